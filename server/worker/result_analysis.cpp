#include "server/worker/result_analysis.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace dem::server {

namespace {

using engine::Vec3;
namespace an = engine::analysis;

std::uint64_t key(std::int64_t a, std::int64_t b) {
    return static_cast<std::uint64_t>(a) << 32 | static_cast<std::uint64_t>(b);
}

// The engine's force on the lower-id sphere of every contact it integrates (mobile pairs and
// pairs with a fixed sphere), and on the sphere of every wall contact, at the final state:
// sorted by key, for lookup (a flat array, a third of the memory of a hash map).
struct EngineForces {
    std::vector<std::pair<std::uint64_t, Vec3>> pair, wall;

    static const Vec3* find(const std::vector<std::pair<std::uint64_t, Vec3>>& v, std::uint64_t k) {
        auto it = std::lower_bound(v.begin(), v.end(), k,
                                   [](const auto& e, std::uint64_t x) { return e.first < x; });
        return it != v.end() && it->first == k ? &it->second : nullptr;
    }
};

EngineForces engine_forces(const engine::Simulation& sim) {
    EngineForces out;
    const auto& p = sim.particles();
    const engine::ContactForceList forces = sim.evaluate_contact_forces();
    out.pair.reserve(forces.pairs.size());
    for (const engine::PairContactForce& c : forces.pairs) {
        const std::int64_t a = p.id[c.first], b = p.id[c.second];
        out.pair.emplace_back(a < b ? key(a, b) : key(b, a), a < b ? c.force : -c.force);
    }
    out.wall.reserve(forces.walls.size());
    for (const engine::WallContactForce& c : forces.walls)
        out.wall.emplace_back(key(p.id[c.sphere], c.wall), c.force);
    const auto by_key = [](const auto& x, const auto& y) { return x.first < y.first; };
    std::sort(out.pair.begin(), out.pair.end(), by_key);
    std::sort(out.wall.begin(), out.wall.end(), by_key);
    return out;
}

// Position of the largest value of g in [lo, hi] (0 when the range is empty).
double peak(const an::RadialResult& g, double lo, double hi) {
    double best = -1, at = 0;
    for (std::size_t k = 0; k < g.r_centre.size(); ++k)
        if (g.r_centre[k] >= lo && g.r_centre[k] <= hi && g.g[k] > best) {
            best = g.g[k];
            at = g.r_centre[k];
        }
    return at;
}

// Rows of three doubles straight from the array (a Vec3 is three packed doubles): no copy of a
// list that can be the size of the contacts.
void write_vec3(H5File& h5, const std::string& path, const std::vector<Vec3>& v) {
    static_assert(sizeof(Vec3) == 3 * sizeof(double));
    h5.write_rows(path, v.empty() ? nullptr : &v.data()->x, v.size(), 3);
}

} // namespace

AnalysisResults analyse(const proto::AnalysisSpec& spec, const PreparedJob& job,
                        const engine::Simulation& sim, const std::vector<Vec3>& final_position,
                        const engine::Container& final_container) {
    AnalysisResults r;
    r.with_contacts = spec.contacts;
    r.with_stress = spec.stress;
    const std::size_t n = final_position.size();
    std::vector<double> radius(n);
    for (std::size_t i = 0; i < n; ++i)
        radius[i] = 0.5 * job.diameter[i];
    const an::PackingView initial{job.initial_position, radius, job.fixed};
    const an::PackingView relaxed{final_position, radius, job.fixed};
    const Vec3 g = job.config.gravity;

    r.interior_initial = an::interior(initial, job.container, spec.interior_margin, g);
    r.interior_final = an::interior(relaxed, final_container, spec.interior_margin, g);
    const int rdf_bins = static_cast<int>(spec.rdf.bins);
    const int nt_bins = static_cast<int>(spec.neighbours.bins);
    r.rdf_initial = an::radial_distribution(initial, job.container, r.interior_initial,
                                            spec.rdf.r_max, rdf_bins);
    r.rdf_final = an::radial_distribution(relaxed, final_container, r.interior_final,
                                          spec.rdf.r_max, rdf_bins);
    r.nt_initial = an::radial_distribution(initial, job.container, r.interior_initial,
                                           spec.neighbours.r_max, nt_bins);
    r.nt_final = an::radial_distribution(relaxed, final_container, r.interior_final,
                                         spec.neighbours.r_max, nt_bins);
    r.jump_initial = an::neighbour_jump(initial, job.container, r.interior_initial);
    r.jump_final = an::neighbour_jump(relaxed, final_container, r.interior_final);
    r.fraction_initial = an::packing_fraction(initial, r.interior_initial.region);
    r.fraction_final = an::packing_fraction(relaxed, r.interior_final.region);
    r.g_peaks = {peak(r.rdf_final, 0.9, 1.25), peak(r.rdf_final, 1.6, 1.85),
                 peak(r.rdf_final, 1.85, 2.2)};

    // Contacts with the engine's forces where it integrates them; between two fixed spheres
    // (and a fixed sphere and a wall) the static Hertz force of the overlap. The engine's forces
    // first: their evaluation's scratch is gone before the contact list is made.
    EngineForces ef = engine_forces(sim);
    r.contacts = an::find_contacts(relaxed, final_container);
    const std::size_t m = r.contacts.size();
    std::vector<Vec3> force(m);
    r.normal_force.resize(m);
    r.tangential_force.resize(m);
    r.from_dynamics.assign(m, 0);
    for (std::size_t c = 0; c < m; ++c) {
        Vec3 f = an::static_normal_force(job.config.contact, r.contacts.overlap[c]) *
                 r.contacts.normal[c];
        const Vec3* dynamic =
            r.contacts.is_wall(c)
                ? EngineForces::find(ef.wall, key(r.contacts.i[c], r.contacts.wall[c]))
                : EngineForces::find(ef.pair, key(r.contacts.i[c], r.contacts.j[c]));
        if (dynamic) {
            f = *dynamic;
            r.from_dynamics[c] = 1;
        }
        const Vec3& nrm = r.contacts.normal[c];
        force[c] = f;
        r.normal_force[c] = dot(f, nrm);
        r.tangential_force[c] = f - r.normal_force[c] * nrm;
    }
    ef = {}; // looked up; freed before the lists below
    r.coordination = an::coordination(relaxed, r.contacts, r.interior_final.mask);
    const std::vector<std::uint8_t> inside = an::contacts_in(r.contacts, r.interior_final.mask);
    r.force_distribution = an::force_distribution(r.normal_force, inside);
    if (spec.stress) {
        r.stress = an::love_weber_stress(relaxed, r.contacts, force, r.interior_final.mask,
                                         r.interior_final.volume);
        r.sphere_stress =
            an::per_sphere_stress(relaxed, r.contacts, force,
                                  r.fraction_final.fraction > 0 ? r.fraction_final.fraction : 0.64);
        r.sphere_pressure.resize(n);
        for (std::size_t i = 0; i < n; ++i) {
            double q = 0;
            an::stress_invariants(r.sphere_stress[i], r.sphere_pressure[i], q);
        }
    }
    return r;
}

