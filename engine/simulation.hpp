// The state of one DEM run and the velocity-Verlet step that advances it.
//
// A step: half kick (v += dt/2 F/m, w += dt/2 T/I) and drift (x += dt v) of the mobile spheres;
// a neighbour rebuild if a sphere moved more than half the skin (else the ghosts follow their
// owners); forces at the new positions (velocities at the half step, as LAMMPS's nve/sphere);
// second half kick. Fixed spheres never move and have zero velocity; the forces on them are
// computed (gravity plus their pairs with mobile spheres), for the results.
#pragma once

#include "engine/boundaries.hpp"
#include "engine/contact_law.hpp"
#include "engine/neighbour_list.hpp"
#include "engine/particles.hpp"
#include "engine/scatter_plan.hpp"

#include <cstdint>
#include <istream>
#include <ostream>
#include <span>
#include <string>
#include <vector>

namespace dem::engine {

struct SimulationConfig {
    ContactParams contact;
    Vec3 gravity{0, 0, -1};
    Domain domain;
    std::vector<Wall> walls;
    double dt = 1e-3;
    NeighbourSettings neighbour;
    // An overlap beyond this fraction of R_i + R_j (or of R for a wall) is a numerical blow-up.
    double max_overlap_fraction = 0.5;
    int threads = 0; // 0: OpenMP's default (all cores)
};

// Contact forces of a state, for the results (the step does not keep them per pair).
struct PairContactForce {
    std::uint32_t first, second; // local indices as in the neighbour list (second may be a ghost)
    Vec3 force;                  // on first
};
struct WallContactForce {
    std::uint32_t sphere, wall; // local sphere index, index into the walls
    Vec3 force;                 // of the wall on the sphere
};
struct ContactForceList {
    std::vector<PairContactForce> pairs; // the listed pairs in contact, in list order
    std::vector<WallContactForce> walls;
};

class Simulation {
public:
    // Takes the spheres (owned, at rest or with velocities) and computes the initial forces.
    Simulation(Particles particles, SimulationConfig config);

    void step();
    // n steps, as n calls of step() would make them (the same bits), with fewer passes over the
    // spheres; stops early after a step that blew up (see blow_up()).
    void run_steps(std::int64_t n);
    // Forces and torques at the current positions and velocities; advances the springs by one
    // dt (part of the step; public for tests).
    void compute_forces();
    // The force of every contact at the current state (positions, velocities, springs): the
    // step's law with the springs read but not advanced. Changes nothing. After a step this
    // differs from the step's own forces only by the velocities (v at the full step here, at the
    // half step in the step's force computation).
    ContactForceList evaluate_contact_forces() const;
    // The forces the next step's law gives at the current state with the springs' increment
    // dt v_t included and the Coulomb cap applied, nothing stored: a contact whose tangential
    // force is at mu F_n here slides in that step.
    ContactForceList trial_contact_forces() const;

    // Loads that change with time (engine/loads.cpp), for the stages of engine/protocol.
    // Gravity (a tilt turns it, a tap modulates it): the forces of the next force computation
    // use it. Fixed spheres that no pair touches, whose force is kept as their weight between
    // scatter plans, get the new weight at once.
    void set_gravity(const Vec3& gravity);
    // A wall added to the boundaries (a piston); its pairs are listed at the next step's
    // neighbour build. Returns its index.
    std::size_t add_wall(const Wall& wall);
    // The wall translates at `velocity` from the next step on (its point advances by dt v a
    // step, and its contacts see the velocity); the neighbour list is rebuilt when it has moved
    // more than half the skin since the last build.
    void set_wall_velocity(std::size_t wall, const Vec3& velocity);
    // The force of one wall on the spheres at the current state (springs read, not advanced),
    // summed in list order: the same bits for any thread count.
    Vec3 wall_force(std::size_t wall) const;
    // Affine deformation of the periodic cell at true strain rate `rate` (d ln L / dt per axis;
    // negative compresses) from the next step on: each step the cell and every centre (fixed
    // ones too) are scaled about the domain's lower corner by exp(rate dt); velocities are kept
    // (they are relative to the affine flow). An axis with a rate must be periodic.
    void set_cell_strain_rate(const Vec3& rate);

