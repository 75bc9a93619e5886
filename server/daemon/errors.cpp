#include "server/daemon/errors.hpp"

#include "server/daemon/sqlite.hpp"

#include <sqlite3.h>

#include <cerrno>
#include <system_error>

namespace dem::server::daemon {

namespace {

struct Row {
    const char* name;
    int rpc;
    int http;
};

Row row(ErrorCode c) {
    switch (c) {
    case ErrorCode::parse_error:
        return {"parse_error", -32700, 400};
    case ErrorCode::invalid_request:
        return {"invalid_request", -32600, 400};
    case ErrorCode::method_not_found:
        return {"method_not_found", -32601, 404};
    case ErrorCode::invalid_params:
        return {"invalid_params", -32602, 400};
    case ErrorCode::internal:
        return {"internal", -32603, 500};
    case ErrorCode::unauthorized:
        return {"unauthorized", -32001, 401};
    case ErrorCode::not_found:
        return {"not_found", -32002, 404};
    case ErrorCode::bad_spec:
        return {"bad_spec", -32003, 422};
    case ErrorCode::bad_packing:
        return {"bad_packing", -32004, 422};
    case ErrorCode::limit_exceeded:
        return {"limit_exceeded", -32005, 413};
    case ErrorCode::conflict:
        return {"conflict", -32006, 409};
    case ErrorCode::bad_file:
        return {"bad_file", -32007, 400};
    case ErrorCode::unavailable:
        return {"unavailable", -32008, 503};
    case ErrorCode::method_not_allowed:
        return {"method_not_allowed", -32601, 405};
    case ErrorCode::range_not_satisfiable:
        return {"range_not_satisfiable", -32602, 416};
    case ErrorCode::no_space:
        return {"no_space", -32009, 507};
    }
    return {"internal", -32603, 500};
}

} // namespace

const char* error_name(ErrorCode c) {
    return row(c).name;
}
int rpc_code(ErrorCode c) {
    return row(c).rpc;
}
int http_status(ErrorCode c) {
    return row(c).http;
}

nlohmann::json ApiError::body() const {
    return {{"code", error_name(code)},
            {"message", message},
            {"details", details.is_null() ? nlohmann::json::object() : details}};
}

ApiError storage_error(const std::string& what, const std::exception& e) {
    bool full = false;
    if (const auto* s = dynamic_cast<const std::system_error*>(&e))
        full = s->code() == std::errc::no_space_on_device || s->code().value() == EDQUOT;
    if (const auto* q = dynamic_cast<const SqliteError*>(&e))
        full = (q->code() & 0xff) == SQLITE_FULL;
    if (full)
        return ApiError(ErrorCode::no_space,
                        what + ": the data folder's disk is full (" + e.what() + ")", {}, 507);
    return ApiError(ErrorCode::internal, what + ": " + e.what());
}

std::string quoted(const std::string& text) {
    return nlohmann::json(text).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

nlohmann::json http_error_body(const ApiError& e) {
    return {{"error", e.body()}};
}

nlohmann::json rpc_error_object(const ApiError& e) {
    return {{"code", rpc_code(e.code)},
            {"message", e.message},
            {"data",
             {{"code", error_name(e.code)},
              {"details", e.details.is_null() ? nlohmann::json::object() : e.details}}}};
}

} // namespace dem::server::daemon
