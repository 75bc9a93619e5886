// The analyses (docs/analysis.md) on a finished run, from the engine's final state (dem::analysis
// functions), and their place in result.h5 and summary.json (docs/results.md).
#pragma once

#include "engine/analysis/analysis.hpp"
#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/job_setup.hpp"

#include <nlohmann/json.hpp>

#include <vector>

namespace dem::server {

struct AnalysisResults {
    // Contacts of the relaxed packing (pairs, then walls) with their forces on sphere i.
    engine::analysis::ContactList contacts;
    std::vector<double> normal_force;
    std::vector<engine::Vec3> tangential_force;
    std::vector<std::uint8_t> from_dynamics; // 1: the engine's force; 0: static k_n xi^{3/2}
    engine::analysis::Coordination coordination;
    engine::analysis::Interior interior_initial, interior_final;
    engine::analysis::RadialResult rdf_initial, rdf_final, nt_initial, nt_final;
    engine::analysis::NeighbourJump jump_initial, jump_final;
    engine::analysis::PackingFraction fraction_initial, fraction_final;
    engine::analysis::StressResult stress;
    std::vector<engine::analysis::Tensor3> sphere_stress;
    std::vector<double> sphere_pressure;
    engine::analysis::ForceDistribution force_distribution;
    std::array<double, 3> g_peaks{}; // final g(r) maxima near 1, sqrt 3 and 2
    bool with_contacts = true, with_stress = true;

    nlohmann::json headline() const; // for summary.json
    void write(H5File& h5) const;
};

// `final_position` by global id; the simulation for its contact forces. The initial packing is
// analysed in job.container, the final one in `final_container` (the cell a compression left).
AnalysisResults analyse(const proto::AnalysisSpec& spec, const PreparedJob& job,
                        const engine::Simulation& sim,
                        const std::vector<engine::Vec3>& final_position,
                        const engine::Container& final_container);

// Writes result.xdmf beside result.h5: the final particles with diameter, fixed flag,
// velocity, contact number and per-sphere pressure as point data, and the contacts as lines.
void write_xdmf(const std::string& path, std::size_t n_spheres, std::size_t n_pair_contacts,
                bool with_stress);

} // namespace dem::server
