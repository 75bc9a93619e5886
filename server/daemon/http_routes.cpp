#include "server/daemon/http_routes.hpp"

#include "proto/codec.hpp"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

namespace dem::server::daemon {

using nlohmann::json;

namespace {

int hex_value(char c) {
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

HttpRoute error_route(ErrorCode code, std::string message, std::string pattern = "unknown") {
    HttpRoute r;
    r.kind = HttpRoute::Kind::error;
    r.pattern = std::move(pattern);
    r.error = ApiError(code, std::move(message));
    return r;
}

} // namespace

std::optional<std::string> percent_decode(std::string_view s, bool plus_is_space) {
    std::string out;
    out.reserve(s.size());
    for (std::size_t i = 0; i < s.size(); ++i) {
        char c = s[i];
        if (c == '%') {
            if (i + 2 >= s.size())
                return std::nullopt;
            const int hi = hex_value(s[i + 1]), lo = hex_value(s[i + 2]);
            if (hi < 0 || lo < 0)
                return std::nullopt;
            c = static_cast<char>(hi * 16 + lo);
            i += 2;
            if (c == '\0')
                return std::nullopt;
        } else if (c == '+' && plus_is_space) {
            c = ' ';
        }
        out += c;
    }
    return out;
}

namespace {

using K = HttpRoute::Kind;
using B = HttpRoute::Body;
using A = HttpRoute::Answer;
using T = QueryParam::Type;

RouteSpec route(std::string_view verb, std::string_view pattern, K kind) {
    RouteSpec r;
    r.verb = verb;
    r.pattern = pattern;
    r.kind = kind;
    return r;
}

RouteSpec api_route(std::string_view verb, std::string_view pattern, std::string_view method,
                    B body = B::none, std::vector<QueryParam> query = {}, A answer = A::json) {
    RouteSpec r = route(verb, pattern, K::api);
    r.method = method;
    r.body = body;
    r.query = std::move(query);
    r.answer = answer;
    return r;
}

RouteSpec asset_route(std::string_view pattern, std::string_view asset) {
    RouteSpec r = route("GET", pattern, K::asset);
    r.asset = asset;
    return r;
}

} // namespace

const std::vector<RouteSpec>& http_route_table() {
    static const std::vector<RouteSpec> table = {
        route("GET", "/v1/health", K::health),
        route("GET", "/metrics", K::metrics),
        api_route("POST", "/v1/inputs", "input.upload", B::packing_text,
                  {{"name"}, {"columns", T::list}}),
        api_route("GET", "/v1/jobs", "job.list", B::none,
                  {{"state"}, {"name"}, {"sweep"}, {"since"}, {"limit", T::integer}, {"cursor"}}),
        api_route("POST", "/v1/jobs", "job.submit", B::json_params),
        api_route("GET", "/v1/jobs/{id}", "job.status"),
        api_route("DELETE", "/v1/jobs/{id}", "job.delete"),
        api_route("POST", "/v1/jobs/{id}/cancel", "job.cancel"),
        api_route("GET", "/v1/jobs/{id}/files", "job.files"),
        route("GET", "/v1/jobs/{id}/files/{name}", K::file),
        route("HEAD", "/v1/jobs/{id}/files/{name}", K::file),
        route("GET", "/v1/jobs/{id}/events", K::events),
        api_route("GET", "/v1/jobs/{id}/series", "job.series", B::none,
                  {{"since", T::integer}, {"fields", T::list}, {"limit", T::integer}}),
        api_route("GET", "/v1/jobs/{id}/analysis", "job.analysis"),
        api_route("GET", "/v1/sweeps", "sweep.list", B::none, {{"limit", T::integer}, {"cursor"}}),
        api_route("POST", "/v1/sweeps", "sweep.submit", B::json_params),
        api_route("GET", "/v1/sweeps/{id}", "sweep.status"),
        api_route("DELETE", "/v1/sweeps/{id}", "sweep.delete"),
        api_route("POST", "/v1/sweeps/{id}/cancel", "sweep.cancel"),
        api_route("GET", "/v1/sweeps/{id}/table.csv", "sweep.table", B::none, {}, A::csv),
        asset_route("/v1/openapi.json", "openapi.json"),
        asset_route("/v1/job-spec.schema.json", "job_spec.schema.json"),
        // The dashboard: its pages are one page that routes itself (server/dashboard/).
        asset_route("/", "dashboard/index.html"),
        asset_route("/jobs/{id}", "dashboard/index.html"),
        asset_route("/sweeps/{id}", "dashboard/index.html"),
        asset_route("/dashboard/{name}", "dashboard/{name}"),
    };
    return table;
}

namespace {

// The segments of a pattern ("/v1/jobs/{id}" -> v1, jobs, {id}).
std::vector<std::string_view> pattern_segments(std::string_view pattern) {
    std::vector<std::string_view> out;
    std::size_t at = 1;
    while (at < pattern.size()) {
        const std::size_t slash = std::min(pattern.find('/', at), pattern.size());
        out.push_back(pattern.substr(at, slash - at));
        at = slash + 1;
    }
    return out;
}

// Whether the path's segments match the pattern's; fills the {id} and the {name} (the rest of
// the path, '/'-joined: "../x" or "a/b" are then refused by name).
bool match(std::string_view pattern, const std::vector<std::string>& seg, std::string& id,
           std::string& name) {
    const std::vector<std::string_view> pat = pattern_segments(pattern);
    for (std::size_t k = 0; k < pat.size(); ++k) {
        if (k >= seg.size())
            return false;
        if (pat[k] == "{name}" && k + 1 == pat.size()) {
            name.clear();
            for (std::size_t i = k; i < seg.size(); ++i)
                name += (i > k ? "/" : "") + seg[i];
            return true;
        }
        if (pat[k] == "{id}")
            id = seg[k];
        else if (pat[k] != seg[k])
            return false;
    }
    return pat.size() == seg.size();
}

// The route's query parameters into params, or the error route naming what is wrong.
std::optional<HttpRoute> read_query(const RouteSpec& spec, std::string_view query,
                                    nlohmann::json& params) {
    const std::string pattern(spec.pattern);
    std::size_t qs = 0;
    while (qs < query.size()) {
        std::size_t amp = query.find('&', qs);
        if (amp == std::string_view::npos)
            amp = query.size();
        const std::string_view kv = query.substr(qs, amp - qs);
        qs = amp + 1;
        if (kv.empty())
            continue;
        const auto eq = kv.find('=');
        const auto key = percent_decode(kv.substr(0, eq), true);
        const auto value = percent_decode(
            eq == std::string_view::npos ? std::string_view() : kv.substr(eq + 1), true);
        if (!key || !value)
            return error_route(ErrorCode::invalid_request, "bad percent-encoding in the query",
                               pattern);
        if (!proto::is_valid_utf8(*key) || !proto::is_valid_utf8(*value))
            return error_route(ErrorCode::invalid_request, "the query is not valid UTF-8", pattern);
        const auto it = std::find_if(spec.query.begin(), spec.query.end(),
                                     [&](const QueryParam& q) { return q.name == *key; });
        if (it == spec.query.end()) {
            std::string expected;
            for (const QueryParam& q : spec.query)
                expected += (expected.empty() ? "" : ", ") + std::string(q.name);
            HttpRoute e = error_route(
                ErrorCode::invalid_params,
                "unknown query parameter '" + *key + "' (expected: " + expected + ")", pattern);
            e.error->details = {{"field", *key}};
            return e;
        }
        switch (it->type) {
        case QueryParam::Type::string:
            params[*key] = *value;
            break;
        case QueryParam::Type::integer: {
            // Digits only, and short enough not to overflow.
            bool ok = !value->empty() && value->size() < 12;
            for (const char c : *value)
                ok = ok && c >= '0' && c <= '9';
            if (!ok) {
                HttpRoute e = error_route(
                    ErrorCode::invalid_params,
                    *key + ": expected a non-negative integer, got '" + *value + "'", pattern);
                e.error->details = {{"field", *key}};
                return e;
            }
            params[*key] = std::stoll(*value);
            break;
        }
        case QueryParam::Type::list: {
            nlohmann::json names = nlohmann::json::array();
            std::size_t at = 0;
            while (at <= value->size()) {
                const std::size_t comma = std::min(value->find(',', at), value->size());
                names.push_back(value->substr(at, comma - at));
                at = comma + 1;
            }
            params[*key] = std::move(names);
            break;
        }
        }
    }
    return std::nullopt;
}

} // namespace

HttpRoute route_request(std::string_view verb, std::string_view target) {
    std::string_view path = target, query;
    if (const auto q = target.find('?'); q != std::string_view::npos) {
        path = target.substr(0, q);
        query = target.substr(q + 1);
    }
    // Segments, percent-decoded; empty segments (a trailing slash) are dropped.
    std::vector<std::string> seg;
    std::size_t start = 0;
    if (path.empty() || path.front() != '/')
        return error_route(ErrorCode::invalid_request, "the request target must be a path");
    while (start < path.size()) {
        std::size_t end = path.find('/', start + 1);
        if (end == std::string_view::npos)
            end = path.size();
        const std::string_view raw = path.substr(start + 1, end - start - 1);
        if (!raw.empty()) {
            auto d = percent_decode(raw, false);
            if (!d)
                return error_route(ErrorCode::invalid_request, "bad percent-encoding in the path");
            if (!proto::is_valid_utf8(*d))
                return error_route(ErrorCode::invalid_request,
                                   "the path is not valid UTF-8 (segment " +
                                       std::to_string(seg.size() + 1) + ")");
            seg.push_back(std::move(*d));
        }
        start = end;
    }

    std::string allow, allowed_pattern;
    for (const RouteSpec& spec : http_route_table()) {
        std::string id, name;
        if (!match(spec.pattern, seg, id, name))
            continue;
        if (spec.verb != verb) {
            if (allow.find(spec.verb) == std::string::npos)
                allow += (allow.empty() ? "" : ", ") + std::string(spec.verb);
            allowed_pattern = spec.pattern;
            continue;
        }
        HttpRoute r;
        r.kind = spec.kind;
        r.pattern = spec.pattern;
        r.method = spec.method;
        r.body = spec.body;
        r.answer = spec.answer;
        r.head = verb == "HEAD";
        if (spec.pattern.find("{id}") != std::string_view::npos) {
            r.id = id;
            if (spec.kind == HttpRoute::Kind::api)
                r.params["id"] = id;
        }
        if (spec.kind == HttpRoute::Kind::file)
            r.file = name;
        if (spec.kind == HttpRoute::Kind::asset) {
            r.file = spec.asset;
            if (const auto at = r.file.find("{name}"); at != std::string::npos)
                r.file.replace(at, 6, name);
        }
        if (!spec.query.empty())
            if (auto e = read_query(spec, query, r.params))
                return std::move(*e);
        return r;
    }
    if (!allow.empty()) {
        HttpRoute r = error_route(ErrorCode::method_not_allowed,
                                  std::string(verb) + " is not allowed on " + allowed_pattern +
                                      " (allowed: " + allow + ")",
                                  allowed_pattern);
        r.error->details = {{"allow", allow}};
        return r;
    }
    if (seg.empty() || (seg[0] != "v1" && seg[0] != "metrics"))
        return error_route(ErrorCode::method_not_found, "no route " + std::string(verb) + " " +
                                                            std::string(path) +
                                                            " (the API is under /v1/)");
    return error_route(ErrorCode::method_not_found,
                       "no route " + std::string(verb) + " " + std::string(path));
}

} // namespace dem::server::daemon
