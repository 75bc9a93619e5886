// The pure pieces of demd (server/daemon/): base64, SHA-256, RFC 3339, JSON-RPC envelopes,
// HTTP Range and routes, the mapping of worker exits and spec errors, the config reader, and
// the SQLite job store on :memory: (migrations, state transitions, idempotency).
#include "proto/series_text.hpp"
#include "server/daemon/api.hpp"
#include "server/daemon/assets.hpp"
#include "server/daemon/config.hpp"
#include "server/daemon/http_range.hpp"
#include "server/daemon/http_routes.hpp"
#include "server/daemon/job_results.hpp"
#include "server/daemon/job_store.hpp"
#include "server/daemon/jsonrpc.hpp"
#include "server/daemon/run_command.hpp"
#include "server/daemon/service.hpp"
#include "server/daemon/slurm.hpp"
#include "server/daemon/sweep_points.hpp"
#include "server/daemon/sweep_table.hpp"
#include "server/daemon/util.hpp"

#include "client/sweep_args.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <thread>

namespace dem::server::daemon {
namespace {

using nlohmann::json;

// ---- base64 ----

TEST(Base64, Rfc4648Vectors) {
    const std::pair<const char*, const char*> v[] = {{"", ""},
                                                     {"f", "Zg=="},
                                                     {"fo", "Zm8="},
                                                     {"foo", "Zm9v"},
                                                     {"foob", "Zm9vYg=="},
                                                     {"fooba", "Zm9vYmE="},
                                                     {"foobar", "Zm9vYmFy"}};
    for (const auto& [plain, coded] : v) {
        EXPECT_EQ(base64_encode(plain), coded);
        EXPECT_EQ(base64_decode(coded), std::optional<std::string>(plain));
    }
}

TEST(Base64, RoundTripsEveryByte) {
    std::mt19937 rng(7);
    for (std::size_t n = 0; n < 300; ++n) {
        std::string s(n, '\0');
        for (char& c : s)
            c = static_cast<char>(rng() & 0xff);
        EXPECT_EQ(base64_decode(base64_encode(s)), std::optional<std::string>(s)) << n;
    }
}

TEST(Base64, RejectsWhatIsNotCanonical) {
    for (const char* bad :
         {"Zg=", "Z===", "Zh==", "Zm9=", "Zm9v!", "=Zm9", "Zg==Zg==", "Zm 9v", "Zm9v\n", "Zg=a"})
        EXPECT_FALSE(base64_decode(bad).has_value()) << bad;
}

// ---- SHA-256 ----

TEST(Sha256, KnownDigests) {
    EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    EXPECT_EQ(sha256_hex("abc"),
              "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
              "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256, IncrementalEqualsOneShotAndFile) {
    std::string data;
    for (int i = 0; i < 200000; ++i)
        data += static_cast<char>(i * 31 % 251);
    Sha256 h;
    for (std::size_t i = 0; i < data.size(); i += 777)
        h.update(std::string_view(data).substr(i, 777));
    const std::string expect = sha256_hex(data);
    EXPECT_EQ(h.hex(), expect);
    const std::string path = testing::TempDir() + "/sha_" + std::to_string(::getpid());
    std::ofstream(path, std::ios::binary) << data;
    EXPECT_EQ(sha256_file(path), expect);
    std::remove(path.c_str());
    EXPECT_THROW(sha256_file(path), std::runtime_error);
}

TEST(ConstantTimeEqual, ComparesContents) {
    EXPECT_TRUE(constant_time_equal("secret-token-123", "secret-token-123"));
    EXPECT_FALSE(constant_time_equal("secret-token-123", "secret-token-124"));
    EXPECT_FALSE(constant_time_equal("secret-token-123", "secret"));
    EXPECT_FALSE(constant_time_equal("", "x"));
}

TEST(RandomHex, LengthAndAlphabet) {
    const std::string a = random_hex(8), b = random_hex(8);
    EXPECT_EQ(a.size(), 16u);
    EXPECT_NE(a, b);
    EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos);
}

TEST(Utf8, AcceptsWellFormedAndRefusesTheRest) {
    using dem::proto::is_valid_utf8;
    EXPECT_TRUE(is_valid_utf8(""));
    EXPECT_TRUE(is_valid_utf8("plain ascii"));
    EXPECT_TRUE(is_valid_utf8("\xC3\xA9t\xC3\xA9")); // été
    EXPECT_TRUE(is_valid_utf8("\xE2\x82\xAC"));      // U+20AC
    EXPECT_TRUE(is_valid_utf8("\xF0\x9F\x98\x80"));  // U+1F600
    EXPECT_TRUE(is_valid_utf8("\xF4\x8F\xBF\xBF"));  // U+10FFFF
    EXPECT_FALSE(is_valid_utf8("\xFF"));             // never in UTF-8
    EXPECT_FALSE(is_valid_utf8("\x80"));             // lone continuation
    EXPECT_FALSE(is_valid_utf8("\xC3"));             // truncated
    EXPECT_FALSE(is_valid_utf8("\xC0\xAF"));         // overlong '/'
    EXPECT_FALSE(is_valid_utf8("\xE0\x80\xAF"));     // overlong
    EXPECT_FALSE(is_valid_utf8("\xED\xA0\x80"));     // surrogate U+D800
    EXPECT_FALSE(is_valid_utf8("\xF4\x90\x80\x80")); // above U+10FFFF
    EXPECT_FALSE(is_valid_utf8("\xE2\x82"));         // truncated
    EXPECT_FALSE(is_valid_utf8("\xE2\x28\xA1"));     // bad continuation
}

TEST(Quoted, ReplacesWhatIsNotUtf8InsteadOfThrowing) {
    EXPECT_EQ(quoted("abc"), "\"abc\"");
    EXPECT_EQ(quoted("a\xFF"), "\"a\xEF\xBF\xBD\"");
}

// ---- RFC 3339 ----

TEST(Rfc3339, Formats) {
    EXPECT_EQ(format_rfc3339(0), "1970-01-01T00:00:00.000Z");
    EXPECT_EQ(format_rfc3339(951782400123), "2000-02-29T00:00:00.123Z");
    EXPECT_EQ(format_rfc3339(1700000000000), "2023-11-14T22:13:20.000Z");
    EXPECT_EQ(format_rfc3339(-1), "1969-12-31T23:59:59.999Z");
}

TEST(Rfc3339, ParsesAndRoundTrips) {
    EXPECT_EQ(parse_rfc3339("1970-01-01T00:00:00Z"), 0);
    EXPECT_EQ(parse_rfc3339("2000-02-29T00:00:00.123Z"), 951782400123);
    EXPECT_EQ(parse_rfc3339("2000-02-29T02:00:00.123+02:00"), 951782400123);
    EXPECT_EQ(parse_rfc3339("2000-02-28T19:30:00-04:30"), 951782400000);
    EXPECT_EQ(parse_rfc3339("2023-11-14t22:13:20.5z"), 1700000000500);
    for (std::int64_t t : {0LL, 1LL, 86399999LL, 1700000000123LL, 4102444800000LL})
        EXPECT_EQ(parse_rfc3339(format_rfc3339(t)), t);
}

TEST(Rfc3339, RejectsInvalid) {
    for (const char* bad :
         {"", "2024-02-30T00:00:00Z", "2023-02-29T00:00:00Z", "2024-13-01T00:00:00Z",
          "2024-01-01 00:00:00Z", "2024-01-01T00:00:00", "2024-01-01T24:00:00Z",
          "2024-01-01T00:00:00.Z", "2024-01-01T00:00:00+0200", "2024-1-01T00:00:00Z",
          "2024-01-01T00:00:00Zjunk"})
        EXPECT_FALSE(parse_rfc3339(bad).has_value()) << bad;
}

// ---- JSON-RPC envelopes ----

const RpcRequest& request_of(const RpcLine& l, std::size_t i = 0) {
    return std::get<RpcRequest>(l.items.at(i));
}
const RpcFailure& failure_of(const RpcLine& l, std::size_t i = 0) {
    return std::get<RpcFailure>(l.items.at(i));
}

TEST(JsonRpc, ParsesRequestsAndNotifications) {
    const RpcLine a = parse_rpc_line(
        R"({"jsonrpc":"2.0","id":7,"method":"job.status","params":{"id":"ab"},"token":"t"})", 10);
    ASSERT_FALSE(a.batch);
    const RpcRequest& r = request_of(a);
    EXPECT_EQ(r.id, 7);
    EXPECT_FALSE(r.notification);
    EXPECT_EQ(r.method, "job.status");
    EXPECT_EQ(r.params, (json{{"id", "ab"}}));
    EXPECT_EQ(r.token, std::optional<std::string>("t"));

    const RpcLine nl = parse_rpc_line(R"({"jsonrpc":"2.0","method":"ping"})", 10);
    const RpcRequest& n = request_of(nl);
    EXPECT_TRUE(n.notification);
    EXPECT_TRUE(n.params.is_object());
    EXPECT_FALSE(n.token.has_value());

    const RpcLine sl = parse_rpc_line(R"({"jsonrpc":"2.0","id":"x-1","method":"ping"})", 10);
    const RpcRequest& s = request_of(sl);
    EXPECT_EQ(s.id, "x-1");
    const RpcLine zl = parse_rpc_line(R"({"jsonrpc":"2.0","id":null,"method":"ping"})", 10);
    const RpcRequest& z = request_of(zl);
    EXPECT_FALSE(z.notification);
    EXPECT_TRUE(z.id.is_null());
}

TEST(JsonRpc, InvalidEnvelopes) {
    struct Case {
        const char* line;
        ErrorCode code;
        json id;
    };
    const Case cases[] = {
        {"{bad", ErrorCode::parse_error, nullptr},
        {"", ErrorCode::parse_error, nullptr},
        {"[]", ErrorCode::invalid_request, nullptr},
        {"42", ErrorCode::invalid_request, nullptr},
        {R"({"jsonrpc":"1.0","id":1,"method":"ping"})", ErrorCode::invalid_request, 1},
        {R"({"id":1,"method":"ping"})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":1})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":1,"method":5})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":{"a":1},"method":"ping"})", ErrorCode::invalid_request, nullptr},
        {R"({"jsonrpc":"2.0","id":1,"method":"ping","extra":1})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":1,"method":"ping","params":[1]})", ErrorCode::invalid_params, 1},
        {R"({"jsonrpc":"2.0","id":1,"method":"ping","params":3})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":1,"method":"ping","token":3})", ErrorCode::invalid_request, 1},
        {R"({"jsonrpc":"2.0","id":1,"method":"ping","method":"x"})", ErrorCode::invalid_request,
         nullptr},
    };
    for (const Case& c : cases) {
        const RpcLine l = parse_rpc_line(c.line, 10);
        ASSERT_EQ(l.items.size(), 1u) << c.line;
        ASSERT_TRUE(std::holds_alternative<RpcFailure>(l.items[0])) << c.line;
        EXPECT_EQ(failure_of(l).error.code, c.code) << c.line;
        EXPECT_EQ(failure_of(l).id, c.id) << c.line;
    }
    EXPECT_EQ(rpc_code(ErrorCode::parse_error), -32700);
    EXPECT_EQ(rpc_code(ErrorCode::invalid_request), -32600);
    EXPECT_EQ(rpc_code(ErrorCode::method_not_found), -32601);
    EXPECT_EQ(rpc_code(ErrorCode::invalid_params), -32602);
    EXPECT_EQ(rpc_code(ErrorCode::internal), -32603);
}

