// The points of a sweep (docs/service.md, "Sweeps"): a table of parameters, each a dotted path
// into the job spec with its list of values, expanded into one child spec per point, as the
// Cartesian product of the lists or by pairing them (zip). Pure: no store, no I/O.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace dem::server::daemon {

enum class SweepMode { product, zip };

struct SweepParameter {
    std::string path; // "model.kn", "model.gravity.0", "protocol.1.rate"
    std::vector<nlohmann::json> values;
};

struct SweepPoint {
    nlohmann::json parameters; // {"model.kn": 1e5, ...}
    nlohmann::json spec;       // the base spec with those values set
};

// What is wrong with the sweep request; `field` names its parameter ("parameters.model.kn").
struct SweepError : std::invalid_argument {
    SweepError(std::string field_, const std::string& message)
        : std::invalid_argument(message), field(std::move(field_)) {}
    std::string field;
};

// {"model.kn": [1e5, 1e6], ...}: in the order of their paths; each list non-empty.
std::vector<SweepParameter> parse_sweep_parameters(const nlohmann::json& parameters);

// The number of points: the product of the lists' lengths, or their common length for zip
// (unequal lengths are an error). Saturates instead of overflowing.
std::size_t sweep_size(const std::vector<SweepParameter>& parameters, SweepMode mode);

// Sets the value at a dotted path: objects are created on the way, an array element (a number
// segment) must exist. Throws SweepError naming the path.
void set_dotted(nlohmann::json& spec, const std::string& path, const nlohmann::json& value);

// Every point, the last parameter varying fastest (product) or all together (zip).
std::vector<SweepPoint> expand_sweep(const nlohmann::json& base,
                                     const std::vector<SweepParameter>& parameters, SweepMode mode);

} // namespace dem::server::daemon
