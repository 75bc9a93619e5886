#include "server/daemon/api.hpp"

#include "proto/job_spec.hpp"
#include "proto/packing_text.hpp"
#include "proto/series_text.hpp"
#include "server/daemon/job_results.hpp"
#include "server/daemon/metrics.hpp"
#include "server/daemon/sweep_points.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

#include <algorithm>

#include <filesystem>

#ifndef DEM_VERSION
#define DEM_VERSION "0.0.0"
#endif

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr std::uint64_t default_chunk = 1u << 20;
constexpr std::uint64_t max_chunk = 8u << 20;

} // namespace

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

namespace {

std::size_t leading_number(std::string_view s) {
    std::size_t v = 0;
    for (const char c : s) {
        if (c < '0' || c > '9')
            break;
        v = v * 10 + static_cast<std::size_t>(c - '0');
    }
    return v;
}

// `file`: the uploaded file's name, which then names the place instead of the field.
ApiError packing_error(const proto::PackingError& e, const char* field,
                       const std::string& file = {}) {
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

} // namespace

bool is_valid_id(std::string_view id) {
    if (id.empty() || id.size() > 64)
        return false;
    for (const char c : id)
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '-' || c == '_'))
            return false;
    return true;
}

ApiError spec_error(const std::string& field, const std::string& message) {
    const std::string full = field + ": " + message;
    if (const auto at = message.find("(limit "); at != std::string::npos) {
        const auto close = message.find(')', at);
        const std::string limit = message.substr(at + 7, close - at - 7);
        return ApiError(ErrorCode::limit_exceeded, full, {{"field", field}, {"limit", limit}}, 422);
    }
    if (field == "packing.text" || field == "packing") {
        // "line 12: ..." or "lines 3 and 8: ..."
        if (message.rfind("line ", 0) == 0)
            return ApiError(ErrorCode::bad_packing, full,
                            {{"field", field}, {"line", leading_number(message.substr(5))}});
        if (message.rfind("lines ", 0) == 0) {
            const std::size_t first = leading_number(message.substr(6));
            const auto and_at = message.find(" and ");
            json d = {{"field", field}, {"line", first}};
            if (and_at != std::string::npos)
                d["other_line"] = leading_number(message.substr(and_at + 5));
            return ApiError(ErrorCode::bad_packing, full, d);
        }
    }
    return ApiError(ErrorCode::bad_spec, full, {{"field", field}});
}

Api::Api(Service& service, FileService& files, Metrics& metrics, const Config& config)
    : service_(service), files_(files), metrics_(metrics), config_(config) {}

bool Api::authorized(const std::optional<std::string>& token) const {
    if (config_.token.empty())
        return true;
    return token && constant_time_equal(*token, config_.token);
}

const std::vector<Api::Method>& Api::method_table() {
    static const std::vector<Method> table = {
        {"ping", {}, &Api::ping},
        {"version", {}, &Api::version},
        {"job.submit", {"spec", "priority", "idempotency_key"}, &Api::submit},
        {"job.status", {"id"}, &Api::status},
        {"job.list", {"state", "name", "sweep", "since", "limit", "cursor"}, &Api::list},
        {"job.cancel", {"id"}, &Api::cancel},
        {"job.delete", {"id"}, &Api::remove},
        {"job.files", {"id"}, &Api::files},
        {"job.fetch", {"id", "file", "offset", "length"}, &Api::fetch},
        {"job.series", {"id", "since", "fields", "limit"}, &Api::series},
        {"job.analysis", {"id"}, &Api::analysis},
        {"job.watch", {"id"}, nullptr},
        {"input.upload", {"text", "name", "columns"}, &Api::upload},
        {"sweep.submit",
         {"spec", "parameters", "mode", "name", "priority", "idempotency_key"},
         &Api::sweep_submit},
        {"sweep.status", {"id"}, &Api::sweep_status},
        {"sweep.list", {"limit", "cursor"}, &Api::sweep_list},
        {"sweep.cancel", {"id"}, &Api::sweep_cancel},
        {"sweep.delete", {"id"}, &Api::sweep_delete},
        {"sweep.table", {"id"}, &Api::sweep_table},
    };
    return table;
}

const Api::Method* Api::find_method(std::string_view name) {
    for (const Method& m : method_table())
        if (m.name == name)
            return &m;
    return nullptr;
}

