// The API's table of methods, the dispatch of a call, and the methods of the daemon itself
// (ping, version, metrics, health); the jobs', sweeps' and files' methods are in api_jobs.cpp,
// api_sweeps.cpp and api_files.cpp.
#include "server/daemon/api.hpp"
#include "proto/version.hpp"

#include "server/daemon/api_internal.hpp"
#include "server/daemon/metrics.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

namespace dem::server::daemon {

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
    reply(Outcome::ok({{"version", proto::version()},
                       {"api", 1},
                       {"methods", methods()},
                       {"job_files", job_file_names}}));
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
