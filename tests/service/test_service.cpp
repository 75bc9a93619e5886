// Service tests (label "service"): a real demd on 127.0.0.1 port 0, real dem-worker processes,
// the real dem-client, real files. Tiny jobs (64 spheres, a few thousand steps) keep each test
// to seconds.
#include "server/h5/h5_file.hpp"
#include "service_harness.hpp"

#include <atomic>
#include <mutex>
#include <set>

namespace demd_test {
namespace {

std::string base64_decode(const std::string& in) {
    std::string out(in.size() / 4 * 3 + 3, '\0');
    const int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                  reinterpret_cast<const unsigned char*>(in.data()),
                                  static_cast<int>(in.size()));
    out.resize(static_cast<std::size_t>(n));
    std::size_t pad = 0;
    for (std::size_t i = in.size(); i > 0 && in[i - 1] == '='; --i)
        ++pad;
    out.resize(out.size() - pad);
    return out;
}

json submit(RpcConn& c, const json& spec, const json& extra = json::object()) {
    json params = extra;
    params["spec"] = spec;
    const json r = c.call("job.submit", params);
    EXPECT_TRUE(r.contains("result")) << r.dump();
    return r.value("result", json::object());
}

// ---- the happy paths ----

TEST(Service, RpcSubmitPollWatchFetch) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    EXPECT_EQ(c.call("ping").at("result"), "pong");
    EXPECT_EQ(c.call("version").at("result").at("api"), 1);

    const json job = submit(c, tiny_spec(3000, "rpc-job"));
    const std::string id = job.at("id");
    EXPECT_EQ(job.at("state"), "queued");
    EXPECT_EQ(job.at("name"), "rpc-job");
    EXPECT_EQ(job.at("priority"), 0);
    EXPECT_TRUE(job.at("submitted_at").get<std::string>().ends_with("Z"));

    // Poll.
    const json done = d.wait_final(id);
    EXPECT_EQ(done.at("state"), "succeeded") << done.dump();
    EXPECT_EQ(done.at("stop_reason"), "max_steps");
    EXPECT_TRUE(done.at("error").is_null());
    EXPECT_EQ(done.at("summary").at("steps"), 3000);
    EXPECT_EQ(done.at("progress").at("step"), 3000);
    EXPECT_FALSE(done.at("started_at").is_null());
    EXPECT_FALSE(done.at("finished_at").is_null());

    // Watch a second, longer job: notifications, then its final state as the result.
    // 512 spheres: ~0.6 s of work, so that progress is sent before it ends.
    const std::string id2 = submit(c, tiny_spec(30000, "watched", 8)).at("id");
    c.notifications.clear();
    const json w = c.call("job.watch", {{"id", id2}});
    ASSERT_TRUE(w.contains("result")) << w.dump();
    EXPECT_EQ(w.at("result").at("state"), "succeeded");
    ASSERT_FALSE(c.notifications.empty());
    EXPECT_EQ(c.notifications.front().at("method"), "job.state");
    bool progress_seen = false;
    for (const json& n : c.notifications) {
        EXPECT_EQ(n.at("params").at("id"), id2);
        progress_seen = progress_seen || n.at("method") == "job.progress";
    }
    EXPECT_TRUE(progress_seen);
    // Watching a finished job answers at once.
    EXPECT_EQ(c.call("job.watch", {{"id", id}}).at("result").at("state"), "succeeded");

    // Files and fetch in small chunks: the bytes the worker wrote, with their sha256.
    const json files = c.call("job.files", {{"id", id}}).at("result").at("files");
    std::set<std::string> names;
    for (const json& f : files)
        names.insert(f.at("name").get<std::string>());
    EXPECT_TRUE(names.count("result.h5") && names.count("summary.json") && names.count("log.txt") &&
                names.count("spec.json"));
    const std::string on_disk = read_file(d.job_dir(id) + "/result.h5");
    ASSERT_GT(on_disk.size(), 1000u);
    std::string fetched, sha;
    std::uint64_t offset = 0;
    int chunks = 0;
    for (;;) {
        const json r = c.call(
            "job.fetch", {{"id", id}, {"file", "result.h5"}, {"offset", offset}, {"length", 4096}});
        ASSERT_TRUE(r.contains("result")) << r.dump();
        const json& f = r.at("result");
        EXPECT_EQ(f.at("size"), on_disk.size());
        EXPECT_EQ(f.at("offset"), offset);
        sha = f.at("sha256");
        const std::string data = base64_decode(f.at("data"));
        fetched += data;
        offset += data.size();
        ++chunks;
        if (f.at("eof").get<bool>())
            break;
    }
    EXPECT_GT(chunks, 2);
    EXPECT_EQ(fetched, on_disk); // byte for byte
    EXPECT_EQ(sha, sha256_hex(on_disk));
    for (const json& f : files) {
        if (f.at("name") == "result.h5") {
            EXPECT_EQ(f.at("sha256"), sha);
        }
    }

    // The real client: fetch to a folder, verified; cmp with the worker's file.
    const std::string out = make_temp_dir("fetch");
    const ClientResult cr =
        run_client({"--server", d.server(), "fetch", id, "result.h5", "summary.json", "-o", out});
    EXPECT_EQ(cr.code, 0) << cr.err;
    EXPECT_EQ(read_file(out + "/result.h5"), on_disk);
    EXPECT_EQ(std::system(("cmp -s " + out + "/result.h5 " + d.job_dir(id) + "/result.h5").c_str()),
              0);
    EXPECT_EQ(json::parse(read_file(out + "/summary.json")).at("steps"), 3000);
    fs::remove_all(out);
}

