#include "engine/protocol/compress.hpp"

#include "engine/analysis/packing_fraction.hpp"
#include "engine/observables.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <variant>

namespace dem::engine {

namespace {

constexpr double pi = 3.141592653589793;
// The servo closes this fraction of the stress error each control interval, by the strain the
// contacts' stiffness says it needs (capped at the strain rate).
constexpr double servo_gain = 0.25;
// "At the target stress": within this fraction of it (the hold's stop rule also asks for it).
constexpr double stress_tolerance = 0.01;

template <class... F>
struct overloaded : F... {
    using F::operator()...;
};
template <class... F>
overloaded(F...) -> overloaded<F...>; // (clang before 17 deduces no aggregate's arguments)

double sphere_volume(const Particles& p) {
    double v = 0;
    for (std::size_t i = 0; i < p.n_owned; ++i)
        v += 4.0 / 3.0 * pi * p.radius[i] * p.radius[i] * p.radius[i];
    return v;
}

bool isotropic(const CompressSettings& s) {
    return s.mode == CompressSettings::Mode::isotropic;
}

// The piston's height above the bottom, or the cell's length along x.
double height(const Simulation& sim, const CompressSettings& s, const CompressState& st) {
    if (isotropic(s))
        return sim.config().domain.length().x;
    return dot(sim.config().walls[st.piston_wall].point, st.piston.up) - st.piston.bottom;
}

double strain(const Simulation& sim, const CompressSettings& s, const CompressState& st) {
    return 1 - height(sim, s, st) / (isotropic(s) ? st.length0.x : st.height0);
}

double enclosed_volume(const Simulation& sim, const CompressSettings& s, const CompressState& st) {
    if (isotropic(s)) {
        const Vec3 l = sim.config().domain.length();
        return l.x * l.y * l.z;
    }
    return st.piston.area * height(sim, s, st);
}

// Piston: its force on the spheres along -up over its area; isotropic: the contacts' pressure.
double stress(const Simulation& sim, const CompressSettings& s, const CompressState& st) {
    if (isotropic(s)) {
        const StressVoigt t = contact_stress(sim, enclosed_volume(sim, s, st));
        return (t[0] + t[1] + t[2]) / 3;
    }
    return -dot(sim.wall_force(st.piston_wall), st.piston.up) / st.piston.area;
}

// The region under the piston that it bears on: the container inside the fixed shell, from the
// bottom up to the piston at height h.
analysis::Region piston_region(const CompressSettings& s, const CompressState& st, double h) {
    const int axis = st.piston.up.x != 0 ? 0 : (st.piston.up.y != 0 ? 1 : 2);
    const bool rising = st.piston.up[axis] > 0;
    return std::visit(
        overloaded{[&](const CylinderContainer& c) -> analysis::Region {
                       return analysis::CylinderRegion{c.axis, c.center, c.radius - s.fixed_shell,
                                                       c.bottom, c.bottom + h};
                   },
                   [&](const BoxContainer& b) -> analysis::Region {
                       analysis::BoxRegion r{b.lo, b.hi, b.periodic};
                       for (int a = 0; a < 3; ++a) {
                           const bool walled = b.walls && !b.periodic[static_cast<std::size_t>(a)];
                           if (a != axis && walled) {
                               r.lo[a] += s.fixed_shell;
                               r.hi[a] -= s.fixed_shell;
                           }
                       }
                       if (rising)
                           r.hi[axis] = b.lo[axis] + h;
                       else
                           r.lo[axis] = b.hi[axis] - h;
                       return r;
                   }},
        s.container);
}

// Packing fraction: of the region under the piston (spheres cut by its boundary counted by the
// part inside), or of the periodic cell.
double packing_fraction_now(const Simulation& sim, const CompressSettings& s,
                            const CompressState& st, double sphere_volume, double volume) {
    if (isotropic(s))
        return volume > 0 ? sphere_volume / volume : 0;
    const Particles& p = sim.particles();
    const auto n = static_cast<std::ptrdiff_t>(p.n_owned);
    const std::vector<Vec3> x(p.position.begin(), p.position.begin() + n);
    const std::vector<double> r(p.radius.begin(), p.radius.begin() + n);
    const std::vector<std::uint8_t> fixed(p.fixed.begin(), p.fixed.begin() + n);
    return analysis::packing_fraction({x, r, fixed}, piston_region(s, st, height(sim, s, st)))
        .fraction;
}

// d stress / d strain that the contacts at the boundary give, an upper bound of the packing's
// (it takes every sphere as pressed by the boundary's whole motion): piston, the Hertz
// stiffnesses 3/2 k_n xi^(1/2) of its contacts times its height over its area; isotropic, the
// affine modulus (1 / 3V) sum_c 3/2 k_n xi^(1/2) |l|^2 of the contacts.
double boundary_modulus(const Simulation& sim, const CompressSettings& s, const CompressState& st) {
    const Particles& p = sim.particles();
    const NeighbourList& nl = sim.neighbours();
    const double k_n = sim.config().contact.k_n;
    double sum = 0;
    if (isotropic(s)) {
        for (std::size_t k = 0; k < nl.first.size(); ++k) {
            const Vec3 l = p.position[nl.first[k]] - p.position[nl.second[k]];
            const double r = norm(l);
            const double xi = p.radius[nl.first[k]] + p.radius[nl.second[k]] - r;
            if (xi > 0)
                sum += 1.5 * k_n * std::sqrt(xi) * r * r;
        }
        return sum / (3 * enclosed_volume(sim, s, st));
    }
    const Wall& w = sim.config().walls[st.piston_wall];
    for (std::size_t k = 0; k < nl.wall_sphere.size(); ++k) {
        if (nl.wall_index[k] != st.piston_wall)
            continue;
        const std::uint32_t i = nl.wall_sphere[k];
        const double xi = p.radius[i] - wall_gap(w, p.position[i]).distance;
        if (xi > 0)
            sum += 1.5 * k_n * std::sqrt(xi);
    }
    return sum * height(sim, s, st) / st.piston.area;
}

} // namespace

PistonGeometry piston_geometry(const Container& container, const Vec3& gravity,
                               double fixed_shell) {
    const double g = norm(gravity);
    if (!(g > 0))
        throw std::invalid_argument("a piston needs gravity (it closes the top it points from)");
    const Vec3 up = (-1.0 / g) * gravity;
    // The axis gravity is along, and its sign (+1: gravity points to -axis).
    int axis = -1;
    for (int a = 0; a < 3; ++a)
        if (std::abs(up[a]) > 1 - 1e-12)
            axis = a;
    if (axis < 0)
        throw std::invalid_argument("a piston needs gravity along an axis of the container");
    const double sign = up[axis] > 0 ? 1.0 : -1.0;
    PistonGeometry out;
    out.up = Vec3{};
    out.up[axis] = sign;
    std::visit(
        overloaded{[&](const CylinderContainer& c) {
                       if (c.axis != axis || sign < 0)
                           throw std::invalid_argument(
                               "a piston in a cylinder needs gravity along -axis (towards its "
                               "bottom)");
                       if (c.top)
                           throw std::invalid_argument(
                               "a piston needs an open top: the cylinder has a lid");
                       out.bottom = c.bottom;
                       const double r = c.radius - fixed_shell;
                       out.area = r > 0 ? pi * r * r : 0.0;
                   },
                   [&](const BoxContainer& b) {
                       if (b.periodic[static_cast<std::size_t>(axis)])
                           throw std::invalid_argument(
                               "a piston needs a bottom: the box is periodic along gravity");
                       out.bottom = sign > 0 ? b.lo[axis] : -b.hi[axis];
                       out.area = 1;
                       for (int a = 0; a < 3; ++a) {
                           const bool walled = b.walls && !b.periodic[static_cast<std::size_t>(a)];
                           if (a != axis)
                               out.area *= std::max(0.0, b.hi[a] - b.lo[a] -
                                                             (walled ? 2 * fixed_shell : 0.0));
                       }
                   }},
        container);
    if (!(out.area > 0))
        throw std::invalid_argument("the fixed shell leaves the piston no area to bear on");
    return out;
}

StressVoigt contact_stress(const Simulation& sim, double volume) {
    const ContactForceList forces = sim.evaluate_contact_forces();
    const Particles& p = sim.particles();
    const std::vector<Wall>& walls = sim.config().walls;
    double s[3][3] = {};
    const auto add = [&](const Vec3& f, const Vec3& l) {
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                s[a][b] += f[a] * l[b];
    };
    for (const PairContactForce& c : forces.pairs)
        add(c.force, p.position[c.first] - p.position[c.second]);
    for (const WallContactForce& c : forces.walls) {
        const WallGap gap = wall_gap(walls[c.wall], p.position[c.sphere]);
        add(c.force, gap.distance * gap.normal);
    }
    const double inv = volume > 0 ? 1 / volume : 0;
    return {inv * s[0][0],
            inv * s[1][1],
            inv * s[2][2],
            inv * 0.5 * (s[1][2] + s[2][1]),
            inv * 0.5 * (s[0][2] + s[2][0]),
            inv * 0.5 * (s[0][1] + s[1][0])};
}

CompressState begin_compress(Simulation& sim, const CompressSettings& settings) {
    CompressState st;
    st.start_step = sim.step_count();
    st.start_time = sim.time();
    if (isotropic(settings)) {
        const Domain& d = sim.config().domain;
        if (!(d.periodic[0] && d.periodic[1] && d.periodic[2]))
            throw std::invalid_argument(
                "isotropic compression needs a box periodic on all three axes");
        st.length0 = d.length();
        return st;
    }
    st.piston = piston_geometry(settings.container, sim.config().gravity, settings.fixed_shell);
    const Particles& p = sim.particles();
    double top = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < p.n_owned; ++i)
        top = std::max(top, dot(p.position[i], st.piston.up) + p.radius[i]);
    st.height0 = top - st.piston.bottom;
    if (!(st.height0 > 0))
        throw std::invalid_argument("the packing's top is not above the container's bottom");
    st.piston_wall = sim.add_wall(plane_wall(top * st.piston.up, -st.piston.up));
    return st;
}

