// The lab-tool side of demd end to end (docs/service.md, "Time series and analyses", "The
// dashboard"): the live series while a job runs and after it ended, its SSE events, the
// analyses, the embedded dashboard and OpenAPI document, and CORS.
#include "server/h5/h5_file.hpp"
#include "service_harness.hpp"

using namespace demd_test;

namespace {

json series(Daemon& d, const std::string& id, const std::string& query = "") {
    const HttpResult r =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/series" + query);
    EXPECT_EQ(r.status, 200) << r.body;
    return r.json_body();
}

// The (kind, data) of each event of a stream, in order.
std::vector<std::pair<std::string, json>> events_of(const std::string& text) {
    std::vector<std::pair<std::string, json>> out;
    std::size_t at = 0;
    while ((at = text.find("\nevent: ", at)) != std::string::npos) {
        const std::size_t kind_end = text.find('\n', at + 8);
        const std::string kind = text.substr(at + 8, kind_end - at - 8);
        const std::size_t data = text.find("data: ", kind_end);
        const std::size_t data_end = text.find('\n', data);
        out.emplace_back(kind, json::parse(text.substr(data + 6, data_end - data - 6)));
        at = data_end;
    }
    return out;
}

} // namespace

// While a job runs its series grows from series.csv; after it ended the same samples, to the
// bit, come from result.h5, and equal its /series datasets.
TEST(LabApi, SeriesWhileRunningAndAfter) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id =
        c.call("job.submit", {{"spec", tiny_spec(50'000'000, "long")}}).at("result").at("id");
    json live;
    ASSERT_TRUE(wait_for(
        [&] {
            live = series(d, id);
            return live.at("step").size() >= 20;
        },
        60))
        << live.dump();
    const auto steps = live.at("step").get<std::vector<std::int64_t>>();
    for (std::size_t i = 0; i < steps.size(); ++i)
        ASSERT_EQ(steps[i], static_cast<std::int64_t>(i) * 100); // run.sample_every
    EXPECT_EQ(live.size(), 15u);
    for (const auto& [name, column] : live.items())
        EXPECT_EQ(column.size(), steps.size()) << name;
    json part = series(d, id, "?since=500&limit=3&fields=kinetic_energy,stage");
    EXPECT_EQ(part.at("step"), json({600, 700, 800}));
    EXPECT_EQ(part.size(), 3u);
    EXPECT_EQ(part.at("kinetic_energy")[0], live.at("kinetic_energy")[6]);
    EXPECT_EQ(part.at("stage"), json({0, 0, 0}));
    // The same over JSON-RPC.
    const json rpc = c.call("job.series", {{"id", id}, {"since", 500}, {"limit", 3}}).at("result");
    EXPECT_EQ(rpc.at("step"), part.at("step"));
    EXPECT_EQ(error_code_of(c.call("job.series", {{"id", id}, {"fields", {"energy"}}})),
              "invalid_params");
    EXPECT_EQ(error_code_of(c.call("job.series", {{"id", id}, {"since", "x"}})), "invalid_params");
    const HttpResult bad =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/series?fields=energy");
    EXPECT_EQ(bad.status, 400);
    EXPECT_EQ(bad.json_body().at("error").at("details").at("field"), "fields");
    // No analysis before result.h5.
    const HttpResult early =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/analysis");
    EXPECT_EQ(early.status, 404);
    EXPECT_EQ(early.json_body().at("error").at("details").at("state"), "running");

    c.call("job.cancel", {{"id", id}});
    ASSERT_EQ(d.wait_final(id).at("state"), "cancelled");
    const json after = series(d, id);
    dem::server::H5File h5 = dem::server::H5File::open_read(d.job_dir(id) + "/result.h5");
    const auto h5_steps = h5.read_int64("/series/step");
    EXPECT_EQ(after.at("step").get<std::vector<std::int64_t>>(), h5_steps);
    for (const auto& [name, column] : after.items()) {
        if (name == "step" || name == "stage")
            continue;
        EXPECT_EQ(column.get<std::vector<double>>(), h5.read_doubles("/series/" + name)) << name;
        // What was live is the start of it, bit for bit.
        for (std::size_t i = 0; i < live.at(name).size(); ++i)
            ASSERT_EQ(live.at(name)[i].get<double>(), column[i].get<double>()) << name << i;
    }
    EXPECT_EQ(after.at("stage").get<std::vector<std::int64_t>>(), h5.read_int64("/series/stage"));
    // series.csv stays beside result.h5, a job file.
    HttpResult csv =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/series.csv");
    EXPECT_EQ(csv.status, 200);
    EXPECT_EQ(csv.body.substr(0, 10), "step,time,");
    EXPECT_NE(csv.headers["Content-Type"].find("text/csv"), std::string::npos);
}