TEST(Service, HttpSubmitEventsFilesRange) {
    Daemon d;
    d.start();
    const json body = {{"spec", tiny_spec(20000, "http-job")}, {"priority", 2}};
    HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs", body.dump(),
                                {{"Content-Type", "application/json"}});
    ASSERT_EQ(r.status, 201) << r.body;
    const json job = r.json_body();
    const std::string id = job.at("id");
    EXPECT_EQ(job.at("priority"), 2);

    // Server-Sent Events until the end.
    {
        const std::string text = read_events(d.http_port, id);
        EXPECT_NE(text.find("HTTP/1.1 200"), std::string::npos) << text;
        EXPECT_NE(text.find("Content-Type: text/event-stream"), std::string::npos);
        EXPECT_NE(text.find("event: state\ndata: {"), std::string::npos);
        const auto end = text.find("event: end\ndata: ");
        ASSERT_NE(end, std::string::npos) << text;
        const std::string data = text.substr(end + 17, text.find('\n', end + 17) - end - 17);
        EXPECT_EQ(json::parse(data).at("state"), "succeeded");
    }

    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id);
    ASSERT_EQ(r.status, 200);
    EXPECT_EQ(r.json_body().at("state"), "succeeded");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs?state=succeeded&limit=10");
    ASSERT_EQ(r.status, 200);
    ASSERT_EQ(r.json_body().at("jobs").size(), 1u);
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files");
    ASSERT_EQ(r.status, 200);
    EXPECT_GE(r.json_body().at("files").size(), 4u);

    const std::string on_disk = read_file(d.job_dir(id) + "/result.h5");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/result.h5");
    ASSERT_EQ(r.status, 200);
    EXPECT_EQ(r.body, on_disk);
    EXPECT_EQ(r.headers["Accept-Ranges"], "bytes");
    EXPECT_EQ(r.headers["Content-Type"], "application/x-hdf5");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/result.h5", "",
                     {{"Range", "bytes=100-1099"}});
    ASSERT_EQ(r.status, 206);
    EXPECT_EQ(r.body, on_disk.substr(100, 1000));
    EXPECT_EQ(r.headers["Content-Range"], "bytes 100-1099/" + std::to_string(on_disk.size()));
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/result.h5", "",
                     {{"Range", "bytes=-10"}});
    EXPECT_EQ(r.body, on_disk.substr(on_disk.size() - 10));
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/result.h5", "",
                     {{"Range", "bytes=" + std::to_string(on_disk.size()) + "-"}});
    EXPECT_EQ(r.status, 416);
    EXPECT_EQ(r.headers["Content-Range"], "bytes */" + std::to_string(on_disk.size()));
    r = http_request(d.http_port, http::verb::head, "/v1/jobs/" + id + "/files/summary.json");
    EXPECT_EQ(r.status, 200);
    EXPECT_EQ(r.headers["Content-Length"],
              std::to_string(fs::file_size(d.job_dir(id) + "/summary.json")));

    // Upload over HTTP, then a job that names the input.
    std::string text = "# x y z\n";
    const json lattice = tiny_spec();
    for (const json& p : lattice.at("packing").at("positions"))
        text += std::to_string(p[0].get<double>()) + " " + std::to_string(p[1].get<double>()) +
                " " + std::to_string(p[2].get<double>()) + "\n";
    r = http_request(d.http_port, http::verb::post, "/v1/inputs", text);
    ASSERT_EQ(r.status, 201) << r.body;
    const json in = r.json_body();
    EXPECT_EQ(in.at("spheres"), 64);
    EXPECT_EQ(in.at("sha256"), sha256_hex(text));
    json spec = tiny_spec(1000, "from-input");
    spec["packing"] = {{"input", in.at("id")}};
    r = http_request(d.http_port, http::verb::post, "/v1/jobs", json{{"spec", spec}}.dump());
    ASSERT_EQ(r.status, 201) << r.body;
    const json fin = d.wait_final(r.json_body().at("id"));
    EXPECT_EQ(fin.at("state"), "succeeded") << fin.dump();
    // The worker's spec names the stored upload by absolute path.
    const json worker_spec = json::parse(read_file(d.job_dir(fin.at("id")) + "/spec.json"));
    EXPECT_EQ(worker_spec.at("packing").at("path"),
              d.data() + "/inputs/" + in.at("id").get<std::string>() + ".txt");

    r = http_request(d.http_port, http::verb::get, "/v1/health");
    ASSERT_EQ(r.status, 200);
    EXPECT_EQ(r.json_body().at("status"), "ok");
    r = http_request(d.http_port, http::verb::get, "/metrics");
    ASSERT_EQ(r.status, 200);
    EXPECT_NE(r.headers["Content-Type"].find("text/plain"), std::string::npos);
    EXPECT_NE(r.body.find("demd_jobs{state=\"succeeded\"} 2"), std::string::npos) << r.body;
    EXPECT_NE(r.body.find("demd_queue_length 0"), std::string::npos);
    EXPECT_NE(r.body.find("demd_workers_running "), std::string::npos);
    EXPECT_NE(r.body.find("demd_steps_per_second "), std::string::npos);
    EXPECT_NE(r.body.find("demd_requests_total{api=\"http\",route=\"/v1/jobs\",status=\"201\"} 2"),
              std::string::npos);
    EXPECT_NE(r.body.find("route=\"/v1/jobs/{id}/files/{name}\",status=\"206\""),
              std::string::npos);
}