const std::vector<std::string>& Api::methods() {
    static const std::vector<std::string> names = [] {
        std::vector<std::string> n;
        for (const Method& m : method_table())
            n.emplace_back(m.name);
        return n;
    }();
    return names;
}

void Api::on_strand(Reply reply, std::function<Outcome()> f) {
    boost::asio::post(service_.strand(), [reply = std::move(reply), f = std::move(f)] {
        guarded(reply, [&] { reply(f()); });
    });
}

void Api::on_pool(Reply reply, std::function<void(Reply)> f) {
    files_.post(
        [reply = std::move(reply), f = std::move(f)] { guarded(reply, [&] { f(reply); }); });
}

void Api::call(const std::string& method, const json& params, Reply reply) {
    guarded(reply, [&] {
        const Method* m = find_method(method);
        if (m == nullptr)
            throw ApiError(ErrorCode::method_not_found,
                           "unknown method " + quoted(method) + " (see version.methods)",
                           {{"method", method}});
        if (m->handle == nullptr)
            throw ApiError(ErrorCode::invalid_request,
                           method + " streams notifications: it cannot be used here (in a "
                                    "batch)");
        (this->*(m->handle))(Params(params, m->params), reply);
    });
}

void Api::ping(const Params&, Reply reply) {
    reply(Outcome::ok("pong"));
}

void Api::version(const Params&, Reply reply) {
    reply(Outcome::ok({{"version", DEM_VERSION},
                       {"api", 1},
                       {"methods", methods()},
                       {"job_files", job_file_names}}));
}

void Api::status(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    on_strand(reply, [this, id] { return Outcome::ok(service_.status(id)); });
}

void Api::list(const Params& p, Reply reply) {
    JobFilter f;
    f.state = p.opt_string("state", 32).value_or("");
    if (!f.state.empty() && !is_state(f.state))
        throw ApiError(ErrorCode::invalid_params,
                       "state: '" + f.state +
                           "' is not one of queued, running, succeeded, failed, cancelled",
                       {{"field", "state"}});
    f.name_prefix = p.opt_string("name", 256).value_or("");
    f.sweep_id = p.opt_string("sweep", 256).value_or("");
    if (const auto since = p.opt_string("since", 64)) {
        f.since = parse_rfc3339(*since);
        if (!f.since)
            throw ApiError(ErrorCode::invalid_params,
                           "since: " + quoted(*since) +
                               " is not an RFC 3339 time (such as 2026-12-01T00:00:00Z)",
                           {{"field", "since"}});
    }
    f.limit = p.integer("limit", 100, 1, 10000);
    f.before_seq = p.cursor();
    on_strand(reply, [this, f] { return Outcome::ok(service_.list(f)); });
}

void Api::remove(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    on_strand(reply, [this, id] { return Outcome::ok(service_.delete_job(id)); });
}

void Api::sweep_status(const Params& p, Reply reply) {
    const std::string id = p.sweep_id();
    on_strand(reply, [this, id] { return Outcome::ok(service_.sweep_status(id)); });
}

void Api::sweep_list(const Params& p, Reply reply) {
    const std::int64_t limit = p.integer("limit", 100, 1, 10000);
    const auto before = p.cursor();
    on_strand(reply,
              [this, before, limit] { return Outcome::ok(service_.sweep_list(before, limit)); });
}

void Api::sweep_cancel(const Params& p, Reply reply) {
    const std::string id = p.sweep_id();
    on_strand(reply, [this, id] { return Outcome::ok(service_.sweep_cancel(id)); });
}

void Api::sweep_delete(const Params& p, Reply reply) {
    const std::string id = p.sweep_id();
    on_strand(reply, [this, id] { return Outcome::ok(service_.delete_sweep(id)); });
}

void Api::sweep_table(const Params& p, Reply reply) {
    const std::string id = p.sweep_id();
    on_strand(reply, [this, id] {
        return Outcome::ok({{"id", id}, {"csv", service_.sweep_table(id)}});
    });
}