    const Particles& particles() const noexcept { return p_; }
    Particles& particles() noexcept { return p_; }
    const NeighbourList& neighbours() const noexcept { return nl_; }
    const SimulationConfig& config() const noexcept { return cfg_; }

    std::int64_t step_count() const noexcept { return step_; }
    double time() const noexcept { return time_; }
    // Largest overlap at the last force computation, as a fraction of the smallest R_i + R_j
    // (of R for a wall).
    double max_overlap_fraction() const noexcept { return max_overlap_; }
    // Empty while the run is sane; else why it blew up (NaN, runaway overlap).
    const std::string& blow_up() const noexcept { return blow_up_; }

    // Energy stored in the normal springs, sum of 2/5 k_n xi^{5/2} over sphere and wall contacts.
    double normal_elastic_energy() const;
    // Contacts with overlap > 0 per owned sphere (with spheres, fixed ones included, and walls).
    std::vector<int> contact_counts() const;
    // Frees what only the step needs and makes again when it runs (the neighbour build's scratch,
    // the pairs' effective masses): for the analysis after the last step.
    void release_build_buffers() noexcept {
        nl_.release_scratch();
        plan_.m_eff = {};
    }
    // Checks positions and velocities for NaN/inf (O(N); call at check intervals).
    void check_finite();
    // Forces a neighbour rebuild at the next step (for tests of history carry-over).
    void force_rebuild_next_step() noexcept { force_rebuild_ = true; }
    // Makes a new scatter plan for the same list at the next force computation, as an imbalance
    // of the ranges would (for tests of those plans).
    void force_replan_next_step() noexcept { force_replan_ = true; }
    // The complete dynamic state (spheres in local order, ghosts, neighbour list with springs,
    // clock), so that a restored run continues bit for bit as the uninterrupted one would.
    void save_state(std::ostream& out) const;
    // Replaces the state with one saved by save_state under the same configuration.
    void restore_state(std::istream& in);

private:
    void kick(double half_dt);
    void find_mobile_end();
    template <int kicks, bool with_drift>
    bool integrate(double half_dt);
    // part(r, lo, hi) for each part r of the mobile spheres, on its thread; part(all_parts, 0,
    // mobile_end_) when they are not split.
    template <class Part>
    int for_mobile_parts(Part&& part);
    static constexpr int all_parts = -1;
    // Writes the halo copies of part `part`'s spheres (all_parts: of every part).
    void write_halo(int part);
    void read_ahead(std::span<const ScatterPlan::RemoteSphere> spheres) const;
    ContactForceList contact_forces(double spring_dt) const;
    // `kicks` half kicks, then the drift; true when the neighbour list must be rebuilt.
    template <int kicks>
    bool kick_and_drift(double half_dt);

    // Moves the walls that have a velocity and deforms the cell by one step; true when the
    // neighbour list must be rebuilt for it.
    bool move_boundaries();
    // A neighbour build (and what depends on it: the mobile range, the walls' points at build).
    void rebuild();

    Particles p_;
    SimulationConfig cfg_;
    NeighbourList nl_;
    std::int64_t step_ = 0;
    double time_ = 0;
    double max_overlap_ = 0;
    double min_radius_ = 1;
    std::string blow_up_;
    bool force_rebuild_ = false;
    bool force_replan_ = false;
    ScatterPlan plan_;
    std::size_t mobile_end_ = 0; // one past the last mobile sphere (mobile ones come first)
    bool mobile_first_ = false;  // no fixed sphere below mobile_end_
    std::vector<Vec3> wall_point_at_build_; // per wall, its point at the last build
    bool walls_move_ = false;               // some wall has a velocity
    Vec3 cell_rate_;                        // d ln L / dt per axis
    Vec3 cell_step_scale_{1, 1, 1};         // exp(rate dt): the scaling of one step
    bool deforming_ = false;
};

} // namespace dem::engine
