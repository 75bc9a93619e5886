// The contact law of the paper (Delaney et al., "Virtual experiments on complex materials"),
// as free functions over a plain parameter struct. Reduced units: d = 1, m = 1, g = 1.
//
// For a contact with unit normal n (pointing from the other body to this one), overlap xi > 0,
// relative velocity v of this body's surface against the other's at the contact point, and
// effective mass m_eff = m_i m_j / (m_i + m_j) (m_i for a wall):
//
//   normal (paper eq. 1 plus its viscoelastic term):
//       F_n = k_n xi^{3/2} - gamma_n xi^{1/2} v_n,   v_n = v . n  (> 0 when separating)
//   i.e. the damping opposes the normal relative velocity (the paper's "-gamma_n xi^{1/2} xi_dot
//   with xi_dot the normal velocity"). F_n is clamped at 0: contacts never attract.
//
//   tangential (paper eq. 2, Cundall-Strack with history):
//       xi_t += v_t dt, then xi_t is projected onto the current tangent plane
//       F_t = -k_t xi^{1/2} xi_t - D,   D = gamma_t v_t               ("viscous", the paper's)
//                                   or D = gamma_t m_eff xi^{1/2} v_t  ("hertzian", LAMMPS's)
//       Coulomb: if |F_t| > mu F_n the contact slides: F_t is scaled to mu F_n and xi_t is
//       rescaled so that the spring alone gives that force with the same damping,
//       xi_t = -(F_t + D) / (k_t xi^{1/2}).
//
// The torque on a sphere of radius R from the tangential force is -R n x F_t (lever arm R, as in
// LAMMPS's gran/hertz/history, so that the two codes integrate the same equations).
#pragma once

#include "engine/vec3.hpp"

#include <algorithm>
#include <cmath>

namespace dem::engine {

enum class TangentialDamping { viscous, hertzian };

struct ContactParams {
    double k_n = 1e5;    // Hertz stiffness: F_n = k_n xi^{3/2}
    double k_t = 4e4;    // tangential stiffness: F_t = -k_t xi^{1/2} xi_t
    double mu = 0.4;     // Coulomb friction coefficient
    double gamma_n = 50; // normal viscoelastic damping, F = -gamma_n xi^{1/2} v_n
    double gamma_t = 2;  // tangential damping (see TangentialDamping)
    TangentialDamping tangential_damping = TangentialDamping::viscous;
};

struct ContactForce {
    Vec3 force;     // total force on this body (normal + tangential)
    Vec3 n_x_ft;    // n x F_t: the torque on a body of radius R is -R * n_x_ft
    double f_n = 0; // magnitude of the (clamped) normal force
};

// The three pieces of the law, which contact_force composes.

// Normal: Hertz with its viscoelastic damping, clamped at 0 (contacts never attract).
inline double normal_force(const ContactParams& p, double xi, double sqrt_xi, double v_n) noexcept {
    return std::max(0.0, sqrt_xi * (p.k_n * xi - p.gamma_n * v_n));
}

// Tangential damping: the coefficient of v_t in D, gamma_t ("viscous") or gamma_t m_eff xi^{1/2}
// ("hertzian").
inline double tangential_damping(const ContactParams& p, double m_eff, double sqrt_xi) noexcept {
    return p.tangential_damping == TangentialDamping::viscous ? p.gamma_t
                                                              : p.gamma_t * m_eff * sqrt_xi;
}

// Coulomb's cap on the trial force f_t = -(k_t_eff spring + d): beyond mu F_n (f_max) the contact
// slides, f_t is scaled to f_max and the history becomes the spring that gives that force with
// the same damping; otherwise both stay as they are, bit for bit. Selects only, no branches.
inline void coulomb_cap(double f_max, double k_t_eff, const Vec3& d, const Vec3& spring, Vec3& f_t,
                        Vec3& xi_t) noexcept {
    const double ft2 = norm2(f_t);
    const bool slides = ft2 > f_max * f_max;
    f_t *= slides ? f_max / std::sqrt(ft2) : 1.0;
    const double inv_k = k_t_eff > 0 ? 1.0 / k_t_eff : 0.0;
    const Vec3 slid = -inv_k * (f_t + d);
    xi_t.x = slides ? slid.x : spring.x;
    xi_t.y = slides ? slid.y : spring.y;
    xi_t.z = slides ? slid.z : spring.z;
}

// Normal force magnitude alone (used by analytic helpers and the restitution solver).
inline double hertz_normal_force(const ContactParams& p, double xi, double v_n) noexcept {
    return normal_force(p, xi, std::sqrt(xi), v_n);
}

// Full contact force; updates the tangential history xi_t in place. Written without branches
// (selects only) so that the pair loop vectorises.
inline ContactForce contact_force(const ContactParams& p, const Vec3& n, double xi, const Vec3& v,
                                  double m_eff, double dt, Vec3& xi_t) noexcept {
    const double sqrt_xi = std::sqrt(xi);
    const double v_n = dot(v, n);
    const double f_n = normal_force(p, xi, sqrt_xi, v_n);
    const Vec3 v_t = v - v_n * n;

    // Spring history: integrate, then keep it in the current tangent plane.
    Vec3 spring = xi_t + dt * v_t;
    spring -= dot(spring, n) * n;

    const double k_t_eff = p.k_t * sqrt_xi;
    const Vec3 d = tangential_damping(p, m_eff, sqrt_xi) * v_t;
    Vec3 f_t = -(k_t_eff * spring + d);
    coulomb_cap(p.mu * f_n, k_t_eff, d, spring, f_t, xi_t);
    return {f_n * n + f_t, cross(n, f_t), f_n};
}

} // namespace dem::engine
