#include "proto/job_spec.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <span>
#include <utility>

namespace dem::proto {

namespace {

using json = nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Messages

std::string format_number(double v) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

std::string quote_text(std::string_view s) {
    constexpr std::size_t max_shown = 60;
    std::string out = "\"";
    for (std::size_t i = 0; i < s.size() && i < max_shown; ++i) {
        const auto c = static_cast<unsigned char>(s[i]);
        if (c < 0x20 || c == 0x7f || c == '"' || c == '\\') {
            out += '?';
        } else {
            out += static_cast<char>(c);
        }
    }
    if (s.size() > max_shown) {
        out += "...";
    }
    return out + "\"";
}

// A JSON value for a message: numbers as numbers, strings quoted, others by type.
std::string describe(const json& v) {
    if (v.is_number_unsigned()) {
        return std::to_string(v.get<std::uint64_t>());
    }
    if (v.is_number_integer()) {
        return std::to_string(v.get<std::int64_t>());
    }
    if (v.is_number_float()) {
        return format_number(v.get<double>());
    }
    if (v.is_string()) {
        return quote_text(v.get_ref<const std::string&>());
    }
    return v.type_name();
}

// A vector as the spec writes it: "[0, 0, -1]".
std::string describe_vector(const std::array<double, 3>& v) {
    std::string s = "[";
    for (std::size_t k = 0; k < v.size(); ++k)
        s.append(k > 0 ? ", " : "").append(format_number(v[k]));
    return s.append("]");
}

std::string join(const std::string& path, std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
}

std::string item(const std::string& path, std::size_t i) {
    return path + "[" + std::to_string(i) + "]";
}

[[noreturn]] void fail(const std::string& field, std::string message) {
    throw SpecError(field, std::move(message));
}

[[noreturn]] void wrong_type(const std::string& field, std::string_view expected, const json& v) {
    fail(field, "expected " + std::string(expected) + ", got " + v.type_name());
}

// Case-insensitive edit distance, for "did you mean" hints on unknown fields.
std::size_t edit_distance(std::string_view a, std::string_view b) {
    std::vector<std::size_t> row(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) {
        row[j] = j;
    }
    for (std::size_t i = 1; i <= a.size(); ++i) {
        std::size_t diag = row[0];
        row[0] = i;
        for (std::size_t j = 1; j <= b.size(); ++j) {
            const std::size_t up = row[j];
            const bool same = std::tolower(static_cast<unsigned char>(a[i - 1])) ==
                              std::tolower(static_cast<unsigned char>(b[j - 1]));
            row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (same ? 0 : 1)});
            diag = up;
        }
    }
    return row[b.size()];
}

using Keys = std::initializer_list<std::string_view>;

// ---------------------------------------------------------------------------------------------
// An object of the spec at `path`, with its allowed keys.

class Object {
public:
    Object(const json& j, std::string path) : j_(j), path_(std::move(path)) {
        if (!j_.is_object()) {
            wrong_type(path_.empty() ? "spec" : path_, "an object", j_);
        }
    }

    // Unknown keys are errors; keys of `other` get `other_message` instead of "unknown field".
    void allow(Keys keys, Keys other = {}, const std::string& other_message = {}) const {
        for (const auto& [key, value] : j_.items()) {
            if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
                continue;
            }
            if (std::find(other.begin(), other.end(), key) != other.end()) {
                fail(at(key), other_message);
            }
            std::string message = "unknown field";
            std::string_view best;
            std::size_t best_distance = 3; // suggest only close matches
            for (std::string_view k : keys) {
                const std::size_t d = edit_distance(key, k);
                if (d < best_distance && d < std::max<std::size_t>(k.size(), 2)) {
                    best = k;
                    best_distance = d;
                }
            }
            if (!best.empty()) {
                message += " (did you mean \"" + std::string(best) + "\"?)";
            }
            fail(at(key), std::move(message));
        }
    }

    const json* get(const char* key) const {
        const auto it = j_.find(key);
        return it == j_.end() ? nullptr : &*it;
    }
    bool has(const char* key) const { return j_.contains(key); }
    std::string at(std::string_view key) const { return join(path_, key); }
    const std::string& path() const { return path_; }

private:
    const json& j_;
    std::string path_;
};

// ---------------------------------------------------------------------------------------------
// Values

enum class Range { any, positive, non_negative };

double number(const json& v, const std::string& field, Range range = Range::any) {
    if (!v.is_number()) {
        wrong_type(field, "a number", v);
    }
    const double d = v.get<double>();
    if (!std::isfinite(d)) {
        fail(field, "must be a finite number, got " + format_number(d));
    }
    if (range == Range::positive && !(d > 0)) {
        fail(field, "must be > 0, got " + describe(v));
    }
    if (range == Range::non_negative && !(d >= 0)) {
        fail(field, "must be >= 0, got " + describe(v));
    }
    return d;
}

std::optional<double> optional_number(const json& v, const std::string& field,
                                      Range range = Range::any) {
    if (v.is_null()) {
        return std::nullopt;
    }
    if (!v.is_number()) {
        wrong_type(field, "a number or null", v);
    }
    return number(v, field, range);
}

// An integer in [min, max]; integral floats (2e6) are accepted, 2.5 is not.
std::int64_t integer(const json& v, const std::string& field, std::int64_t min, std::int64_t max) {
    std::int64_t n = 0;
    if (v.is_number_unsigned()) {
        const auto u = v.get<std::uint64_t>();
        if (u > static_cast<std::uint64_t>(max)) {
            fail(field, "must be <= " + std::to_string(max) + ", got " + std::to_string(u));
        }
        n = static_cast<std::int64_t>(u);
    } else if (v.is_number_integer()) {
        n = v.get<std::int64_t>();
    } else if (v.is_number_float()) {
        const double d = v.get<double>();
        // 2^63 is exact in a double; everything below it converts exactly when integral.
        if (!std::isfinite(d) || d != std::floor(d)) {
            fail(field, "expected an integer, got " + format_number(d));
        }
        if (d >= 9223372036854775808.0 || d < -9223372036854775808.0) {
            fail(field, std::string(d > 0 ? "must be <= " + std::to_string(max)
                                          : "must be >= " + std::to_string(min)) +
                            ", got " + format_number(d));
        }
        n = static_cast<std::int64_t>(d);
    } else {
        wrong_type(field, "an integer", v);
    }
    if (n < min) {
        fail(field, "must be >= " + std::to_string(min) + ", got " + std::to_string(n));
    }
    if (n > max) {
        fail(field, "must be <= " + std::to_string(max) + ", got " + std::to_string(n));
    }
    return n;
}

