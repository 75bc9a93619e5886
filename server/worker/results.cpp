#include "server/worker/results.hpp"

#include "engine/isa.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/job_runner.hpp"
#include "server/worker/result_analysis.hpp"
#include "server/worker/vec3_rows.hpp"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <variant>

namespace dem::server {

namespace {

namespace fs = std::filesystem;
using engine::Vec3;
using nlohmann::json;

json or_null(const std::optional<std::string>& s) {
    return s ? json(*s) : json(nullptr);
}

void write_json_atomically(const std::string& path, const json& j) {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::trunc);
        f << j.dump(2) << '\n';
        f.flush();
        if (!f)
            throw std::runtime_error("cannot write " + tmp);
    }
    fs::rename(tmp, path);
}

// The final state by global id (the engine reorders spheres). The forces on fixed spheres are
// their pairs' (gravity included) from the last step; pairs of two fixed spheres are not listed.
struct FinalState {
    std::vector<Vec3> position, velocity, angular_velocity, force;
    std::vector<std::int32_t> contacts;
    double contact_number_mobile = 0;
};

FinalState final_state(const engine::Simulation& sim, std::size_t n, std::size_t n_mobile) {
    const engine::Particles& p = sim.particles();
    FinalState s;
    s.position.resize(n);
    s.velocity.resize(n);
    s.angular_velocity.resize(n);
    s.force.resize(n);
    s.contacts.resize(n);
    const std::vector<int> counts = sim.contact_counts();
    double contacts_mobile = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const auto id = static_cast<std::size_t>(p.id[i]);
        s.position[id] = p.position[i];
        s.velocity[id] = p.velocity[i];
        s.angular_velocity[id] = p.angular_velocity[i];
        s.force[id] = p.force[i];
        s.contacts[id] = counts[i];
        if (!p.fixed[i])
            contacts_mobile += counts[i];
    }
    s.contact_number_mobile = n_mobile > 0 ? contacts_mobile / static_cast<double>(n_mobile) : 0.0;
    return s;
}

json summary_of(const ResultInputs& in, const FinalState& fin) {
    const RunEnd& r = in.end;
    const RunProvenance& pv = in.provenance;
    const PreparedJob& job = in.job;
    const Series& series = in.series;
    const std::size_t n = fin.position.size();
    json summary = {
        {"name", in.spec.name},
        {"steps", r.steps},
        {"time", in.sim.time()},
        {"stop_reason", r.completed ? in.stages.back().stop_reason : engine::to_string(r.reason)},
        {"stop_message", r.message},
        {"converged", r.reason == engine::StopReason::converged},
        {"exit_code", proto::worker::code(r.exit)},
        {"spheres", n},
        {"mobile", job.n_mobile},
        {"fixed", n - job.n_mobile},
        {"dt", job.config.dt},
        {"gamma_n", job.gamma_n},
        {"length_unit", job.length_unit},
        {"initial_mean_height", in.initial_mean_height},
        {"final_mean_height", r.last.obs.mean_height},
        {"final_mean_height_normalised", r.last.mean_height_normalised},
        {"max_mean_height_normalised",
         series.mean_height_normalised.empty()
             ? 1.0
             : *std::max_element(series.mean_height_normalised.begin(),
                                 series.mean_height_normalised.end())},
        {"mean_displacement", r.last.obs.mean_displacement},
        {"max_displacement", r.last.obs.max_displacement},
        {"contact_number_mobile", fin.contact_number_mobile},
        {"kinetic_energy_per_sphere", r.last.obs.kinetic_energy_per_sphere},
        {"max_velocity", r.last.obs.max_velocity},
        {"max_force", r.last.obs.max_force},
        {"neighbour_builds", in.sim.neighbours().builds},
        {"threads", pv.threads},
        {"isa", engine::to_string(engine::active_isa())},
        {"wall_seconds", r.wall_seconds},
        {"steps_per_second",
         r.wall_seconds > 0 ? static_cast<double>(r.steps) / r.wall_seconds : 0.0},
        {"engine_version", engine_version()},
        {"job_id", or_null(pv.job_id)},
        {"sweep_id", or_null(pv.sweep_id)},
        {"created_at", pv.created_at},
        {"input_name", or_null(pv.input_name)},
        {"input_sha256", job.input_sha256},
        {"host", or_null(pv.host)},
    };
    if (r.reason == engine::StopReason::blow_up)
        summary["error"] = {{"code", "blow_up"}, {"message", r.message}};
    json stage_list = json::array();
    for (const StageRecord& s : in.stages)
        if (s.started)
            stage_list.push_back(stage_summary(s));
    summary["stages"] = std::move(stage_list);
    if (in.spec.material) {
        const proto::SiUnits u = proto::si_units(*in.spec.material);
        summary["units"] = {{"length_m", u.length_m},
                            {"time_s", u.time_s},
                            {"force_n", u.force_n},
                            {"stress_pa", u.stress_pa}};
    }
    return summary;
}