TEST(Service, ClientSubmitUploadsThePackingAndWaits) {
    Daemon d;
    d.start();
    const std::string dir = make_temp_dir("client");
    std::string text;
    const json lattice = tiny_spec();
    for (const json& p : lattice.at("packing").at("positions"))
        text += p[0].dump() + " " + p[1].dump() + " " + p[2].dump() + "\n";
    write_file(dir + "/pack.txt", text);
    json spec = tiny_spec(2000, "client-job");
    spec["packing"] = {{"path", "pack.txt"}}; // relative to the spec: uploaded by the client
    write_file(dir + "/spec.json", spec.dump());
    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    ClientResult r = run_client({"--json", "submit", dir + "/spec.json", "--wait"}, env);
    ASSERT_EQ(r.code, 0) << r.err;
    std::istringstream lines(r.out);
    std::string first, line, last;
    std::getline(lines, first);
    while (std::getline(lines, line))
        if (!line.empty())
            last = line;
    const std::string id = json::parse(first).at("id");
    EXPECT_EQ(json::parse(last).at("state"), "succeeded");
    r = run_client({"status", id}, env);
    EXPECT_EQ(r.code, 0);
    EXPECT_NE(r.out.find("succeeded"), std::string::npos);
    r = run_client({"--json", "list", "--state", "succeeded"}, env);
    EXPECT_EQ(json::parse(r.out).at("jobs").size(), 1u);
    r = run_client({"wait", id}, env);
    EXPECT_EQ(r.code, 0);
    r = run_client({"files", id}, env);
    EXPECT_NE(r.out.find("result.h5"), std::string::npos);
    // The README's command: every file of the job, each checked against its sha256.
    r = run_client({"fetch", id, "-o", dir + "/results"}, env);
    ASSERT_EQ(r.code, 0) << r.err;
    for (const char* name : {"result.h5", "summary.json", "result.xdmf", "log.txt", "spec.json"})
        EXPECT_TRUE(fs::exists(dir + "/results/" + name)) << name << "\n" << r.out;
    EXPECT_EQ(json::parse(read_file(dir + "/results/summary.json")).at("stop_reason"),
              json::parse(read_file(d.job_dir(id) + "/summary.json")).at("stop_reason"));
    r = run_client({"--json", "fetch", id, "-o", dir + "/again"}, env);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_GE(json::parse(r.out).at("files").size(), 4u) << r.out;
    fs::remove_all(dir);
}

// A tomography file laid out "id x y z": refused without packing.columns, with an error that
// names the file and the layout; read with them, through the upload, as the spec says.
TEST(Service, ClientUploadsAFileWithItsColumns) {
    Daemon d;
    d.start();
    const std::string dir = make_temp_dir("columns");
    std::string text = "# id x y z\n";
    int id = 1;
    const json lattice = tiny_spec(); // kept: the loop reads into it
    for (const json& p : lattice.at("packing").at("positions"))
        text +=
            std::to_string(id++) + " " + p[0].dump() + " " + p[1].dump() + " " + p[2].dump() + "\n";
    write_file(dir + "/tomo.txt", text);
    json spec = tiny_spec(1000, "columns-job");
    spec["packing"] = {{"path", "tomo.txt"}};
    write_file(dir + "/spec.json", spec.dump());
    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    ClientResult r = run_client({"submit", dir + "/spec.json"}, env);
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.err.find("tomo.txt: line 2: the first column counts 1 by 1"), std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("packing.columns"), std::string::npos) << r.err;

    spec["packing"]["columns"] = {"id", "x", "y", "z"};
    write_file(dir + "/spec.json", spec.dump());
    r = run_client({"--json", "submit", dir + "/spec.json", "--wait"}, env);
    ASSERT_EQ(r.code, 0) << r.err;
    const std::string job = json::parse(r.out.substr(0, r.out.find('\n'))).at("id");
    const json stored = json::parse(read_file(d.job_dir(job) + "/spec.json"));
    EXPECT_EQ(stored.at("packing").at("columns"), json({"id", "x", "y", "z"}));
    const json summary = json::parse(read_file(d.job_dir(job) + "/summary.json"));
    EXPECT_EQ(summary.at("spheres"), 64);

    // The same over HTTP: the name and the layout in the query.
    HttpResult h = http_request(d.http_port, http::verb::post, "/v1/inputs?name=tomo.txt", text);
    EXPECT_EQ(h.status, 422) << h.body;
    EXPECT_EQ(h.json_body().at("error").at("message").get<std::string>().rfind(
                  "tomo.txt: line 2: the first column counts", 0),
              0u)
        << h.body;
    h = http_request(d.http_port, http::verb::post, "/v1/inputs?name=tomo.txt&columns=id,x,y,z",
                     text);
    EXPECT_EQ(h.status, 201) << h.body;
    EXPECT_EQ(h.json_body().at("spheres"), 64);
    fs::remove_all(dir);
}

TEST(Service, PackingPathsOnlyWhenAllowed) {
    const std::string dir = make_temp_dir("paths");
    std::string text;
    const json lattice = tiny_spec();
    for (const json& p : lattice.at("packing").at("positions"))
        text += p[0].dump() + " " + p[1].dump() + " " + p[2].dump() + "\n";
    write_file(dir + "/pack.txt", text);
    json spec = tiny_spec(500, "server-file");
    spec["packing"] = {{"path", dir + "/pack.txt"}};
    {
        Daemon d;
        d.start();
        RpcConn c(d.rpc_port);
        const json r = c.call("job.submit", {{"spec", spec}});
        EXPECT_EQ(error_code_of(r), "bad_spec");
    }
    Daemon d({"--allow-packing-paths"});
    d.start();
    RpcConn c(d.rpc_port);
    const json job = submit(c, spec);
    EXPECT_EQ(d.wait_final(job.at("id")).at("state"), "succeeded");
    json missing = spec;
    missing["packing"] = {{"path", dir + "/nope.txt"}};
    const json r = c.call("job.submit", {{"spec", missing}});
    EXPECT_EQ(error_code_of(r), "bad_spec");
    EXPECT_NE(r.at("error").at("message").get<std::string>().find("no file"), std::string::npos);
    fs::remove_all(dir);
}