void Api::sweep_submit(const Params& p, Reply reply) {
    const json* spec = p.get("spec");
    if (spec == nullptr || !spec->is_object())
        throw ApiError(ErrorCode::invalid_params,
                       std::string("spec: ") +
                           (spec ? std::string("expected an object, got ") + spec->type_name()
                                 : std::string("missing (the base job spec, a JSON object)")),
                       {{"field", "spec"}});
    const json* parameters = p.get("parameters");
    const std::string mode = p.opt_string("mode", 16).value_or("product");
    if (mode != "product" && mode != "zip")
        throw ApiError(ErrorCode::invalid_params,
                       "mode: " + quoted(mode) + " is not one of product, zip",
                       {{"field", "mode"}});
    PreparedSweep ps;
    ps.mode = mode;
    ps.priority = p.integer("priority", 0, -1'000'000, 1'000'000);
    ps.idempotency_key = p.idempotency_key();
    const auto name = p.opt_string("name", 256);
    std::vector<SweepParameter> params;
    std::size_t n = 0;
    try {
        params = parse_sweep_parameters(parameters ? *parameters : json());
        n = sweep_size(params, mode == "zip" ? SweepMode::zip : SweepMode::product);
    } catch (const SweepError& e) {
        throw ApiError(ErrorCode::invalid_params, e.field + ": " + e.what(), {{"field", e.field}});
    }
    if (n > config_.max_sweep_jobs)
        throw ApiError(ErrorCode::limit_exceeded,
                       "the sweep has " + std::to_string(n) + " points, more than the " +
                           std::to_string(config_.max_sweep_jobs) +
                           " one sweep may make (limit max_sweep_jobs)",
                       {{"field", "parameters"}, {"limit", "max_sweep_jobs"}, {"points", n}}, 422);
    ps.parameters = json::array();
    for (const SweepParameter& sp : params)
        ps.parameters.push_back({sp.path, sp.values});
    on_pool(reply, [this, base = *spec, params = std::move(params), ps = std::move(ps),
                    name](Reply r) mutable {
        std::vector<SweepPoint> points;
        try {
            points =
                expand_sweep(base, params, ps.mode == "zip" ? SweepMode::zip : SweepMode::product);
        } catch (const SweepError& e) {
            throw ApiError(ErrorCode::invalid_params, e.field + ": " + e.what(),
                           {{"field", e.field}});
        }
        // Every child is checked before any is stored: one bad value refuses the sweep.
        for (SweepPoint& point : points) {
            PreparedSubmit child;
            try {
                child = prepare_submit(point.spec);
            } catch (ApiError& e) {
                e.message = "sweep point " + point.parameters.dump() + ": " + e.message;
                e.details["parameters"] = point.parameters;
                throw;
            }
            child.priority = ps.priority;
            child.parameters = point.parameters;
            std::string label;
            for (const auto& [path, value] : point.parameters.items())
                label += (label.empty() ? "" : ", ") + path + "=" + value.dump();
            if (ps.name.empty())
                ps.name = name && !name->empty() ? *name : child.name;
            child.name = ps.name + " [" + label + "]"; // job.list's name prefix finds them
            ps.jobs.push_back(std::move(child));
        }
        ps.request_hash = sha256_hex(json{
            {"spec", base},
            {"parameters", ps.parameters},
            {"mode", ps.mode},
            {"name", ps.name},
            {"priority", ps.priority}}.dump());
        boost::asio::post(service_.strand(), [this, ps = std::move(ps), r] {
            guarded(r, [&] { r(service_.submit_sweep(ps)); });
        });
    });
}

void Api::cancel(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    boost::asio::post(service_.strand(),
                      [this, id, reply] { guarded(reply, [&] { service_.cancel(id, reply); }); });
}

void Api::submit(const Params& p, Reply reply) {
    const json* spec = p.get("spec");
    if (spec == nullptr || !spec->is_object())
        throw ApiError(ErrorCode::invalid_params,
                       std::string("spec: ") +
                           (spec ? std::string("expected an object, got ") + spec->type_name()
                                 : std::string("missing (the job spec, a JSON object)")),
                       {{"field", "spec"}});
    const std::int64_t priority = p.integer("priority", 0, -1'000'000, 1'000'000);
    auto key = p.idempotency_key();
    on_pool(reply, [this, spec_json = *spec, priority, key = std::move(key)](Reply r) {
        PreparedSubmit ps = prepare_submit(spec_json);
        ps.priority = priority;
        ps.idempotency_key = key;
        ps.request_hash = sha256_hex(json{{"spec", ps.spec}, {"priority", ps.priority}}.dump());
        boost::asio::post(service_.strand(), [this, ps = std::move(ps), r] {
            guarded(r, [&] { r(service_.submit(ps)); });
        });
    });
}