bool boolean(const json& v, const std::string& field) {
    if (!v.is_boolean()) {
        wrong_type(field, "true or false", v);
    }
    return v.get<bool>();
}

const std::string& string(const json& v, const std::string& field) {
    if (!v.is_string()) {
        wrong_type(field, "a string", v);
    }
    return v.get_ref<const std::string&>();
}

// One of `names`; returns its index.
std::size_t choice(const json& v, const std::string& field,
                   std::span<const std::string_view> names) {
    const std::string& s = string(v, field);
    std::string allowed;
    std::size_t i = 0;
    for (std::string_view name : names) {
        if (s == name) {
            return i;
        }
        allowed += (i == 0 ? "" : (i + 1 == names.size() ? " or " : ", "));
        allowed.append(1, '"').append(name).append(1, '"');
        ++i;
    }
    fail(field, "must be " + allowed + ", got " + quote_text(s));
}

std::size_t choice(const json& v, const std::string& field, Keys names) {
    return choice(v, field, std::span<const std::string_view>(names.begin(), names.size()));
}

// "relax, tilt, compress, tap"
std::string stage_kind_list() {
    std::string s;
    for (const std::string_view name : stage_kind_names)
        s.append(s.empty() ? "" : ", ").append(name);
    return s;
}

template <std::size_t N>
std::array<double, N> numbers(const json& v, const std::string& field) {
    const std::string expected = "an array of " + std::to_string(N) + " numbers";
    if (!v.is_array()) {
        wrong_type(field, expected, v);
    }
    if (v.size() != N) {
        fail(field, "expected " + expected + ", got " + std::to_string(v.size()) + " values");
    }
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i) {
        out[i] = number(v[i], item(field, i));
    }
    return out;
}

template <std::size_t N>
std::optional<std::array<double, N>> optional_numbers(const json& v, const std::string& field) {
    if (v.is_null()) {
        return std::nullopt;
    }
    return numbers<N>(v, field);
}

constexpr std::int64_t int64_max = std::numeric_limits<std::int64_t>::max();

// ---------------------------------------------------------------------------------------------
// Sections

void parse_model(const json& j, ModelSpec& m) {
    const Object o(j, "model");
    o.allow({"kn", "kt_over_kn", "mu", "gamma_n", "gamma_t", "restitution", "restitution_velocity",
             "tangential_damping", "gravity"});
    if (const json* v = o.get("kn")) {
        m.kn = number(*v, o.at("kn"), Range::positive);
    }
    if (const json* v = o.get("kt_over_kn")) {
        m.kt_over_kn = number(*v, o.at("kt_over_kn"), Range::non_negative);
    }
    if (const json* v = o.get("mu")) {
        m.mu = number(*v, o.at("mu"), Range::non_negative);
    }
    if (const json* v = o.get("gamma_n")) {
        m.gamma_n = number(*v, o.at("gamma_n"), Range::non_negative);
    }
    if (const json* v = o.get("gamma_t")) {
        m.gamma_t = number(*v, o.at("gamma_t"), Range::non_negative);
    }
    if (const json* v = o.get("restitution")) {
        m.restitution = optional_number(*v, o.at("restitution"));
        if (m.restitution && !(*m.restitution > 0 && *m.restitution <= 1)) {
            fail(o.at("restitution"), "must be in (0, 1], got " + describe(*v));
        }
    }
    if (const json* v = o.get("restitution_velocity")) {
        m.restitution_velocity = number(*v, o.at("restitution_velocity"), Range::positive);
    }
    if (const json* v = o.get("tangential_damping")) {
        m.tangential_damping = static_cast<ModelSpec::TangentialDamping>(
            choice(*v, o.at("tangential_damping"), {"viscous", "hertzian"}));
    }
    if (const json* v = o.get("gravity")) {
        m.gravity = numbers<3>(*v, o.at("gravity"));
    }
}

void parse_container(const json& j, ContainerSpec& c) {
    const Object o(j, "container");
    if (const json* v = o.get("type")) {
        c.type = static_cast<ContainerSpec::Type>(choice(*v, o.at("type"), {"cylinder", "box"}));
    }
    if (c.type == ContainerSpec::Type::cylinder) {
        o.allow({"type", "axis", "center", "radius", "bottom", "top", "walls"},
                {"lo", "hi", "periodic"},
                "a box field, not allowed with container type \"cylinder\"");
        if (const json* v = o.get("axis")) {
            c.axis = static_cast<int>(choice(*v, o.at("axis"), {"x", "y", "z"}));
        }
        if (const json* v = o.get("center")) {
            c.center = optional_numbers<2>(*v, o.at("center"));
        }
        if (const json* v = o.get("radius")) {
            c.radius = optional_number(*v, o.at("radius"), Range::positive);
        }
        if (const json* v = o.get("bottom")) {
            c.bottom = optional_number(*v, o.at("bottom"));
        }
        if (const json* v = o.get("top")) {
            c.top = optional_number(*v, o.at("top"));
        }
        if (c.bottom && c.top && !(*c.top > *c.bottom)) {
            fail(o.at("top"), "must be > container.bottom (" + format_number(*c.bottom) +
                                  "), got " + format_number(*c.top));
        }
    } else {
        o.allow({"type", "lo", "hi", "periodic", "walls"},
                {"axis", "center", "radius", "bottom", "top"},
                "a cylinder field, not allowed with container type \"box\"");
        if (const json* v = o.get("lo")) {
            c.lo = optional_numbers<3>(*v, o.at("lo"));
        }
        if (const json* v = o.get("hi")) {
            c.hi = optional_numbers<3>(*v, o.at("hi"));
        }
        if (c.lo && c.hi) {
            for (std::size_t a = 0; a < 3; ++a) {
                if (!((*c.hi)[a] > (*c.lo)[a])) {
                    fail(item(o.at("hi"), a), "must be > " + item(o.at("lo"), a) + " (" +
                                                  format_number((*c.lo)[a]) + "), got " +
                                                  format_number((*c.hi)[a]));
                }
            }
        }
        if (const json* v = o.get("periodic")) {
            const std::string field = o.at("periodic");
            if (!v->is_array()) {
                wrong_type(field, "an array of 3 booleans", *v);
            }
            if (v->size() != 3) {
                fail(field, "expected an array of 3 booleans, got " + std::to_string(v->size()) +
                                " values");
            }
            for (std::size_t a = 0; a < 3; ++a) {
                c.periodic[a] = boolean((*v)[a], item(field, a));
            }
        }
    }
    if (const json* v = o.get("walls")) {
        c.walls = boolean(*v, o.at("walls"));
    }
}

