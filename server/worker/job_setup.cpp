#include "server/worker/job_setup.hpp"

#include "engine/restitution.hpp"
#include "engine/timestep.hpp"
#include "proto/codec.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

namespace dem::server {

namespace {

using engine::Vec3;

// The packing, and the SHA-256 of the bytes it was parsed from (PreparedJob::input_sha256): a
// file is read once, and the buffer hashed is the buffer parsed.
proto::PackingData load_packing(const proto::JobSpec& spec, const std::string& base_dir,
                                const proto::PackingLimits& limits, std::string& sha256) {
    const proto::PackingSource& src = spec.packing;
    switch (src.kind) {
    case proto::PackingSource::Kind::path: {
        std::filesystem::path p(src.path);
        if (p.is_relative() && !base_dir.empty())
            p = std::filesystem::path(base_dir) / p;
        const std::string bytes = proto::read_packing_bytes(p.string());
        sha256 = proto::sha256_hex(bytes);
        return proto::parse_packing_text(bytes, limits, src.layout);
    }
    case proto::PackingSource::Kind::text:
        sha256 = proto::sha256_hex(src.text);
        return proto::parse_packing_text(src.text, limits, src.layout);
    case proto::PackingSource::Kind::arrays:
        sha256 = proto::sha256_hex(proto::to_json(spec).at("packing").dump());
        return src.arrays;
    case proto::PackingSource::Kind::input:
        throw proto::SpecError("packing.input",
                               "uploaded inputs are resolved by the daemon; dem-worker needs a "
                               "path, text or positions");
    }
    throw std::logic_error("unknown packing kind");
}

std::string number_text(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}

// A time step that cannot resolve the contact makes no simulation (a run of zero steps that
// "converges", or one that moves spheres to infinity at its first step): refuse it, naming what
// makes it so. The weight alone may also overlap contacts past the blow-up limit.
void check_time_step(const proto::JobSpec& spec, const engine::SimulationConfig& cfg,
                     const engine::TimeStepInputs& steps, bool from_default) {
    const double xi = engine::expected_overlap(steps);
    const double d_min = std::cbrt(2 * steps.m_eff); // m = d^3 in reduced units
    if (!(xi < cfg.max_overlap_fraction * d_min))
        throw proto::SpecError(
            "model.kn",
            "k_n = " + number_text(spec.model.kn) + " is too soft for this packing: " +
                "the expected overlap (the weight of its height under |g| = " +
                number_text(std::hypot(cfg.gravity.x, std::hypot(cfg.gravity.y, cfg.gravity.z))) +
                ", its initial overlaps, a " + "collision at the reference speed) is " +
                number_text(xi) + " d, beyond the blow-up limit of " +
                number_text(cfg.max_overlap_fraction * d_min) + " d");
    const double t_c = engine::contact_time(steps);
    const bool normal = std::isnormal(cfg.dt) && cfg.dt > 0;
    if (normal && cfg.dt < engine::min_time_step)
        throw proto::SpecError(
            from_default ? "model.kn" : "run.dt",
            std::string(from_default ? "the default time step" : "run.dt") + " is " +
                number_text(cfg.dt) + ", below the floor of " + number_text(engine::min_time_step) +
                " sqrt(d/g): a billion steps would not simulate one unit of time" +
                (from_default ? " (the contact time at k_n = " + number_text(spec.model.kn) +
                                    " is " + number_text(t_c) + ")"
                              : ""));
    if (normal && t_c / cfg.dt >= engine::min_steps_per_contact)
        return;
    const std::string why = "the Hertz contact time here is t_c = " + number_text(t_c) +
                            " (k_n = " + number_text(spec.model.kn) + ", expected overlap " +
                            number_text(xi) + " d), and a step must be at most t_c / " +
                            number_text(engine::min_steps_per_contact);
    if (from_default)
        throw proto::SpecError(
            "model.kn", "the default time step comes out as " + number_text(cfg.dt) +
                            ", which runs nothing: " + why + "; check model.kn and model.gravity");
    throw proto::SpecError(
        "run.dt", number_text(cfg.dt) +
                      (normal ? " cannot resolve the contact: " : " is not a usable time step: ") +
                      why + " = " + number_text(t_c / engine::min_steps_per_contact));
}

// The spec names the two coordinates of the cylinder centre in the plane normal to its axis,
// in x, y, z order (axis z: x, y; axis y: x, z; axis x: y, z).
Vec3 centre_point(int axis, const std::array<double, 2>& c, double unit) {
    Vec3 v{};
    int k = 0;
    for (int a = 0; a < 3; ++a)
        if (a != axis)
            v[a] = c[k++] / unit;
    return v;
}

engine::Container make_container(const proto::ContainerSpec& c, const std::vector<Vec3>& x,
                                 const std::vector<double>& d, double unit) {
    if (c.type == proto::ContainerSpec::Type::cylinder) {
        std::optional<Vec3> centre;
        if (c.center)
            centre = centre_point(c.axis, *c.center, unit);
        auto scaled = [&](const std::optional<double>& v) -> std::optional<double> {
            if (v)
                return *v / unit;
            return std::nullopt;
        };
        engine::CylinderContainer cyl =
            engine::fit_cylinder(x, d, c.axis, centre, scaled(c.radius), scaled(c.bottom));
        cyl.top = scaled(c.top);
        cyl.walls = c.walls;
        if (cyl.top && !(*cyl.top > cyl.bottom))
            throw proto::SpecError("container.top", "must be above container.bottom");
        return cyl;
    }
    auto vec = [&](const std::optional<std::array<double, 3>>& v) -> std::optional<Vec3> {
        if (v)
            return Vec3{(*v)[0] / unit, (*v)[1] / unit, (*v)[2] / unit};
        return std::nullopt;
    };
    for (int a = 0; a < 3; ++a)
        if (c.periodic[a] && (!c.lo || !c.hi))
            throw proto::SpecError("container.lo",
                                   "a periodic box needs lo and hi: its period cannot be fitted");
    engine::BoxContainer box = engine::fit_box(x, d, vec(c.lo), vec(c.hi), c.periodic);
    box.walls = c.walls;
    return box;
}

} // namespace

PreparedJob prepare_job(const proto::JobSpec& spec, const std::string& base_dir,
                        const SetupLimits& limits, int threads) {
    const proto::PackingLimits plimits{limits.max_spheres};
    PreparedJob job;
    const proto::PackingData packing = load_packing(spec, base_dir, plimits, job.input_sha256);
    if (spec.packing.kind == proto::PackingSource::Kind::path)
        job.input_name = std::filesystem::path(spec.packing.path).filename().string();
    const double unit = proto::resolve_length_unit(spec.length_unit, packing);
    proto::validate_packing(packing, proto::min_separation_per_length_unit * unit, plimits);

    job.length_unit = unit;
    const std::size_t n = packing.positions.size();
    job.initial_position.resize(n);
    job.diameter.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const auto& q = packing.positions[i];
        job.initial_position[i] = {q[0] / unit, q[1] / unit, q[2] / unit};
        job.diameter[i] =
            spec.monodisperse || packing.diameters.empty() ? 1.0 : packing.diameters[i] / unit;
    }
    job.container = make_container(spec.container, job.initial_position, job.diameter, unit);

