// Hardening (label "service"): inputs that once stopped or wedged a real demd. Each test sends
// the reproducer, checks the named error, then that the daemon still serves.
#include "service_harness.hpp"

namespace demd_test {
namespace {

void expect_serving(const Daemon& d) {
    RpcConn c(d.rpc_port);
    EXPECT_EQ(c.call("ping").at("result"), "pong");
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/v1/health").status, 200);
}

// A JSON number beyond the range of a double made nlohmann throw out_of_range, which escaped
// the reader and ended demd (before any token check).
TEST(Hardening, NumberBeyondADoubleIsAnErrorNotAnOutage) {
    Daemon d;
    d.start();
    {
        RpcConn c(d.rpc_port);
        const json r = c.raw(R"({"jsonrpc":"2.0","id":1e309,"method":"ping"})");
        EXPECT_EQ(r.at("error").at("code"), -32600) << r.dump();
        EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "id");
        EXPECT_TRUE(r.at("id").is_null());
        const json s = c.raw(R"({"jsonrpc":"2.0","id":2,"method":"job.submit",)"
                             R"("params":{"spec":{"packing":{"positions":[[0,0,1e309]]}}}})");
        EXPECT_EQ(s.at("error").at("data").at("code"), "bad_spec") << s.dump();
        EXPECT_EQ(s.at("error").at("data").at("details").at("field"), "packing.positions[0][2]");
        // The same connection goes on.
        EXPECT_EQ(c.call("ping").at("result"), "pong");
    }
    const HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                                      R"({"spec":{"packing":{"positions":[[0,0,1e309]]}}})");
    EXPECT_EQ(r.status, 422) << r.body;
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_spec");
    EXPECT_EQ(r.json_body().at("error").at("details").at("field"), "packing.positions[0][2]");
    expect_serving(d);

    // dem-client refuses such a spec as bad input (exit 2), naming the field.
    const std::string dir = make_temp_dir("huge-number");
    write_file(dir + "/spec.json", R"({"packing": {"positions": [[0, 0, 1e309]]}})");
    const ClientResult c = run_client({"submit", dir + "/spec.json"}, {{"DEM_SERVER", d.server()}});
    EXPECT_EQ(c.code, 2) << c.out << c.err;
    EXPECT_NE(c.err.find("packing.positions[0][2]"), std::string::npos) << c.err;
    fs::remove_all(dir);
}

// Invalid UTF-8 in a path: quoting it in the error message threw type_error.316 (uncaught) for
// a file name, and answered 500 with the library's text for a job id.
TEST(Hardening, InvalidUtf8InThePathIsABadRequest) {
    Daemon d;
    d.start();
    for (const std::string target :
         {"/v1/jobs/x/files/%FF", "/v1/jobs/%FF", "/v1/jobs/%C0%AF/events",
          "/v1/jobs/abc/files/a%ED%A0%80", "/v1/jobs?state=%FF"}) {
        const HttpResult r = http_request(d.http_port, http::verb::get, target);
        EXPECT_EQ(r.status, 400) << target << ": " << r.body;
        EXPECT_EQ(r.json_body().at("error").at("code"), "invalid_request") << target;
        EXPECT_NE(r.json_body().at("error").at("message").get<std::string>().find("UTF-8"),
                  std::string::npos)
            << r.body;
    }
    // Well-formed UTF-8 that names no job is still a plain 404.
    const HttpResult r = http_request(d.http_port, http::verb::get, "/v1/jobs/%C3%A9t%C3%A9");
    EXPECT_EQ(r.status, 404) << r.body;
    expect_serving(d);
}

// A time step that cannot resolve the contact spun the worker at step 0 past every cap (dt
// 1e300), or let degenerate runs pass as converged at time 0 (gravity 1e300, dt 1e-320, k_n
// 1e300): each job now fails at once as bad input naming the field, and demd goes on.
TEST(Hardening, DegenerateTimeStepsFailTheJobWithANamedError) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    const std::vector<std::pair<json, std::string>> cases = {
        {{{"run", {{"dt", 1e300}}}}, "run.dt"},
        {{{"run", {{"dt", 1e-320}}}}, "run.dt"},
        {{{"model", {{"gravity", {0, 0, -1e300}}}}, {"run", {{"dt", nullptr}}}}, "model.kn"},
        {{{"model", {{"kn", 1e300}}}, {"run", {{"dt", nullptr}}}}, "model.kn"},
    };
    for (const auto& [change, field] : cases) {
        json spec = tiny_spec(3000, "degenerate");
        for (const auto& [section, values] : change.items())
            spec[section].update(values);
        const json r = c.call("job.submit", {{"spec", spec}});
        ASSERT_TRUE(r.contains("result")) << r.dump();
        const auto t0 = Clock::now();
        const json done = d.wait_final(r["result"]["id"].get<std::string>());
        EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 20);
        EXPECT_EQ(done.at("state"), "failed") << change.dump() << " " << done.dump();
        EXPECT_EQ(done.at("error").at("code"), "bad_input") << done.dump();
        EXPECT_NE(done.at("error").at("message").get<std::string>().find(field), std::string::npos)
            << done.dump();
    }
    expect_serving(d);
}

} // namespace
} // namespace demd_test
