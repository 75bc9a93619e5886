#include "engine/analysis/contacts.hpp"

#include "engine/analysis/cell_grid.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <tuple>

namespace dem::engine::analysis {

namespace {

void push(ContactList& c, std::int64_t i, std::int64_t j, int wall, const Vec3& point,
          const Vec3& normal, const Vec3& branch, double overlap) {
    c.i.push_back(i);
    c.j.push_back(j);
    c.wall.push_back(wall);
    c.point.push_back(point);
    c.normal.push_back(normal);
    c.branch.push_back(branch);
    c.overlap.push_back(overlap);
}

} // namespace

void check_contacts(const ContactList& c, std::size_t n_spheres, const char* what) {
    const std::size_t m = c.i.size();
    bool ok = c.j.size() == m && c.wall.size() == m && c.point.size() == m &&
              c.normal.size() == m && c.branch.size() == m && c.overlap.size() == m &&
              c.n_pairs <= m;
    for (std::size_t k = 0; ok && k < m; ++k)
        ok = c.i[k] >= 0 && static_cast<std::size_t>(c.i[k]) < n_spheres &&
             (c.wall[k] >= 0 || (c.j[k] >= 0 && static_cast<std::size_t>(c.j[k]) < n_spheres));
    if (!ok)
        throw std::invalid_argument(std::string(what) +
                                    ": the contact list does not fit this packing of " +
                                    std::to_string(n_spheres) + " spheres");
}

ContactList find_contacts(const PackingView& packing, const Container& container,
                          double gap_tolerance) {
    check_view(packing, "find_contacts");
    if (!(gap_tolerance >= 0) || !std::isfinite(gap_tolerance))
        throw std::invalid_argument("find_contacts: gap_tolerance must be finite and >= 0");
    ContactList out;
    const std::size_t n = packing.size();
    if (n == 0)
        return out;
    double r_max = 0;
    for (std::size_t i = 0; i < n; ++i)
        r_max = std::max(r_max, packing.radius[i]);
    const double cutoff = 2 * r_max + gap_tolerance;
    if (cutoff > 0) {
        const detail::CellGrid grid(packing.position, make_domain(container), cutoff, 1);
        struct Near {
            std::size_t j;
            Vec3 xj;
            double d2;
        };
        std::vector<Near> near;
        for (std::size_t i = 0; i < n; ++i) {
            near.clear();
            const Vec3 xi = grid.wrapped(i);
            const double ri = packing.radius[i];
            grid.for_each_near(i, [&](std::size_t j, const Vec3& xj) {
                if (j <= i)
                    return;
                const double reach = ri + packing.radius[j] + gap_tolerance;
                const double d2 = norm2(xi - xj);
                if (d2 > 0 && d2 < reach * reach)
                    near.push_back({j, xj, d2});
            });
            // Deterministic order: by j, then by image (nearest first).
            std::sort(near.begin(), near.end(), [](const Near& a, const Near& b) {
                return std::tie(a.j, a.d2) < std::tie(b.j, b.d2);
            });
            for (const Near& m : near) {
                const double d = std::sqrt(m.d2);
                const double rj = packing.radius[m.j];
                const Vec3 branch = xi - m.xj;
                const Vec3 normal = (1.0 / d) * branch;
                const double overlap = ri + rj - d;
                // Contact point in the input frame of sphere i (unwrapped positions kept).
                const Vec3 point = packing.position[i] - (ri - 0.5 * overlap) * normal;
                push(out, static_cast<std::int64_t>(i), static_cast<std::int64_t>(m.j), -1, point,
                     normal, branch, overlap);
            }
        }
    }
    out.n_pairs = out.i.size();

    const std::vector<Wall> walls = make_walls(container);
    for (std::size_t i = 0; i < n; ++i) {
        const Vec3& x = packing.position[i];
        for (std::size_t w = 0; w < walls.size(); ++w) {
            const WallGap gap = wall_gap(walls[w], x);
            const double overlap = packing.radius[i] - gap.distance;
            if (!(overlap > -gap_tolerance) || norm2(gap.normal) == 0)
                continue;
            const Vec3 point = x - gap.distance * gap.normal;
            push(out, static_cast<std::int64_t>(i), -1, static_cast<int>(w), point, gap.normal,
                 x - point, overlap);
        }
    }
    return out;
}

ContactForces contact_forces(const ContactList& contacts, const ContactParams& params,
                             const std::vector<Vec3>& tangential) {
    const std::size_t m = contacts.size();
    if (!tangential.empty() && tangential.size() != m)
        throw std::invalid_argument("contact_forces: " + std::to_string(tangential.size()) +
                                    " tangential forces for " + std::to_string(m) + " contacts");
    ContactForces f;
    f.normal.resize(m);
    f.tangential.assign(m, Vec3{});
    f.force.resize(m);
    for (std::size_t c = 0; c < m; ++c) {
        f.normal[c] = static_normal_force(params, contacts.overlap[c]);
        if (!tangential.empty())
            f.tangential[c] = tangential[c];
        f.force[c] = f.normal[c] * contacts.normal[c] + f.tangential[c];
    }
    return f;
}

Coordination coordination(const PackingView& packing, const ContactList& contacts,
                          const std::vector<std::uint8_t>& interior_mask, double gap_tolerance) {
    check_view(packing, "coordination");
    check_contacts(contacts, packing.size(), "coordination");
    const std::size_t n = packing.size();
    Coordination z;
    z.per_sphere.assign(n, 0);
    z.walls.assign(n, 0);
    for (std::size_t c = 0; c < contacts.size(); ++c) {
        if (!(contacts.overlap[c] > -gap_tolerance))
            continue;
        const auto i = static_cast<std::size_t>(contacts.i[c]);
        if (contacts.is_wall(c)) {
            ++z.walls[i];
        } else {
            ++z.per_sphere[i];
            ++z.per_sphere[static_cast<std::size_t>(contacts.j[c])];
        }
    }
    std::int64_t sum_mobile = 0, sum_interior = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const int k = std::min(z.per_sphere[i], coordination_histogram_max);
        const auto bin = static_cast<std::size_t>(k);
        if (!packing.is_fixed(i)) {
            ++z.n_mobile;
            sum_mobile += z.per_sphere[i];
            ++z.histogram_mobile[bin];
        }
        if (i < interior_mask.size() && interior_mask[i]) {
            ++z.n_interior;
            sum_interior += z.per_sphere[i];
            ++z.histogram_interior[bin];
        }
    }
    if (z.n_mobile > 0)
        z.mean_mobile = static_cast<double>(sum_mobile) / static_cast<double>(z.n_mobile);
    if (z.n_interior > 0)
        z.mean_interior = static_cast<double>(sum_interior) / static_cast<double>(z.n_interior);
    return z;
}

