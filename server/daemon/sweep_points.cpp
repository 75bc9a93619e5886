#include "server/daemon/sweep_points.hpp"

#include <limits>

namespace dem::server::daemon {

using nlohmann::json;

namespace {

bool is_index(const std::string& s) {
    if (s.empty() || s.size() > 9)
        return false;
    for (const char c : s)
        if (c < '0' || c > '9')
            return false;
    return true;
}

std::vector<std::string> split_path(const std::string& path) {
    std::vector<std::string> out;
    std::size_t at = 0;
    while (true) {
        const std::size_t dot = path.find('.', at);
        out.push_back(path.substr(at, dot == std::string::npos ? std::string::npos : dot - at));
        if (dot == std::string::npos)
            return out;
        at = dot + 1;
    }
}

} // namespace

std::vector<SweepParameter> parse_sweep_parameters(const json& parameters) {
    if (!parameters.is_object() || parameters.empty())
        throw SweepError("parameters",
                         "expected an object of dotted spec paths and their values, such as "
                         "{\"model.kn\": [1e5, 1e6, 1e7]}");
    std::vector<SweepParameter> out;
    for (const auto& [path, values] : parameters.items()) {
        const std::string field = "parameters." + path;
        if (path.empty() || path.size() > 200)
            throw SweepError(field, "a path is 1 to 200 characters");
        for (const std::string& seg : split_path(path))
            if (seg.empty())
                throw SweepError(field, "'" + path + "' has an empty segment");
        if (!values.is_array() || values.empty())
            throw SweepError(field, "expected a non-empty array of values");
        out.push_back({path, values.get<std::vector<json>>()});
    }
    // A path and one inside it ("model" and "model.kn") would overwrite each other.
    for (const SweepParameter& a : out)
        for (const SweepParameter& b : out)
            if (&a != &b && b.path.size() > a.path.size() && b.path.rfind(a.path + ".", 0) == 0)
                throw SweepError("parameters." + b.path,
                                 "'" + b.path + "' lies inside '" + a.path + "', also swept");
    return out;
}

std::size_t sweep_size(const std::vector<SweepParameter>& parameters, SweepMode mode) {
    if (parameters.empty())
        return 0;
    if (mode == SweepMode::zip) {
        for (const SweepParameter& p : parameters)
            if (p.values.size() != parameters.front().values.size())
                throw SweepError("parameters." + p.path,
                                 "zip pairs the lists, which must have equal lengths: '" +
                                     parameters.front().path + "' has " +
                                     std::to_string(parameters.front().values.size()) +
                                     " values, '" + p.path + "' " +
                                     std::to_string(p.values.size()));
        return parameters.front().values.size();
    }
    std::size_t n = 1;
    for (const SweepParameter& p : parameters) {
        if (n > std::numeric_limits<std::size_t>::max() / p.values.size())
            return std::numeric_limits<std::size_t>::max();
        n *= p.values.size();
    }
    return n;
}

void set_dotted(json& spec, const std::string& path, const json& value) {
    const std::vector<std::string> segs = split_path(path);
    const std::string field = "parameters." + path;
    json* node = &spec;
    std::string walked = "the spec";
    for (std::size_t k = 0; k < segs.size(); ++k) {
        const std::string& seg = segs[k];
        if (node->is_array()) {
            if (!is_index(seg))
                throw SweepError(field, "'" + walked + "' is an array: '" + seg +
                                            "' is not an index into it");
            const std::size_t i = std::stoul(seg);
            if (i >= node->size())
                throw SweepError(field, "'" + walked + "' has " + std::to_string(node->size()) +
                                            " elements: there is no element " + seg);
            node = &(*node)[i];
        } else if (node->is_object()) {
            const bool next_is_index = k + 1 < segs.size() && is_index(segs[k + 1]);
            if (next_is_index && !node->contains(seg))
                throw SweepError(field, "'" + (walked == "the spec" ? seg : walked + "." + seg) +
                                            "' is not in the base spec: give the array there to "
                                            "sweep one of its elements");
            if (!node->contains(seg))
                (*node)[seg] = k + 1 < segs.size() ? json::object() : json();
            node = &(*node)[seg];
        } else {
            throw SweepError(field, "'" + walked + "' is a " + node->type_name() +
                                        ", not an object or an array");
        }
        walked = walked == "the spec" ? seg : walked + "." + seg;
    }
    *node = value;
}

std::vector<SweepPoint>
expand_sweep(const json& base, const std::vector<SweepParameter>& parameters, SweepMode mode) {
    const std::size_t n = sweep_size(parameters, mode);
    std::vector<SweepPoint> out;
    out.reserve(n);
    std::vector<std::size_t> at(parameters.size(), 0);
    for (std::size_t point = 0; point < n; ++point) {
        SweepPoint p{json::object(), base};
        for (std::size_t k = 0; k < parameters.size(); ++k) {
            const json& v = parameters[k].values[mode == SweepMode::zip ? point : at[k]];
            p.parameters[parameters[k].path] = v;
            set_dotted(p.spec, parameters[k].path, v);
        }
        out.push_back(std::move(p));
        // The odometer: the last parameter turns fastest.
        for (std::size_t k = parameters.size(); k-- > 0;) {
            if (++at[k] < parameters[k].values.size())
                break;
            at[k] = 0;
        }
    }
    return out;
}

} // namespace dem::server::daemon