std::optional<double> tangent_modulus(const CompressState& st) {
    // A parabola fitted to the branch's last tenth of strain (least squares, in strain measured
    // from the end), its slope at the end: a straight line there would give the mean slope of
    // the tenth, a few per cent below the end's on a Hertz curve.
    const std::vector<double>& e = st.loading_strain;
    const std::vector<double>& s = st.loading_stress;
    const std::size_t n = e.size();
    if (n < 3)
        return std::nullopt;
    const double end = e.back();
    std::size_t first = n - 3;
    while (first > 0 && e[first - 1] >= 0.9 * end)
        --first;
    // Normal equations of s = a + b u + c u^2, u = e - end; the slope at the end is b.
    double m[3][4] = {};
    for (std::size_t k = first; k < n; ++k) {
        const double u = e[k] - end;
        const double basis[3] = {1, u, u * u};
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c)
                m[r][c] += basis[r] * basis[c];
            m[r][3] += basis[r] * s[k];
        }
    }
    for (int col = 0; col < 3; ++col) { // Gauss-Jordan with partial pivoting
        int pivot = col;
        for (int r = col + 1; r < 3; ++r)
            if (std::abs(m[r][col]) > std::abs(m[pivot][col]))
                pivot = r;
        if (!(std::abs(m[pivot][col]) > 0))
            return std::nullopt;
        for (int c = 0; c < 4; ++c)
            std::swap(m[col][c], m[pivot][c]);
        for (int r = 0; r < 3; ++r) {
            if (r == col)
                continue;
            const double f = m[r][col] / m[col][col];
            for (int c = col; c < 4; ++c)
                m[r][c] -= f * m[col][c];
        }
    }
    const double slope = m[1][3] / m[1][1];
    return std::isfinite(slope) ? std::optional<double>(slope) : std::nullopt;
}