void write_series(H5File& h5, const Series& series) {
    h5.write("/series/step", series.step);
    h5.write("/series/time", series.time);
    h5.write("/series/mean_height", series.mean_height);
    h5.write("/series/mean_height_normalised", series.mean_height_normalised);
    h5.write("/series/kinetic_energy", series.kinetic_energy);
    h5.write("/series/kinetic_energy_total", series.kinetic_energy_total);
    h5.write("/series/kinetic_energy_translational", series.kinetic_translational);
    h5.write("/series/kinetic_energy_rotational", series.kinetic_rotational);
    h5.write("/series/max_velocity", series.max_velocity);
    h5.write("/series/max_force", series.max_force);
    h5.write("/series/mean_force", series.mean_force);
    h5.write("/series/mean_displacement", series.mean_displacement);
    h5.write("/series/max_overlap", series.max_overlap);
    h5.write("/series/wall_seconds", series.wall_seconds);
    h5.write("/series/stage", series.stage);
}

void write_result_h5(const ResultInputs& in, const FinalState& fin, const json& summary,
                     const AnalysisResults& analysis) {
    const PreparedJob& job = in.job;
    const RunProvenance& pv = in.provenance;
    const std::size_t n = fin.position.size();
    const json full_spec = proto::to_json(in.spec);
    write_file_atomically((fs::path(in.out_dir) / "result.h5").string(), [&](H5File& h5) {
        std::vector<std::int64_t> ids(n);
        for (std::size_t i = 0; i < n; ++i)
            ids[i] = static_cast<std::int64_t>(i);
        h5.write("/particles/id", ids);
        h5.write("/particles/diameter", job.diameter);
        h5.write("/particles/fixed", job.fixed);
        write_rows3(h5, "/particles/initial/position", job.initial_position);
        write_rows3(h5, "/particles/initial/position_input_units", job.initial_position,
                    job.length_unit);
        write_rows3(h5, "/particles/final/position", fin.position);
        write_rows3(h5, "/particles/final/position_input_units", fin.position, job.length_unit);
        write_rows3(h5, "/particles/final/velocity", fin.velocity);
        write_rows3(h5, "/particles/final/angular_velocity", fin.angular_velocity);
        write_rows3(h5, "/particles/final/force", fin.force);
        h5.write("/particles/final/contact_number", fin.contacts);
        write_series(h5, in.series);
        h5.write_attribute("/", "spec", full_spec.dump());
        h5.write_attribute("/", "engine_version", engine_version());
        // Provenance: strings, a null written as "" (docs/results.md).
        h5.write_attribute("/", "job_id", pv.job_id.value_or(""));
        h5.write_attribute("/", "sweep_id", pv.sweep_id.value_or(""));
        h5.write_attribute("/", "created_at", pv.created_at);
        h5.write_attribute("/", "input_name", pv.input_name.value_or(""));
        h5.write_attribute("/", "input_sha256", job.input_sha256);
        h5.write_attribute("/", "host", pv.host.value_or(""));
        h5.write_attribute("/", "threads", static_cast<std::int64_t>(pv.threads));
        h5.write_attribute("/", "stop_reason", summary["stop_reason"].get<std::string>());
        for (std::size_t k = 0; k < in.stages.size(); ++k)
            if (in.stages[k].started)
                write_stage(h5, k, in.stages[k]);
        h5.write_attribute("/", "summary", summary.dump());
        h5.write_attribute("/", "length_unit", job.length_unit);
        h5.write_attribute("/", "dt", job.config.dt);
        h5.write_attribute("/", "wall_seconds", in.end.wall_seconds);
        analysis.write(h5);
    });
}

} // namespace

json write_results(const ResultInputs& in) {
    const FinalState fin = final_state(in.sim, in.job.initial_position.size(), in.job.n_mobile);
    json summary = summary_of(in, fin);
    if (in.end.reason != engine::StopReason::blow_up) {
        const auto t0 = std::chrono::steady_clock::now();
        in.sim.release_build_buffers(); // the job steps no more: room for the analysis
        // The final packing in the cell as the stages left it (an isotropic compression scales
        // it; walls added by a stage, a piston, are not part of the container's analysis).
        engine::Container final_container = in.job.container;
        if (auto* box = std::get_if<engine::BoxContainer>(&final_container)) {
            box->lo = in.sim.config().domain.lo;
            box->hi = in.sim.config().domain.hi;
        }
        const AnalysisResults analysis =
            analyse(in.spec.analysis, in.job, in.sim, fin.position, final_container);
        summary["analysis"] = analysis.headline();
        summary["analysis_seconds"] =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        write_result_h5(in, fin, summary, analysis);
        write_xdmf((fs::path(in.out_dir) / "result.xdmf").string(), fin.position.size(),
                   in.spec.analysis.contacts ? analysis.contacts.n_pairs : 0,
                   in.spec.analysis.stress);
    }
    write_json_atomically((fs::path(in.out_dir) / "summary.json").string(), summary);
    return summary;
}

} // namespace dem::server