std::vector<std::uint8_t> contacts_in(const ContactList& contacts,
                                      const std::vector<std::uint8_t>& mask) {
    std::vector<std::uint8_t> in(contacts.size(), 0);
    auto inside = [&](std::int64_t s) {
        return s >= 0 && static_cast<std::size_t>(s) < mask.size() &&
               mask[static_cast<std::size_t>(s)] != 0;
    };
    for (std::size_t c = 0; c < contacts.size(); ++c)
        in[c] = inside(contacts.i[c]) && (contacts.is_wall(c) || inside(contacts.j[c])) ? 1 : 0;
    return in;
}

ForceDistribution force_distribution(const std::vector<double>& normal_force,
                                     const std::vector<std::uint8_t>& selection, int bins,
                                     double x_max) {
    if (bins < 1 || !(x_max > 0))
        throw std::invalid_argument("force_distribution: bins must be >= 1 and x_max > 0");
    if (!selection.empty() && selection.size() != normal_force.size())
        throw std::invalid_argument("force_distribution: selection size differs from forces");
    ForceDistribution d;
    const auto nb = static_cast<std::size_t>(bins);
    const double dx = x_max / bins;
    d.x.resize(nb);
    d.p.assign(nb, 0.0);
    for (std::size_t k = 0; k < nb; ++k)
        d.x[k] = (static_cast<double>(k) + 0.5) * dx;
    double sum = 0;
    for (std::size_t c = 0; c < normal_force.size(); ++c)
        if ((selection.empty() || selection[c]) && normal_force[c] > 0) {
            sum += normal_force[c];
            ++d.count;
        }
    if (d.count == 0)
        return d;
    d.mean = sum / static_cast<double>(d.count);
    std::vector<std::int64_t> counts(nb, 0);
    for (std::size_t c = 0; c < normal_force.size(); ++c) {
        if (!((selection.empty() || selection[c]) && normal_force[c] > 0))
            continue;
        const double x = normal_force[c] / d.mean;
        if (x > x_max) {
            ++d.above;
            continue;
        }
        const double k = std::floor(x / dx);
        ++counts[static_cast<std::size_t>(std::clamp(k, 0.0, static_cast<double>(nb - 1)))];
    }
    for (std::size_t k = 0; k < nb; ++k)
        d.p[k] = static_cast<double>(counts[k]) / (static_cast<double>(d.count) * dx);
    return d;
}

} // namespace dem::engine::analysis