// A job with a protocol: its progress names the stage, its summary lists the stages, and a
// stage kind that does not exist is refused at submit.
TEST(Service, ProtocolJobShowsItsStages) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    json spec = tiny_spec(20000, "protocol-job");
    spec["protocol"] = json::parse(R"([
        {"kind": "relax", "name": "drop", "max_steps": 2000, "stop": null},
        {"kind": "tilt", "rate": 50, "max_angle": 5, "after_avalanche": 0}])");
    const std::string id = submit(c, spec).at("id");
    const json done = d.wait_final(id);
    EXPECT_EQ(done.at("state"), "succeeded") << done.dump();
    const json& stages = done.at("summary").at("stages");
    ASSERT_EQ(stages.size(), 2u) << done.dump();
    EXPECT_EQ(stages[0].at("name"), "drop");
    EXPECT_EQ(stages[0].at("steps"), 2000);
    EXPECT_EQ(stages[1].at("kind"), "tilt");
    ASSERT_TRUE(done.at("progress").contains("stage")) << done.dump();
    EXPECT_TRUE(done.at("progress").at("stage").contains("kind"));

    json bad = tiny_spec();
    bad["protocol"] = json::parse(R"([{"kind": "relax"}, {"kind": "shake"}])");
    const json r = c.call("job.submit", {{"spec", bad}});
    EXPECT_EQ(error_code_of(r), "bad_spec") << r.dump();
    EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "protocol[1].kind");
}

// Compress and tap through the daemon: a piston to a target stress, held and unloaded, then a
// tap; the summary has each stage's outcome and the progress names the last stage's quantity.
TEST(Service, CompressAndTapStagesRunAsJobs) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    json spec = tiny_spec(400000, "compress-tap");
    spec["run"]["stop"] = {{"kinetic_energy_per_sphere", 1e-7}, {"consecutive", 3}};
    spec["protocol"] = json::parse(R"([
        {"kind": "relax", "name": "settle"},
        {"kind": "compress", "name": "piston", "target_stress": 5, "strain_rate": 2e-3,
         "unload": true},
        {"kind": "tap", "taps": 1, "gamma": 0.5, "frequency": 1}])");
    const std::string id = submit(c, spec).at("id");
    const json done = d.wait_final(id, 120);
    ASSERT_EQ(done.at("state"), "succeeded") << done.dump();
    const json& stages = done.at("summary").at("stages");
    ASSERT_EQ(stages.size(), 3u) << done.dump();
    EXPECT_EQ(stages[1].at("kind"), "compress");
    EXPECT_EQ(stages[1].at("stop_reason"), "unloaded");
    EXPECT_NEAR(stages[1].at("loaded_stress").get<double>(), 5, 0.05);
    EXPECT_TRUE(stages[1].at("residual_strain").is_number());
    EXPECT_EQ(stages[2].at("kind"), "tap");
    EXPECT_EQ(stages[2].at("stop_reason"), "tapped");
    EXPECT_EQ(stages[2].at("taps").size(), 1u);
    EXPECT_EQ(done.at("summary").at("stop_reason"), "tapped");
    EXPECT_EQ(done.at("progress").at("stage").at("kind"), "tap") << done.dump();
    EXPECT_TRUE(done.at("progress").at("stage").contains("tap")) << done.dump();

    json bad = tiny_spec();
    bad["protocol"] = json::parse(R"([{"kind": "compress", "target_strain": 0.01,
                                       "target_stress": 3}])");
    const json r = c.call("job.submit", {{"spec", bad}});
    EXPECT_EQ(error_code_of(r), "bad_spec") << r.dump();
    EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "protocol[0]");
}

// ---- bad input: each gets its own code, and the daemon goes on ----

TEST(Service, BadInputOverJsonRpc) {
    Daemon d({"--max-line-bytes", "4M", "--max-spheres", "100"});
    d.start();
    RpcConn c(d.rpc_port);
    json r = c.raw("{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": ");
    EXPECT_EQ(r.at("error").at("code"), -32700);
    EXPECT_TRUE(r.at("id").is_null());

    r = c.raw(R"({"jsonrpc":"2.0","id":2,"method":"ping","params":{},"x":1})");
    EXPECT_EQ(r.at("error").at("code"), -32600);

    r = c.call("job.frobnicate");
    EXPECT_EQ(r.at("error").at("code"), -32601);

    r = c.call("job.status", {{"idd", "x"}});
    EXPECT_EQ(r.at("error").at("code"), -32602);
    EXPECT_EQ(error_code_of(r), "invalid_params");

    // Nesting a million levels deep: refused, not a crash.
    r = c.raw(R"({"jsonrpc":"2.0","id":4,"method":"ping","params":{"a":)" +
              std::string(1'000'000, '[') + std::string(1'000'000, ']') + "}}");
    EXPECT_EQ(r.at("error").at("data").at("details").at("limit"), "max_json_depth");

    // A line over the limit: its own error, then the connection still works.
    r = c.raw(R"({"jsonrpc":"2.0","id":3,"method":"ping","params":{"pad":")" +
              std::string(5'000'000, 'x') + "\"}}");
    EXPECT_EQ(r.at("error").at("code"), -32005);
    EXPECT_EQ(r.at("error").at("data").at("details").at("limit"), "max_line_bytes");
    EXPECT_EQ(c.call("ping").at("result"), "pong");

    json spec = tiny_spec();
    spec["run"]["max_stepz"] = 5;
    r = c.call("job.submit", {{"spec", spec}});
    EXPECT_EQ(r.at("error").at("code"), -32003);
    EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "run.max_stepz");
    EXPECT_NE(r.at("error").at("message").get<std::string>().find("unknown field"),
              std::string::npos);

    r = c.call("input.upload", {{"text", "0 0 0\n1 1 1\n2 2 abc\n"}});
    EXPECT_EQ(r.at("error").at("code"), -32004);
    EXPECT_EQ(r.at("error").at("data").at("details").at("line"), 3);

    spec = tiny_spec();
    spec["packing"] = {{"text", "0 0 0\n1 x 1\n"}};
    r = c.call("job.submit", {{"spec", spec}});
    EXPECT_EQ(error_code_of(r), "bad_packing");
    EXPECT_EQ(r.at("error").at("data").at("details").at("line"), 2);

    // Too many spheres: 64 allowed in a job of 5^3 = 125.
    r = c.call("job.submit", {{"spec", tiny_spec(100, "big", 5)}});
    EXPECT_EQ(r.at("error").at("code"), -32005);
    EXPECT_EQ(r.at("error").at("data").at("details").at("limit"), "max_spheres");
    std::string many;
    for (int i = 0; i < 101; ++i)
        many += std::to_string(i * 2) + " 0 0\n";
    r = c.call("input.upload", {{"text", many}});
    EXPECT_EQ(error_code_of(r), "limit_exceeded");
    EXPECT_EQ(r.at("error").at("data").at("details").at("limit"), "max_spheres");

    r = c.call("job.status", {{"id", "0123456789abcdef"}});
    EXPECT_EQ(r.at("error").at("code"), -32002);
    r = c.call("job.status", {{"id", "../../etc/passwd"}});
    EXPECT_EQ(r.at("error").at("code"), -32002);

    const std::string id = submit(c, tiny_spec(500)).at("id");
    r = c.call("job.fetch", {{"id", id}, {"file", "../x"}});
    EXPECT_EQ(r.at("error").at("code"), -32007);
    EXPECT_EQ(error_code_of(r), "bad_file");
    r = c.call("job.fetch", {{"id", id}, {"file", "checkpoint.bin"}});
    EXPECT_EQ(error_code_of(r), "bad_file");
    r = c.call("job.fetch", {{"id", "0123456789abcdef"}, {"file", "log.txt"}});
    EXPECT_EQ(error_code_of(r), "not_found");

    spec = tiny_spec();
    spec["packing"] = {{"path", "/etc/passwd"}};
    r = c.call("job.submit", {{"spec", spec}});
    EXPECT_EQ(error_code_of(r), "bad_spec");
    EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "packing.path");
    EXPECT_NE(r.at("error").at("message").get<std::string>().find("upload"), std::string::npos);

    spec = tiny_spec();
    spec["packing"] = {{"input", "in-0000"}};
    r = c.call("job.submit", {{"spec", spec}});
    EXPECT_EQ(error_code_of(r), "not_found");
    EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "packing.input");

    // Batches: answers in one array, notifications unanswered.
    c.send_line(R"([{"jsonrpc":"2.0","id":"a","method":"ping"},{"jsonrpc":"2.0","method":"ping"},)"
                R"({"jsonrpc":"2.0","id":"b","method":"nope"}])");
    r = c.read();
    ASSERT_TRUE(r.is_array());
    ASSERT_EQ(r.size(), 2u);

    // Still serving, on this connection and on new ones.
    EXPECT_EQ(c.call("ping").at("result"), "pong");
    RpcConn c2(d.rpc_port);
    EXPECT_EQ(c2.call("ping").at("result"), "pong");
    EXPECT_EQ(d.wait_final(id).at("state"), "succeeded");
}

