// From a validated job spec to the engine's starting state: the packing read and checked,
// converted to reduced units, the container fitted where the spec leaves it open, the fixed
// spheres chosen, and the contact model and time step resolved.
#pragma once

#include "engine/setup.hpp"
#include "engine/simulation.hpp"
#include "proto/job_spec.hpp"

#include <optional>
#include <string>
#include <vector>

namespace dem::server {

struct PreparedJob {
    engine::Particles particles;                // ids = input order
    engine::SimulationConfig config;            // model, boundaries, dt, neighbour settings
    engine::Container container;                // as used (fitted values filled in), reduced units
    std::vector<engine::Vec3> initial_position; // reduced, by id
    std::vector<double> diameter;               // reduced, by id
    std::vector<std::uint8_t> fixed;            // by id
    std::size_t n_mobile = 0;
    double length_unit = 1; // input length of one d
    double gamma_n = 0;     // as used (solved from restitution when given)
    bool dt_from_default = false;
    // Provenance (docs/results.md, "Provenance"): the SHA-256 (64 lower-case hex digits) of the
    // packing's bytes as read and parsed: a packing.path file's bytes, an inline packing.text's
    // bytes, or for inline positions the compact JSON (nlohmann dump()) of the spec's packing
    // object as proto::to_json writes it (the `packing` member of the spec attribute).
    std::string input_sha256;
    std::optional<std::string> input_name; // packing.path's file name; nullopt when inline
};

struct SetupLimits {
    std::size_t max_spheres = 2'000'000;
};

// Throws proto::SpecError / proto::PackingError / std::invalid_argument for bad input.
// Relative packing paths are taken from `base_dir` (the spec file's folder).
PreparedJob prepare_job(const proto::JobSpec& spec, const std::string& base_dir,
                        const SetupLimits& limits, int threads);

} // namespace dem::server
