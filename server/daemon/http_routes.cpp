#include "server/daemon/http_routes.hpp"

#include "proto/codec.hpp"

#include <algorithm>
#include <string>
#include <utility>
#include <variant>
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

HttpRoute not_allowed(std::string_view verb, const std::string& pattern, const char* allow) {
    HttpRoute r = error_route(
        ErrorCode::method_not_allowed,
        std::string(verb) + " is not allowed on " + pattern + " (allowed: " + allow + ")", pattern);
    r.error->details = {{"allow", allow}};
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
    const bool get = verb == "GET", head = verb == "HEAD", post = verb == "POST";

    auto api = [](const char* pattern, const char* method) {
        HttpRoute r;
        r.kind = HttpRoute::Kind::api;
        r.pattern = pattern;
        r.method = method;
        return r;
    };

    if (seg.size() == 1 && seg[0] == "metrics") {
        if (!get)
            return not_allowed(verb, "/metrics", "GET");
        HttpRoute r;
        r.kind = HttpRoute::Kind::metrics;
        r.pattern = "/metrics";
        return r;
    }
    if (seg.empty() || seg[0] != "v1")
        return error_route(ErrorCode::method_not_found, "no route " + std::string(verb) + " " +
                                                            std::string(path) +
                                                            " (the API is under /v1/)");
    if (seg.size() == 2 && seg[1] == "health") {
        if (!get)
            return not_allowed(verb, "/v1/health", "GET");
        HttpRoute r;
        r.kind = HttpRoute::Kind::health;
        r.pattern = "/v1/health";
        return r;
    }
    // The query's key=value pairs, decoded, or the error route naming what is wrong.
    const auto query_pairs = [&](const char* pattern)
        -> std::variant<std::vector<std::pair<std::string, std::string>>, HttpRoute> {
        std::vector<std::pair<std::string, std::string>> out;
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
                return error_route(ErrorCode::invalid_request, "the query is not valid UTF-8",
                                   pattern);
            out.emplace_back(*key, *value);
        }
        return out;
    };
    // A query's limit: digits only, not too long to overflow.
    const auto positive_integer = [&](const std::string& value,
                                      const char* pattern) -> std::optional<HttpRoute> {
        bool ok = !value.empty() && value.size() < 12;
        for (const char c : value)
            ok = ok && c >= '0' && c <= '9';
        if (ok)
            return std::nullopt;
        HttpRoute e =
            error_route(ErrorCode::invalid_params,
                        "limit: expected a positive integer, got '" + value + "'", pattern);
        e.error->details = {{"field", "limit"}};
        return e;
    };
    const auto unknown_parameter = [&](const std::string& key, const char* expected,
                                       const char* pattern) {
        HttpRoute e = error_route(
            ErrorCode::invalid_params,
            "unknown query parameter '" + key + "' (expected: " + expected + ")", pattern);
        e.error->details = {{"field", key}};
        return e;
    };
    if (seg.size() == 2 && seg[1] == "inputs") {
        if (!post)
            return not_allowed(verb, "/v1/inputs", "POST");
        HttpRoute r = api("/v1/inputs", "input.upload");
        r.body = HttpRoute::Body::packing_text;
        // name=FILE&columns=id,x,y,z: the file's name and layout (input.upload's name, columns).
        auto pairs = query_pairs("/v1/inputs");
        if (auto* e = std::get_if<HttpRoute>(&pairs))
            return std::move(*e);
        for (const auto& [key, value] :
             std::get<std::vector<std::pair<std::string, std::string>>>(pairs)) {
            if (key == "name") {
                r.params["name"] = value;
            } else if (key == "columns") {
                nlohmann::json names = nlohmann::json::array();
                std::size_t at = 0;
                while (at <= value.size()) {
                    const std::size_t comma = std::min(value.find(',', at), value.size());
                    names.push_back(value.substr(at, comma - at));
                    at = comma + 1;
                }
                r.params["columns"] = std::move(names);
            } else {
                return unknown_parameter(key, "name, columns", "/v1/inputs");
            }
        }
        return r;
    }
    if (seg.size() >= 2 && seg[1] == "jobs") {
        if (seg.size() == 2) {
            if (post) {
                HttpRoute r = api("/v1/jobs", "job.submit");
                r.body = HttpRoute::Body::json_params;
                return r;
            }
            if (!get)
                return not_allowed(verb, "/v1/jobs", "GET, POST");
            HttpRoute r = api("/v1/jobs", "job.list");
            // state=S&name=PREFIX&sweep=ID&since=TIME&limit=N&cursor=C
            auto pairs = query_pairs("/v1/jobs");
            if (auto* e = std::get_if<HttpRoute>(&pairs))
                return std::move(*e);
            for (const auto& [key, value] :
                 std::get<std::vector<std::pair<std::string, std::string>>>(pairs)) {
                if (key == "state" || key == "name" || key == "sweep" || key == "since" ||
                    key == "cursor") {
                    r.params[key] = value;
                } else if (key == "limit") {
                    if (auto e = positive_integer(value, "/v1/jobs"))
                        return std::move(*e);
                    r.params["limit"] = std::stoll(value);
                } else {
                    return unknown_parameter(key, "state, name, sweep, since, limit, cursor",
                                             "/v1/jobs");
                }
            }
            return r;
        }
        const std::string& id = seg[2];
        if (seg.size() == 3) {
            if (verb == "DELETE") {
                HttpRoute r = api("/v1/jobs/{id}", "job.delete");
                r.params = {{"id", id}};
                return r;
            }
            if (!get)
                return not_allowed(verb, "/v1/jobs/{id}", "GET, DELETE");
            HttpRoute r = api("/v1/jobs/{id}", "job.status");
            r.params = {{"id", id}};
            return r;
        }
        if (seg.size() == 4 && seg[3] == "cancel") {
            if (!post)
                return not_allowed(verb, "/v1/jobs/{id}/cancel", "POST");
            HttpRoute r = api("/v1/jobs/{id}/cancel", "job.cancel");
            r.params = {{"id", id}};
            return r;
        }
        if (seg.size() == 4 && seg[3] == "events") {
            if (!get)
                return not_allowed(verb, "/v1/jobs/{id}/events", "GET");
            HttpRoute r;
            r.kind = HttpRoute::Kind::events;
            r.pattern = "/v1/jobs/{id}/events";
            r.id = id;
            return r;
        }
        if (seg.size() == 4 && seg[3] == "files") {
            if (!get)
                return not_allowed(verb, "/v1/jobs/{id}/files", "GET");
            HttpRoute r = api("/v1/jobs/{id}/files", "job.files");
            r.params = {{"id", id}};
            return r;
        }
        if (seg.size() >= 5 && seg[3] == "files") {
            if (!get && !head)
                return not_allowed(verb, "/v1/jobs/{id}/files/{name}", "GET, HEAD");
            HttpRoute r;
            r.kind = HttpRoute::Kind::file;
            r.pattern = "/v1/jobs/{id}/files/{name}";
            r.id = id;
            // Everything after files/ is the name: "../x" or "a/b" are then refused by name.
            for (std::size_t i = 4; i < seg.size(); ++i)
                r.file += (i > 4 ? "/" : "") + seg[i];
            r.head = head;
            return r;
        }
    }
    if (seg.size() >= 2 && seg[1] == "sweeps") {
        if (seg.size() == 2) {
            if (post) {
                HttpRoute r = api("/v1/sweeps", "sweep.submit");
                r.body = HttpRoute::Body::json_params;
                return r;
            }
            if (!get)
                return not_allowed(verb, "/v1/sweeps", "GET, POST");
            HttpRoute r = api("/v1/sweeps", "sweep.list");
            auto pairs = query_pairs("/v1/sweeps");
            if (auto* e = std::get_if<HttpRoute>(&pairs))
                return std::move(*e);
            for (const auto& [key, value] :
                 std::get<std::vector<std::pair<std::string, std::string>>>(pairs)) {
                if (key == "cursor") {
                    r.params[key] = value;
                } else if (key == "limit") {
                    if (auto e = positive_integer(value, "/v1/sweeps"))
                        return std::move(*e);
                    r.params["limit"] = std::stoll(value);
                } else {
                    return unknown_parameter(key, "limit, cursor", "/v1/sweeps");
                }
            }
            return r;
        }
        const std::string& id = seg[2];
        if (seg.size() == 3) {
            if (verb == "DELETE") {
                HttpRoute r = api("/v1/sweeps/{id}", "sweep.delete");
                r.params = {{"id", id}};
                return r;
            }
            if (!get)
                return not_allowed(verb, "/v1/sweeps/{id}", "GET, DELETE");
            HttpRoute r = api("/v1/sweeps/{id}", "sweep.status");
            r.params = {{"id", id}};
            return r;
        }
        if (seg.size() == 4 && seg[3] == "cancel") {
            if (!post)
                return not_allowed(verb, "/v1/sweeps/{id}/cancel", "POST");
            HttpRoute r = api("/v1/sweeps/{id}/cancel", "sweep.cancel");
            r.params = {{"id", id}};
            return r;
        }
        if (seg.size() == 4 && seg[3] == "table.csv") {
            if (!get)
                return not_allowed(verb, "/v1/sweeps/{id}/table.csv", "GET");
            HttpRoute r = api("/v1/sweeps/{id}/table.csv", "sweep.table");
            r.params = {{"id", id}};
            r.answer = HttpRoute::Answer::csv;
            return r;
        }
    }
    return error_route(ErrorCode::method_not_found,
                       "no route " + std::string(verb) + " " + std::string(path));
}

} // namespace dem::server::daemon