nlohmann::json AnalysisResults::headline() const {
    auto jump_at = [](const an::NeighbourJump& j, double eps) {
        for (std::size_t k = 0; k < j.eps.size(); ++k)
            if (std::abs(j.eps[k] - eps) < 1e-12)
                return j.jump[k];
        return 0.0;
    };
    nlohmann::json h = {
        {"interior_spheres", interior_final.count},
        {"contact_number_mobile_spheres_only", coordination.mean_mobile},
        {"contact_number_interior", coordination.mean_interior},
        {"contacts", contacts.size()},
        {"packing_fraction_initial", fraction_initial.fraction},
        {"packing_fraction_final", fraction_final.fraction},
        {"neighbour_jump_initial", jump_at(jump_initial, 0.01)},
        {"neighbour_jump_final", jump_at(jump_final, 0.01)},
        {"neighbour_jump_eps", 0.01},
        {"g_peaks", g_peaks},
        {"mean_normal_force_interior", force_distribution.mean},
    };
    if (with_stress) {
        h["pressure"] = stress.pressure;
        h["deviatoric_q"] = stress.q;
        h["stress"] = stress.sigma;
    }
    return h;
}

void AnalysisResults::write(H5File& h5) const {
    if (with_contacts) {
        h5.write("/contacts/i", contacts.i);
        h5.write("/contacts/j", contacts.j);
        h5.write("/contacts/wall",
                 std::vector<std::int32_t>(contacts.wall.begin(), contacts.wall.end()));
        write_vec3(h5, "/contacts/point", contacts.point);
        write_vec3(h5, "/contacts/normal", contacts.normal);
        h5.write("/contacts/normal_force", normal_force);
        write_vec3(h5, "/contacts/tangential_force", tangential_force);
        h5.write("/contacts/overlap", contacts.overlap);
        h5.write("/contacts/from_dynamics", from_dynamics);
        std::vector<std::int64_t> lines;
        lines.reserve(2 * contacts.n_pairs);
        for (std::size_t c = 0; c < contacts.n_pairs; ++c) {
            lines.push_back(contacts.i[c]);
            lines.push_back(contacts.j[c]);
        }
        h5.write_rows("/contacts/pairs", lines.data(), contacts.n_pairs, 2);
        h5.write_attribute("/contacts", "description",
                           "pairs (j >= 0, wall = -1) then sphere-wall contacts (j = -1, wall = "
                           "index); forces on sphere i; normal from j (or the wall) to i");
    }
    h5.write("/analysis/neighbours/r", nt_final.r);
    h5.write("/analysis/neighbours/initial", nt_initial.n_t);
    h5.write("/analysis/neighbours/final", nt_final.n_t);
    h5.write("/analysis/rdf/r", rdf_final.r_centre);
    h5.write("/analysis/rdf/initial", rdf_initial.g);
    h5.write("/analysis/rdf/final", rdf_final.g);
    h5.write("/analysis/neighbour_jump/eps", jump_final.eps);
    h5.write("/analysis/neighbour_jump/initial", jump_initial.jump);
    h5.write("/analysis/neighbour_jump/final", jump_final.jump);
    h5.write("/analysis/interior/initial", interior_initial.mask);
    h5.write("/analysis/interior/final", interior_final.mask);
    h5.write_scalar("/analysis/interior/volume", interior_final.volume);
    h5.write(
        "/analysis/coordination/per_sphere",
        std::vector<std::int32_t>(coordination.per_sphere.begin(), coordination.per_sphere.end()));
    h5.write("/analysis/coordination/walls",
             std::vector<std::int32_t>(coordination.walls.begin(), coordination.walls.end()));
    h5.write("/analysis/coordination/histogram_mobile",
             std::vector<std::int64_t>(coordination.histogram_mobile.begin(),
                                       coordination.histogram_mobile.end()));
    h5.write("/analysis/coordination/histogram_interior",
             std::vector<std::int64_t>(coordination.histogram_interior.begin(),
                                       coordination.histogram_interior.end()));
    h5.write_scalar("/analysis/coordination/mean_mobile", coordination.mean_mobile);
    h5.write_scalar("/analysis/coordination/mean_interior", coordination.mean_interior);
    h5.write_scalar("/analysis/packing_fraction/initial", fraction_initial.fraction);
    h5.write_scalar("/analysis/packing_fraction/final", fraction_final.fraction);
    h5.write("/analysis/force_distribution/x", force_distribution.x);
    h5.write("/analysis/force_distribution/p", force_distribution.p);
    h5.write_scalar("/analysis/force_distribution/mean", force_distribution.mean);
    h5.write("/analysis/rdf/peaks", std::vector<double>(g_peaks.begin(), g_peaks.end()));
    if (with_stress) {
        h5.write_rows("/analysis/stress/sigma", stress.sigma.data(), 3, 3);
        h5.write_scalar("/analysis/stress/pressure", stress.pressure);
        h5.write_scalar("/analysis/stress/q", stress.q);
        h5.write_scalar("/analysis/stress/volume", stress.volume);
        static_assert(sizeof(an::Tensor3) == 9 * sizeof(double));
        h5.write_rows("/analysis/stress/per_sphere",
                      sphere_stress.empty() ? nullptr : sphere_stress.data()->data(),
                      sphere_stress.size(), 9);
        h5.write("/analysis/stress/per_sphere_pressure", sphere_pressure);
        h5.write_attribute("/analysis/stress", "convention",
                           "Love-Weber sigma = (1/V) sum f (x) l over the interior region, "
                           "compression positive; per sphere V_i = (4/3 pi R^3) / phi_interior");
    }
}