TEST(Service, BadInputOverHttp) {
    Daemon d({"--max-request-bytes", "16384"});
    d.start();
    HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs", "{\"spec\": ");
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(r.json_body().at("error").at("code"), "parse_error");
    r = http_request(d.http_port, http::verb::post, "/v1/jobs", "[1]");
    EXPECT_EQ(r.status, 400);
    json spec = tiny_spec();
    spec["model"] = {{"kn", -1}};
    r = http_request(d.http_port, http::verb::post, "/v1/jobs", json{{"spec", spec}}.dump());
    EXPECT_EQ(r.status, 422);
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_spec");
    EXPECT_EQ(r.json_body().at("error").at("details").at("field"), "model.kn");
    r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                     R"({"spec": {"packing": {"text": "0 0 0"}, "name": "a", "name": "b"}})");
    EXPECT_EQ(r.status, 422);
    EXPECT_EQ(r.json_body().at("error").at("details").at("field"), "name");
    r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                     json{{"spec", tiny_spec()}, {"colour", 1}}.dump());
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(r.json_body().at("error").at("code"), "invalid_params");
    r = http_request(d.http_port, http::verb::post, "/v1/jobs", std::string(20000, ' ') + "{}");
    EXPECT_EQ(r.status, 413);
    EXPECT_EQ(r.json_body().at("error").at("details").at("limit"), "max_request_bytes");
    r = http_request(d.http_port, http::verb::post, "/v1/inputs", "1 2\n");
    EXPECT_EQ(r.status, 422);
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_packing");
    EXPECT_EQ(r.json_body().at("error").at("details").at("line"), 1);
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/0123456789abcdef");
    EXPECT_EQ(r.status, 404);
    EXPECT_EQ(r.json_body().at("error").at("code"), "not_found");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/0123456789abcdef/files/../x");
    EXPECT_EQ(r.status, 400);
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_file");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs/abc/files/%2E%2E%2Fdemd.db");
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_file");
    r = http_request(d.http_port, http::verb::get, "/v1/nothing");
    EXPECT_EQ(r.status, 404);
    EXPECT_EQ(r.json_body().at("error").at("code"), "method_not_found");
    r = http_request(d.http_port, http::verb::delete_, "/v1/jobs");
    EXPECT_EQ(r.status, 405);
    EXPECT_EQ(r.headers["Allow"], "GET, POST");
    r = http_request(d.http_port, http::verb::get, "/v1/jobs?limit=-3");
    EXPECT_EQ(r.status, 400);
    // Garbage that is not HTTP.
    {
        const std::string text = exchange_raw(d.http_port, "\x01\x02 nonsense\r\n\r\n");
        EXPECT_NE(text.find("400"), std::string::npos) << text;
    }
    r = http_request(d.http_port, http::verb::get, "/v1/health");
    EXPECT_EQ(r.status, 200);
}

