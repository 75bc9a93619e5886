// Contacts of a packing, their static forces, the contact number and the force distribution.
#pragma once

#include "engine/analysis/region.hpp"
#include "engine/contact_law.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace dem::engine::analysis {

// One entry per contact: sphere-sphere pairs first, ordered by (i, j), then sphere-wall
// contacts ordered by (i, wall).
//  - pair: i < j, wall = -1; normal = (x_i - x_j) / |x_i - x_j| (from j to i, the engine's
//    convention: the force on i is along +normal), branch = x_i - x_j (j's nearest periodic
//    image), overlap = R_i + R_j - |x_i - x_j|, point = the middle of the overlap region on the
//    line of centres, x_j + (R_j - overlap / 2) normal (the midpoint of centres when R_i = R_j).
//  - wall: j = -1, wall = index into engine::make_walls(container); normal = from the wall
//    surface to the centre (engine::wall_gap), branch = x_i - point, overlap = R_i - gap,
//    point = the foot of the centre on the wall surface, x_i - gap * normal.
struct ContactList {
    std::vector<std::int64_t> i, j;
    std::vector<int> wall;
    std::vector<Vec3> point, normal, branch;
    std::vector<double> overlap;
    std::size_t n_pairs = 0; // entries [0, n_pairs) are pairs, the rest wall contacts

    std::size_t size() const noexcept { return i.size(); }
    bool is_wall(std::size_t c) const noexcept { return wall[c] >= 0; }
};

// Throws std::invalid_argument unless the list's arrays have one entry per contact and every
// sphere index is below n_spheres (a list made for another packing).
void check_contacts(const ContactList& contacts, std::size_t n_spheres, const char* what);

// Every contact with overlap > -gap_tolerance (gap_tolerance = 0: strict overlap xi > 0; a
// positive tolerance also lists nearly touching pairs, with overlap <= 0 and no force). Uses the
// packing's radii, the walls of engine::make_walls(container) and the periodic axes of
// engine::make_domain(container) (minimum image). O(N) with a cell list.
ContactList find_contacts(const PackingView& packing, const Container& container,
                          double gap_tolerance = 0);

// Static contact forces on sphere i (from j or the wall) of each contact.
struct ContactForces {
    std::vector<double> normal;   // f_n = k_n xi^{3/2} (0 when xi <= 0): the Hertz static part
    std::vector<Vec3> tangential; // as passed in (zero when none was given)
    std::vector<Vec3> force;      // f_n normal + tangential
};

// The static normal force of an overlap xi: k_n xi^{3/2}, 0 when xi <= 0 (see contact_forces).
inline double static_normal_force(const ContactParams& params, double xi) noexcept {
    return xi > 0 ? hertz_normal_force(params, xi, 0.0) : 0.0;
}

// Normal force of the engine's law at rest: the damping term -gamma_n xi^{1/2} v_n vanishes
// when the spheres are at rest, so f_n = k_n xi^{3/2}. `tangential` holds the tangential force
// on i of each contact (from the engine's history springs), or is empty for none. Throws
// std::invalid_argument when it is neither empty nor one per contact.
ContactForces contact_forces(const ContactList& contacts, const ContactParams& params,
                             const std::vector<Vec3>& tangential = {});

inline constexpr int coordination_histogram_max = 20;

struct Coordination {
    std::vector<int> per_sphere; // sphere-sphere contacts of each sphere
    std::vector<int> walls;      // wall contacts of each sphere
    double mean_mobile = 0;      // mean per_sphere over mobile spheres (0 when none)
    double mean_interior = 0;    // mean per_sphere over the interior mask (0 when none)
    std::size_t n_mobile = 0, n_interior = 0;
    // histogram[k]: spheres with k sphere-sphere contacts, k = 0..20 (the last bin holds >= 20)
    std::array<std::int64_t, coordination_histogram_max + 1> histogram_mobile{},
        histogram_interior{};
};

// Contact numbers from a contact list: contacts with overlap > -gap_tolerance count (default 0:
// strict overlap, so a list made with a gap tolerance gives the same numbers as a strict one;
// pass the list's tolerance to count the near contacts too). `interior_mask` may be empty.
Coordination coordination(const PackingView& packing, const ContactList& contacts,
                          const std::vector<std::uint8_t>& interior_mask, double gap_tolerance = 0);

// A contact is "in" a mask when every sphere it touches is (a wall contact: its sphere).
std::vector<std::uint8_t> contacts_in(const ContactList& contacts,
                                      const std::vector<std::uint8_t>& mask);

// P(f / <f>) of the normal forces of the selected contacts with f > 0 (selection empty: all):
// a probability density over `bins` bins on [0, x_max] (sum P dx = fraction below x_max).
struct ForceDistribution {
    std::vector<double> x, p; // bin centres of f / <f>, density
    double mean = 0;          // <f>
    std::size_t count = 0;    // forces used
    std::size_t above = 0;    // of them with f / <f> > x_max
};
ForceDistribution force_distribution(const std::vector<double>& normal_force,
                                     const std::vector<std::uint8_t>& selection, int bins = 50,
                                     double x_max = 5);

} // namespace dem::engine::analysis
