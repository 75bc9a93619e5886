// The one error envelope of both APIs. An ApiError has a stable string code ("bad_spec"), a
// message for humans and optional details (the offending field, line, limit...). HTTP answers
// {"error": {"code", "message", "details"}} with http_status(); JSON-RPC answers
// {"error": {"code": rpc_code(), "message", "data": {"code", "details"}}}.
// The table of codes is in docs/service.md.
#pragma once

#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>

namespace dem::server::daemon {

enum class ErrorCode {
    parse_error,           // -32700 400 malformed JSON
    invalid_request,       // -32600 400 not a JSON-RPC request / bad HTTP request
    method_not_found,      // -32601 404 unknown method or route
    invalid_params,        // -32602 400 missing, unknown or ill-typed parameter
    internal,              // -32603 500
    unauthorized,          // -32001 401 missing or wrong token
    not_found,             // -32002 404 unknown job, input or (not yet written) file
    bad_spec,              // -32003 422 the job spec is invalid (details.field)
    bad_packing,           // -32004 422 the packing text is invalid (details.line)
    limit_exceeded,        // -32005 413/422/503 an operator limit (details.limit)
    conflict,              // -32006 409 idempotency key reused / job cannot be cancelled
    bad_file,              // -32007 400 file name not in the fixed list
    unavailable,           // -32008 503 the daemon is shutting down
    method_not_allowed,    // -32601 405 (HTTP only: known route, other method)
    range_not_satisfiable, // -32602 416 (HTTP only)
    no_space,              // -32009 507 the data folder's disk is full: nothing was stored
};

const char* error_name(ErrorCode c);
int rpc_code(ErrorCode c);
int http_status(ErrorCode c);

struct ApiError : std::runtime_error {
    ApiError(ErrorCode code_, std::string message_,
             nlohmann::json details_ = nlohmann::json::object(), int http_status_override = 0)
        : std::runtime_error(message_), code(code_), message(std::move(message_)),
          details(std::move(details_)), status_override(http_status_override) {}

    ErrorCode code;
    std::string message;
    nlohmann::json details;
    int status_override; // 0: http_status(code)

    int status() const { return status_override != 0 ? status_override : http_status(code); }
    // {"code": "bad_spec", "message": ..., "details": {...}}
    nlohmann::json body() const;
};

// A string as a JSON literal for a message ("\"abc\""); bytes that are not UTF-8 become U+FFFD
// instead of throwing, since the string may be a client's.
std::string quoted(const std::string& text);

// A failure to store something (a file write, the database) as the API reports it: no_space
// when the disk is full (ENOSPC, EDQUOT, SQLITE_FULL), else internal; `what` says what.
ApiError storage_error(const std::string& what, const std::exception& e);

// {"error": {...}} (HTTP).
nlohmann::json http_error_body(const ApiError& e);
// The JSON-RPC error object {"code": -32003, "message", "data": {"code", "details"}}.
nlohmann::json rpc_error_object(const ApiError& e);

} // namespace dem::server::daemon
