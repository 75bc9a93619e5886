// The API's job methods: submit, status, list, cancel, delete, series, analysis, watch.
#include "server/daemon/api.hpp"

#include "proto/job_spec.hpp"
#include "proto/series_text.hpp"
#include "server/daemon/api_internal.hpp"
#include "server/daemon/job_results.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

#include <algorithm>
#include <filesystem>

namespace dem::server::daemon {

namespace fs = std::filesystem;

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

} // namespace dem::server::daemon
