// The compress stage (docs/experiments.md). A piston: a flat wall normal to gravity, placed on
// the highest sphere of a vessel or box and moved into the packing. Isotropic: the periodic cell
// and every centre scaled affinely, velocities relative to the affine flow kept. Both at a true
// strain rate up to a target strain, or under a servo up to a target stress that they then hold;
// the hold ends when the stop criteria hold, and unload takes the stress back to zero at the
// same rate. Records strain, stress, the Love-Weber stress tensor, the packing fraction and the
// contact number.
#pragma once

#include "engine/protocol/driver.hpp"
#include "engine/setup.hpp"
#include "engine/simulation.hpp"

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace dem::engine {

struct CompressSettings {
    enum class Mode { piston, isotropic };
    Mode mode = Mode::piston;
    double strain_rate = 1e-4;           // true strain rate, in sqrt(g/d)
    std::optional<double> target_strain; // engineering strain; exactly one of the two targets
    std::optional<double> target_stress; // m g / d^2 (piston: force over area; isotropic: p)
    bool unload = false;                 // after the hold, back to zero stress
    // The depth of the fixed spheres' shell at the side walls (d): walls act on mobile spheres
    // only, so the piston bears on the packing inside the shell, and its area is that one's.
    double fixed_shell = 0;
    Container container; // the vessel (piston): where the packing under the piston lies
};

// Where the piston is: the vertical (along -gravity), the bottom's height along it, and the
// cross-section it bears on: the container's inside the fixed shell (a cylinder of radius
// R - shell; a box less the shell at each walled side, periodic sides whole).
struct PistonGeometry {
    Vec3 up{0, 0, 1};
    double bottom = 0;
    double area = 0;
};
// Throws std::invalid_argument when the container has no open top under gravity along one of
// its axes (a cylinder along gravity without a lid; a box with gravity along a non-periodic
// axis), or the shell leaves no cross-section.
PistonGeometry piston_geometry(const Container& container, const Vec3& gravity,
                               double fixed_shell = 0);

// The stress of the contacts the engine integrates (every contact but those of two fixed
// spheres), sigma = (1/V) sum_c f_c (x) l_c with the force on the first sphere and its branch
// vector (to the other centre's image, or to the wall's contact point), compression positive, in
// Voigt order xx, yy, zz, yz, xz, xy.
using StressVoigt = std::array<double, 6>;
StressVoigt contact_stress(const Simulation& sim, double volume);

struct CompressState {
    enum class Phase : std::int32_t { loading, holding, unloading, done };
    Phase phase = Phase::loading;
    std::int64_t start_step = 0;
    double start_time = 0;
    PistonGeometry piston;                  // piston mode
    std::size_t piston_wall = 0;            // its index among the simulation's walls
    double height0 = 0;                     // piston: its initial height above the bottom
    Vec3 length0;                           // isotropic: the cell at the start
    std::int64_t held = 0;                  // consecutive checks of the stop rule met in the hold
    double last_stress = 0;                 // at the last control update
    std::optional<double> strain_at_target; // strain when the target was first reached
    std::optional<double> loaded_strain, loaded_stress; // at the end of the hold
    std::optional<double> residual_strain;              // where unloading reached zero stress
    // The loading branch's samples (strain, stress): the tangent modulus at its end.
    std::vector<double> loading_strain, loading_stress;
};

struct CompressSample {
    Sample sample;
    double strain = 0, stress = 0;
    StressVoigt stress_tensor{};
    double packing_fraction = 0; // of the volume under the piston (inside the shell) / the cell
    double contact_number = 0;   // contacts (spheres and walls) per mobile sphere
};

using CompressCallbacks = DriverCallbacks<CompressSample>;
// stop_reason: "held", "unloaded", or the reason's name.
using CompressResult = DriverResult<CompressSample>;

// The compress stage for drive(): the boundary's motion set at the start of each 16 steps (the
// strain rate towards the target, or the servo's), the phases (loading, holding, unloading), the
// hold's stop rule, the loading branch; at its end the boundary stops.
class Compress {
public:
    using sample_type = CompressSample;

    // `controls.stop`: the hold's stop rule (none: hold to the cap). Resumed mid-interval, the
    // boundary keeps the motion the checkpoint saved.
    Compress(const Simulation& sim, const CompressSettings& settings, const RunControls& controls,
             CompressState& state);

    Vec3 vertical(const Simulation& sim) const { return sim.config().gravity; }
    CompressSample sample(const Simulation& sim, const Sample& s) const;
    bool loads(Simulation& sim, const RunControls& controls);
    std::int64_t check_period() const { return stopping() ? (*stop_)->check_every : 0; }
    bool check_due(const Simulation& sim) const;
    void check(const Simulation& sim, const Observables& o);
    void observe(const CompressSample& c);
    std::optional<StageEnd> done(const Simulation& sim) const;
    void end(Simulation& sim, StopReason reason);

private:
    bool stopping() const { return any_stop_criterion(*stop_); }
    void control(Simulation& sim, std::int64_t steps);

    const CompressSettings* settings_;
    const std::optional<StopCriteria>* stop_;
    CompressState* state_;
    double sphere_volume_ = 0;
    bool controls_set_ = false;
};

// The state of a compression that starts now: the piston wall added on the highest sphere
// (piston, in settings.container), or the cell's size noted (isotropic; throws
// std::invalid_argument unless every axis is periodic).
CompressState begin_compress(Simulation& sim, const CompressSettings& settings);

// Runs the stage from `state`. `controls.stop`: the hold's stop rule (none: hold to the cap).
CompressResult compress(Simulation& sim, const CompressSettings& settings,
                        const RunControls& controls, CompressState& state,
                        const std::vector<Vec3>& reference_by_id, double initial_mean_height,
                        const CompressCallbacks& callbacks = {});

// d stress / d strain at the end of the loading branch: the slope at its end of a parabola
// fitted to its samples in the last tenth of its strain (at least its last three); nullopt with
// fewer than three or a degenerate fit.
std::optional<double> tangent_modulus(const CompressState& state);

} // namespace dem::engine
