// What the API's files share (not an interface): a call's named parameters, an exception as
// the reply, and the error of a packing that cannot be read.
#pragma once

#include "server/daemon/api.hpp"

#include "proto/packing_text.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dem::server::daemon {

using nlohmann::json;

// Named parameters of one call: unknown names are errors, like unknown spec fields.
class Params {
public:
    Params(const json& p, const std::vector<std::string_view>& allowed) : p_(p) {
        for (const auto& [key, value] : p.items()) {
            bool ok = false;
            for (const std::string_view a : allowed)
                ok = ok || key == a;
            if (!ok) {
                std::string names;
                for (const std::string_view a : allowed)
                    names += (names.empty() ? "" : ", ") + std::string(a);
                throw ApiError(ErrorCode::invalid_params,
                               "unknown parameter '" + key + "'" +
                                   (names.empty() ? " (this method takes none)"
                                                  : " (expected: " + names + ")"),
                               {{"field", key}});
            }
        }
    }

    const json* get(const char* key) const {
        const auto it = p_.find(key);
        return it == p_.end() ? nullptr : &*it;
    }

    std::string string(const char* key, std::size_t max_size) const {
        const json* v = get(key);
        if (v == nullptr)
            throw ApiError(ErrorCode::invalid_params, std::string(key) + ": missing",
                           {{"field", key}});
        return string_value(key, *v, max_size);
    }

    std::optional<std::string> opt_string(const char* key, std::size_t max_size) const {
        const json* v = get(key);
        if (v == nullptr || v->is_null())
            return std::nullopt;
        return string_value(key, *v, max_size);
    }

    std::int64_t integer(const char* key, std::int64_t def, std::int64_t lo,
                         std::int64_t hi) const {
        const json* v = get(key);
        if (v == nullptr || v->is_null())
            return def;
        std::int64_t x = 0;
        if (v->is_number_integer()) {
            x = v->get<std::int64_t>();
        } else if (v->is_number_unsigned()) {
            x = v->get<std::uint64_t>() > static_cast<std::uint64_t>(hi)
                    ? hi + 1
                    : static_cast<std::int64_t>(v->get<std::uint64_t>());
        } else {
            throw ApiError(ErrorCode::invalid_params,
                           std::string(key) + ": expected an integer, got " + v->type_name(),
                           {{"field", key}});
        }
        if (x < lo || x > hi)
            throw ApiError(ErrorCode::invalid_params,
                           std::string(key) + ": " + std::to_string(x) + " is out of range [" +
                               std::to_string(lo) + ", " + std::to_string(hi) + "]",
                           {{"field", key}});
        return x;
    }

    // A job id: a string; an id demd cannot have made names no job.
    std::string job_id() const {
        const std::string id = string("id", 256);
        if (!is_valid_id(id))
            throw ApiError(ErrorCode::not_found, "no job " + quoted(id), {{"id", id}});
        return id;
    }

    std::string sweep_id() const {
        const std::string id = string("id", 256);
        if (!is_valid_id(id))
            throw ApiError(ErrorCode::not_found, "no sweep " + quoted(id), {{"id", id}});
        return id;
    }

    // A page's cursor: the next_cursor of the page before (a decimal sequence number).
    std::optional<std::int64_t> cursor() const {
        const auto c = opt_string("cursor", 32);
        if (!c)
            return std::nullopt;
        std::int64_t v = 0;
        bool ok = !c->empty() && c->size() < 19;
        for (const char ch : *c) {
            ok = ok && ch >= '0' && ch <= '9';
            if (!ok)
                break;
            v = v * 10 + (ch - '0');
        }
        if (!ok)
            throw ApiError(ErrorCode::invalid_params,
                           "cursor: " + quoted(*c) +
                               " is not a cursor (use the next_cursor of the page before)",
                           {{"field", "cursor"}});
        return v;
    }

    std::optional<std::string> idempotency_key() const {
        auto key = opt_string("idempotency_key", 200);
        if (key) {
            if (key->empty())
                throw ApiError(ErrorCode::invalid_params, "idempotency_key: empty",
                               {{"field", "idempotency_key"}});
            for (const char c : *key)
                if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
                    throw ApiError(ErrorCode::invalid_params,
                                   "idempotency_key: control characters are not allowed",
                                   {{"field", "idempotency_key"}});
        }
        return key;
    }

private:
    static std::string string_value(const char* key, const json& v, std::size_t max_size) {
        if (!v.is_string())
            throw ApiError(ErrorCode::invalid_params,
                           std::string(key) + ": expected a string, got " + v.type_name(),
                           {{"field", key}});
        std::string s = v.get<std::string>();
        if (s.size() > max_size)
            throw ApiError(ErrorCode::invalid_params,
                           std::string(key) + ": longer than " + std::to_string(max_size) +
                               " bytes",
                           {{"field", key}});
        return s;
    }

    const json& p_;
};

inline // `file`: the uploaded file's name, which then names the place instead of the field.
    ApiError
    packing_error(const proto::PackingError& e, const char* field, const std::string& file = {}) {
    const std::string what = e.what();
    json details = {{"field", field}};
    if (!file.empty())
        details["file"] = file;
    if (e.line != 0)
        details["line"] = e.line;
    if (e.other_line != 0)
        details["other_line"] = e.other_line;
    if (what.find("(limit max_spheres)") != std::string::npos) {
        details["limit"] = "max_spheres";
        return ApiError(ErrorCode::limit_exceeded, (file.empty() ? field : file) + ": " + what,
                        details, 422);
    }
    return ApiError(ErrorCode::bad_packing, (file.empty() ? field : file) + ": " + what, details);
}

template <class F>
void guarded(const Reply& reply, F&& f) {
    try {
        f();
    } catch (const ApiError& e) {
        reply(Outcome::fail(e));
    } catch (const std::exception& e) {
        reply(Outcome::fail(ApiError(ErrorCode::internal, e.what())));
    }
}

} // namespace dem::server::daemon