void parse_fixed(const json& j, FixedSpec& f, std::size_t max_indices) {
    const Object o(j, "fixed");
    o.allow({"boundary_distance", "indices"});
    if (const json* v = o.get("boundary_distance")) {
        f.boundary_distance = number(*v, o.at("boundary_distance"), Range::non_negative);
    }
    if (const json* v = o.get("indices")) {
        const std::string field = o.at("indices");
        if (!v->is_array()) {
            wrong_type(field, "an array of sphere indices", *v);
        }
        if (v->size() > max_indices) {
            fail(field, std::to_string(v->size()) + " indices exceed the limit of " +
                            std::to_string(max_indices) + " (limit max_spheres)");
        }
        f.indices.reserve(v->size());
        for (std::size_t i = 0; i < v->size(); ++i) {
            f.indices.push_back(
                static_cast<std::size_t>(integer((*v)[i], item(field, i), 0, int64_max)));
        }
    }
}

void parse_stop(const json& j, StopSpec& s, const std::string& path = "run.stop") {
    const Object o(j, path);
    o.allow(
        {"kinetic_energy_per_sphere", "max_velocity", "max_force", "check_every", "consecutive"});
    if (const json* v = o.get("kinetic_energy_per_sphere")) {
        s.kinetic_energy_per_sphere =
            optional_number(*v, o.at("kinetic_energy_per_sphere"), Range::positive);
    }
    if (const json* v = o.get("max_velocity")) {
        s.max_velocity = optional_number(*v, o.at("max_velocity"), Range::positive);
    }
    if (const json* v = o.get("max_force")) {
        s.max_force = optional_number(*v, o.at("max_force"), Range::positive);
    }
    if (const json* v = o.get("check_every")) {
        s.check_every = integer(*v, o.at("check_every"), 1, int64_max);
    }
    if (const json* v = o.get("consecutive")) {
        s.consecutive = integer(*v, o.at("consecutive"), 1, int64_max);
    }
}

constexpr int max_threads = 4096;

void parse_run(const json& j, RunSpec& r, const SpecLimits& limits) {
    const Object o(j, "run");
    o.allow({"dt", "max_steps", "max_wall_seconds", "threads", "stop", "sample_every",
             "checkpoint_every_seconds", "skin"});
    if (const json* v = o.get("dt")) {
        r.dt = optional_number(*v, o.at("dt"), Range::positive);
    }
    if (const json* v = o.get("max_steps")) {
        const std::string field = o.at("max_steps");
        // The operator's limit first, so that 1e30 is named against it rather than 2^63 - 1.
        if (v->is_number() && v->get<double>() > static_cast<double>(limits.max_steps)) {
            fail(field, describe(*v) + " exceeds the limit of " + std::to_string(limits.max_steps) +
                            " (limit max_steps)");
        }
        r.max_steps = integer(*v, field, 0, int64_max);
        if (r.max_steps > limits.max_steps) {
            fail(field, std::to_string(r.max_steps) + " exceeds the limit of " +
                            std::to_string(limits.max_steps) + " (limit max_steps)");
        }
    }
    if (const json* v = o.get("max_wall_seconds")) {
        r.max_wall_seconds = number(*v, o.at("max_wall_seconds"), Range::positive);
    }
    if (const json* v = o.get("threads")) {
        r.threads = static_cast<int>(integer(*v, o.at("threads"), 0, max_threads));
    }
    if (const json* v = o.get("stop")) {
        if (v->is_null()) {
            r.stop.reset();
        } else {
            r.stop = StopSpec{};
            parse_stop(*v, *r.stop);
        }
    }
    if (const json* v = o.get("sample_every")) {
        r.sample_every = integer(*v, o.at("sample_every"), 1, int64_max);
    }
    if (const json* v = o.get("checkpoint_every_seconds")) {
        r.checkpoint_every_seconds = number(*v, o.at("checkpoint_every_seconds"), Range::positive);
    }
    if (const json* v = o.get("skin")) {
        r.skin = optional_number(*v, o.at("skin"), Range::positive);
    }
}

constexpr std::int64_t max_bins = 1'000'000;

void parse_histogram(const json& j, const std::string& path, HistogramSpec& h) {
    const Object o(j, path);
    o.allow({"r_max", "bins"});
    if (const json* v = o.get("r_max")) {
        h.r_max = number(*v, o.at("r_max"), Range::positive);
    }
    if (const json* v = o.get("bins")) {
        h.bins = integer(*v, o.at("bins"), 1, max_bins);
    }
}

void parse_analysis(const json& j, AnalysisSpec& a) {
    const Object o(j, "analysis");
    o.allow({"interior_margin", "rdf", "neighbours", "contacts", "stress"});
    if (const json* v = o.get("interior_margin")) {
        a.interior_margin = number(*v, o.at("interior_margin"), Range::non_negative);
    }
    if (const json* v = o.get("rdf")) {
        parse_histogram(*v, o.at("rdf"), a.rdf);
    }
    if (const json* v = o.get("neighbours")) {
        parse_histogram(*v, o.at("neighbours"), a.neighbours);
    }
    if (const json* v = o.get("contacts")) {
        a.contacts = boolean(*v, o.at("contacts"));
    }
    if (const json* v = o.get("stress")) {
        a.stress = boolean(*v, o.at("stress"));
    }
}