PreparedSubmit Api::prepare_submit(const json& spec_json) const {
    const json* packing = spec_json.contains("packing") ? &spec_json["packing"] : nullptr;
    if (packing && packing->is_object() && packing->contains("path") &&
        !config_.allow_packing_paths)
        throw ApiError(ErrorCode::bad_spec,
                       "packing.path: this server does not read packing files named by "
                       "clients; upload the file (input.upload, POST /v1/inputs, or "
                       "dem-client submit, which uploads packing.path for you) and use "
                       "{\"input\": ID}, or give the packing inline as {\"text\": ...} or "
                       "{\"positions\": ...}",
                       {{"field", "packing.path"}});
    proto::SpecLimits limits;
    limits.max_spheres = config_.max_spheres;
    limits.max_steps = config_.max_steps;
    limits.max_text_bytes = std::max(config_.max_line_bytes, config_.max_request_bytes);
    proto::JobSpec parsed;
    try {
        parsed = proto::parse_job_spec(spec_json, limits);
    } catch (const proto::SpecError& e) {
        throw spec_error(e.field, e.message);
    } catch (const proto::PackingError& e) {
        throw packing_error(e, "packing");
    } catch (const std::invalid_argument& e) {
        throw ApiError(ErrorCode::bad_spec, e.what());
    }
    PreparedSubmit ps;
    ps.spec = proto::to_json(parsed);
    ps.name = parsed.name;
    switch (parsed.packing.kind) {
    case proto::PackingSource::Kind::input:
        ps.packing = PreparedSubmit::Packing::input;
        ps.input_id = parsed.packing.input;
        break;
    case proto::PackingSource::Kind::path: {
        ps.packing = PreparedSubmit::Packing::path;
        const fs::path abs = fs::absolute(parsed.packing.path).lexically_normal();
        std::error_code ec;
        if (!fs::is_regular_file(abs, ec))
            throw ApiError(ErrorCode::bad_spec,
                           "packing.path: no file '" + abs.string() + "' on the server",
                           {{"field", "packing.path"}});
        ps.packing_path = abs.string();
        break;
    }
    default:
        ps.packing = PreparedSubmit::Packing::inline_data;
        break;
    }
    return ps;
}

void Api::upload(const Params& p, Reply reply) {
    const json* t = p.get("text");
    if (t == nullptr || !t->is_string())
        throw ApiError(ErrorCode::invalid_params,
                       "text: expected the packing text (a string: x y z [d] per line)",
                       {{"field", "text"}});
    // The file's name (for messages) and its layout (packing.columns), both optional.
    std::string name;
    if (const json* n = p.get("name"); n != nullptr && !n->is_null()) {
        if (!n->is_string() || n->get_ref<const std::string&>().empty() ||
            n->get_ref<const std::string&>().size() > 255 ||
            std::any_of(n->get_ref<const std::string&>().begin(),
                        n->get_ref<const std::string&>().end(),
                        [](char c) { return static_cast<unsigned char>(c) < 0x20; }))
            throw ApiError(ErrorCode::invalid_params,
                           "name: expected the file's name (1 to 255 bytes, no control characters)",
                           {{"field", "name"}});
        name = n->get<std::string>();
    }
    proto::ColumnLayout layout;
    if (const json* c = p.get("columns"); c != nullptr && !c->is_null()) {
        std::vector<std::string> names;
        bool strings = c->is_array();
        for (std::size_t i = 0; strings && i < c->size(); ++i) {
            strings = (*c)[i].is_string();
            if (strings)
                names.push_back((*c)[i].get<std::string>());
        }
        try {
            if (!strings)
                throw std::invalid_argument("expected an array of column names");
            layout = proto::parse_column_layout(names);
        } catch (const std::invalid_argument& e) {
            throw ApiError(ErrorCode::invalid_params, std::string("columns: ") + e.what(),
                           {{"field", "columns"}});
        }
    }
    on_pool(reply, [this, text = std::make_shared<const std::string>(t->get<std::string>()), name,
                    layout](Reply r) {
        const proto::PackingLimits limits{config_.max_spheres};
        proto::PackingData data;
        try {
            data = proto::parse_packing_text(*text, limits, layout);
            const double length_unit = proto::resolve_length_unit(std::nullopt, data);
            proto::validate_packing(data, proto::min_separation_per_length_unit * length_unit,
                                    limits);
        } catch (const proto::PackingError& e) {
            throw packing_error(e, "text", name);
        }
        InputRecord rec;
        rec.sha256 = sha256_hex(*text);
        rec.id = "in-" + rec.sha256.substr(0, 32);
        rec.size = static_cast<std::int64_t>(text->size());
        rec.spheres = static_cast<std::int64_t>(data.positions.size());
        rec.created_at = now_ms();
        if (!name.empty())
            rec.name = name;
        const std::string path = service_.input_path(rec.id);
        std::error_code ec;
        if (!fs::exists(path, ec)) {
            try {
                write_file_atomically(path, *text);
            } catch (const std::exception& e) {
                throw storage_error("cannot store the input", e);
            }
        }
        boost::asio::post(service_.strand(), [this, rec, r, text, path] {
            guarded(r, [&] {
                try {
                    // An orphan removed between the check above and now: written again.
                    std::error_code missing;
                    if (!fs::exists(path, missing))
                        write_file_atomically(path, *text);
                    r(Outcome::ok(service_.add_input(rec), 201));
                } catch (const SqliteError& e) {
                    throw storage_error("cannot store the input", e);
                } catch (const std::system_error& e) {
                    throw storage_error("cannot store the input", e);
                }
            });
        });
    });
}