void write_xdmf(const std::string& path, std::size_t n, std::size_t n_pairs, bool with_stress) {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream x(tmp, std::ios::trunc);
        auto item = [&](const std::string& dims, const char* type, int precision,
                        const std::string& dataset) {
            x << "        <DataItem Dimensions=\"" << dims << "\" NumberType=\"" << type
              << "\" Precision=\"" << precision << "\" Format=\"HDF\">result.h5:" << dataset
              << "</DataItem>\n";
        };
        auto attribute = [&](const char* name, const char* kind, const std::string& dims,
                             const char* type, int precision, const std::string& dataset) {
            x << "      <Attribute Name=\"" << name << "\" AttributeType=\"" << kind
              << "\" Center=\"Node\">\n";
            item(dims, type, precision, dataset);
            x << "      </Attribute>\n";
        };
        const std::string N = std::to_string(n);
        x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n  <Domain>\n"
          << "    <Grid Name=\"particles\" GridType=\"Uniform\">\n"
          << "      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << N
          << "\" NodesPerElement=\"1\"/>\n      <Geometry GeometryType=\"XYZ\">\n";
        item(N + " 3", "Float", 8, "/particles/final/position");
        x << "      </Geometry>\n";
        attribute("diameter", "Scalar", N, "Float", 8, "/particles/diameter");
        attribute("fixed", "Scalar", N, "UChar", 1, "/particles/fixed");
        attribute("velocity", "Vector", N + " 3", "Float", 8, "/particles/final/velocity");
        attribute("contact_number", "Scalar", N, "Int", 4, "/particles/final/contact_number");
        if (with_stress)
            attribute("pressure", "Scalar", N, "Float", 8, "/analysis/stress/per_sphere_pressure");
        x << "    </Grid>\n";
        if (n_pairs > 0) {
            const std::string M = std::to_string(n_pairs);
            x << "    <Grid Name=\"contacts\" GridType=\"Uniform\">\n"
              << "      <Topology TopologyType=\"Polyline\" NumberOfElements=\"" << M
              << "\" NodesPerElement=\"2\">\n";
            item(M + " 2", "Int", 8, "/contacts/pairs");
            x << "      </Topology>\n      <Geometry GeometryType=\"XYZ\">\n";
            item(N + " 3", "Float", 8, "/particles/final/position");
            x << "      </Geometry>\n    </Grid>\n";
        }
        x << "  </Domain>\n</Xdmf>\n";
        if (!x)
            throw std::runtime_error("cannot write " + tmp);
    }
    std::filesystem::rename(tmp, path);
}

} // namespace dem::server
