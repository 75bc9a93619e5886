// The API's sweep methods: submit (every point checked as job.submit checks a spec), status,
// list, cancel, delete, table.
#include "server/daemon/api.hpp"

#include "server/daemon/api_internal.hpp"
#include "server/daemon/sweep_points.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

namespace dem::server::daemon {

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

} // namespace dem::server::daemon
