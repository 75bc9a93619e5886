#include "server/daemon/jsonrpc.hpp"

#include "proto/job_spec.hpp"

namespace dem::server::daemon {

using nlohmann::json;

ApiError json_text_error(const std::string& field, const std::string& message) {
    if (field == "spec" && message.rfind("invalid JSON", 0) == 0)
        return ApiError(ErrorCode::parse_error, message);
    // Duplicate key at `field` ("params.spec.model.kn", "spec.model.kn", "[2].method").
    for (const std::string prefix : {"params.spec.", "spec."}) {
        const std::size_t at = field.find(prefix);
        if (at != std::string::npos && (at == 0 || field[at - 1] == '.' || field[at - 1] == ']')) {
            const std::string inner = field.substr(at + prefix.size());
            return ApiError(ErrorCode::bad_spec, inner + ": " + message, {{"field", inner}});
        }
    }
    return ApiError(ErrorCode::invalid_request, field + ": " + message, {{"field", field}});
}

std::size_t json_depth(std::string_view text, std::size_t stop_at) {
    std::size_t depth = 0, deepest = 0;
    bool in_string = false, escaped = false;
    for (const char c : text) {
        if (in_string) {
            if (escaped)
                escaped = false;
            else if (c == '\\')
                escaped = true;
            else if (c == '"')
                in_string = false;
            continue;
        }
        if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            deepest = std::max(deepest, ++depth);
            if (deepest > stop_at)
                return deepest;
        } else if ((c == ']' || c == '}') && depth > 0) {
            --depth;
        }
    }
    return deepest;
}

json parse_request_json(std::string_view text) {
    if (json_depth(text, max_json_depth) > max_json_depth)
        throw ApiError(ErrorCode::limit_exceeded,
                       "JSON nested deeper than " + std::to_string(max_json_depth) +
                           " levels (limit max_json_depth)",
                       {{"limit", "max_json_depth"}, {"value", max_json_depth}}, 400);
    try {
        return proto::parse_json_strict(text);
    } catch (const proto::SpecError& e) {
        throw json_text_error(e.field, e.message);
    }
}

std::variant<RpcRequest, RpcFailure> parse_rpc_request(const json& j) {
    auto fail = [](json id, std::string message) {
        return RpcFailure{std::move(id), ApiError(ErrorCode::invalid_request, std::move(message))};
    };
    if (!j.is_object())
        return fail(nullptr, "a request must be a JSON object");
    json id = nullptr;
    const bool has_id = j.contains("id");
    if (has_id) {
        const json& v = j["id"];
        if (!(v.is_string() || v.is_number() || v.is_null()))
            return fail(nullptr, "id must be a string, a number or null");
        id = v;
    }
    for (const auto& [key, value] : j.items()) {
        if (key != "jsonrpc" && key != "method" && key != "params" && key != "id" && key != "token")
            return fail(id, "unknown member '" + key + "' in the request");
    }
    const auto version = j.find("jsonrpc");
    if (version == j.end() || !version->is_string() || version->get<std::string>() != "2.0")
        return fail(id, "jsonrpc must be \"2.0\"");
    const auto method = j.find("method");
    if (method == j.end() || !method->is_string())
        return fail(id, "method must be a string");
    RpcRequest r;
    r.id = id;
    r.notification = !has_id;
    r.method = method->get<std::string>();
    if (const auto p = j.find("params"); p != j.end()) {
        if (p->is_array()) {
            // Positional parameters are not used by any method; name them.
            return RpcFailure{id, ApiError(ErrorCode::invalid_params,
                                           "params must be an object (named parameters)")};
        }
        if (!p->is_object())
            return fail(id, "params must be an object");
        r.params = *p;
    }
    if (const auto t = j.find("token"); t != j.end()) {
        if (!t->is_string())
            return fail(id, "token must be a string");
        r.token = t->get<std::string>();
    }
    return r;
}

RpcLine parse_rpc_line(std::string_view line, std::size_t max_batch) {
    RpcLine out;
    json j;
    try {
        j = parse_request_json(line);
    } catch (const ApiError& e) {
        out.items.emplace_back(RpcFailure{nullptr, e});
        return out;
    }
    if (j.is_array()) {
        out.batch = true;
        if (j.empty()) {
            out.batch = false;
            out.items.emplace_back(
                RpcFailure{nullptr, ApiError(ErrorCode::invalid_request, "empty batch")});
            return out;
        }
        if (j.size() > max_batch) {
            out.batch = false;
            out.items.emplace_back(
                RpcFailure{nullptr, ApiError(ErrorCode::limit_exceeded,
                                             "batch of " + std::to_string(j.size()) +
                                                 " requests exceeds the limit of " +
                                                 std::to_string(max_batch) + " (limit max_batch)",
                                             {{"limit", "max_batch"}, {"value", max_batch}})});
            return out;
        }
        for (const json& item : j)
            out.items.push_back(parse_rpc_request(item));
        return out;
    }
    out.items.push_back(parse_rpc_request(j));
    return out;
}

json rpc_result(const json& id, json result) {
    return {{"jsonrpc", "2.0"}, {"id", id}, {"result", std::move(result)}};
}

json rpc_error(const json& id, const ApiError& e) {
    return {{"jsonrpc", "2.0"}, {"id", id}, {"error", rpc_error_object(e)}};
}

json rpc_notification(const std::string& method, json params) {
    return {{"jsonrpc", "2.0"}, {"method", method}, {"params", std::move(params)}};
}

std::string to_line(const json& j) {
    std::string s = j.dump(-1, ' ', false, json::error_handler_t::replace);
    s += '\n';
    return s;
}

} // namespace dem::server::daemon