Compress::Compress(const Simulation& sim, const CompressSettings& settings,
                   const RunControls& controls, CompressState& state)
    : settings_(&settings), stop_(&controls.stop), state_(&state),
      sphere_volume_(sphere_volume(sim.particles())), controls_set_(controls.resumed) {}

CompressSample Compress::sample(const Simulation& sim, const Sample& s) const {
    const CompressSettings& settings = *settings_;
    const CompressState& state = *state_;
    CompressSample c;
    c.sample = s;
    c.strain = strain(sim, settings, state);
    const double volume = enclosed_volume(sim, settings, state);
    c.stress_tensor = contact_stress(sim, volume);
    c.stress = isotropic(settings)
                   ? (c.stress_tensor[0] + c.stress_tensor[1] + c.stress_tensor[2]) / 3
                   : stress(sim, settings, state);
    c.packing_fraction = packing_fraction_now(sim, settings, state, sphere_volume_, volume);
    const std::vector<int> counts = sim.contact_counts();
    const Particles& p = sim.particles();
    double sum = 0;
    for (std::size_t i = 0; i < p.n_owned; ++i)
        if (!p.fixed[i])
            sum += counts[i];
    c.contact_number = s.obs.n_mobile > 0 ? sum / static_cast<double>(s.obs.n_mobile) : 0;
    return c;
}

bool Compress::loads(Simulation& sim, const RunControls& controls) {
    // The control acts at the start of each interval of 16 steps, whatever the samples and
    // checks in between: its gain is per interval.
    const std::int64_t now = sim.step_count();
    if (now % driver_chunk_steps == 0 || !controls_set_) {
        control(sim, next_stop(now, controls.max_steps, {driver_chunk_steps}) - now);
        controls_set_ = true;
    }
    return state_->phase != CompressState::Phase::done;
}

