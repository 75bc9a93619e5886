// Sweeps, job deletion and retention, listing filters and pages, and provenance (service
// label): a real demd, real dem-worker processes, the real dem-client.
#include "server/h5/h5_file.hpp"
#include "service_harness.hpp"

#include <cmath>
#include <set>
#include <sstream>

namespace demd_test {
namespace {

std::vector<std::string> csv_lines(const std::string& csv) {
    std::vector<std::string> out;
    std::istringstream in(csv);
    std::string line;
    while (std::getline(in, line)) {
        if (!line.empty() && line.back() == '\r')
            line.pop_back();
        if (!line.empty())
            out.push_back(line);
    }
    return out;
}

// A column of n unit spheres on the floor of a box exactly as wide, under gravity, relaxed to
// rest: the floor carries the weight of all, so its overlap is (n m g / k_n)^(2/3).
constexpr int column_n = 5;

std::string column_text() {
    std::string text = "# x y z\n";
    for (int k = 0; k < column_n; ++k)
        text += "0.5 0.5 " + std::to_string(0.5 + k) + "\n";
    return text;
}

json column_spec() {
    return {{"name", "column"},
            {"packing", {{"path", "column.txt"}}},
            {"container", {{"type", "box"}, {"lo", {0, 0, 0}}, {"hi", {1, 1, column_n + 2}}}},
            {"fixed", {{"boundary_distance", 0}}},
            {"model", {{"kn", 1e5}, {"restitution", 0.5}}},
            {"run",
             {{"max_steps", 400'000},
              {"threads", 1},
              {"sample_every", 1000},
              {"stop",
               {{"kinetic_energy_per_sphere", 1e-16}, {"check_every", 100}, {"consecutive", 5}}}}}};
}

TEST(Sweeps, ColumnOverKnFromTheClientMatchesHertzForEveryJob) {
    Daemon d({"--workers", "2"});
    d.start();
    const std::string dir = make_temp_dir("sweep-col");
    write_file(dir + "/column.txt", column_text());
    write_file(dir + "/spec.json", column_spec().dump());
    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    ClientResult r = run_client(
        {"--json", "sweep", dir + "/spec.json", "--set", "model.kn=1e4,1e5,1e6", "--wait"}, env,
        120);
    ASSERT_EQ(r.code, 0) << r.err << r.out;
    const json sweep = json::parse(r.out.substr(0, r.out.find('\n')));
    const std::string sweep_id = sweep.at("id");
    ASSERT_EQ(sweep.at("jobs").size(), 3u);

    RpcConn c(d.rpc_port);
    std::set<double> kns;
    for (const json& j : sweep.at("jobs")) {
        const std::string id = j.at("id");
        const double kn = j.at("parameters").at("model.kn");
        kns.insert(kn);
        const json job = d.wait_final(id, 60);
        ASSERT_EQ(job.at("state"), "succeeded") << job.dump();
        EXPECT_EQ(job.at("sweep"), sweep_id);
        EXPECT_EQ(job.at("parameters"), (json{{"model.kn", kn}}));
        EXPECT_EQ(job.at("name").get<std::string>().rfind("column [model.kn=", 0), 0u);
        EXPECT_EQ(job.at("summary").at("stop_reason"), "converged");
        // The physics: the floor's overlap under the column's weight (m = g = d = 1). At rest to
        // a kinetic energy of 1e-16 per sphere (speeds of 1.4e-8), an oscillation about the
        // equilibrium has amplitude v / omega, omega = (1.5 k_n xi^(1/2))^(1/2) >= 34 here: below
        // 1e-9 d, at most 4e-7 of the overlap (2.9e-4 d at k_n 1e6). 1e-5 leaves room for that.
        auto f = dem::server::H5File::open_read(d.job_dir(id) + "/result.h5");
        const std::vector<double> x = f.read_doubles("/particles/final/position");
        double z_min = 1e9;
        for (std::size_t i = 2; i < x.size(); i += 3)
            z_min = std::min(z_min, x[i]);
        const double expected = std::pow(column_n / kn, 2.0 / 3.0);
        EXPECT_NEAR((0.5 - z_min) / expected, 1.0, 1e-5) << "k_n " << kn;
        // The spec stored with the result is the base with the point's value.
        const json spec = json::parse(f.read_string_attribute("/", "spec"));
        EXPECT_EQ(spec.at("model").at("kn"), kn);
        // Provenance: the result says what made it.
        const json s = job.at("summary");
        EXPECT_EQ(s.at("job_id"), id);
        EXPECT_EQ(s.at("sweep_id"), sweep_id);
        EXPECT_EQ(s.at("input_name"), "column.txt");
        EXPECT_EQ(s.at("input_sha256"), sha256_hex(column_text()));
        EXPECT_EQ(s.at("created_at"), job.at("submitted_at"));
        EXPECT_EQ(f.read_string_attribute("/", "job_id"), id);
        EXPECT_EQ(f.read_string_attribute("/", "sweep_id"), sweep_id);
        EXPECT_EQ(f.read_string_attribute("/", "input_sha256"), sha256_hex(column_text()));
    }
    EXPECT_EQ(kns, (std::set<double>{1e4, 1e5, 1e6}));

    const json status = c.call("sweep.status", {{"id", sweep_id}}).at("result");
    EXPECT_EQ(status.at("state"), "succeeded");
    EXPECT_EQ(status.at("mode"), "product");
    EXPECT_EQ(status.at("counts").at("succeeded"), 3);
    for (const json& j : status.at("jobs")) {
        EXPECT_EQ(j.at("state"), "succeeded");
        EXPECT_GT(j.at("headline").at("steps").get<int>(), 0);
    }
    EXPECT_EQ(c.call("job.list", {{"sweep", sweep_id}}).at("result").at("jobs").size(), 3u);

    r = run_client({"sweep-table", sweep_id, "-o", dir + "/table.csv"}, env);
    ASSERT_EQ(r.code, 0) << r.err;
    const std::string csv = read_file(dir + "/table.csv");
    const auto lines = csv_lines(csv);
    ASSERT_EQ(lines.size(), 4u) << csv;
    EXPECT_EQ(lines[0].rfind("model.kn,id,state,steps,stop_reason,final_mean_height,"
                             "contact_number,packing_fraction,pressure",
                             0),
              0u)
        << lines[0];
    for (std::size_t k = 1; k < lines.size(); ++k)
        EXPECT_NE(lines[k].find(",succeeded,"), std::string::npos) << lines[k];
    const HttpResult h =
        http_request(d.http_port, http::verb::get, "/v1/sweeps/" + sweep_id + "/table.csv");
    EXPECT_EQ(h.status, 200);
    EXPECT_EQ(h.headers.at("Content-Type"), "text/csv; charset=utf-8");
    EXPECT_EQ(h.body, csv);
    r = run_client({"sweep-status", sweep_id}, env);
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.out.find("succeeded"), std::string::npos) << r.out;
    fs::remove_all(dir);
}

TEST(Sweeps, OneBadPointRefusesTheWholeSweepAndQueuesNothing) {
    Daemon d;
    d.start();
    const json base = tiny_spec(100, "bad-sweep");
    HttpResult h =
        http_request(d.http_port, http::verb::post, "/v1/sweeps",
                     json{{"spec", base}, {"parameters", {{"model.kn", {1e5, -1.0, 1e6}}}}}.dump());
    EXPECT_EQ(h.status, 422) << h.body;
    json e = h.json_body().at("error");
    EXPECT_EQ(e.at("code"), "bad_spec");
    EXPECT_NE(e.at("message").get<std::string>().find(R"(sweep point {"model.kn":-1.0})"),
              std::string::npos)
        << e.dump();
    EXPECT_EQ(e.at("details").at("field"), "model.kn");
    EXPECT_EQ(e.at("details").at("parameters"), (json{{"model.kn", -1.0}}));

    RpcConn c(d.rpc_port);
    json a = c.call("sweep.submit", {{"spec", base},
                                     {"parameters", {{"model.mu", {0.1, 0.2}}, {"run.dt", {1e-3}}}},
                                     {"mode", "zip"}});
    EXPECT_EQ(error_code_of(a), "invalid_params") << a.dump();
    a = c.call("sweep.submit", {{"spec", base}, {"parameters", {{"model.mu", json::array()}}}});
    EXPECT_EQ(error_code_of(a), "invalid_params") << a.dump();
    // 100 x 100 points: more than one sweep may make (max_sweep_jobs, 1000 by default).
    json many = json::array();
    for (int k = 0; k < 100; ++k)
        many.push_back(0.01 * (k + 1));
    a = c.call("sweep.submit",
               {{"spec", base}, {"parameters", {{"model.mu", many}, {"model.kt_over_kn", many}}}});
    EXPECT_EQ(error_code_of(a), "limit_exceeded") << a.dump();
    EXPECT_EQ(a.at("error").at("data").at("details").at("limit"), "max_sweep_jobs");
    EXPECT_NE(a.at("error").at("message").get<std::string>().find("10000 points"),
              std::string::npos);

    EXPECT_TRUE(c.call("job.list").at("result").at("jobs").empty());
    EXPECT_TRUE(c.call("sweep.list").at("result").at("sweeps").empty());
    EXPECT_TRUE(fs::is_empty(d.data() + "/jobs"));
    // The same request, made valid, goes through; its idempotency key gives it back again.
    const json ok = {
        {"spec", base}, {"parameters", {{"model.kn", {1e5, 1e6}}}}, {"idempotency_key", "k-1"}};
    h = http_request(d.http_port, http::verb::post, "/v1/sweeps", ok.dump());
    EXPECT_EQ(h.status, 201) << h.body;
    const std::string id = h.json_body().at("id");
    h = http_request(d.http_port, http::verb::post, "/v1/sweeps", ok.dump());
    EXPECT_EQ(h.status, 200);
    EXPECT_EQ(h.json_body().at("id"), id);
    EXPECT_EQ(c.call("job.list").at("result").at("jobs").size(), 2u);
}

TEST(Sweeps, Kill9MidSweepLosesNoJobAndRunsNoneTwice) {
    Daemon d({"--workers", "1"});
    d.start();
    // Four children, one at a time, each long enough to be killed while it runs.
    const json base = tiny_spec(40'000, "kill-sweep", 8);
    RpcConn c(d.rpc_port);
    const json sw = c.call("sweep.submit",
                           {{"spec", base}, {"parameters", {{"model.mu", {0.3, 0.4, 0.5, 0.6}}}}})
                        .at("result");
    const std::string id = sw.at("id");
    ASSERT_EQ(sw.at("jobs").size(), 4u);
    const std::string first = sw.at("jobs").at(0).at("id");
    ASSERT_TRUE(wait_for(
        [&] {
            const json j = d.status(first);
            return j.at("state") == "running" && j.at("progress").is_object() &&
                   fs::exists(d.job_dir(first) + "/checkpoint.bin");
        },
        60))
        << d.log();
    d.kill9();
    d.start();
    for (const json& j : sw.at("jobs")) {
        const json job = d.wait_final(j.at("id"), 120);
        EXPECT_EQ(job.at("state"), "succeeded") << job.dump();
        EXPECT_EQ(job.at("sweep"), id);
    }
    RpcConn c2(d.rpc_port);
    const json status = c2.call("sweep.status", {{"id", id}}).at("result");
    EXPECT_EQ(status.at("state"), "succeeded");
    EXPECT_EQ(status.at("size"), 4);
    EXPECT_EQ(c2.call("job.list").at("result").at("jobs").size(), 4u); // none lost, none added
    EXPECT_EQ(d.status(first).at("attempts"), 2);
}

TEST(Sweeps, CancelAndDelete) {
    Daemon d({"--workers", "1"});
    d.start();
    RpcConn c(d.rpc_port);
    const json sw = c.call("sweep.submit", {{"spec", tiny_spec(400'000, "cancel-sweep", 8)},
                                            {"parameters", {{"model.mu", {0.3, 0.4, 0.5}}}}})
                        .at("result");
    const std::string id = sw.at("id");
    const std::string first = sw.at("jobs").at(0).at("id");
    ASSERT_TRUE(wait_for([&] { return d.status(first).at("state") == "running"; }, 30));
    json a = c.call("sweep.delete", {{"id", id}});
    EXPECT_EQ(error_code_of(a), "conflict") << a.dump(); // a job runs
    a = c.call("sweep.cancel", {{"id", id}});
    ASSERT_TRUE(a.contains("result")) << a.dump();
    for (const json& j : sw.at("jobs"))
        EXPECT_EQ(d.wait_final(j.at("id"), 60).at("state"), "cancelled");
    EXPECT_EQ(c.call("sweep.status", {{"id", id}}).at("result").at("state"), "cancelled");
    const HttpResult h = http_request(d.http_port, http::verb::delete_, "/v1/sweeps/" + id);
    EXPECT_EQ(h.status, 200) << h.body;
    EXPECT_EQ(error_code_of(c.call("sweep.status", {{"id", id}})), "not_found");
    for (const json& j : sw.at("jobs")) {
        EXPECT_EQ(error_code_of(c.call("job.status", {{"id", j.at("id")}})), "not_found");
        EXPECT_FALSE(fs::exists(d.job_dir(j.at("id"))));
    }
}

TEST(Jobs, DeleteRefusesARunningJobAndRemovesTheRestWithTheirInput) {
    // Inputs no job reads go once last uploaded 3 s ago; looked for every second.
    Daemon d({"--workers", "1", "--orphan-input-grace", "3", "--retention-interval", "1"});
    d.start();
    RpcConn c(d.rpc_port);
    std::string text;
    const json lattice = tiny_spec(1, "x", 8); // kept: the loop reads into it
    for (const json& p : lattice.at("packing").at("positions"))
        text += p[0].dump() + " " + p[1].dump() + " " + p[2].dump() + "\n";
    const json up = c.call("input.upload", {{"text", text}, {"name", "lattice.txt"}});
    ASSERT_TRUE(up.contains("result")) << up.dump();
    const json in = up.at("result");
    const std::string input_file = d.data() + "/inputs/" + in.at("id").get<std::string>() + ".txt";
    ASSERT_TRUE(fs::exists(input_file));
    json spec = tiny_spec(400'000, "long", 8);
    spec["packing"] = {{"input", in.at("id")}};
    const std::string running = c.call("job.submit", {{"spec", spec}}).at("result").at("id");
    const std::string queued = c.call("job.submit", {{"spec", spec}}).at("result").at("id");
    ASSERT_TRUE(wait_for([&] { return d.status(running).at("state") == "running"; }, 30));

    HttpResult h = http_request(d.http_port, http::verb::delete_, "/v1/jobs/" + running);
    EXPECT_EQ(h.status, 409) << h.body;
    EXPECT_EQ(h.json_body().at("error").at("code"), "conflict");
    EXPECT_EQ(d.status(running).at("state"), "running");

    json a = c.call("job.delete", {{"id", queued}}); // dequeued
    ASSERT_TRUE(a.contains("result")) << a.dump();
    EXPECT_EQ(error_code_of(c.call("job.status", {{"id", queued}})), "not_found");
    EXPECT_FALSE(fs::exists(d.job_dir(queued)));
    EXPECT_TRUE(fs::exists(input_file)); // the running job still reads it

    c.call("job.cancel", {{"id", running}});
    EXPECT_EQ(d.wait_final(running, 60).at("state"), "cancelled");
    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    // Uploaded again just before the delete (a client about to submit): kept for the grace,
    // then removed, as no job reads it.
    ASSERT_TRUE(c.call("input.upload", {{"text", text}}).contains("result"));
    const ClientResult r = run_client({"delete", running}, env);
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_FALSE(fs::exists(d.job_dir(running)));
    EXPECT_TRUE(fs::exists(input_file));
    EXPECT_TRUE(wait_for([&] { return !fs::exists(input_file); }, 10)) << d.log();
    EXPECT_NE(d.log().find("removed (no job reads it any more)"), std::string::npos);
    EXPECT_EQ(error_code_of(c.call("job.delete", {{"id", running}})), "not_found");
    EXPECT_NE(d.log().find("deleted"), std::string::npos);
}

TEST(Jobs, RetentionDeletesEndedJobsOlderThanItsDays) {
    // 0.00003 days: 2.6 s after its end a job is due; looked for every second.
    Daemon d({"--retention-days", "0.00003", "--retention-interval", "1"});
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id = c.call("job.submit", {{"spec", tiny_spec(100)}}).at("result").at("id");
    const json job = d.wait_final(id, 30);
    ASSERT_EQ(job.at("state"), "succeeded");
    EXPECT_TRUE(fs::exists(d.job_dir(id))); // not yet due
    EXPECT_TRUE(wait_for(
        [&] {
            return error_code_of(c.call("job.status", {{"id", id}})) == "not_found";
        },
        20))
        << d.log();
    EXPECT_FALSE(fs::exists(d.job_dir(id)));
    EXPECT_NE(d.log().find("retention: deleted 1 job"), std::string::npos) << d.log();
}

TEST(Jobs, ListFiltersAndPagesOnBothApisAndTheClient) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    std::vector<std::string> ids;
    for (const char* name : {"alpha-1", "alpha-2", "beta-1", "alpha-3", "beta-2"})
        ids.push_back(c.call("job.submit", {{"spec", tiny_spec(10, name)}}).at("result").at("id"));
    for (const std::string& id : ids)
        d.wait_final(id, 30);
    // Pages of two, newest first, until next_cursor is null.
    std::vector<std::string> seen;
    json cursor = nullptr;
    for (int page = 0; page < 5; ++page) {
        json params = {{"limit", 2}};
        if (!cursor.is_null())
            params["cursor"] = cursor;
        const json r = c.call("job.list", params).at("result");
        for (const json& j : r.at("jobs"))
            seen.push_back(j.at("id"));
        cursor = r.at("next_cursor");
        if (cursor.is_null())
            break;
    }
    EXPECT_EQ(seen, (std::vector<std::string>{ids[4], ids[3], ids[2], ids[1], ids[0]}));
    EXPECT_EQ(c.call("job.list", {{"name", "alpha"}}).at("result").at("jobs").size(), 3u);
    EXPECT_EQ(c.call("job.list", {{"name", "alpha"}, {"state", "succeeded"}})
                  .at("result")
                  .at("jobs")
                  .size(),
              3u);
    EXPECT_TRUE(
        c.call("job.list", {{"since", "2999-01-01T00:00:00Z"}}).at("result").at("jobs").empty());
    EXPECT_EQ(
        c.call("job.list", {{"since", "2000-01-01T00:00:00Z"}}).at("result").at("jobs").size(), 5u);
    EXPECT_EQ(error_code_of(c.call("job.list", {{"since", "yesterday"}})), "invalid_params");
    EXPECT_EQ(error_code_of(c.call("job.list", {{"cursor", "abc"}})), "invalid_params");

    HttpResult h = http_request(d.http_port, http::verb::get, "/v1/jobs?name=beta&limit=1");
    ASSERT_EQ(h.status, 200);
    json r = h.json_body();
    ASSERT_EQ(r.at("jobs").size(), 1u);
    EXPECT_EQ(r.at("jobs")[0].at("id"), ids[4]);
    h = http_request(d.http_port, http::verb::get,
                     "/v1/jobs?name=beta&limit=1&cursor=" + r.at("next_cursor").get<std::string>());
    r = h.json_body();
    ASSERT_EQ(r.at("jobs").size(), 1u);
    EXPECT_EQ(r.at("jobs")[0].at("id"), ids[2]);
    EXPECT_TRUE(r.at("next_cursor").is_null());

    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    ClientResult cr = run_client({"list", "--name", "alpha", "--limit", "2"}, env);
    EXPECT_EQ(cr.code, 0) << cr.err;
    EXPECT_NE(cr.out.find("alpha-3"), std::string::npos) << cr.out;
    EXPECT_NE(cr.out.find("more: --cursor "), std::string::npos) << cr.out;
    cr = run_client({"list", "--since", "yesterday"}, env);
    EXPECT_NE(cr.code, 0);
    EXPECT_NE(cr.err.find("since"), std::string::npos) << cr.err;
}

} // namespace
} // namespace demd_test