    const auto& m = spec.model;
    engine::SimulationConfig& cfg = job.config;
    cfg.gravity = {m.gravity[0], m.gravity[1], m.gravity[2]};
    cfg.contact.k_n = m.kn;
    cfg.contact.k_t = m.kt_over_kn * m.kn;
    cfg.contact.mu = m.mu;
    cfg.contact.gamma_t = m.gamma_t;
    cfg.contact.tangential_damping =
        m.tangential_damping == proto::ModelSpec::TangentialDamping::viscous
            ? engine::TangentialDamping::viscous
            : engine::TangentialDamping::hertzian;
    double mean_d = 0;
    for (double d : job.diameter)
        mean_d += d;
    mean_d /= static_cast<double>(n);
    // Restitution refers to a head-on impact of two spheres of the mean diameter.
    const double m_eff_mean = 0.5 * mean_d * mean_d * mean_d;
    cfg.contact.gamma_n =
        m.restitution ? engine::gamma_n_for_restitution(*m.restitution, m.restitution_velocity,
                                                        m.kn, m_eff_mean)
                      : m.gamma_n;
    job.gamma_n = cfg.contact.gamma_n;
    cfg.walls = engine::make_walls(job.container);
    cfg.domain = engine::make_domain(job.container);
    if (spec.run.skin)
        cfg.neighbour.skin = *spec.run.skin;
    cfg.threads = threads > 0 ? threads : spec.run.threads;

    job.fixed = engine::select_fixed(job.initial_position, job.container,
                                     spec.fixed.boundary_distance, spec.fixed.indices, cfg.gravity);
    for (std::uint8_t f : job.fixed)
        job.n_mobile += f ? 0 : 1;
    job.particles = engine::make_particles(job.initial_position, job.diameter, job.fixed);

    const double v_ref = m.restitution ? m.restitution_velocity : 0.0;
    const engine::TimeStepInputs steps =
        engine::time_step_inputs(job.particles, cfg.contact, cfg.gravity, v_ref);
    if (spec.run.dt) {
        cfg.dt = *spec.run.dt;
    } else {
        cfg.dt = engine::default_time_step(steps);
        job.dt_from_default = true;
    }
    check_time_step(spec, cfg, steps, job.dt_from_default);
    return job;
}

} // namespace dem::server