void Api::files(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    boost::asio::post(service_.strand(), [this, id, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, dir = dir, st = st, reply] {
                guarded(reply, [&] {
                    json list = json::array();
                    for (const auto name : job_file_names) {
                        if (const auto f = files_.info(dir, name))
                            list.push_back({{"name", f->name},
                                            {"size", f->size},
                                            {"modified_at", format_rfc3339(f->modified_ms)},
                                            {"sha256", f->sha256}});
                    }
                    reply(Outcome::ok({{"id", id}, {"state", st}, {"files", list}}));
                });
            });
        });
    });
}

void Api::series(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    SeriesQuery q;
    q.since = p.integer("since", -1, -1, std::numeric_limits<std::int64_t>::max());
    const auto most = static_cast<std::int64_t>(config_.max_series_samples);
    // A larger limit is not an error: an answer holds at most max_series_samples, and the
    // next one is asked for from its last step.
    q.limit = static_cast<std::size_t>(
        std::min(p.integer("limit", most, 1, std::numeric_limits<std::int64_t>::max()), most));
    if (const json* fields = p.get("fields"); fields != nullptr && !fields->is_null()) {
        std::string names;
        for (const auto name : proto::series::columns)
            names += (names.empty() ? "" : ", ") + std::string(name);
        if (!fields->is_array())
            throw ApiError(ErrorCode::invalid_params,
                           "fields: expected an array of column names (" + names + ")",
                           {{"field", "fields"}});
        std::vector<std::size_t> columns;
        for (const json& f : *fields) {
            const auto k =
                f.is_string() ? proto::series::column_index(f.get<std::string>()) : std::nullopt;
            if (!k)
                throw ApiError(ErrorCode::invalid_params,
                               "fields: " +
                                   (f.is_string() ? quoted(f.get<std::string>())
                                                  : std::string(f.type_name())) +
                                   " is not a column of the series (" + names + ")",
                               {{"field", "fields"}});
            if (*k != 0 && std::find(columns.begin(), columns.end(), *k) == columns.end())
                columns.push_back(*k);
        }
        std::sort(columns.begin(), columns.end());
        q.columns = std::move(columns);
    }
    boost::asio::post(service_.strand(), [this, id, q, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([dir = dir, q, reply] {
                guarded(reply, [&] { reply(Outcome::ok(read_job_series(dir, q))); });
            });
        });
    });
}

void Api::analysis(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    boost::asio::post(service_.strand(), [this, id, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([id, dir = dir, st = st, reply] {
                guarded(reply, [&] { reply(Outcome::ok(read_job_analysis(dir, id, st))); });
            });
        });
    });
}

namespace {
std::string job_file_list() {
    std::string names;
    for (const auto n : job_file_names)
        names += std::string(names.empty() ? "" : ", ") + std::string(n);
    return names;
}
} // namespace