constexpr std::size_t max_name_length = 200;

std::string parse_name(const json& v, const std::string& field = "name") {
    const std::string& s = string(v, field);
    const bool ok =
        !s.empty() && s.size() <= max_name_length && std::all_of(s.begin(), s.end(), [](char c) {
            return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                   c == '.' || c == '_' || c == '-';
        });
    if (!ok) {
        fail(field, "must be 1 to 200 characters of A-Z a-z 0-9 . _ -, got " + quote_text(s));
    }
    return s;
}

void parse_material(const json& j, MaterialSpec& m) {
    const Object o(j, "material");
    o.allow({"youngs_modulus", "poisson_ratio", "density", "diameter"});
    auto required = [&](const char* key, Range range) {
        const json* v = o.get(key);
        if (v == nullptr) {
            fail(o.at(key), "missing: material needs youngs_modulus (Pa), poisson_ratio, "
                            "density (kg/m^3) and diameter (m)");
        }
        return number(*v, o.at(key), range);
    };
    m.youngs_modulus = required("youngs_modulus", Range::positive);
    m.poisson_ratio = required("poisson_ratio", Range::non_negative);
    if (!(m.poisson_ratio < 0.5)) {
        fail(o.at("poisson_ratio"), "must be in [0, 0.5), got " + format_number(m.poisson_ratio));
    }
    m.density = required("density", Range::positive);
    m.diameter = required("diameter", Range::positive);
}

constexpr double degrees_per_radian = 57.29577951308232;

