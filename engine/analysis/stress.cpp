#include "engine/analysis/stress.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace dem::engine::analysis {

namespace {

void check_sizes(const ContactList& contacts, const std::vector<Vec3>& force, const char* what) {
    if (force.size() != contacts.size())
        throw std::invalid_argument(std::string(what) + ": " + std::to_string(force.size()) +
                                    " forces for " + std::to_string(contacts.size()) + " contacts");
}

// t += scale f (x) arm
void add_outer(Tensor3& t, const Vec3& f, const Vec3& arm, double scale) {
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
            t[3 * static_cast<std::size_t>(a) + static_cast<std::size_t>(b)] +=
                scale * f[a] * arm[b];
}

Tensor3 symmetric(const Tensor3& t) {
    Tensor3 s{};
    for (std::size_t a = 0; a < 3; ++a)
        for (std::size_t b = 0; b < 3; ++b)
            s[3 * a + b] = 0.5 * (t[3 * a + b] + t[3 * b + a]);
    return s;
}

} // namespace

void stress_invariants(const Tensor3& sigma, double& pressure, double& q) {
    const Tensor3 s = symmetric(sigma);
    pressure = (s[0] + s[4] + s[8]) / 3.0;
    double ss = 0;
    for (std::size_t a = 0; a < 3; ++a)
        for (std::size_t b = 0; b < 3; ++b) {
            const double d = s[3 * a + b] - (a == b ? pressure : 0.0);
            ss += d * d;
        }
    q = std::sqrt(1.5 * ss);
}

StressResult love_weber_stress(const PackingView& packing, const ContactList& contacts,
                               const std::vector<Vec3>& force,
                               const std::vector<std::uint8_t>& mask, double volume) {
    check_view(packing, "love_weber_stress");
    check_contacts(contacts, packing.size(), "love_weber_stress");
    check_sizes(contacts, force, "love_weber_stress");
    StressResult out;
    out.volume = volume;
    auto inside = [&](std::int64_t s) {
        return s >= 0 && static_cast<std::size_t>(s) < mask.size() &&
               mask[static_cast<std::size_t>(s)] != 0;
    };
    Tensor3 sum{};
    for (std::size_t c = 0; c < contacts.size(); ++c) {
        const bool in_i = inside(contacts.i[c]);
        const bool in_j = !contacts.is_wall(c) && inside(contacts.j[c]);
        if (!in_i && !in_j)
            continue;
        ++out.n_contacts;
        const Vec3& f = force[c]; // on i
        if (in_i && in_j) {
            add_outer(sum, f, contacts.branch[c], 1.0); // -f (x) (x_c - x_i) - (-f) (x) (x_c - x_j)
            continue;
        }
        const auto i = static_cast<std::size_t>(contacts.i[c]);
        if (in_i) {
            add_outer(sum, f, contacts.point[c] - packing.position[i], -1.0);
        } else {
            // Only j counts: the force on j is -f, its arm x_c - x_j = (x_c - x_i) + branch.
            const Vec3 arm_j = contacts.point[c] - packing.position[i] + contacts.branch[c];
            add_outer(sum, f, arm_j, 1.0);
        }
    }
    if (volume > 0)
        for (double& v : sum)
            v /= volume;
    else
        sum = Tensor3{};
    out.sigma_raw = sum;
    out.sigma = symmetric(sum);
    stress_invariants(out.sigma, out.pressure, out.q);
    return out;
}

std::vector<Tensor3> per_sphere_stress(const PackingView& packing, const ContactList& contacts,
                                       const std::vector<Vec3>& force, double phi) {
    check_view(packing, "per_sphere_stress");
    check_contacts(contacts, packing.size(), "per_sphere_stress");
    check_sizes(contacts, force, "per_sphere_stress");
    if (!(phi > 0) || phi > 1)
        throw std::invalid_argument("per_sphere_stress: phi must be in (0, 1]");
    const std::size_t n = packing.size();
    std::vector<Tensor3> t(n, Tensor3{});
    for (std::size_t c = 0; c < contacts.size(); ++c) {
        const auto i = static_cast<std::size_t>(contacts.i[c]);
        const Vec3 arm_i = contacts.point[c] - packing.position[i];
        add_outer(t[i], force[c], arm_i, -1.0);
        if (!contacts.is_wall(c)) {
            const auto j = static_cast<std::size_t>(contacts.j[c]);
            add_outer(t[j], force[c], arm_i + contacts.branch[c], 1.0);
        }
    }
    for (std::size_t i = 0; i < n; ++i) {
        const double r = packing.radius[i];
        const double vi = 4.0 / 3.0 * std::numbers::pi * r * r * r / phi;
        for (double& v : t[i])
            v /= vi;
        t[i] = symmetric(t[i]);
    }
    return t;
}

} // namespace dem::engine::analysis
