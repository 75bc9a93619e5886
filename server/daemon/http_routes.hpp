// The HTTP routes (docs/service.md, proto/openapi.json) as a table, and the pure function from
// method and target to what to do, kept apart from the transport (http_server.cpp) so that it
// can be tested alone. http_route_table() is the list of every route the server answers.
#pragma once

#include "server/daemon/errors.hpp"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dem::server::daemon {

struct HttpRoute {
    // asset: an embedded file (the dashboard, the OpenAPI document), answered without a token.
    enum class Kind { api, file, events, health, metrics, asset, error };
    Kind kind = Kind::error;
    std::string pattern = "unknown"; // for metrics: "/v1/jobs/{id}"
    std::string method;              // Kind::api: the API method
    nlohmann::json params = nlohmann::json::object();
    enum class Body { none, json_params, packing_text } body = Body::none;
    enum class Answer { json, csv } answer = Answer::json; // csv: the result's "csv" as text/csv
    std::string id;                                        // Kind::file, Kind::events
    std::string file;                                      // Kind::file; Kind::asset: its path
    bool head = false;
    std::optional<ApiError> error; // Kind::error
};

// A query parameter a route takes: a string, an integer (digits), or a comma-separated list
// (a JSON array of strings).
struct QueryParam {
    std::string_view name;
    enum class Type { string, integer, list } type = Type::string;
};

// One route: its method and path pattern ("{id}" is one segment; a last "{name}" is the rest
// of the path), what it does, and the query parameters it takes (a route with none ignores
// its query).
struct RouteSpec {
    std::string_view verb;
    std::string_view pattern;
    HttpRoute::Kind kind = HttpRoute::Kind::api;
    std::string_view method; // Kind::api: the API method
    HttpRoute::Body body = HttpRoute::Body::none;
    HttpRoute::Answer answer = HttpRoute::Answer::json;
    std::vector<QueryParam> query;
    std::string_view asset; // Kind::asset: the embedded file; "{name}" in it is the path's
};
const std::vector<RouteSpec>& http_route_table();

// The route of a request; a path that matches no pattern, or a method the path does not take
// (error method_not_allowed, details.allow: the methods it takes), is Kind::error.
HttpRoute route_request(std::string_view verb, std::string_view target);

// Percent-decoding of a path segment or query component (plus_is_space for queries). nullopt
// for bad escapes or a decoded NUL.
std::optional<std::string> percent_decode(std::string_view s, bool plus_is_space);

} // namespace dem::server::daemon
