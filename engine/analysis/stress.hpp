// Love-Weber stress of a packing (global over a region and per sphere), pressure and the
// deviatoric invariant. Sign: compression positive.
#pragma once

#include "engine/analysis/contacts.hpp"
#include "engine/analysis/region.hpp"

#include <array>
#include <cstddef>
#include <vector>

namespace dem::engine::analysis {

// Row-major 3x3: t[3 * a + b] = t_ab.
using Tensor3 = std::array<double, 9>;

struct StressResult {
    Tensor3 sigma{};            // symmetric part, compression positive
    Tensor3 sigma_raw{};        // before symmetrisation (its antisymmetric part measures imbalance)
    double pressure = 0;        // tr(sigma) / 3
    double q = 0;               // sqrt(3/2 s:s), s = sigma - pressure 1
    double volume = 0;          // V of the average
    std::size_t n_contacts = 0; // contacts that contributed (with a sphere in the mask)
};

// Pressure and q of a tensor (symmetrised first).
void stress_invariants(const Tensor3& sigma, double& pressure, double& q);

// Love-Weber average over the spheres whose centre is in `mask` (usually Interior::mask, with
// volume = Interior::volume):
//   sigma_ab = -(1/V) sum_{i in mask} sum_{c of i} f^c_a (x_c - x_i)_b
// with f^c the force on i at contact c and x_c the contact point. A sphere-sphere contact with
// both centres in the mask gives f_a l_b with l = x_i - x_j = the contact's branch vector and f
// the force on i (compression positive); one with a single centre in the mask gives only that
// sphere's arm to the contact point; a wall contact gives f on i times its arm to the wall
// point. `force` is ContactForces::force (one per contact).
StressResult love_weber_stress(const PackingView& packing, const ContactList& contacts,
                               const std::vector<Vec3>& force,
                               const std::vector<std::uint8_t>& mask, double volume);

// Per-sphere stress sigma_i = -(1/V_i) sum_{c of i} f^c (x) (x_c - x_i), symmetrised, with
// V_i = (4/3 pi R_i^3) / phi: the sphere's share of the volume when the local packing fraction
// is phi (pass the interior packing fraction). Spheres without contacts get 0.
std::vector<Tensor3> per_sphere_stress(const PackingView& packing, const ContactList& contacts,
                                       const std::vector<Vec3>& force, double phi);

} // namespace dem::engine::analysis