namespace {

bool at_target_stress(const CompressSettings& s, double sigma) {
    return std::abs(sigma - *s.target_stress) <= stress_tolerance * *s.target_stress;
}

} // namespace

// The strain rate of the next `steps` steps (positive compresses), and the phase changes the
// stress and strain of now call for.
void Compress::control(Simulation& sim, std::int64_t steps) {
    using Phase = CompressState::Phase;
    const CompressSettings& settings = *settings_;
    CompressState& state = *state_;
    const double sigma = stress(sim, settings, state);
    const double eps = strain(sim, settings, state);
    state.last_stress = sigma;
    const double rate = settings.strain_rate;
    const double span = static_cast<double>(steps) * sim.config().dt;
    double r = 0;
    if (state.phase == Phase::unloading) {
        if (!(sigma > 0)) {
            state.residual_strain = eps;
            state.phase = Phase::done;
        } else {
            r = -rate;
        }
    } else if (settings.target_strain) {
        const double target = *settings.target_strain;
        if (state.phase == Phase::loading && eps >= target * (1 - 1e-9)) {
            state.phase = Phase::holding;
            state.strain_at_target = eps;
        }
        // Lands on the target: the last chunk's rate takes exactly the strain left.
        if (state.phase == Phase::loading)
            r = std::min(rate, std::log((1 - eps) / (1 - target)) / span);
    } else {
        const double target = *settings.target_stress;
        // The strain that would close the error if the packing were as stiff as its boundary
        // contacts (it is softer: the approach is from below), a part of it per interval; full
        // rate while nothing touches.
        const double modulus = boundary_modulus(sim, settings, state);
        r = modulus > 0 ? std::clamp(servo_gain * (target - sigma) / (modulus * span), -rate, rate)
                        : rate;
        if (state.phase == Phase::loading && at_target_stress(settings, sigma)) {
            state.phase = Phase::holding;
            state.strain_at_target = eps;
        }
    }
    if (isotropic(settings)) {
        sim.set_cell_strain_rate(Vec3{-r, -r, -r});
    } else {
        const double h = height(sim, settings, state);
        sim.set_wall_velocity(state.piston_wall, (-r * h) * state.piston.up);
    }
}

bool Compress::check_due(const Simulation& sim) const {
    return stopping() && state_->phase == CompressState::Phase::holding &&
           sim.step_count() % (*stop_)->check_every == 0;
}

// The hold's stop rule at a check: the criteria and the target both hold.
void Compress::check(const Simulation& sim, const Observables& obs) {
    const CompressSettings& settings = *settings_;
    CompressState& state = *state_;
    const double sigma = stress(sim, settings, state);
    const bool on_target = settings.target_strain ? true : at_target_stress(settings, sigma);
    state.held = stop_criteria_hold(**stop_, obs) && on_target ? state.held + 1 : 0;
    if (state.held < (*stop_)->consecutive)
        return;
    state.loaded_strain = strain(sim, settings, state);
    state.loaded_stress = sigma;
    state.phase = settings.unload ? CompressState::Phase::unloading : CompressState::Phase::done;
}

void Compress::observe(const CompressSample& c) {
    if (state_->phase == CompressState::Phase::loading) {
        state_->loading_strain.push_back(c.strain);
        state_->loading_stress.push_back(c.stress);
    }
}

std::optional<StageEnd> Compress::done(const Simulation&) const {
    if (state_->phase != CompressState::Phase::done)
        return std::nullopt;
    return settings_->unload ? StageEnd{"unloaded to zero stress", "unloaded"}
                             : StageEnd{"target held at rest", "held"};
}

void Compress::end(Simulation& sim, StopReason reason) {
    // At rest at the end (the piston stays where it is; the cell keeps its size).
    if (reason == StopReason::suspended)
        return;
    if (isotropic(*settings_))
        sim.set_cell_strain_rate(Vec3{});
    else
        sim.set_wall_velocity(state_->piston_wall, Vec3{});
}

CompressResult compress(Simulation& sim, const CompressSettings& settings,
                        const RunControls& controls, CompressState& state,
                        const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                        const CompressCallbacks& callbacks) {
    Compress stage(sim, settings, controls, state);
    return drive(sim, stage, controls, SampleFrame{reference_by_id, initial_mean_height},
                 callbacks);
}

} // namespace dem::engine
