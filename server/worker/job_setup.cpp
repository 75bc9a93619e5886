#include "server/worker/job_setup.hpp"

#include "engine/restitution.hpp"
#include "engine/timestep.hpp"

#include <filesystem>
#include <stdexcept>

namespace dem::server {

namespace {

using engine::Vec3;

proto::PackingData load_packing(const proto::PackingSource& src, const std::string& base_dir,
                                const proto::PackingLimits& limits) {
    switch (src.kind) {
    case proto::PackingSource::Kind::path: {
        std::filesystem::path p(src.path);
        if (p.is_relative() && !base_dir.empty())
            p = std::filesystem::path(base_dir) / p;
        return proto::read_packing_file(p.string(), limits);
    }
    case proto::PackingSource::Kind::text:
        return proto::parse_packing_text(src.text, limits);
    case proto::PackingSource::Kind::arrays:
        return src.arrays;
    case proto::PackingSource::Kind::input:
        throw proto::SpecError("packing.input",
                               "uploaded inputs are resolved by the daemon; dem-worker needs a "
                               "path, text or positions");
    }
    throw std::logic_error("unknown packing kind");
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
    const proto::PackingData packing = load_packing(spec.packing, base_dir, plimits);
    const double unit = proto::resolve_length_unit(spec.length_unit, packing);
    proto::validate_packing(packing, proto::min_separation_per_length_unit * unit, plimits);

    PreparedJob job;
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

    if (spec.run.dt) {
        cfg.dt = *spec.run.dt;
    } else {
        const double v_ref = m.restitution ? m.restitution_velocity : 0.0;
        cfg.dt = engine::default_time_step(
            engine::time_step_inputs(job.particles, cfg.contact, cfg.gravity, v_ref));
        job.dt_from_default = true;
    }
    return job;
}

} // namespace dem::server
