// JSON-RPC 2.0 envelopes (https://www.jsonrpc.org/specification), one request or batch per line.
// Requests may carry the bearer token as a top-level "token" member (an extension, see
// docs/service.md); every other member but jsonrpc, method, params and id is an error.
#pragma once

#include "server/daemon/errors.hpp"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace dem::server::daemon {

struct RpcRequest {
    nlohmann::json id;         // string, number or null; absent for a notification
    bool notification = false; // no "id" member: no response is sent
    std::string method;
    nlohmann::json params = nlohmann::json::object(); // object (absent params: {})
    std::optional<std::string> token;
};

// A request that cannot be run: the id to answer with (null when unknown) and the error.
struct RpcFailure {
    nlohmann::json id;
    ApiError error;
};

struct RpcLine {
    bool batch = false;
    std::vector<std::variant<RpcRequest, RpcFailure>> items;
};

// Parses one line (without its '\n'). Malformed JSON is one RpcFailure (parse_error, id null);
// an empty batch or a batch longer than max_batch is one RpcFailure (invalid_request or
// limit_exceeded). Never throws for client input.
RpcLine parse_rpc_line(std::string_view line, std::size_t max_batch);

// Validates one parsed JSON value as a request.
std::variant<RpcRequest, RpcFailure> parse_rpc_request(const nlohmann::json& j);

// Response and notification objects.
nlohmann::json rpc_result(const nlohmann::json& id, nlohmann::json result);
nlohmann::json rpc_error(const nlohmann::json& id, const ApiError& e);
nlohmann::json rpc_notification(const std::string& method, nlohmann::json params);

// Serialises a JSON value as one line ('\n' included). Invalid UTF-8 in strings is replaced.
std::string to_line(const nlohmann::json& j);

// Nesting deeper than this in a request is refused before parsing (limit_exceeded,
// "max_json_depth"): copying or printing deeper documents would recurse too deep. A job spec
// needs 5 levels; a request around it 3 more.
inline constexpr std::size_t max_json_depth = 64;

// The deepest nesting of arrays and objects in JSON text (strings skipped), stopping early once
// past `stop_at`. Malformed text is measured as far as it goes (the parser reports it).
std::size_t json_depth(std::string_view text, std::size_t stop_at);

// Parses a request body (proto::parse_json_strict, after the depth check). Throws ApiError.
nlohmann::json parse_request_json(std::string_view text);

// Maps a SpecError thrown by proto::parse_json_strict on a request body to the API error:
// malformed JSON -> parse_error; a duplicate key inside the spec -> bad_spec (field relative to
// the spec); any other duplicate key -> invalid_request.
ApiError json_text_error(const std::string& field, const std::string& message);

} // namespace dem::server::daemon