TEST(Service, Token) {
    const std::string dir = make_temp_dir("token");
    write_file(dir + "/token", "s3cret-token-0123456789\n");
    ::chmod((dir + "/token").c_str(), 0600);
    Daemon d({"--token-file", dir + "/token"});
    d.start();
    RpcConn c(d.rpc_port);
    EXPECT_EQ(c.call("ping").at("result"), "pong"); // ping needs no token
    json r = c.call("job.list");
    EXPECT_EQ(r.at("error").at("code"), -32001);
    EXPECT_EQ(error_code_of(r), "unauthorized");
    r = c.call("job.list", json::object(), "s3cret-token-012345678");
    EXPECT_EQ(r.at("error").at("code"), -32001);
    r = c.call("job.list", json::object(), "s3cret-token-0123456789");
    EXPECT_TRUE(r.contains("result")) << r.dump();
    r = c.call("job.watch", {{"id", "0123456789abcdef"}});
    EXPECT_EQ(r.at("error").at("code"), -32001);

    HttpResult h = http_request(d.http_port, http::verb::get, "/v1/jobs");
    EXPECT_EQ(h.status, 401);
    EXPECT_EQ(h.json_body().at("error").at("code"), "unauthorized");
    EXPECT_NE(h.headers["WWW-Authenticate"].find("Bearer"), std::string::npos);
    h = http_request(d.http_port, http::verb::get, "/v1/jobs", "",
                     {{"Authorization", "Bearer wrong"}});
    EXPECT_EQ(h.status, 401);
    h = http_request(d.http_port, http::verb::get, "/metrics");
    EXPECT_EQ(h.status, 401);
    h = http_request(d.http_port, http::verb::get, "/v1/jobs", "",
                     {{"Authorization", "Bearer s3cret-token-0123456789"}});
    EXPECT_EQ(h.status, 200);
    h = http_request(d.http_port, http::verb::get, "/v1/health");
    EXPECT_EQ(h.status, 200);

    ClientResult cr = run_client({"--server", d.server(), "list"}, {{"DEM_TOKEN", "nope"}});
    EXPECT_EQ(cr.code, 7) << cr.err;
    cr = run_client({"--server", d.server(), "list"}, {{"DEM_TOKEN", "s3cret-token-0123456789"}});
    EXPECT_EQ(cr.code, 0) << cr.err;
    fs::remove_all(dir);
}

TEST(Service, ConnectionLimit) {
    Daemon d({"--max-connections", "3"});
    d.start();
    std::vector<std::unique_ptr<RpcConn>> held;
    for (int i = 0; i < 3; ++i) {
        held.push_back(std::make_unique<RpcConn>(d.rpc_port));
        EXPECT_EQ(held.back()->call("ping").at("result"), "pong");
    }
    RpcConn extra(d.rpc_port);
    const json r = extra.read(); // refused with an error line
    EXPECT_EQ(r.at("error").at("code"), -32005);
    EXPECT_EQ(r.at("error").at("data").at("details").at("limit"), "max_connections");
    const HttpResult h = http_request(d.http_port, http::verb::get, "/v1/health");
    EXPECT_EQ(h.status, 503);
    held.pop_back();
    EXPECT_TRUE(wait_for(
        [&] {
            try {
                RpcConn c(d.rpc_port);
                return c.call("ping").contains("result");
            } catch (const std::exception&) {
                return false;
            }
        },
        5));
}

TEST(Service, ClientExitCodes) {
    Daemon d;
    d.start();
    const std::map<std::string, std::string> env = {{"DEM_SERVER", d.server()}};
    const std::string dir = make_temp_dir("codes");
    json bad = tiny_spec();
    bad["run"]["dt"] = -1;
    write_file(dir + "/bad.json", bad.dump());
    EXPECT_EQ(run_client({"submit", dir + "/bad.json"}, env).code, 2);
    write_file(dir + "/broken.json", "{\"name\": ");
    EXPECT_EQ(run_client({"submit", dir + "/broken.json"}, env).code, 2);
    EXPECT_EQ(run_client({"status", "0123456789abcdef"}, env).code, 5);
    EXPECT_EQ(run_client({"--server", "127.0.0.1:1", "ping"}).code, 6);
    EXPECT_EQ(run_client({"frobnicate"}, env).code, 64);
    write_file(dir + "/good.json", tiny_spec().dump());
    const ClientResult priority =
        run_client({"submit", dir + "/good.json", "--priority", "abc"}, env);
    EXPECT_EQ(priority.code, 64);
    EXPECT_NE(priority.err.find("--priority: expected an integer, got 'abc'"), std::string::npos)
        << priority.err;
    EXPECT_EQ(run_client({"list", "--limit", "5x"}, env).code, 64);
    // A job that cannot meet its stop criterion in 200 steps: failed (cap_reached), exit 3.
    json capped = tiny_spec(200, "capped");
    capped["run"]["stop"] = {
        {"kinetic_energy_per_sphere", 1e-30}, {"check_every", 100}, {"consecutive", 1}};
    write_file(dir + "/capped.json", capped.dump());
    ClientResult r = run_client({"submit", dir + "/capped.json", "--wait"}, env);
    EXPECT_EQ(r.code, 3) << r.out << r.err;
    EXPECT_NE(r.err.find("cap_reached"), std::string::npos) << r.err;
    const std::string id = r.out.substr(0, r.out.find('\n'));
    const json job = d.status(id);
    EXPECT_EQ(job.at("state"), "failed");
    EXPECT_EQ(job.at("error").at("code"), "cap_reached");
    EXPECT_TRUE(fs::exists(d.job_dir(id) + "/result.h5")); // files kept
    EXPECT_EQ(run_client({"wait", id}, env).code, 3);
    fs::remove_all(dir);
}

// ---- load ----