// A protocol's samples carry their stage: the sample where one stage ends is its last, the
// next begins after it; the SSE stream carries every sample once, before its end event.
TEST(LabApi, StagesAndEvents) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    json spec = tiny_spec(20000, "protocol-series");
    spec["protocol"] = json::parse(R"([
        {"kind": "relax", "name": "drop", "max_steps": 2050, "stop": null},
        {"kind": "tilt", "rate": 50, "max_angle": 5, "after_avalanche": 0}])");
    const std::string id = c.call("job.submit", {{"spec", spec}}).at("result").at("id");
    const std::string text = read_events(d.http_port, id);
    const auto events = events_of(text);
    ASSERT_GE(events.size(), 3u) << text;
    EXPECT_EQ(events.front().first, "state");
    EXPECT_EQ(events.back().first, "end");
    EXPECT_EQ(events.back().second.at("state"), "succeeded");
    std::vector<std::int64_t> streamed;
    for (const auto& [kind, data] : events)
        if (kind == "series")
            for (const json& s : data.at("step"))
                streamed.push_back(s.get<std::int64_t>());

    const json all = series(d, id);
    EXPECT_EQ(streamed, all.at("step").get<std::vector<std::int64_t>>());
    const json job = d.status(id);
    const std::int64_t first_end = job.at("summary").at("stages")[0].at("end_step");
    EXPECT_EQ(first_end, 2050);
    bool seen_second = false;
    for (std::size_t i = 0; i < all.at("step").size(); ++i) {
        const std::int64_t step = all.at("step")[i], stage = all.at("stage")[i];
        EXPECT_EQ(stage, step <= first_end ? 0 : 1) << step;
        seen_second = seen_second || stage == 1;
    }
    EXPECT_TRUE(seen_second);
    // An ended job's stream: its samples at once, then end.
    const auto again = events_of(read_events(d.http_port, id));
    ASSERT_EQ(again.size(), 2u);
    EXPECT_EQ(again[0].first, "series");
    EXPECT_EQ(again[0].second.at("step"), all.at("step"));
    EXPECT_EQ(again[1].first, "end");
}

// job.analysis mirrors result.h5's /analysis.
TEST(LabApi, AnalysisMirrorsTheResultFile) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id =
        c.call("job.submit", {{"spec", tiny_spec(3000, "analysed")}}).at("result").at("id");
    ASSERT_EQ(d.wait_final(id).at("state"), "succeeded");
    const HttpResult r = http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/analysis");
    ASSERT_EQ(r.status, 200) << r.body;
    const json a = r.json_body();
    dem::server::H5File h5 = dem::server::H5File::open_read(d.job_dir(id) + "/result.h5");
    for (const char* path : {"neighbours/r", "neighbours/initial", "neighbours/final", "rdf/r",
                             "rdf/initial", "rdf/final", "rdf/peaks", "force_distribution/x",
                             "force_distribution/p", "neighbour_jump/final"}) {
        const std::string p(path);
        const std::string group = p.substr(0, p.find('/')), name = p.substr(p.find('/') + 1);
        EXPECT_EQ(a.at(group).at(name).get<std::vector<double>>(),
                  h5.read_doubles("/analysis/" + p))
            << p;
    }
    EXPECT_EQ(a.at("coordination").at("histogram_mobile").get<std::vector<std::int64_t>>(),
              h5.read_int64("/analysis/coordination/histogram_mobile"));
    EXPECT_EQ(a.at("packing_fraction").at("final").get<double>(),
              h5.read_doubles("/analysis/packing_fraction/final").at(0));
    const auto sigma = h5.read_doubles("/analysis/stress/sigma");
    EXPECT_EQ(a.at("stress").at("sigma")[1][2].get<double>(), sigma.at(5));
    EXPECT_EQ(c.call("job.analysis", {{"id", id}}).at("result"), a);
    EXPECT_EQ(error_code_of(c.call("job.analysis", {{"id", "0123456789abcdef"}})), "not_found");
}

