// Measurements of a simulation's contacts: the elastic energy of the normal springs and the
// contact count of each sphere.
#include "engine/simulation.hpp"

#include <cmath>

namespace dem::engine {

double Simulation::normal_elastic_energy() const {
    double e = 0;
    const double k = cfg_.contact.k_n;
    for (std::size_t q = 0; q < nl_.first.size(); ++q) {
        const std::uint32_t i = nl_.first[q], j = nl_.second[q];
        const double xi = p_.radius[i] + p_.radius[j] - norm(p_.position[i] - p_.position[j]);
        if (xi > 0)
            e += 0.4 * k * xi * xi * std::sqrt(xi);
    }
    for (std::size_t q = 0; q < nl_.wall_sphere.size(); ++q) {
        const std::uint32_t i = nl_.wall_sphere[q];
        const double xi =
            p_.radius[i] - wall_gap(cfg_.walls[nl_.wall_index[q]], p_.position[i]).distance;
        if (xi > 0)
            e += 0.4 * k * xi * xi * std::sqrt(xi);
    }
    return e;
}

std::vector<int> Simulation::contact_counts() const {
    std::vector<int> c(p_.n_owned, 0);
    for (std::size_t q = 0; q < nl_.first.size(); ++q) {
        const std::uint32_t i = nl_.first[q], j = nl_.second[q];
        if (norm(p_.position[i] - p_.position[j]) < p_.radius[i] + p_.radius[j]) {
            ++c[i];
            ++c[p_.owner_of(j)];
        }
    }
    for (std::size_t q = 0; q < nl_.wall_sphere.size(); ++q) {
        const std::uint32_t i = nl_.wall_sphere[q];
        if (wall_gap(cfg_.walls[nl_.wall_index[q]], p_.position[i]).distance < p_.radius[i])
            ++c[i];
    }
    return c;
}

} // namespace dem::engine