TEST(Service, FiftyConcurrentClients) {
    Daemon d({"--workers", "2", "--max-connections", "256"});
    d.start();
    constexpr int clients = 50;
    std::vector<std::string> ids(clients);
    std::vector<std::string> states(clients);
    std::atomic<int> failures{0};
    std::mutex m;
    std::vector<std::string> errors;
    auto fail = [&](const std::string& e) {
        ++failures;
        std::lock_guard lock(m);
        errors.push_back(e);
    };
    std::vector<std::thread> threads;
    for (int i = 0; i < clients; ++i) {
        threads.emplace_back([&, i] {
            try {
                const json spec = tiny_spec(300, "load-" + std::to_string(i));
                const std::string key = "key-" + std::to_string(i);
                std::string id, again;
                if (i % 2 == 0) { // JSON-RPC
                    RpcConn c(d.rpc_port);
                    const json p = {{"spec", spec}, {"idempotency_key", key}};
                    id = c.call("job.submit", p).at("result").at("id");
                    again = c.call("job.submit", p).at("result").at("id");
                    for (int k = 0; k < 3000; ++k) {
                        const std::string s =
                            c.call("job.status", {{"id", id}}).at("result").at("state");
                        states[i] = s;
                        if (s == "succeeded" || s == "failed" || s == "cancelled")
                            break;
                        std::this_thread::sleep_for(std::chrono::milliseconds(20));
                    }
                } else { // HTTP
                    const std::string body = json{{"spec", spec}, {"idempotency_key", key}}.dump();
                    HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs", body);
                    if (r.status != 201)
                        throw std::runtime_error("submit: " + std::to_string(r.status) + r.body);
                    id = r.json_body().at("id");
                    r = http_request(d.http_port, http::verb::post, "/v1/jobs", body);
                    if (r.status != 200) // a replay answers 200 with the same job
                        throw std::runtime_error("replay: " + std::to_string(r.status));
                    again = r.json_body().at("id");
                    for (int k = 0; k < 3000; ++k) {
                        const std::string s =
                            http_request(d.http_port, http::verb::get, "/v1/jobs/" + id)
                                .json_body()
                                .at("state");
                        states[i] = s;
                        if (s == "succeeded" || s == "failed" || s == "cancelled")
                            break;
                        std::this_thread::sleep_for(std::chrono::milliseconds(20));
                    }
                }
                if (id != again)
                    throw std::runtime_error("resubmit with the same key gave another job");
                ids[i] = id;
            } catch (const std::exception& e) {
                fail(e.what());
            }
        });
    }
    for (auto& t : threads)
        t.join();
    EXPECT_EQ(failures.load(), 0) << (errors.empty() ? "" : errors.front());
    std::set<std::string> unique(ids.begin(), ids.end());
    EXPECT_EQ(unique.size(), static_cast<std::size_t>(clients));
    for (int i = 0; i < clients; ++i)
        EXPECT_EQ(states[i], "succeeded") << i;
    RpcConn c(d.rpc_port);
    const json all = c.call("job.list", {{"limit", 1000}}).at("result").at("jobs");
    EXPECT_EQ(all.size(), static_cast<std::size_t>(clients)); // no duplicates, none lost
    std::set<std::string> listed;
    for (const json& j : all)
        listed.insert(j.at("id").get<std::string>());
    EXPECT_EQ(listed, unique);
    // The same key with another spec is a conflict, not a new job.
    const json r = c.call("job.submit", {{"spec", tiny_spec(301)}, {"idempotency_key", "key-0"}});
    EXPECT_EQ(error_code_of(r), "conflict");
}

// ---- cancel, crashes, restarts ----

TEST(Service, CancelQueuedAndRunning) {
    Daemon d({"--workers", "1"});
    d.start();
    RpcConn c(d.rpc_port);
    const std::string running = submit(c, tiny_spec(100'000'000, "forever")).at("id");
    const std::string queued = submit(c, tiny_spec(1000, "waiting")).at("id");
    ASSERT_TRUE(wait_for(
        [&] {
            const json j = d.status(running);
            return j.at("state") == "running" && j.at("progress").is_object() &&
                   j.at("progress").at("step").get<int>() > 0;
        },
        20));
    EXPECT_EQ(d.status(queued).at("state"), "queued");

    json r = c.call("job.cancel", {{"id", queued}});
    EXPECT_EQ(r.at("result").at("state"), "cancelled") << r.dump();
    EXPECT_FALSE(r.at("result").at("finished_at").is_null());

    const ClientResult cr = run_client({"--server", d.server(), "cancel", running});
    EXPECT_EQ(cr.code, 0) << cr.err;
    EXPECT_NE(cr.out.find("cancelled"), std::string::npos) << cr.out;
    const json j = d.status(running);
    EXPECT_EQ(j.at("state"), "cancelled");
    EXPECT_EQ(j.at("stop_reason"), "cancelled");
    EXPECT_TRUE(worker_pids(d.job_dir(running)).empty());       // the child is stopped
    EXPECT_TRUE(fs::exists(d.job_dir(running) + "/result.h5")); // files kept
    EXPECT_TRUE(fs::exists(d.job_dir(running) + "/summary.json"));
    // Cancelling again is harmless; a finished job cannot be cancelled.
    EXPECT_EQ(c.call("job.cancel", {{"id", running}}).at("result").at("state"), "cancelled");
    const std::string done = submit(c, tiny_spec(200)).at("id");
    EXPECT_EQ(d.wait_final(done).at("state"), "succeeded");
    EXPECT_EQ(error_code_of(c.call("job.cancel", {{"id", done}})), "conflict");
    EXPECT_EQ(run_client({"--server", d.server(), "wait", running}).code, 4);
}

TEST(Service, KilledWorkerFailsTheJobAndTheDaemonGoesOn) {
    Daemon d({"--workers", "1"});
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id = submit(c, tiny_spec(100'000'000, "victim")).at("id");
    std::vector<pid_t> pids;
    ASSERT_TRUE(wait_for(
        [&] {
            pids = worker_pids(d.job_dir(id));
            return !pids.empty() && d.status(id).at("state") == "running";
        },
        20));
    ::kill(pids.front(), SIGKILL);
    const json j = d.wait_final(id, 20);
    EXPECT_EQ(j.at("state"), "failed") << j.dump();
    EXPECT_EQ(j.at("error").at("code"), "worker_crashed");
    EXPECT_NE(j.at("error").at("message").get<std::string>().find("SIGKILL"), std::string::npos);
    const std::string next = submit(c, tiny_spec(500)).at("id");
    EXPECT_EQ(d.wait_final(next).at("state"), "succeeded");
}

// Final positions of a result file.
std::vector<double> final_positions(const std::string& path) {
    auto f = dem::server::H5File::open_read(path);
    return f.read_doubles("/particles/final/position");
}