TEST(JsonRpc, DuplicateKeyInsideTheSpecIsABadSpec) {
    const RpcLine l = parse_rpc_line(
        R"({"jsonrpc":"2.0","id":1,"method":"job.submit","params":{"spec":{"model":{"kn":1,"kn":2}}}})",
        10);
    const ApiError& e = failure_of(l).error;
    EXPECT_EQ(e.code, ErrorCode::bad_spec);
    EXPECT_EQ(e.details["field"], "model.kn");
    EXPECT_NE(e.message.find("duplicate key"), std::string::npos);
}

TEST(JsonRpc, DeepNestingIsRefusedBeforeParsing) {
    EXPECT_EQ(json_depth(R"({"a":[1,{"b":[]}]})", 100), 4u);
    EXPECT_EQ(json_depth(R"({"a":"[[[[{{{{\"[["})", 100), 1u); // brackets in strings do not count
    const std::string deep = std::string(100000, '[') + std::string(100000, ']');
    EXPECT_EQ(json_depth(deep, 64), 65u); // stops early
    const RpcLine l = parse_rpc_line(
        R"({"jsonrpc":"2.0","id":1,"method":"ping","params":{"a":)" + deep + "}}", 10);
    EXPECT_EQ(failure_of(l).error.code, ErrorCode::limit_exceeded);
    EXPECT_EQ(failure_of(l).error.details["limit"], "max_json_depth");
}

TEST(JsonRpc, Batches) {
    const RpcLine l = parse_rpc_line(
        R"([{"jsonrpc":"2.0","id":1,"method":"ping"},5,{"jsonrpc":"2.0","method":"ping"}])", 10);
    ASSERT_TRUE(l.batch);
    ASSERT_EQ(l.items.size(), 3u);
    EXPECT_EQ(request_of(l, 0).id, 1);
    EXPECT_EQ(failure_of(l, 1).error.code, ErrorCode::invalid_request);
    EXPECT_TRUE(request_of(l, 2).notification);
    const RpcLine big = parse_rpc_line(
        R"([{"jsonrpc":"2.0","id":1,"method":"ping"},{"jsonrpc":"2.0","id":2,"method":"ping"}])",
        1);
    EXPECT_EQ(failure_of(big).error.code, ErrorCode::limit_exceeded);
    EXPECT_EQ(failure_of(big).error.details["limit"], "max_batch");
}

TEST(JsonRpc, ResponseShapes) {
    EXPECT_EQ(rpc_result(3, "pong"), (json{{"jsonrpc", "2.0"}, {"id", 3}, {"result", "pong"}}));
    const json e = rpc_error("a", ApiError(ErrorCode::not_found, "no job 'x'", {{"id", "x"}}));
    EXPECT_EQ(e["id"], "a");
    EXPECT_EQ(e["error"]["code"], -32002);
    EXPECT_EQ(e["error"]["message"], "no job 'x'");
    EXPECT_EQ(e["error"]["data"]["code"], "not_found");
    EXPECT_EQ(e["error"]["data"]["details"]["id"], "x");
    const json h = http_error_body(ApiError(ErrorCode::bad_file, "nope"));
    EXPECT_EQ(h,
              (json{{"error",
                     {{"code", "bad_file"}, {"message", "nope"}, {"details", json::object()}}}}));
    EXPECT_EQ(to_line(json{{"a", 1}}), "{\"a\":1}\n");
    EXPECT_EQ(to_line(json(std::string("\xff"))), "\"\xef\xbf\xbd\"\n"); // invalid UTF-8 replaced
}

// ---- HTTP Range ----

TEST(HttpRange, SingleRanges) {
    using K = RangeRequest::Kind;
    auto check = [](const char* h, std::uint64_t size, K kind, std::uint64_t a = 0,
                    std::uint64_t b = 0) {
        const RangeRequest r = parse_range(h, size);
        EXPECT_EQ(r.kind, kind) << h;
        if (kind == K::partial && r.kind == K::partial) {
            EXPECT_EQ(r.first, a) << h;
            EXPECT_EQ(r.last, b) << h;
        }
    };
    check("bytes=0-9", 100, K::partial, 0, 9);
    check("bytes=90-", 100, K::partial, 90, 99);
    check("bytes=-10", 100, K::partial, 90, 99);
    check("bytes=-200", 100, K::partial, 0, 99);
    check("bytes=0-1000", 100, K::partial, 0, 99);
    check(" Bytes=5-5 ", 100, K::partial, 5, 5);
    check("bytes=100-", 100, K::unsatisfiable);
    check("bytes=100-200", 100, K::unsatisfiable);
    check("bytes=-0", 100, K::unsatisfiable);
    check("bytes=0-", 0, K::unsatisfiable);
    check("bytes=5-2", 100, K::none);
    check("bytes=0-9,20-29", 100, K::none);
    check("items=0-1", 100, K::none);
    check("bytes=a-b", 100, K::none);
    check("bytes=", 100, K::none);
    check("", 100, K::none);
    check("bytes=99999999999999999999-", 100, K::none);
    EXPECT_EQ(parse_range("bytes=10-19", 100).length(), 10u);
}

// ---- HTTP routes ----

TEST(HttpRoutes, MapsToMethods) {
    HttpRoute r = route_request("POST", "/v1/jobs");
    EXPECT_EQ(r.kind, HttpRoute::Kind::api);
    EXPECT_EQ(r.method, "job.submit");
    EXPECT_EQ(r.body, HttpRoute::Body::json_params);
    r = route_request("GET", "/v1/jobs?state=running&limit=5");
    EXPECT_EQ(r.method, "job.list");
    EXPECT_EQ(r.params, (json{{"state", "running"}, {"limit", 5}}));
    r = route_request("GET", "/v1/jobs/ab12/");
    EXPECT_EQ(r.method, "job.status");
    EXPECT_EQ(r.params["id"], "ab12");
    EXPECT_EQ(r.pattern, "/v1/jobs/{id}");
    EXPECT_EQ(route_request("POST", "/v1/jobs/ab12/cancel").method, "job.cancel");
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab12/files").method, "job.files");
    r = route_request("GET", "/v1/jobs/ab12/files/result.h5");
    EXPECT_EQ(r.kind, HttpRoute::Kind::file);
    EXPECT_EQ(r.id, "ab12");
    EXPECT_EQ(r.file, "result.h5");
    EXPECT_TRUE(route_request("HEAD", "/v1/jobs/ab12/files/log.txt").head);
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab12/events").kind, HttpRoute::Kind::events);
    EXPECT_EQ(route_request("POST", "/v1/inputs").body, HttpRoute::Body::packing_text);
    r = route_request("POST", "/v1/inputs?name=tomo%20b.txt&columns=id,x,y,z");
    EXPECT_EQ(r.params.at("name"), "tomo b.txt");
    EXPECT_EQ(r.params.at("columns"), json({"id", "x", "y", "z"}));
    r = route_request("POST", "/v1/inputs?colums=x,y,z");
    ASSERT_EQ(r.kind, HttpRoute::Kind::error);
    EXPECT_EQ(r.error->message, "unknown query parameter 'colums' (expected: name, columns)");
    EXPECT_EQ(route_request("GET", "/v1/health").kind, HttpRoute::Kind::health);
    EXPECT_EQ(route_request("GET", "/metrics").kind, HttpRoute::Kind::metrics);
}

TEST(HttpRoutes, PathsOutsideTheListAreNamedAsFiles) {
    // ".." is not resolved: the whole rest is the (refused) file name.
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab/files/../x").file, "../x");
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab/files/..%2Fx").file, "../x");
    EXPECT_EQ(route_request("GET", "/v1/jobs/..%2F..%2Fetc/files/log.txt").id, "../../etc");
    EXPECT_FALSE(is_valid_id("../../etc"));
    EXPECT_TRUE(is_valid_id("0123abcdef"));
}

TEST(HttpRoutes, Errors) {
    HttpRoute r = route_request("DELETE", "/v1/jobs");
    EXPECT_EQ(r.kind, HttpRoute::Kind::error);
    EXPECT_EQ(r.error->code, ErrorCode::method_not_allowed);
    EXPECT_EQ(r.error->status(), 405);
    EXPECT_EQ(r.error->details["allow"], "GET, POST");
    EXPECT_EQ(route_request("GET", "/v2/jobs").error->code, ErrorCode::method_not_found);
    EXPECT_EQ(route_request("GET", "/v1/jobs?limit=abc").error->code, ErrorCode::invalid_params);
    EXPECT_EQ(route_request("GET", "/v1/jobs?color=red").error->code, ErrorCode::invalid_params);
    EXPECT_EQ(route_request("GET", "/v1/jobs/a%zz").error->code, ErrorCode::invalid_request);
    EXPECT_EQ(route_request("GET", "/v1/jobs/a%00b").error->code, ErrorCode::invalid_request);
    EXPECT_EQ(route_request("GET", "/v1/jobs/x/files/%FF").error->code, ErrorCode::invalid_request);
    EXPECT_EQ(route_request("GET", "/v1/jobs?state=%C0%AF").error->code,
              ErrorCode::invalid_request);
    // Found by fuzz_http_request: a long limit overflowed the parse (UB) before it was refused.
    EXPECT_EQ(route_request("GET", "/v1/jobs?limit=1/qozzzzzzzzzzzzzzzzzzzzzzzzzbs?qtate=run5")
                  .error->code,
              ErrorCode::invalid_params);
    EXPECT_EQ(route_request("GET", "/v1/jobs?limit=99999999999999999999999").error->code,
              ErrorCode::invalid_params);
    EXPECT_EQ(percent_decode("a%20b+c", true), std::optional<std::string>("a b c"));
    EXPECT_EQ(percent_decode("a%2", false), std::nullopt);
}

TEST(HttpRoutes, SeriesAnalysisAndTheDashboard) {
    HttpRoute r = route_request("GET", "/v1/jobs/ab12/series?since=300&fields=time,stage&limit=7");
    EXPECT_EQ(r.method, "job.series");
    EXPECT_EQ(r.params,
              (json{{"id", "ab12"}, {"since", 300}, {"fields", {"time", "stage"}}, {"limit", 7}}));
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab12/series?since=-1").error->details["field"],
              "since");
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab12/series?step=1").error->code,
              ErrorCode::invalid_params);
    EXPECT_EQ(route_request("GET", "/v1/jobs/ab12/analysis").method, "job.analysis");
    for (const char* page : {"/", "/jobs/ab12", "/sweeps/cd34"}) {
        r = route_request("GET", page);
        EXPECT_EQ(r.kind, HttpRoute::Kind::asset) << page;
        EXPECT_EQ(r.file, "dashboard/index.html") << page;
    }
    EXPECT_EQ(route_request("GET", "/dashboard/app.js").file, "dashboard/app.js");
    EXPECT_EQ(route_request("GET", "/v1/openapi.json").file, "openapi.json");
    EXPECT_EQ(route_request("POST", "/").error->code, ErrorCode::method_not_allowed);
    EXPECT_EQ(route_request("OPTIONS", "/v1/jobs").error->details["allow"], "GET, POST");
    // Every page and asset a route names is in the binary.
    for (const RouteSpec& spec : http_route_table()) {
        if (spec.kind == HttpRoute::Kind::asset &&
            spec.asset.find("{name}") == std::string_view::npos) {
            EXPECT_NE(find_asset(spec.asset), nullptr) << spec.asset;
        }
    }
    EXPECT_NE(find_asset("dashboard/app.js"), nullptr);
    EXPECT_EQ(find_asset("dashboard/none.js"), nullptr);
}

// proto/openapi.json documents exactly the routes the server answers.
TEST(HttpRoutes, TheOpenApiDocumentHasEveryRouteAndNoOther) {
    const json doc =
        json::parse(std::ifstream(std::string(DEM_SOURCE_DIR) + "/proto/openapi.json"));
    EXPECT_EQ(doc.at("openapi"), "3.1.0");
    std::set<std::string> documented, answered;
    for (const auto& [path, item] : doc.at("paths").items())
        for (const auto& [verb, op] : item.items())
            if (verb == "get" || verb == "post" || verb == "delete" || verb == "head" ||
                verb == "put" || verb == "patch" || verb == "options")
                documented.insert(verb + " " + path);
    for (const RouteSpec& spec : http_route_table()) {
        std::string verb(spec.verb);
        for (char& c : verb)
            c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        answered.insert(verb + " " + std::string(spec.pattern));
    }
    for (const std::string& route : answered)
        EXPECT_TRUE(documented.count(route)) << route << " is answered but not documented";
    for (const std::string& route : documented)
        EXPECT_TRUE(answered.count(route)) << route << " is documented but not answered";
    // The served document is this file.
    const Asset* served = find_asset("openapi.json");
    ASSERT_NE(served, nullptr);
    EXPECT_TRUE(json::parse(served->bytes) == doc) << "the embedded openapi.json is not the file";
}

// ---- the live series ----

std::string series_text(int samples, int every = 100) {
    namespace series = proto::series;
    std::string text = series::header_line();
    for (int i = 0; i < samples; ++i) {
        series::Row row{};
        for (std::size_t k = 0; k < series::column_count; ++k)
            row[k] = 0.1 * i + static_cast<double>(k) / 3.0;
        row[0] = i * every;
        row[series::column_count - 1] = i < samples / 2 ? 0 : 1;
        text += series::format_row(row);
    }
    return text;
}

TEST(SeriesText, RowsReadBackToTheSameBits) {
    namespace series = proto::series;
    series::Row row{};
    row[0] = 1234567;
    for (std::size_t k = 1; k + 1 < series::column_count; ++k)
        row[k] = std::nextafter(1.0 / static_cast<double>(k), 2.0) *
                 std::pow(10.0, -3.0 * static_cast<double>(k));
    row[series::column_count - 1] = 3;
    std::string line = series::format_row(row);
    ASSERT_EQ(line.back(), '\n');
    line.pop_back();
    const auto back = series::parse_row(line);
    ASSERT_TRUE(back);
    for (std::size_t k = 0; k < series::column_count; ++k)
        EXPECT_EQ((*back)[k], row[k]) << series::columns[k];
    EXPECT_FALSE(series::parse_row(line + ",1"));
    EXPECT_FALSE(series::parse_row(line.substr(0, line.rfind(','))));
    EXPECT_FALSE(series::parse_row("1.5" + line.substr(line.find(','))));
    EXPECT_EQ(series::column_index("kinetic_energy"), std::optional<std::size_t>(4));
    EXPECT_FALSE(series::column_index("energy"));
}

TEST(SeriesText, TheStageOfASample) {
    using proto::series::stage_of_step;
    const std::vector<std::int64_t> ended = {100, 200}; // of three stages
    EXPECT_EQ(stage_of_step(ended, 3, 0), 0);
    EXPECT_EQ(stage_of_step(ended, 3, 100), 0); // where stage 0 ends: its last sample
    EXPECT_EQ(stage_of_step(ended, 3, 101), 1);
    EXPECT_EQ(stage_of_step(ended, 3, 200), 1);
    EXPECT_EQ(stage_of_step(ended, 3, 201), 2); // the stage running
    EXPECT_EQ(stage_of_step(ended, 2, 201), 1); // never past the last
    EXPECT_EQ(stage_of_step({}, 1, 50), 0);
    EXPECT_EQ(stage_of_step({}, 0, 50), 0);
}

TEST(SeriesText, SinceLimitFieldsAndAHalfWrittenLine) {
    const std::string text = series_text(50);
    for (const std::int64_t since : {-1, 0, 1, 99, 100, 2450, 4899, 4900, 100000}) {
        SeriesQuery q;
        q.since = since;
        const json out = series_from_text(text, q);
        std::vector<std::int64_t> want;
        for (int i = 0; i < 50; ++i)
            if (i * 100 > since)
                want.push_back(i * 100);
        EXPECT_EQ(out.at("step").get<std::vector<std::int64_t>>(), want) << since;
        EXPECT_EQ(out.at("stage").size(), want.size());
        EXPECT_EQ(out.size(), proto::series::column_count);
    }
    SeriesQuery q;
    q.since = 1000;
    q.limit = 3;
    q.columns = std::vector<std::size_t>{4, 14};
    const json out = series_from_text(text, q);
    EXPECT_EQ(out.at("step"), json({1100, 1200, 1300}));
    EXPECT_EQ(out.at("stage"), json({0, 0, 0}));
    EXPECT_DOUBLE_EQ(out.at("kinetic_energy")[0].get<double>(), 1.1 + 4.0 / 3.0);
    EXPECT_EQ(out.size(), 3u);
    // The worker is writing the last line, or has not written the header yet.
    const std::string half = text.substr(0, text.size() - 10);
    EXPECT_EQ(series_from_text(half, SeriesQuery{}).at("step").size(), 49u);
    EXPECT_EQ(series_from_text(text.substr(0, 20), SeriesQuery{}).at("step").size(), 0u);
    std::string other = proto::series::header_line();
    other.replace(other.find("stage"), 5, "phase");
    EXPECT_THROW(series_from_text(other + "0,0\n", SeriesQuery{}), ApiError);
}

TEST(SeriesText, AFolderWithoutFilesHasNoSamples) {
    const json out = read_job_series("/nonexistent-demd-folder", SeriesQuery{});
    EXPECT_TRUE(out.at("step").empty());
    EXPECT_THROW(read_job_analysis("/nonexistent-demd-folder", "ab", "queued"), ApiError);
}

// ---- the Slurm executor's pure parts ----

TEST(Slurm, SbatchArgumentsAndTimeLimit) {
    SlurmSettings s;
    s.partition = "debug";
    s.account = "granular";
    s.extra_args = {"--qos=long", "--time=720"};
    s.signal_seconds = 90;
    const auto a = slurm::sbatch_args(s, "ab12", "/data/jobs/ab12", 4, 67);
    const std::vector<std::string> want = {"--parsable",
                                           "--job-name=demd-ab12",
                                           "--chdir=/data/jobs/ab12",
                                           "--output=/data/jobs/ab12/slurm.out",
                                           "--open-mode=append",
                                           "--ntasks=1",
                                           "--cpus-per-task=4",
                                           "--time=67",
                                           "--signal=B:USR1@90",
                                           "--requeue",
                                           "--partition=debug",
                                           "--account=granular",
                                           "--qos=long",
                                           "--time=720",
                                           "/data/jobs/ab12/slurm-job.sh"};
    EXPECT_EQ(a, want);
    // max_wall_seconds + 5 minutes to start and write + the warning, in whole minutes.
    EXPECT_EQ(slurm::time_limit_minutes(3600, 120), 67);
    EXPECT_EQ(slurm::time_limit_minutes(1, 120), 8);
    EXPECT_EQ(slurm::time_limit_minutes(1e12, 120), 525600);
}

TEST(Slurm, ReadsWhatTheToolsPrint) {
    EXPECT_EQ(slurm::parse_sbatch_id("4711\n"), std::optional<std::string>("4711"));
    EXPECT_EQ(slurm::parse_sbatch_id("4712;cluster2\n"), std::optional<std::string>("4712"));
    EXPECT_EQ(slurm::parse_sbatch_id("sbatch: error: invalid partition\n"), std::nullopt);
    const auto q = slurm::parse_squeue("  4711 RUNNING\n4712 PENDING\n\nbad line\n");
    EXPECT_EQ(q.size(), 2u);
    EXPECT_EQ(q.at("4711"), "RUNNING");
    EXPECT_EQ(q.at("4712"), "PENDING");
    const std::string sacct = "4711|FAILED|6:0\n4711.batch|FAILED|6:0\n"
                              "4713|CANCELLED by 0|0:15\n";
    const auto r = slurm::parse_sacct(sacct, "4711");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->state, "FAILED");
    EXPECT_EQ(r->exit_code, 6);
    const auto c = slurm::parse_sacct(sacct, "4713");
    ASSERT_TRUE(c);
    EXPECT_EQ(c->state, "CANCELLED");
    EXPECT_EQ(c->signal, 15);
    EXPECT_FALSE(slurm::parse_sacct(sacct, "471"));
    // A requeued job's latest run is its last line.
    const auto again = slurm::parse_sacct("9|REQUEUED|0:15\n9|COMPLETED|0:0\n", "9");
    ASSERT_TRUE(again);
    EXPECT_EQ(again->state, "COMPLETED");
}

TEST(Slurm, RunCommandCapturesAndTimesOut) {
    const auto r = run_command({"sh", "-c", "echo out; echo err >&2; exit 3"}, 10);
    EXPECT_EQ(r.status, 3);
    EXPECT_EQ(r.out, "out\n");
    EXPECT_EQ(r.err, "err\n");
    const auto t = run_command({"sleep", "5"}, 0.2);
    EXPECT_EQ(t.status, -1);
    EXPECT_NE(t.err.find("timed out"), std::string::npos);
    EXPECT_EQ(run_command({"/nonexistent/sbatch"}, 5).status, 127);
}

// The batch script needs no Slurm to be tried: bash runs it as a batch job's shell would.
TEST(Slurm, TheBatchScriptRunsTheWorkerAndKeepsItsStatus) {
    const std::string dir =
        testing::TempDir() + "/slurm-script-" + std::to_string(::getpid()) + " it's";
    std::filesystem::create_directories(dir);
    std::ofstream(dir + "/worker.exit") << "99\n"; // a last attempt's
    const std::vector<std::string> argv = {"/bin/sh", "-c",
                                           "echo '{\"event\":\"start\"}'; echo oops >&2; exit 6"};
    std::ofstream(dir + "/slurm-job.sh") << slurm::batch_script(argv, dir);
    const auto r = run_command({"bash", dir + "/slurm-job.sh"}, 30);
    EXPECT_EQ(r.status, 6) << r.err;
    std::ifstream exit_file(dir + "/worker.exit");
    int status = -1;
    exit_file >> status;
    EXPECT_EQ(status, 6);
    std::ifstream events(dir + "/events.jsonl");
    std::string line;
    std::getline(events, line);
    EXPECT_EQ(line, "{\"event\":\"start\"}");
    std::ifstream err(dir + "/worker.stderr");
    std::getline(err, line);
    EXPECT_EQ(line, "oops");
    // A signal to the batch shell (the time limit's warning) reaches the worker, whose status
    // is kept. (Not SIGINT here: a shell started in the background ignores it for good, while
    // dem-worker sets its own handler.)
    const std::vector<std::string> trap = {
        "/bin/sh", "-c", "trap 'exit 6' USR1; echo ready >&2; while :; do sleep 0.05; done"};
    std::ofstream(dir + "/slurm-job.sh", std::ios::trunc) << slurm::batch_script(trap, dir);
    const pid_t pid = ::fork();
    if (pid == 0) {
        ::execlp("bash", "bash", (dir + "/slurm-job.sh").c_str(), static_cast<char*>(nullptr));
        ::_exit(127);
    }
    for (int k = 0; k < 500; ++k) {
        std::ifstream e(dir + "/worker.stderr");
        const std::string text((std::istreambuf_iterator<char>(e)),
                               std::istreambuf_iterator<char>());
        if (text.find("ready") != std::string::npos)
            break;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ::kill(pid, SIGUSR1);
    int st = 0;
    ::waitpid(pid, &st, 0);
    ASSERT_TRUE(WIFEXITED(st));
    EXPECT_EQ(WEXITSTATUS(st), 6);
    std::ifstream again(dir + "/worker.exit");
    again >> status;
    EXPECT_EQ(status, 6);
    std::filesystem::remove_all(dir);
}

// ---- outcomes ----

TEST(WorkerExit, MapsExitCodesToStates) {
    WorkerExit w;
    w.summary = json{{"stop_reason", "converged"}, {"stop_message", "E below 1e-8"}};
    auto d = classify_worker_exit(w);
    EXPECT_FALSE(d.requeue);
    EXPECT_EQ(d.outcome.state, "succeeded");
    EXPECT_EQ(d.outcome.stop_reason, std::optional<std::string>("converged"));
    EXPECT_FALSE(d.outcome.error_code.has_value());

    w.code = 3;
    w.summary = json{{"stop_reason", "max_steps"}, {"stop_message", "step cap 100 reached"}};
    d = classify_worker_exit(w);
    EXPECT_EQ(d.outcome.state, "failed");
    EXPECT_EQ(d.outcome.error_code, std::optional<std::string>("cap_reached"));
    EXPECT_EQ(d.outcome.error_message, std::optional<std::string>("step cap 100 reached"));
    EXPECT_EQ(d.outcome.stop_reason, std::optional<std::string>("max_steps"));

    w.code = 4;
    EXPECT_EQ(classify_worker_exit(w).outcome.state, "cancelled");
    w.suspend_requested = true; // SIGTERM from outside while demd stops: run it again
    EXPECT_TRUE(classify_worker_exit(w).requeue);
    w.suspend_requested = false;
    w.code = 5;
    w.summary = json{{"error", "NaN at step 12"}};
    d = classify_worker_exit(w);
    EXPECT_EQ(d.outcome.error_code, std::optional<std::string>("blow_up"));
    EXPECT_EQ(d.outcome.error_message, std::optional<std::string>("NaN at step 12"));
    w.code = 2;
    w.summary.reset();
    w.error_event = dem::proto::worker::ErrorEvent{"bad_input", "packing: line 3: bad", {}};
    d = classify_worker_exit(w);
    EXPECT_EQ(d.outcome.error_code, std::optional<std::string>("bad_input"));
    EXPECT_EQ(d.outcome.error_message, std::optional<std::string>("packing: line 3: bad"));
    w.code = 1;
    EXPECT_EQ(classify_worker_exit(w).outcome.error_code, std::optional<std::string>("internal"));
    w.code = 6;
    EXPECT_TRUE(classify_worker_exit(w).requeue);
    w.cancel_requested = true;
    EXPECT_EQ(classify_worker_exit(w).outcome.state, "cancelled");
    w.cancel_requested = false;
    w.code = 77;
    EXPECT_EQ(classify_worker_exit(w).outcome.error_code,
              std::optional<std::string>("worker_crashed"));

    WorkerExit k;
    k.exited = false;
    k.code = SIGKILL;
    d = classify_worker_exit(k);
    EXPECT_EQ(d.outcome.state, "failed");
    EXPECT_EQ(d.outcome.error_code, std::optional<std::string>("worker_crashed"));
    EXPECT_NE(d.outcome.error_message->find("SIGKILL"), std::string::npos);
    k.suspend_requested = true;
    EXPECT_TRUE(classify_worker_exit(k).requeue);
    k.suspend_requested = false;
    k.cancel_requested = true;
    EXPECT_EQ(classify_worker_exit(k).outcome.state, "cancelled");
}

TEST(SpecErrors, MapToCodes) {
    ApiError e = spec_error("model.kn", "must be > 0, got -1");
    EXPECT_EQ(e.code, ErrorCode::bad_spec);
    EXPECT_EQ(e.message, "model.kn: must be > 0, got -1");
    EXPECT_EQ(e.details["field"], "model.kn");
    e = spec_error("run.max_steps", "5 exceeds the limit of 4 (limit max_steps)");
    EXPECT_EQ(e.code, ErrorCode::limit_exceeded);
    EXPECT_EQ(e.details["limit"], "max_steps");
    EXPECT_EQ(e.status(), 422);
    e = spec_error("packing.text", "line 12: column 3 'abc' is not a number");
    EXPECT_EQ(e.code, ErrorCode::bad_packing);
    EXPECT_EQ(e.details["line"], 12);
    e = spec_error("packing.text", "lines 3 and 8: centres 1e-07 apart");
    EXPECT_EQ(e.details["line"], 3);
    EXPECT_EQ(e.details["other_line"], 8);
}

TEST(JobObject, HasTheContractFields) {
    JobRecord r;
    r.id = "abc";
    r.name = "n";
    r.submitted_at = 0;
    r.error_code = "blow_up";
    r.error_message = "NaN";
    r.summary = R"({"steps": 5})";
    const json j = job_to_json(r);
    for (const char* k : {"id", "name", "state", "priority", "submitted_at", "started_at",
                          "finished_at", "progress", "stop_reason", "error", "summary"})
        EXPECT_TRUE(j.contains(k)) << k;
    EXPECT_EQ(j["submitted_at"], "1970-01-01T00:00:00.000Z");
    EXPECT_TRUE(j["started_at"].is_null());
    EXPECT_EQ(j["error"], (json{{"code", "blow_up"}, {"message", "NaN"}}));
    EXPECT_EQ(j["summary"]["steps"], 5);
    const json live = {{"step", 10}};
    EXPECT_EQ(job_to_json(r, &live)["progress"]["step"], 10);
}

// ---- config ----

TEST(Config, EndpointsAndFileAndFlags) {
    EXPECT_EQ(parse_endpoint("127.0.0.1:0", "x").port, 0);
    EXPECT_EQ(parse_endpoint("[::1]:8740", "x").host, "::1");
    EXPECT_FALSE(parse_endpoint("off", "x").enabled);
    EXPECT_THROW(parse_endpoint("localhost", "x"), ConfigError);
    EXPECT_THROW(parse_endpoint("h:70000", "x"), ConfigError);

    const std::string path = testing::TempDir() + "/demd_" + std::to_string(::getpid()) + ".conf";
    std::ofstream(path) << "# comment\nworkers = 3\nmax-line-bytes = 2M  # trailing\n"
                           "rpc-listen = 0.0.0.0:9000\n";
    std::string arg0 = "demd", a1 = "--config", a2 = path, a3 = "--workers", a4 = "5",
                a5 = "--allow-packing-paths";
    char* argv[] = {arg0.data(), a1.data(), a2.data(), a3.data(), a4.data(), a5.data()};
    const auto c = parse_command_line(6, argv);
    ASSERT_TRUE(c.has_value());
    EXPECT_EQ(c->workers, 5); // the flag wins over the file
    EXPECT_EQ(c->max_line_bytes, 2u << 20);
    EXPECT_EQ(c->rpc.host, "0.0.0.0");
    EXPECT_TRUE(c->allow_packing_paths);

    std::ofstream(path) << "workers = 2\nwokers = 3\n";
    Config d;
    try {
        apply_config_file(d, path);
        ADD_FAILURE() << "no error for an unknown key";
    } catch (const ConfigError& e) {
        EXPECT_NE(std::string(e.what()).find(path + ":2"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("wokers"), std::string::npos) << e.what();
    }
    std::remove(path.c_str());
}

// ---- the job store ----

JobRecord job(const std::string& id, std::int64_t priority = 0,
              std::optional<std::string> key = std::nullopt) {
    JobRecord r;
    r.id = id;
    r.name = "job-" + id;
    r.priority = priority;
    r.spec = R"({"packing":{"input":"x"}})";
    r.idempotency_key = std::move(key);
    r.request_hash = "h-" + id;
    r.submitted_at = 1000;
    return r;
}

// job.list's filter: state, name prefix, sweep, since, cursor (before seq), limit.
JobFilter filter(std::string state = {}, std::string name = {}, std::string sweep = {},
                 std::optional<std::int64_t> since = {}, std::optional<std::int64_t> before = {},
                 std::int64_t limit = 100) {
    JobFilter f;
    f.state = std::move(state);
    f.name_prefix = std::move(name);
    f.sweep_id = std::move(sweep);
    f.since = since;
    f.before_seq = before;
    f.limit = limit;
    return f;
}

TEST(JobStore, MigratesToTheLatestVersion) {
    JobStore s(":memory:");
    EXPECT_EQ(s.schema_version(), 4);
    Statement st(s.database(), "SELECT count(*) FROM schema_version");
    ASSERT_TRUE(st.step());
    EXPECT_EQ(st.int64(0), 1);
}

TEST(JobStore, ReopeningAppliesNothingAndANewerDatabaseIsRefused) {
    const std::string path = testing::TempDir() + "/store_" + std::to_string(::getpid()) + ".db";
    std::filesystem::remove(path);
    {
        JobStore s(path);
        s.insert(job("a"));
    }
    {
        JobStore s(path); // migrations 1 to 4 must not run again (they would fail)
        EXPECT_EQ(s.schema_version(), 4);
        EXPECT_TRUE(s.get("a").has_value());
        s.database().exec("UPDATE schema_version SET version = 99");
    }
    EXPECT_THROW(JobStore{path}, std::runtime_error);
    for (const char* suffix : {"", "-wal", "-shm"})
        std::filesystem::remove(path + suffix);
}

TEST(JobStore, AFailedMigrationRollsBackWithItsVersion) {
    const std::string path =
        testing::TempDir() + "/store_fail_" + std::to_string(::getpid()) + ".db";
    std::filesystem::remove(path);
    auto migrations = JobStore::default_migrations();
    migrations.push_back({5, "CREATE TABLE extra (x INTEGER); INSERT INTO nowhere VALUES (1);"});
    EXPECT_THROW(JobStore(path, migrations), SqliteError);
    {
        JobStore s(path); // the first four applied, the fifth rolled back
        EXPECT_EQ(s.schema_version(), 4);
        EXPECT_THROW(Statement(s.database(), "SELECT * FROM extra"), SqliteError);
    }
    migrations.back().sql = "CREATE TABLE extra (x INTEGER);";
    {
        JobStore s(path, migrations);
        EXPECT_EQ(s.schema_version(), 5);
        Statement(s.database(), "SELECT * FROM extra").step();
    }
    for (const char* suffix : {"", "-wal", "-shm"})
        std::filesystem::remove(path + suffix);
}

TEST(JobStore, StateTransitions) {
    JobStore s(":memory:");
    s.insert(job("a"));
    auto r = s.get("a");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->state, "queued");
    EXPECT_EQ(r->attempts, 0);
    EXPECT_FALSE(r->started_at);

    EXPECT_THROW(s.finish("a", {"succeeded", {}, {}, {}, {}, 0}, 5), StateError); // not running
    EXPECT_THROW(s.requeue("a"), StateError);
    s.mark_running("a", 2000);
    EXPECT_THROW(s.mark_running("a", 2001), StateError);
    s.set_worker_pid("a", 1234);
    s.set_progress("a", R"({"step":5})");
    r = s.get("a");
    EXPECT_EQ(r->state, "running");
    EXPECT_EQ(r->started_at, 2000);
    EXPECT_EQ(r->attempts, 1);
    EXPECT_EQ(r->worker_pid, 1234);
    EXPECT_EQ(r->progress, std::optional<std::string>(R"({"step":5})"));

    s.requeue("a"); // suspended: back in the queue, started_at kept
    r = s.get("a");
    EXPECT_EQ(r->state, "queued");
    EXPECT_FALSE(r->worker_pid);
    s.mark_running("a", 3000);
    r = s.get("a");
    EXPECT_EQ(r->started_at, 2000);
    EXPECT_EQ(r->attempts, 2);

    s.request_cancel("a");
    EXPECT_TRUE(s.get("a")->cancel_requested);
    JobOutcome o{"failed", "max_steps", "cap_reached", "cap", R"({"steps":9})", 3};
    s.finish("a", o, 4000);
    r = s.get("a");
    EXPECT_EQ(r->state, "failed");
    EXPECT_EQ(r->finished_at, 4000);
    EXPECT_EQ(r->error_code, std::optional<std::string>("cap_reached"));
    EXPECT_EQ(r->summary, std::optional<std::string>(R"({"steps":9})"));
    EXPECT_EQ(r->exit_code, 3);
    EXPECT_THROW(s.finish("a", o, 5000), StateError); // final states are final
    EXPECT_THROW(s.cancel_queued("a", 5000), StateError);
    EXPECT_THROW(s.mark_running("zzz", 1), StateError);
    EXPECT_THROW(s.finish("a", {"running", {}, {}, {}, {}, {}}, 1), StateError);

    s.insert(job("b"));
    s.cancel_queued("b", 6000);
    EXPECT_EQ(s.get("b")->state, "cancelled");
    EXPECT_EQ(s.get("b")->stop_reason, std::optional<std::string>("cancelled"));

    const auto counts = s.count_by_state();
    EXPECT_EQ(counts.at("failed"), 1);
    EXPECT_EQ(counts.at("cancelled"), 1);
    EXPECT_EQ(counts.at("queued"), 0);
}

TEST(JobStore, QueueOrderIsPriorityThenFifo) {
    JobStore s(":memory:");
    s.insert(job("low1", -1));
    s.insert(job("mid1", 0));
    s.insert(job("high", 5));
    s.insert(job("mid2", 0));
    std::vector<std::string> order;
    while (const auto next = s.next_queued()) {
        order.push_back(next->id);
        s.mark_running(next->id, 1);
    }
    EXPECT_EQ(order, (std::vector<std::string>{"high", "mid1", "mid2", "low1"}));
    const auto all = s.list(filter());
    ASSERT_EQ(all.size(), 4u);
    EXPECT_EQ(all.front().id, "mid2"); // newest first
    EXPECT_EQ(s.list(filter("running", {}, {}, {}, {}, 2)).size(), 2u);
    EXPECT_TRUE(s.list(filter("queued")).empty());
}

TEST(JobStore, IdempotencyKeysAreUnique) {
    JobStore s(":memory:");
    s.insert(job("a", 0, "key-1"));
    try {
        s.insert(job("b", 0, "key-1"));
        ADD_FAILURE() << "a second job with the same key was stored";
    } catch (const SqliteError& e) {
        EXPECT_EQ(e.primary(), SQLITE_CONSTRAINT);
    }
    EXPECT_THROW(s.insert(job("a")), SqliteError); // duplicate id
    s.insert(job("c"));                            // no key: any number of them
    s.insert(job("d"));
    const auto found = s.find_by_idempotency_key("key-1");
    ASSERT_TRUE(found);
    EXPECT_EQ(found->id, "a");
    EXPECT_EQ(found->request_hash, std::optional<std::string>("h-a"));
    EXPECT_FALSE(s.find_by_idempotency_key("key-2"));
    EXPECT_EQ(s.list(filter()).size(), 3u);
}

TEST(JobStore, Inputs) {
    JobStore s(":memory:");
    s.insert_input({"in-1", 100, 4, "abc", 5, std::nullopt});
    s.insert_input(
        {"in-1", 999, 9, "zzz", 6, std::nullopt}); // content-addressed: the first one stays
    const auto in = s.get_input("in-1");
    ASSERT_TRUE(in);
    EXPECT_EQ(in->size, 100);
    EXPECT_EQ(in->spheres, 4);
    EXPECT_FALSE(s.get_input("in-2"));
}

TEST(JobStore, WritesSurviveReopen) {
    const std::string path =
        testing::TempDir() + "/store_wal_" + std::to_string(::getpid()) + ".db";
    std::filesystem::remove(path);
    {
        JobStore s(path);
        Statement mode(s.database(), "PRAGMA journal_mode");
        ASSERT_TRUE(mode.step());
        EXPECT_EQ(mode.text(0), "wal");
        s.insert(job("a"));
        s.mark_running("a", 1);
    }
    JobStore s(path);
    EXPECT_EQ(s.get("a")->state, "running");
    for (const char* suffix : {"", "-wal", "-shm"})
        std::filesystem::remove(path + suffix);
}

TEST(JobStore, ListFiltersAndPages) {
    JobStore s(":memory:");
    const std::vector<std::string> names = {"j0", "j1", "j2", "j3", "j4", "j5", "j6"};
    for (int k = 0; k < 7; ++k) {
        JobRecord r = job(names[static_cast<std::size_t>(k)]);
        r.name = k < 4 ? "relax-" : "tilt-";
        r.name += std::to_string(k);
        r.submitted_at = 1000 * k;
        if (k % 2 == 1)
            r.sweep_id = "sw-1";
        s.insert(r);
    }
    s.mark_running("j6", 1);
    auto ids = [](const std::vector<JobRecord>& rows) {
        std::vector<std::string> out;
        for (const JobRecord& r : rows)
            out.push_back(r.id);
        return out;
    };
    EXPECT_EQ(ids(s.list(filter({}, "tilt"))), (std::vector<std::string>{"j6", "j5", "j4"}));
    EXPECT_EQ(ids(s.list(filter({}, {}, "sw-1"))), (std::vector<std::string>{"j5", "j3", "j1"}));
    EXPECT_EQ(ids(s.list(filter({}, {}, {}, 5000))), (std::vector<std::string>{"j6", "j5"}));
    EXPECT_EQ(ids(s.list(filter("queued", "relax", "sw-1"))),
              (std::vector<std::string>{"j3", "j1"}));
    // "%" and "_" are not patterns: the prefix is compared as it is.
    EXPECT_TRUE(s.list(filter({}, "relax%")).empty());
    EXPECT_TRUE(s.list(filter({}, "_elax")).empty());
    // Pages: newest first, each before the last one's seq.
    std::vector<std::string> seen;
    std::optional<std::int64_t> cursor;
    for (int page = 0; page < 10; ++page) {
        const auto rows = s.list(filter({}, {}, {}, {}, cursor, 3));
        for (const JobRecord& r : rows)
            seen.push_back(r.id);
        if (rows.size() < 3)
            break;
        cursor = rows.back().seq;
    }
    EXPECT_EQ(seen, (std::vector<std::string>{"j6", "j5", "j4", "j3", "j2", "j1", "j0"}));
}

TEST(JobStore, EraseAndTheInputsNoJobReadsAnyMore) {
    JobStore s(":memory:");
    s.insert_input({"in-a", 10, 1, "sha", 1, "a.txt"});
    s.insert_input({"in-new", 10, 1, "sha2", 1, std::nullopt}); // read by no job yet
    for (const char* id : {"x", "y"}) {
        JobRecord r = job(id);
        r.input_id = "in-a";
        s.insert(r);
    }
    s.mark_running("y", 2);
    EXPECT_THROW(s.erase("y"), StateError); // running
    EXPECT_TRUE(s.get("y"));
    s.erase("x");
    EXPECT_FALSE(s.get("x"));
    EXPECT_TRUE(s.orphan_inputs(100).empty()); // y still reads in-a
    s.finish("y", {"succeeded", {}, {}, {}, {}, 0}, 10);
    EXPECT_EQ(s.ended_before(11, 10), (std::vector<std::string>{"y"}));
    EXPECT_TRUE(s.ended_before(10, 10).empty());
    s.erase("y");
    EXPECT_THROW(s.erase("y"), StateError);
    // in-a is an orphan once its last upload is old enough; in-new was never read by a job.
    EXPECT_EQ(s.orphan_inputs(100), (std::vector<std::string>{"in-a"}));
    EXPECT_TRUE(s.orphan_inputs(1).empty());
    s.insert_input({"in-a", 10, 1, "sha", 50, "b.txt"}); // uploaded again at 50
    EXPECT_EQ(s.get_input("in-a")->name, std::optional<std::string>("a.txt")); // the first name
    EXPECT_FALSE(s.erase_input("in-a", 40));                                   // within its grace
    EXPECT_TRUE(s.get_input("in-a"));
    EXPECT_TRUE(s.erase_input("in-a", 100));
    EXPECT_FALSE(s.get_input("in-a"));
    EXPECT_TRUE(s.get_input("in-new"));
}

TEST(JobStore, SweepsAreStoredWithTheirJobsOrNotAtAll) {
    JobStore s(":memory:");
    SweepRecord sw{0, "sw-1", "kn", "product", R"([["model.kn",[1,2]]])", 0, "key", "h", 5};
    std::vector<JobRecord> jobs = {job("a"), job("b")};
    for (JobRecord& j : jobs)
        j.sweep_id = "sw-1";
    s.insert_sweep(sw, jobs);
    EXPECT_EQ(s.sweep_jobs("sw-1").size(), 2u);
    EXPECT_EQ(s.find_sweep_by_idempotency_key("key")->id, "sw-1");
    // A second sweep whose second job collides: neither the sweep nor its first job stays.
    SweepRecord other{0, "sw-2", "kn", "zip", "[]", 0, std::nullopt, std::nullopt, 6};
    std::vector<JobRecord> bad = {job("c"), job("a")};
    EXPECT_THROW(s.insert_sweep(other, bad), SqliteError);
    EXPECT_FALSE(s.get_sweep("sw-2"));
    EXPECT_FALSE(s.get("c"));
    EXPECT_EQ(s.list_sweeps(std::nullopt, 10).size(), 1u);
    EXPECT_TRUE(s.empty_sweeps_before(100).empty());
    s.erase("a");
    s.erase("b");
    EXPECT_EQ(s.empty_sweeps_before(100), (std::vector<std::string>{"sw-1"}));
    s.erase_sweep("sw-1");
    EXPECT_FALSE(s.get_sweep("sw-1"));
}

TEST(SweepPoints, ProductTurnsTheLastParameterFastest) {
    const json base = {{"name", "b"}, {"model", {{"kn", 1}, {"gravity", {0, 0, -1}}}}};
    const auto params =
        parse_sweep_parameters({{"model.kn", {1e5, 1e6}}, {"model.gravity.0", {0.0, 0.1, 0.2}}});
    EXPECT_EQ(sweep_size(params, SweepMode::product), 6u);
    const auto points = expand_sweep(base, params, SweepMode::product);
    ASSERT_EQ(points.size(), 6u);
    // Paths in order: model.gravity.0 before model.kn; the last one turns fastest.
    EXPECT_EQ(points[0].parameters, (json{{"model.gravity.0", 0.0}, {"model.kn", 1e5}}));
    EXPECT_EQ(points[1].parameters, (json{{"model.gravity.0", 0.0}, {"model.kn", 1e6}}));
    EXPECT_EQ(points[5].parameters, (json{{"model.gravity.0", 0.2}, {"model.kn", 1e6}}));
    EXPECT_EQ(points[5].spec["model"]["gravity"], (json{0.2, 0, -1}));
    EXPECT_EQ(points[5].spec["model"]["kn"], 1e6);
    EXPECT_EQ(points[5].spec["name"], "b");
    EXPECT_EQ(base["model"]["kn"], 1); // the base is not changed
}

TEST(SweepPoints, ZipPairsEqualLists) {
    const json base = json::object();
    const auto params =
        parse_sweep_parameters({{"material.youngs_modulus", {1e7, 1e8}}, {"run.dt", {5e-4, 2e-4}}});
    const auto points = expand_sweep(base, params, SweepMode::zip);
    ASSERT_EQ(points.size(), 2u);
    EXPECT_EQ(points[1].spec,
              (json{{"material", {{"youngs_modulus", 1e8}}}, {"run", {{"dt", 2e-4}}}}));
    const auto unequal = parse_sweep_parameters({{"a", {1, 2}}, {"b", {1, 2, 3}}});
    EXPECT_THROW(sweep_size(unequal, SweepMode::zip), SweepError);
    EXPECT_EQ(sweep_size(unequal, SweepMode::product), 6u);
}

TEST(SweepPoints, BadParametersNameThePath) {
    auto message = [](const json& parameters, const json& base = json::object()) {
        try {
            expand_sweep(base, parse_sweep_parameters(parameters), SweepMode::product);
        } catch (const SweepError& e) {
            return e.field + ": " + e.what();
        }
        return std::string("no error");
    };
    EXPECT_EQ(message(json::array()).rfind("parameters: expected an object", 0), 0u);
    EXPECT_EQ(message({{"model.kn", json::array()}}),
              "parameters.model.kn: expected a non-empty array of values");
    EXPECT_EQ(message({{"model.kn", 5}}),
              "parameters.model.kn: expected a non-empty array of values");
    EXPECT_EQ(message({{"model..kn", {1}}}),
              "parameters.model..kn: 'model..kn' has an empty segment");
    EXPECT_EQ(message({{"model.gravity.0", {1}}}),
              "parameters.model.gravity.0: 'model.gravity' is not in the base spec: give the "
              "array there to sweep one of its elements");
    EXPECT_EQ(message({{"model.gravity.3", {1}}}, {{"model", {{"gravity", {0, 0, -1}}}}}),
              "parameters.model.gravity.3: 'model.gravity' has 3 elements: there is no element 3");
    EXPECT_EQ(message({{"name.x", {1}}}, {{"name", "n"}}),
              "parameters.name.x: 'name' is a string, not an object or an array");
    EXPECT_EQ(message({{"model", {json::object()}}, {"model.kn", {1}}}),
              "parameters.model.kn: 'model.kn' lies inside 'model', also swept");
    // A product too large to count saturates instead of overflowing.
    std::vector<SweepParameter> huge;
    for (int k = 0; k < 40; ++k)
        huge.push_back({std::string(1, static_cast<char>('a' + k % 26)) + std::to_string(k),
                        std::vector<json>(1000, 1)});
    EXPECT_EQ(sweep_size(huge, SweepMode::product), std::numeric_limits<std::size_t>::max());
}

TEST(SweepTable, OneRowAJobWithTheStagesHeadlines) {
    JobRecord a = job("a");
    a.state = "succeeded";
    a.parameters = R"({"model.kn":100000.0})";
    a.spec = R"({"protocol":[{"kind":"relax"},{"kind":"tilt"}]})";
    a.stop_reason = "avalanche";
    a.summary = R"({"steps":120,"final_mean_height":9.5,
        "analysis":{"contact_number_interior":5.5,"packing_fraction_final":0.63,"pressure":2.25},
        "stages":[{"kind":"relax"},{"kind":"tilt","avalanche_angle":28.5,
                   "sliding_fraction_before":0.03,"precursors":[{"angle":1},{"angle":2}]}]})";
    JobRecord b = job("b");
    b.parameters = R"({"model.kn":"a, \"b\""})";
    b.spec = a.spec;
    const std::string csv = sweep_csv({"model.kn"}, {a, b});
    EXPECT_EQ(csv, "model.kn,id,state,steps,stop_reason,final_mean_height,contact_number,"
                   "packing_fraction,pressure,avalanche_angle,sliding_fraction_before,"
                   "precursors\r\n"
                   "100000.0,a,succeeded,120,avalanche,9.5,5.5,0.63,2.25,28.5,0.03,2\r\n"
                   "\"a, \"\"b\"\"\",b,queued,,,,,,,,,\r\n");
    // Two tilts: their columns are told apart by the stage's index.
    b.spec = R"({"protocol":[{"kind":"tilt"},{"kind":"relax"},{"kind":"tilt"}]})";
    const auto cols = stage_columns({b});
    ASSERT_EQ(cols.size(), 6u);
    EXPECT_EQ(cols[0].column, "stage0.avalanche_angle");
    EXPECT_EQ(cols[3].column, "stage2.avalanche_angle");
}

TEST(SweepArgs, SetOptionValues) {
    using dem::client::parse_set_option;
    auto [path, values] = parse_set_option("model.kn=1e5,1e6,1e7");
    EXPECT_EQ(path, "model.kn");
    EXPECT_EQ(values, (json{1e5, 1e6, 1e7}));
    std::tie(path, values) = parse_set_option("model.gravity=[0,0,-1],[0.1,0,-1]");
    EXPECT_EQ(values, (json{{0, 0, -1}, {0.1, 0, -1}}));
    std::tie(path, values) = parse_set_option("name=a,\"b,c\",true");
    EXPECT_EQ(values, (json{"a", "b,c", true}));
    EXPECT_THROW(parse_set_option("model.kn"), dem::client::SetOptionError);
    EXPECT_THROW(parse_set_option("=1,2"), dem::client::SetOptionError);
    EXPECT_THROW(parse_set_option("model.kn=1,,2"), dem::client::SetOptionError);
}

TEST(HttpRoutes, SweepsAndDeletion) {
    HttpRoute r = route_request("POST", "/v1/sweeps");
    EXPECT_EQ(r.method, "sweep.submit");
    EXPECT_EQ(r.body, HttpRoute::Body::json_params);
    EXPECT_EQ(route_request("GET", "/v1/sweeps?limit=5&cursor=12").params,
              (json{{"limit", 5}, {"cursor", "12"}}));
    EXPECT_EQ(route_request("GET", "/v1/sweeps/sw-1").method, "sweep.status");
    EXPECT_EQ(route_request("DELETE", "/v1/sweeps/sw-1").method, "sweep.delete");
    EXPECT_EQ(route_request("POST", "/v1/sweeps/sw-1/cancel").method, "sweep.cancel");
    r = route_request("GET", "/v1/sweeps/sw-1/table.csv");
    EXPECT_EQ(r.method, "sweep.table");
    EXPECT_EQ(r.answer, HttpRoute::Answer::csv);
    EXPECT_EQ(route_request("DELETE", "/v1/jobs/ab12").method, "job.delete");
    EXPECT_EQ(route_request("PUT", "/v1/jobs/ab12").error->details.at("allow"), "GET, DELETE");
    r = route_request("GET", "/v1/jobs?state=queued&name=tilt&sweep=sw-1&since=2026-01-01T00:00:00Z"
                             "&limit=10&cursor=99");
    EXPECT_EQ(r.params, (json{{"state", "queued"},
                              {"name", "tilt"},
                              {"sweep", "sw-1"},
                              {"since", "2026-01-01T00:00:00Z"},
                              {"limit", 10},
                              {"cursor", "99"}}));
    EXPECT_EQ(route_request("GET", "/v1/jobs?limit=-1").kind, HttpRoute::Kind::error);
}

TEST(Config, SweepAndRetentionSettings) {
    Config c;
    apply_setting(c, "max-sweep-jobs", "20", "test");
    apply_setting(c, "retention-days", "0.5", "test");
    apply_setting(c, "retention-interval", "10", "test");
    apply_setting(c, "orphan-input-grace", "30", "test");
    EXPECT_EQ(c.orphan_input_grace, 30);
    EXPECT_EQ(c.max_sweep_jobs, 20u);
    EXPECT_EQ(c.retention_days, 0.5);
    EXPECT_EQ(c.retention_interval, 10);
    apply_setting(c, "retention-days", "off", "test");
    EXPECT_EQ(c.retention_days, 0);
    EXPECT_THROW(apply_setting(c, "retention-days", "-1", "test"), ConfigError);
    EXPECT_THROW(apply_setting(c, "max-sweep-jobs", "0", "test"), ConfigError);
}

TEST(Config, CorsOriginAndSeriesLimit) {
    Config c;
    EXPECT_EQ(c.cors_origin, "");
    apply_setting(c, "cors-origin", "http://localhost:8888", "test");
    EXPECT_EQ(c.cors_origin, "http://localhost:8888");
    apply_setting(c, "cors-origin", "*", "test");
    EXPECT_EQ(c.cors_origin, "*");
    apply_setting(c, "cors-origin", "off", "test");
    EXPECT_EQ(c.cors_origin, "");
    for (const char* bad : {"localhost:8888", "http://lab.org/path", "ftp://lab.org", "http://",
                            "http://a b", "https://x\r\nSet-Cookie: y"}) {
        try {
            apply_setting(c, "cors-origin", bad, "demd.conf:4");
            ADD_FAILURE() << bad;
        } catch (const ConfigError& e) {
            EXPECT_NE(std::string(e.what()).find("demd.conf:4"), std::string::npos);
        }
    }
    apply_setting(c, "max-series-samples", "500", "test");
    EXPECT_EQ(c.max_series_samples, 500u);
    EXPECT_THROW(apply_setting(c, "max-series-samples", "0", "test"), ConfigError);
}

} // namespace
} // namespace dem::server::daemon
