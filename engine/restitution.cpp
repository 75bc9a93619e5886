#include "engine/restitution.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace dem::engine {

namespace {
// Dimensionless acceleration, with the force clamped at 0 (no attraction).
double accel(double x, double v, double beta) {
    if (x <= 0)
        return 0;
    const double s = std::sqrt(x);
    return -std::max(0.0, s * (x + beta * v));
}
} // namespace

double restitution_for_beta(double beta) {
    if (beta <= 0)
        return 1.0;
    double x = 0, v = 1;
    const double h = 5e-5;
    for (int it = 0; it < 10'000'000; ++it) {
        const double k1x = v, k1v = accel(x, v, beta);
        const double k2x = v + 0.5 * h * k1v, k2v = accel(x + 0.5 * h * k1x, k2x, beta);
        const double k3x = v + 0.5 * h * k2v, k3v = accel(x + 0.5 * h * k2x, k3x, beta);
        const double k4x = v + h * k3v, k4v = accel(x + h * k3x, k4x, beta);
        const double xn = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
        const double vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
        if (vn < 0 && (xn <= 0 || accel(xn, vn, beta) == 0.0))
            return -vn; // separated, or the clamped force is zero and stays zero
        x = xn;
        v = vn;
    }
    throw std::runtime_error("restitution: collision did not end");
}

double restitution_coefficient(double gamma_n, double v, double k_n, double m_eff) {
    const double beta = gamma_n * std::pow(m_eff, -0.4) * std::pow(k_n, -0.6) * std::pow(v, 0.2);
    return restitution_for_beta(beta);
}

double gamma_n_for_restitution(double e, double v, double k_n, double m_eff) {
    if (!(e > 0 && e <= 1))
        throw std::invalid_argument("restitution must be in (0, 1]");
    if (e == 1)
        return 0;
    double lo = 0, hi = 1;
    while (restitution_for_beta(hi) > e) {
        lo = hi;
        hi *= 2;
        if (hi > 1e6)
            throw std::invalid_argument("restitution too small to reach");
    }
    for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        (restitution_for_beta(mid) > e ? lo : hi) = mid;
    }
    const double beta = 0.5 * (lo + hi);
    return beta * std::pow(m_eff, 0.4) * std::pow(k_n, 0.6) * std::pow(v, -0.2);
}

double hertz_max_overlap(double v, double k_n, double m_eff) {
    return std::pow(1.25 * m_eff * v * v / k_n, 0.4);
}

double hertz_contact_time_at_overlap(double x_max, double k_n, double m_eff) {
    // 2 * (2/5) B(2/5, 1/2) * sqrt(5/4) = 3.29058...
    const double c =
        2.0 * 0.4 * std::tgamma(0.4) * std::tgamma(0.5) / std::tgamma(0.9) * std::sqrt(1.25);
    return c * std::sqrt(m_eff / k_n) * std::pow(x_max, -0.25);
}

} // namespace dem::engine