// The dashboard and the OpenAPI document come from the binary, without a token; the API
// still needs one.
TEST(LabApi, DashboardAndOpenApiAreServed) {
    const std::string dir = make_temp_dir("dash");
    write_file(dir + "/token", "dash-token-0123456789\n");
    ::chmod((dir + "/token").c_str(), 0600);
    Daemon d({"--token-file", dir + "/token"});
    d.start();
    for (const char* page : {"/", "/jobs/0123456789abcdef", "/sweeps/0123456789abcdef"}) {
        HttpResult r = http_request(d.http_port, http::verb::get, page);
        EXPECT_EQ(r.status, 200) << page;
        EXPECT_NE(r.headers["Content-Type"].find("text/html"), std::string::npos) << page;
        EXPECT_NE(r.body.find("/dashboard/app.js"), std::string::npos) << page;
    }
    HttpResult js = http_request(d.http_port, http::verb::get, "/dashboard/app.js");
    EXPECT_EQ(js.status, 200);
    EXPECT_NE(js.headers["Content-Type"].find("javascript"), std::string::npos);
    const std::string etag = js.headers["ETag"];
    EXPECT_FALSE(etag.empty());
    js = http_request(d.http_port, http::verb::get, "/dashboard/app.js", "",
                      {{"If-None-Match", etag}});
    EXPECT_EQ(js.status, 304);
    EXPECT_TRUE(js.body.empty());
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/dashboard/nothing.js").status, 404);
    const HttpResult doc = http_request(d.http_port, http::verb::get, "/v1/openapi.json");
    ASSERT_EQ(doc.status, 200);
    EXPECT_EQ(doc.json_body(),
              json::parse(read_file(std::string(DEM_SOURCE_DIR) + "/proto/openapi.json")));
    const HttpResult schema =
        http_request(d.http_port, http::verb::get, "/v1/job-spec.schema.json");
    ASSERT_EQ(schema.status, 200);
    EXPECT_EQ(schema.json_body(),
              json::parse(read_file(std::string(DEM_SOURCE_DIR) + "/proto/job_spec.schema.json")));
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/v1/jobs").status, 401);
    fs::remove_all(dir);
}

// --cors-origin: a page of that origin may call the API (preflight and answers); others, or
// a daemon without the flag, get no CORS headers.
TEST(LabApi, CorsOnlyForTheConfiguredOrigin) {
    {
        Daemon d({"--cors-origin", "http://lab.example:8888"});
        d.start();
        HttpResult r = http_request(d.http_port, http::verb::options, "/v1/jobs", "",
                                    {{"Origin", "http://lab.example:8888"},
                                     {"Access-Control-Request-Method", "POST"},
                                     {"Access-Control-Request-Headers", "authorization"}});
        EXPECT_EQ(r.status, 204);
        EXPECT_EQ(r.headers["Access-Control-Allow-Origin"], "http://lab.example:8888");
        EXPECT_EQ(r.headers["Access-Control-Allow-Methods"], "GET, POST");
        EXPECT_NE(r.headers["Access-Control-Allow-Headers"].find("Authorization"),
                  std::string::npos);
        r = http_request(d.http_port, http::verb::get, "/v1/jobs", "",
                         {{"Origin", "http://lab.example:8888"}});
        EXPECT_EQ(r.status, 200);
        EXPECT_EQ(r.headers["Access-Control-Allow-Origin"], "http://lab.example:8888");
        r = http_request(d.http_port, http::verb::get, "/v1/jobs", "",
                         {{"Origin", "http://elsewhere.example"}});
        EXPECT_EQ(r.status, 200);
        EXPECT_EQ(r.headers.count("Access-Control-Allow-Origin"), 0u);
    }
    Daemon d;
    d.start();
    HttpResult r = http_request(d.http_port, http::verb::options, "/v1/jobs", "",
                                {{"Origin", "http://lab.example:8888"}});
    EXPECT_EQ(r.status, 405);
    r = http_request(d.http_port, http::verb::get, "/v1/jobs", "",
                     {{"Origin", "http://lab.example:8888"}});
    EXPECT_EQ(r.headers.count("Access-Control-Allow-Origin"), 0u);
}
