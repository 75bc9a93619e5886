// Coefficient of restitution of the paper's damped Hertz contact and its inverse.
//
// m_eff x'' = -k_n x^{3/2} - gamma_n x^{1/2} x'  (x: overlap, force clamped at 0), x(0) = 0,
// x'(0) = v. With X = (m_eff v^2 / k_n)^{2/5} and T = X / v this becomes
// x'' = -x^{3/2} - beta x^{1/2} x', x'(0) = 1, with
//     beta = gamma_n m_eff^{-2/5} k_n^{-3/5} v^{1/5},
// so e depends on the parameters only through beta, and 1 - e grows with v like v^{1/5}.
#pragma once

namespace dem::engine {

// e(beta): the dimensionless problem integrated with RK4 until the spheres separate.
double restitution_for_beta(double beta);

// The gamma_n that gives restitution e (0 < e <= 1) at impact speed v for k_n and m_eff.
double gamma_n_for_restitution(double e, double v, double k_n, double m_eff);

// Restitution of the contact law at impact speed v.
double restitution_coefficient(double gamma_n, double v, double k_n, double m_eff);

// Duration of an undamped Hertz collision with maximum overlap x_max:
// t_c = 2 (x_max / v) * integral_0^1 du / sqrt(1 - u^{5/2}) = 3.2906 sqrt(m_eff / k_n)
// x_max^{-1/4}.
double hertz_contact_time_at_overlap(double x_max, double k_n, double m_eff);
// Maximum overlap of an undamped Hertz collision at impact speed v: (5 m_eff v^2 / (4 k_n))^{2/5}.
double hertz_max_overlap(double v, double k_n, double m_eff);

} // namespace dem::engine