void Api::fetch(const Params& p, Reply reply) {
    const std::string file = p.string("file", 256);
    if (!is_job_file(file))
        throw ApiError(ErrorCode::bad_file,
                       "file: " + quoted(file) + " is not a job file (one of " + job_file_list() +
                           ")",
                       {{"field", "file"}, {"file", file}});
    const std::string id = p.job_id();
    const auto offset = static_cast<std::uint64_t>(
        p.integer("offset", 0, 0, std::numeric_limits<std::int64_t>::max()));
    const auto length = static_cast<std::uint64_t>(
        p.integer("length", default_chunk, 1, static_cast<std::int64_t>(max_chunk)));
    boost::asio::post(service_.strand(), [this, id, file, offset, length, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, file, offset, length, dir = dir, st = st, reply] {
                guarded(reply, [&] {
                    const auto f = files_.open(dir + "/" + file);
                    if (!f)
                        throw ApiError(ErrorCode::not_found,
                                       "job " + id + " has no " + file +
                                           (is_terminal(st) ? "" : " yet (it is " + st + ")"),
                                       {{"id", id}, {"file", file}, {"state", st}});
                    if (offset > f->size)
                        throw ApiError(ErrorCode::invalid_params,
                                       "offset: " + std::to_string(offset) +
                                           " is beyond the end of " + file + " (" +
                                           std::to_string(f->size) + " bytes)",
                                       {{"field", "offset"}, {"size", f->size}});
                    const std::string data = files_.read(*f, offset, length);
                    reply(Outcome::ok({{"id", id},
                                       {"file", file},
                                       {"data", base64_encode(data)},
                                       {"offset", offset},
                                       {"length", data.size()},
                                       {"size", f->size},
                                       {"eof", offset + data.size() >= f->size},
                                       {"sha256", files_.sha256(*f)}}));
                });
            });
        });
    });
}

void Api::watch(const json& params, Service::WatchFn on_event, Started started) {
    std::string id;
    try {
        id = Params(params, find_method("job.watch")->params).job_id();
    } catch (const ApiError& e) {
        started(e, 0);
        return;
    }
    boost::asio::post(service_.strand(),
                      [this, id, on_event = std::move(on_event), started = std::move(started)] {
                          try {
                              const std::uint64_t token = service_.watch(id, on_event);
                              started(std::nullopt, token);
                          } catch (const ApiError& e) {
                              started(e, 0);
                          } catch (const std::exception& e) {
                              started(ApiError(ErrorCode::internal, e.what()), 0);
                          }
                      });
}

void Api::unwatch(std::uint64_t token) {
    if (token == 0)
        return;
    boost::asio::post(service_.strand(), [this, token] { service_.unwatch(token); });
}

void Api::open_job_file(const std::string& id, const std::string& name, Opened done) {
    if (!is_job_file(name)) {
        done(ApiError(ErrorCode::bad_file,
                      quoted(name) + " is not a job file (one of " + job_file_list() + ")",
                      {{"file", name}}),
             std::nullopt);
        return;
    }
    if (!is_valid_id(id)) {
        done(ApiError(ErrorCode::not_found, "no job " + quoted(id), {{"id", id}}), std::nullopt);
        return;
    }
    boost::asio::post(service_.strand(), [this, id, name, done] {
        try {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, name, dir = dir, st = st, done] {
                try {
                    auto f = files_.open(dir + "/" + name);
                    if (!f)
                        done(ApiError(ErrorCode::not_found,
                                      "job " + id + " has no " + name +
                                          (is_terminal(st) ? "" : " yet (it is " + st + ")"),
                                      {{"id", id}, {"file", name}, {"state", st}}),
                             std::nullopt);
                    else
                        done(std::nullopt, std::move(f));
                } catch (const std::exception& e) {
                    done(ApiError(ErrorCode::internal, e.what()), std::nullopt);
                }
            });
        } catch (const ApiError& e) {
            done(e, std::nullopt);
        } catch (const std::exception& e) {
            done(ApiError(ErrorCode::internal, e.what()), std::nullopt);
        }
    });
}

void Api::metrics_text(std::function<void(std::string)> done) {
    boost::asio::post(service_.strand(), [this, done] {
        ServiceSnapshot s;
        try {
            s = service_.snapshot();
        } catch (const std::exception&) {
        }
        done(metrics_.render(s));
    });
}

void Api::health(Reply reply) {
    on_strand(reply, [this] { return Outcome::ok(service_.health()); });
}

} // namespace dem::server::daemon