double norm3(const std::array<double, 3>& v) {
    return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

TiltStage parse_tilt(const Object& o, const JobSpec& spec) {
    TiltStage t;
    if (const json* v = o.get("axis")) {
        t.axis = numbers<3>(*v, o.at("axis"));
    }
    const double axis_norm = norm3(t.axis);
    if (!(axis_norm > 0)) {
        fail(o.at("axis"), "must not be the zero vector");
    }
    const double g_norm = norm3(spec.model.gravity);
    if (!(g_norm > 0)) {
        fail(o.at("kind"), "a tilt turns gravity, and model.gravity is zero");
    }
    double along = 0;
    for (int a = 0; a < 3; ++a) {
        along +=
            t.axis[static_cast<std::size_t>(a)] * spec.model.gravity[static_cast<std::size_t>(a)];
    }
    if (std::abs(along) > 1e-9 * axis_norm * g_norm) {
        fail(o.at("axis"),
             "must be normal to model.gravity (the angle between them is " +
                 format_number(std::acos(std::clamp(along / (axis_norm * g_norm), -1.0, 1.0)) *
                               degrees_per_radian) +
                 " degrees)");
    }
    if (const json* v = o.get("rate")) {
        t.rate = number(*v, o.at("rate"), Range::positive);
    }
    if (const json* v = o.get("max_angle")) {
        t.max_angle = number(*v, o.at("max_angle"), Range::positive);
        if (t.max_angle > 180) {
            fail(o.at("max_angle"), "must be at most 180 degrees, got " + describe(*v));
        }
    }
    if (const json* v = o.get("avalanche")) {
        const Object a(*v, o.at("avalanche"));
        a.allow({"kinetic_energy_per_sphere", "precursor_kinetic_energy_per_sphere"});
        if (const json* e = a.get("kinetic_energy_per_sphere")) {
            t.avalanche_kinetic_energy =
                number(*e, a.at("kinetic_energy_per_sphere"), Range::positive);
        }
        if (const json* e = a.get("precursor_kinetic_energy_per_sphere")) {
            t.precursor_kinetic_energy =
                number(*e, a.at("precursor_kinetic_energy_per_sphere"), Range::positive);
        }
    }
    if (!(t.precursor_kinetic_energy < t.avalanche_kinetic_energy)) {
        fail(o.at("avalanche.precursor_kinetic_energy_per_sphere"),
             "must be below avalanche.kinetic_energy_per_sphere (" +
                 format_number(t.avalanche_kinetic_energy) + ")");
    }
    if (const json* v = o.get("after_avalanche")) {
        t.after_avalanche = number(*v, o.at("after_avalanche"), Range::non_negative);
    }
    return t;
}

// The axis gravity points along, or -1 when it is zero or oblique.
int gravity_axis(const ModelSpec& m) {
    int axis = -1, nonzero = 0;
    for (int a = 0; a < 3; ++a) {
        if (m.gravity[static_cast<std::size_t>(a)] != 0) {
            axis = a;
            ++nonzero;
        }
    }
    return nonzero == 1 ? axis : -1;
}

CompressStage parse_compress(const Object& o, const JobSpec& spec) {
    CompressStage c;
    if (const json* v = o.get("mode")) {
        c.mode = choice(*v, o.at("mode"), {"piston", "isotropic"}) == 0
                     ? CompressStage::Mode::piston
                     : CompressStage::Mode::isotropic;
    }
    if (const json* v = o.get("strain_rate")) {
        c.strain_rate = number(*v, o.at("strain_rate"), Range::positive);
        if (c.strain_rate > 1) {
            fail(o.at("strain_rate"), "must be at most 1 per unit time (faster is an impact, not "
                                      "a compression), got " +
                                          describe(*v));
        }
    }
    const json* strain = o.get("target_strain");
    const json* stress = o.get("target_stress");
    if ((strain == nullptr || strain->is_null()) == (stress == nullptr || stress->is_null())) {
        fail(o.path(), "give exactly one of target_strain and target_stress");
    }
    if (strain != nullptr && !strain->is_null()) {
        c.target_strain = number(*strain, o.at("target_strain"), Range::positive);
        if (!(*c.target_strain < 1)) {
            fail(o.at("target_strain"), "must be below 1 (1 - L/L0), got " + describe(*strain));
        }
    } else {
        c.target_stress = number(*stress, o.at("target_stress"), Range::positive);
    }
    if (const json* v = o.get("unload")) {
        c.unload = boolean(*v, o.at("unload"));
    }
    const ContainerSpec& box = spec.container;
    if (c.mode == CompressStage::Mode::isotropic) {
        if (box.type != ContainerSpec::Type::box ||
            !(box.periodic[0] && box.periodic[1] && box.periodic[2])) {
            fail(o.at("mode"), "isotropic compression needs a box periodic on all three axes "
                               "(container.type \"box\", periodic [true, true, true])");
        }
        if (spec.model.gravity != std::array<double, 3>{0, 0, 0}) {
            // Under gravity a fully periodic cell free-falls: the packing never rests, and the
            // hold's stop rule never holds.
            fail(o.at("mode"), "isotropic compression of a periodic cell needs model.gravity "
                               "[0, 0, 0] (under gravity the cell free-falls and never rests), "
                               "got " +
                                   describe_vector(spec.model.gravity));
        }
        return c;
    }
    const int axis = gravity_axis(spec.model);
    if (axis < 0) {
        fail(o.at("mode"), "a piston moves against gravity, which must point along x, y or z "
                           "(model.gravity is " +
                               describe_vector(spec.model.gravity) + ")");
    }
    if (box.type == ContainerSpec::Type::cylinder) {
        if (box.axis != axis || spec.model.gravity[static_cast<std::size_t>(axis)] > 0) {
            fail(o.at("mode"), "a piston in a cylinder needs gravity along -" +
                                   std::string(axis_name(box.axis)) + ", towards its bottom");
        }
        if (box.top) {
            fail(o.at("mode"), "a piston needs an open top, and the cylinder has a lid "
                               "(container.top)");
        }
    } else if (box.periodic[static_cast<std::size_t>(axis)]) {
        fail(o.at("mode"), "a piston needs a bottom, and the box is periodic along gravity");
    }
    return c;
}

TapStage parse_tap(const Object& o, const JobSpec& spec) {
    TapStage t;
    if (const json* v = o.get("taps")) {
        t.taps = integer(*v, o.at("taps"), 1, 1'000'000);
    }
    if (const json* v = o.get("gamma")) {
        t.gamma = number(*v, o.at("gamma"), Range::positive);
    }
    if (const json* v = o.get("frequency")) {
        t.frequency = number(*v, o.at("frequency"), Range::positive);
    }
    if (!(norm3(spec.model.gravity) > 0)) {
        fail(o.at("kind"), "a tap moves the vessel against gravity, and model.gravity is zero");
    }
    return t;
}

StageSpec parse_stage(const json& j, const std::string& path, const JobSpec& spec) {
    const Object o(j, path);
    const json* kind = o.get("kind");
    if (kind == nullptr) {
        fail(o.at("kind"), "missing: each stage names its kind (" + stage_kind_list() + ")");
    }
    StageSpec s;
    const std::size_t k = choice(*kind, o.at("kind"), stage_kind_names);
    switch (k) {
    case 0:
        o.allow({"kind", "name", "max_steps", "stop"});
        s.kind = RelaxStage{};
        break;
    case 1:
        o.allow({"kind", "name", "max_steps", "axis", "rate", "max_angle", "avalanche",
                 "after_avalanche"});
        s.kind = parse_tilt(o, spec);
        break;
    case 2:
        o.allow({"kind", "name", "max_steps", "stop", "mode", "strain_rate", "target_strain",
                 "target_stress", "unload"});
        s.kind = parse_compress(o, spec);
        break;
    default:
        o.allow({"kind", "name", "max_steps", "stop", "taps", "gamma", "frequency"});
        s.kind = parse_tap(o, spec);
        break;
    }
    if (const json* v = o.get("stop")) {
        s.stop_from_run = false;
        if (v->is_null()) {
            s.stop.reset();
        } else {
            s.stop = StopSpec{};
            parse_stop(*v, *s.stop, o.at("stop"));
        }
    }
    if (std::holds_alternative<TapStage>(s.kind)) {
        const std::optional<StopSpec>& stop = s.stop_from_run ? spec.run.stop : s.stop;
        if (!stop || !(stop->kinetic_energy_per_sphere || stop->max_velocity || stop->max_force)) {
            fail(o.at("stop"), std::string("a tap stage relaxes after each tap and needs a stop "
                                           "criterion (") +
                                   (s.stop_from_run ? "run.stop has none" : "this one has none") +
                                   ")");
        }
    }
    s.name = std::string(stage_kind(s));
    if (const json* v = o.get("name")) {
        s.name = parse_name(*v, o.at("name"));
    }
    if (const json* v = o.get("max_steps")) {
        if (!v->is_null()) {
            s.max_steps = integer(*v, o.at("max_steps"), 0, int64_max);
        }
    }
    return s;
}

constexpr std::int64_t max_stages = 1000;

// An identifier-like string: a non-empty path or input id without control characters.
std::string parse_reference(const json& v, const std::string& field, std::size_t max_length) {
    const std::string& s = string(v, field);
    if (s.empty()) {
        fail(field, "must not be empty");
    }
    if (s.size() > max_length) {
        fail(field, "must be at most " + std::to_string(max_length) + " characters, got " +
                        std::to_string(s.size()));
    }
    if (std::any_of(s.begin(), s.end(), [](char c) {
            const auto u = static_cast<unsigned char>(c);
            return u < 0x20 || u == 0x7f;
        })) {
        fail(field, "must not contain control characters, got " + quote_text(s));
    }
    return s;
}

void parse_positions(const Object& o, PackingData& p, const SpecLimits& limits) {
    const std::string field = o.at("positions");
    const json& v = *o.get("positions");
    if (!v.is_array()) {
        wrong_type(field, "an array of [x, y, z]", v);
    }
    if (v.size() > limits.max_spheres) {
        fail(field, std::to_string(v.size()) + " spheres exceed the limit of " +
                        std::to_string(limits.max_spheres) + " (limit max_spheres)");
    }
    p.positions.reserve(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) {
        p.positions.push_back(numbers<3>(v[i], item(field, i)));
    }
    const json* d = o.get("diameters");
    if (d == nullptr || d->is_null()) {
        return;
    }
    const std::string dfield = o.at("diameters");
    if (!d->is_array()) {
        wrong_type(dfield, "an array of numbers", *d);
    }
    if (d->size() != v.size()) {
        fail(dfield, std::to_string(d->size()) + " diameters for " + std::to_string(v.size()) +
                         " positions");
    }
    p.diameters.reserve(d->size());
    for (std::size_t i = 0; i < d->size(); ++i) {
        p.diameters.push_back(number((*d)[i], item(dfield, i), Range::positive));
    }
}

// Parses `packing` (its close-centre check waits for the length unit: check_packing).
void parse_packing(const json& j, PackingSource& s, const SpecLimits& limits) {
    const Object o(j, "packing");
    o.allow({"path", "text", "input", "positions", "diameters", "columns"});
    std::string given;
    int kinds = 0;
    for (const char* k : {"path", "text", "input", "positions"}) {
        if (o.has(k)) {
            given += (kinds == 0 ? "" : " and ");
            given += k;
            ++kinds;
        }
    }
    if (kinds != 1) {
        fail("packing", "exactly one of path, text, input, positions must be given, got " +
                            (kinds == 0 ? std::string("none") : given));
    }
    if (o.has("diameters") && !o.has("positions")) {
        fail(o.at("diameters"), "only allowed with positions");
    }
    if (const json* c = o.get("columns"); c != nullptr && !c->is_null()) {
        const std::string field = o.at("columns");
        if (o.has("positions")) {
            fail(field, "only allowed with path, text or input (a text's layout)");
        }
        if (!c->is_array()) {
            wrong_type(field, "an array of column names", *c);
        }
        for (std::size_t i = 0; i < c->size(); ++i) {
            s.columns.push_back(string((*c)[i], item(field, i)));
        }
        try {
            s.layout = parse_column_layout(s.columns);
        } catch (const std::invalid_argument& e) {
            fail(field, e.what());
        }
    }
    if (const json* v = o.get("path")) {
        s.kind = PackingSource::Kind::path;
        s.path = parse_reference(*v, o.at("path"), 4096);
    } else if (const json* t = o.get("text")) {
        s.kind = PackingSource::Kind::text;
        const std::string field = o.at("text");
        s.text = string(*t, field);
        if (s.text.size() > limits.max_text_bytes) {
            fail(field, std::to_string(s.text.size()) + " bytes exceed the limit of " +
                            std::to_string(limits.max_text_bytes) + " (limit max_text_bytes)");
        }
        try {
            s.arrays = parse_packing_text(s.text, PackingLimits{limits.max_spheres}, s.layout);
        } catch (const PackingError& e) {
            fail(field, e.what());
        }
    } else if (const json* in = o.get("input")) {
        s.kind = PackingSource::Kind::input;
        s.input = parse_reference(*in, o.at("input"), 256);
    } else {
        s.kind = PackingSource::Kind::arrays;
        parse_positions(o, s.arrays, limits);
    }
}

// The whole-packing checks of an inline packing, with the job's length unit.
void check_packing(const JobSpec& spec, const SpecLimits& limits) {
    const PackingSource& s = spec.packing;
    if (s.kind != PackingSource::Kind::text && s.kind != PackingSource::Kind::arrays) {
        return;
    }
    const double min_separation =
        min_separation_per_length_unit * resolve_length_unit(spec.length_unit, s.arrays);
    try {
        validate_packing(s.arrays, min_separation, PackingLimits{limits.max_spheres});
    } catch (const PackingError& e) {
        if (s.kind == PackingSource::Kind::text) {
            fail("packing.text", e.what());
        }
        // Arrays: name the values by their JSON path (0-based), not by sphere number.
        if (e.other_line != 0) {
            fail(item("packing.positions", e.other_line - 1),
                 "too close to " + item("packing.positions", e.line - 1) + ": " + e.reason);
        }
        fail(e.line != 0 ? item("packing.positions", e.line - 1) : "packing.positions", e.reason);
    }
    const std::size_t n = s.arrays.positions.size();
    for (std::size_t i = 0; i < spec.fixed.indices.size(); ++i) {
        if (spec.fixed.indices[i] >= n) {
            fail(item("fixed.indices", i),
                 std::to_string(spec.fixed.indices[i]) + " is out of range: the packing has " +
                     std::to_string(n) + " spheres (indices are 0-based)");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Writing

json optional_to_json(const std::optional<double>& v) {
    return v ? json(*v) : json(nullptr);
}

template <std::size_t N>
json optional_to_json(const std::optional<std::array<double, N>>& v) {
    return v ? json(*v) : json(nullptr);
}

json stop_to_json(const StopSpec& s) {
    return {{"kinetic_energy_per_sphere", optional_to_json(s.kinetic_energy_per_sphere)},
            {"max_velocity", optional_to_json(s.max_velocity)},
            {"max_force", optional_to_json(s.max_force)},
            {"check_every", s.check_every},
            {"consecutive", s.consecutive}};
}

json histogram_to_json(const HistogramSpec& h) {
    return {{"r_max", h.r_max}, {"bins", h.bins}};
}

} // namespace

double hertz_kn(const MaterialSpec& m) {
    constexpr double pi = 3.141592653589793;
    return 2 * m.youngs_modulus /
           ((1 - m.poisson_ratio * m.poisson_ratio) * pi * m.density * standard_gravity *
            m.diameter);
}

SiUnits si_units(const MaterialSpec& m) {
    constexpr double pi = 3.141592653589793;
    const double mass = m.density * pi * m.diameter * m.diameter * m.diameter / 6;
    SiUnits u;
    u.length_m = m.diameter;
    u.time_s = std::sqrt(m.diameter / standard_gravity);
    u.force_n = mass * standard_gravity;
    u.stress_pa = u.force_n / (m.diameter * m.diameter);
    return u;
}

std::string_view stage_kind(const StageSpec& s) {
    return stage_kind_names[s.kind.index()];
}

bool plain_relaxation(const JobSpec& s) {
    return s.protocol.size() == 1 && std::holds_alternative<RelaxStage>(s.protocol[0].kind);
}

std::string_view to_string(CompressStage::Mode m) {
    return m == CompressStage::Mode::piston ? "piston" : "isotropic";
}

SpecError::SpecError(std::string field_, std::string message_)
    : std::runtime_error(field_ + ": " + message_), field(std::move(field_)),
      message(std::move(message_)) {}

std::string_view to_string(ModelSpec::TangentialDamping v) {
    return v == ModelSpec::TangentialDamping::hertzian ? "hertzian" : "viscous";
}

std::string_view to_string(ContainerSpec::Type v) {
    return v == ContainerSpec::Type::box ? "box" : "cylinder";
}

std::string_view axis_name(int axis) {
    switch (axis) {
    case 0:
        return "x";
    case 1:
        return "y";
    case 2:
        return "z";
    default:
        throw std::invalid_argument("axis_name: axis " + std::to_string(axis) + " is not 0, 1, 2");
    }
}

JobSpec parse_job_spec(const nlohmann::json& j, const SpecLimits& limits) {
    JobSpec spec;
    spec.run.max_steps = std::min(spec.run.max_steps, limits.max_steps);
    const Object o(j, "");
    o.allow({"name", "packing", "length_unit", "monodisperse", "model", "container", "fixed", "run",
             "analysis", "material", "protocol"});
    if (const json* v = o.get("name")) {
        spec.name = parse_name(*v);
    }
    if (const json* v = o.get("length_unit")) {
        spec.length_unit = optional_number(*v, "length_unit", Range::positive);
    }
    if (const json* v = o.get("monodisperse")) {
        spec.monodisperse = boolean(*v, "monodisperse");
    }
    if (const json* v = o.get("model")) {
        parse_model(*v, spec.model);
    }
    if (const json* v = o.get("container")) {
        parse_container(*v, spec.container);
    }
    if (const json* v = o.get("fixed")) {
        parse_fixed(*v, spec.fixed, limits.max_spheres);
    }
    if (const json* v = o.get("run")) {
        parse_run(*v, spec.run, limits);
    }
    if (const json* v = o.get("analysis")) {
        parse_analysis(*v, spec.analysis);
    }
    if (const json* v = o.get("material"); v != nullptr && !v->is_null()) {
        spec.material = MaterialSpec{};
        parse_material(*v, *spec.material);
        const double kn = hertz_kn(*spec.material);
        if (!(std::isfinite(kn) && kn > 0)) {
            fail("material", "derives k_n = " + format_number(kn) + ", not a usable stiffness");
        }
        // The stored spec repeats the derived value; any other k_n is a contradiction.
        const json* model = o.get("model");
        if (model != nullptr && model->contains("kn") && spec.model.kn != kn) {
            fail("model.kn", "given with material, which derives k_n = " + format_number(kn) +
                                 " (m g / d^(3/2)): give one of the two");
        }
        spec.model.kn = kn;
    }
    if (const json* v = o.get("protocol")) {
        if (!v->is_array()) {
            wrong_type("protocol", "an array of stages", *v);
        }
        if (v->empty()) {
            fail("protocol", "empty: give at least one stage (absent: [{\"kind\": \"relax\"}])");
        }
        if (static_cast<std::int64_t>(v->size()) > max_stages) {
            fail("protocol",
                 std::to_string(v->size()) + " stages, more than " + std::to_string(max_stages));
        }
        for (std::size_t i = 0; i < v->size(); ++i) {
            spec.protocol.push_back(parse_stage((*v)[i], item("protocol", i), spec));
        }
    } else {
        StageSpec relax;
        relax.name = "relax";
        relax.kind = RelaxStage{};
        spec.protocol.push_back(std::move(relax));
    }
    const json* packing = o.get("packing");
    if (packing == nullptr) {
        fail("packing", "missing: every spec names its packing (path, text, input or positions)");
    }
    parse_packing(*packing, spec.packing, limits);
    check_packing(spec, limits);
    return spec;
}

RunSpec parse_run_spec(const nlohmann::json& j, const SpecLimits& limits) {
    RunSpec run;
    run.max_steps = std::min(run.max_steps, limits.max_steps);
    if (!j.is_object()) {
        wrong_type("spec", "an object", j);
    }
    if (const auto it = j.find("run"); it != j.end()) {
        parse_run(*it, run, limits);
    }
    return run;
}

nlohmann::json parse_json_strict(std::string_view json_text) {
    // Track the path of the value being read, to name a duplicate key.
    struct Frame {
        bool object;
        std::set<std::string> keys;
        std::string key;
        std::size_t count = 0; // elements read so far (arrays)
    };
    std::vector<Frame> stack;
    auto element = [&stack] {
        if (!stack.empty() && !stack.back().object) {
            ++stack.back().count;
        }
    };
    auto path_to = [&stack](const std::string& key) {
        std::string path;
        for (std::size_t i = 0; i + 1 < stack.size(); ++i) {
            path = stack[i].object ? join(path, stack[i].key) : item(path, stack[i].count - 1);
        }
        return join(path, key);
    };
    const json::parser_callback_t callback = [&](int, json::parse_event_t event, json& parsed) {
        switch (event) {
        case json::parse_event_t::object_start:
            element();
            stack.push_back({true, {}, {}, 0});
            break;
        case json::parse_event_t::array_start:
            element();
            stack.push_back({false, {}, {}, 0});
            break;
        case json::parse_event_t::object_end:
        case json::parse_event_t::array_end:
            stack.pop_back();
            break;
        case json::parse_event_t::key: {
            Frame& f = stack.back();
            f.key = parsed.get<std::string>();
            if (!f.keys.insert(f.key).second) {
                throw SpecError(path_to(f.key), "duplicate key");
            }
            break;
        }
        case json::parse_event_t::value:
            element();
            break;
        }
        return true;
    };
    try {
        return json::parse(json_text.begin(), json_text.end(), callback);
    } catch (const json::parse_error& e) {
        // "[json.exception.parse_error.101] parse error at line 1, column 2: syntax error ..."
        const std::string_view what = e.what();
        std::string message = "invalid JSON at byte " + std::to_string(e.byte);
        const std::size_t at = what.find("parse error at ");
        const std::size_t colon = what.find(": ", at == std::string_view::npos ? 0 : at);
        if (at != std::string_view::npos && colon != std::string_view::npos) {
            const std::size_t loc = at + std::string_view("parse error at ").size();
            message += " (" + std::string(what.substr(loc, colon - loc)) + ")" +
                       std::string(what.substr(colon));
        } else {
            message += ": " + std::string(what);
        }
        throw SpecError("spec", std::move(message));
    } catch (const json::out_of_range&) {
        // A number beyond the range of a double ("1e309"): name the value being read, which is
        // the top frame's current key, or its next element.
        std::string path;
        for (std::size_t i = 0; i < stack.size(); ++i) {
            const bool top = i + 1 == stack.size();
            path = stack[i].object ? join(path, stack[i].key)
                                   : item(path, stack[i].count - (top ? 0 : 1));
        }
        throw SpecError(path.empty() ? "spec" : path,
                        "number out of the range of a double (about 1.8e308)");
    } catch (const json::exception& e) {
        throw SpecError("spec", std::string("invalid JSON: ") + e.what());
    }
}

JobSpec parse_job_spec_text(std::string_view json_text, const SpecLimits& limits) {
    return parse_job_spec(parse_json_strict(json_text), limits);
}

nlohmann::json to_json(const JobSpec& s) {
    json packing;
    switch (s.packing.kind) {
    case PackingSource::Kind::path:
        packing["path"] = s.packing.path;
        break;
    case PackingSource::Kind::text:
        packing["text"] = s.packing.text;
        break;
    case PackingSource::Kind::input:
        packing["input"] = s.packing.input;
        break;
    case PackingSource::Kind::arrays:
        packing["positions"] = s.packing.arrays.positions;
        if (!s.packing.arrays.diameters.empty()) {
            packing["diameters"] = s.packing.arrays.diameters;
        }
        break;
    }
    if (!s.packing.columns.empty()) {
        packing["columns"] = s.packing.columns;
    }

    const ModelSpec& m = s.model;
    const json model = {{"kn", m.kn},
                        {"kt_over_kn", m.kt_over_kn},
                        {"mu", m.mu},
                        {"gamma_n", m.gamma_n},
                        {"gamma_t", m.gamma_t},
                        {"restitution", optional_to_json(m.restitution)},
                        {"restitution_velocity", m.restitution_velocity},
                        {"tangential_damping", to_string(m.tangential_damping)},
                        {"gravity", m.gravity}};

    const ContainerSpec& c = s.container;
    json container = {{"type", to_string(c.type)}, {"walls", c.walls}};
    if (c.type == ContainerSpec::Type::cylinder) {
        container["axis"] = axis_name(c.axis);
        container["center"] = optional_to_json(c.center);
        container["radius"] = optional_to_json(c.radius);
        container["bottom"] = optional_to_json(c.bottom);
        container["top"] = optional_to_json(c.top);
    } else {
        container["lo"] = optional_to_json(c.lo);
        container["hi"] = optional_to_json(c.hi);
        container["periodic"] = c.periodic;
    }

    const json fixed = {{"boundary_distance", s.fixed.boundary_distance},
                        {"indices", s.fixed.indices}};

    const RunSpec& r = s.run;
    const json run = {{"dt", optional_to_json(r.dt)},
                      {"max_steps", r.max_steps},
                      {"max_wall_seconds", r.max_wall_seconds},
                      {"threads", r.threads},
                      {"stop", r.stop ? stop_to_json(*r.stop) : json(nullptr)},
                      {"sample_every", r.sample_every},
                      {"checkpoint_every_seconds", r.checkpoint_every_seconds},
                      {"skin", optional_to_json(r.skin)}};

    const AnalysisSpec& a = s.analysis;
    const json analysis = {{"interior_margin", a.interior_margin},
                           {"rdf", histogram_to_json(a.rdf)},
                           {"neighbours", histogram_to_json(a.neighbours)},
                           {"contacts", a.contacts},
                           {"stress", a.stress}};

    json material = nullptr;
    if (s.material) {
        material = {{"youngs_modulus", s.material->youngs_modulus},
                    {"poisson_ratio", s.material->poisson_ratio},
                    {"density", s.material->density},
                    {"diameter", s.material->diameter}};
    }
    json protocol = json::array();
    for (const StageSpec& st : s.protocol) {
        json o = {{"kind", std::string(stage_kind(st))},
                  {"name", st.name},
                  {"max_steps", st.max_steps ? json(*st.max_steps) : json(nullptr)}};
        if (!std::holds_alternative<TiltStage>(st.kind) && !st.stop_from_run) {
            o["stop"] = st.stop ? stop_to_json(*st.stop) : json(nullptr);
        }
        if (const auto* tilt = std::get_if<TiltStage>(&st.kind)) {
            o["axis"] = tilt->axis;
            o["rate"] = tilt->rate;
            o["max_angle"] = tilt->max_angle;
            o["avalanche"] = {
                {"kinetic_energy_per_sphere", tilt->avalanche_kinetic_energy},
                {"precursor_kinetic_energy_per_sphere", tilt->precursor_kinetic_energy}};
            o["after_avalanche"] = tilt->after_avalanche;
        } else if (const auto* compress = std::get_if<CompressStage>(&st.kind)) {
            o["mode"] = std::string(to_string(compress->mode));
            o["strain_rate"] = compress->strain_rate;
            if (compress->target_strain) {
                o["target_strain"] = *compress->target_strain;
            } else {
                o["target_stress"] = *compress->target_stress;
            }
            o["unload"] = compress->unload;
        } else if (const auto* tap = std::get_if<TapStage>(&st.kind)) {
            o["taps"] = tap->taps;
            o["gamma"] = tap->gamma;
            o["frequency"] = tap->frequency;
        }
        protocol.push_back(std::move(o));
    }

    return {{"name", s.name},
            {"packing", std::move(packing)},
            {"length_unit", optional_to_json(s.length_unit)},
            {"monodisperse", s.monodisperse},
            {"model", model},
            {"container", std::move(container)},
            {"fixed", fixed},
            {"run", run},
            {"analysis", analysis},
            {"material", std::move(material)},
            {"protocol", std::move(protocol)}};
}

} // namespace dem::proto