TEST(Service, Kill9MidRunThenRestartResumesToTheSameResult) {
    const std::string ref = make_temp_dir("ref");
    // About two and a half seconds of work (512 spheres, one thread): long enough to be killed
    // mid-run (64 spheres took 0.4 s, about the time to the first checkpoint).
    const json spec = tiny_spec(120'000, "resume", 8);
    write_file(ref + "/spec.json", spec.dump());
    const pid_t w = spawn(
        {DEM_WORKER_BIN, "--spec", ref + "/spec.json", "--out", ref, "--threads", "1", "--quiet"},
        ref + "/out.txt", ref + "/err.txt");
    ASSERT_EQ(wait_exit(w, 120), 0) << read_file(ref + "/err.txt");
    const std::vector<double> expected = final_positions(ref + "/result.h5");
    ASSERT_EQ(expected.size(), 512u * 3);

    Daemon d({"--workers", "1"});
    d.start();
    std::string id, queued;
    {
        RpcConn c(d.rpc_port);
        id = submit(c, spec).at("id");
        queued = submit(c, tiny_spec(1000, "stays-queued")).at("id");
    }
    ASSERT_TRUE(wait_for(
        [&] {
            const json j = d.status(id);
            return j.at("progress").is_object() &&
                   j.at("progress").at("step").get<int>() > 20'000 &&
                   fs::exists(d.job_dir(id) + "/checkpoint.bin");
        },
        60))
        << d.log();
    ASSERT_EQ(d.status(id).at("state"), "running");
    d.kill9();
    // The worker hears of it (PR_SET_PDEATHSIG) and stops after a checkpoint.
    EXPECT_TRUE(wait_for([&] { return worker_pids(d.job_dir(id)).empty(); }, 20));
    EXPECT_FALSE(fs::exists(d.job_dir(id) + "/result.h5"));

    d.start();
    const json j = d.wait_final(id, 120);
    ASSERT_EQ(j.at("state"), "succeeded") << j.dump() << d.log();
    EXPECT_EQ(j.at("attempts"), 2);
    EXPECT_EQ(j.at("summary").at("steps"), 120'000);
    EXPECT_NE(read_file(d.job_dir(id) + "/log.txt").find("resumed from checkpoint"),
              std::string::npos)
        << read_file(d.job_dir(id) + "/log.txt");
    const std::vector<double> got = final_positions(d.job_dir(id) + "/result.h5");
    ASSERT_EQ(got.size(), expected.size());
    for (std::size_t i = 0; i < got.size(); ++i)
        ASSERT_EQ(got[i], expected[i]) << "coordinate " << i; // bit for bit
    // The job that was queued stayed queued, and ran after the restart.
    const json q = d.wait_final(queued, 60);
    EXPECT_EQ(q.at("state"), "succeeded");
    EXPECT_EQ(q.at("attempts"), 1);
    fs::remove_all(ref);
}

TEST(Service, SigtermOnAnIdleDaemonExitsAtOnce) {
    Daemon d;
    for (int i = 0; i < 5; ++i) { // a race between the stop and the signal wait showed here
        d.start();
        RpcConn c(d.rpc_port);
        EXPECT_EQ(c.call("ping").at("result"), "pong");
        const auto t0 = Clock::now();
        EXPECT_EQ(d.terminate(10), 0) << d.log();
        EXPECT_LT(Clock::now() - t0, std::chrono::seconds(5));
    }
    EXPECT_NE(d.log().find("stopped"), std::string::npos);
}

TEST(Service, SigtermWithTwoIoThreadsWhileAnswersAreBeingWritten) {
    // Closing a JSON-RPC connection at the stop freed its queue of answers while a write of the
    // other I/O thread still pointed into it (a double free, about 1 stop in 8 under load).
    Daemon d({"--io-threads", "2"});
    for (int round = 0; round < 6; ++round) {
        d.start();
        std::atomic<bool> go{true};
        std::vector<std::thread> clients;
        for (int c = 0; c < 3; ++c)
            clients.emplace_back([&] {
                try {
                    RpcConn conn(d.rpc_port);
                    const std::string ping = R"({"jsonrpc":"2.0","id":1,"method":"ping"})";
                    while (go) {
                        for (int k = 0; k < 16; ++k) // pipelined: answers are always in flight
                            conn.send_line(ping);
                        for (int k = 0; k < 16; ++k)
                            conn.read();
                    }
                } catch (const std::exception&) { // the daemon closed the connection: expected
                }
            });
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        EXPECT_EQ(d.terminate(20), 0) << "round " << round << ": " << d.log();
        go = false;
        for (auto& t : clients)
            t.join();
    }
}

TEST(Service, SigtermStopsGracefullyAndTheJobResumesAtTheNextStart) {
    Daemon d({"--workers", "1"});
    d.start();
    std::string id;
    {
        RpcConn c(d.rpc_port);
        // 512 spheres, ~2.5 s of work: still running at the SIGTERM.
        id = submit(c, tiny_spec(120'000, "graceful", 8)).at("id");
    }
    ASSERT_TRUE(wait_for(
        [&] {
            const json j = d.status(id);
            return j.at("progress").is_object() && j.at("progress").at("step").get<int>() > 5000;
        },
        60));
    EXPECT_EQ(d.terminate(30), 0) << d.log();
    EXPECT_TRUE(worker_pids(d.job_dir(id)).empty());
    EXPECT_TRUE(fs::exists(d.job_dir(id) + "/checkpoint.bin"));
    EXPECT_NE(d.log().find("suspended, back in the queue"), std::string::npos) << d.log();
    EXPECT_FALSE(fs::exists(d.data() + "/demd.json"));
    d.start();
    const json j = d.wait_final(id, 120);
    EXPECT_EQ(j.at("state"), "succeeded") << j.dump();
    EXPECT_EQ(j.at("attempts"), 2);
    EXPECT_NE(read_file(d.job_dir(id) + "/log.txt").find("resumed from checkpoint"),
              std::string::npos);
}

} // namespace
} // namespace demd_test
