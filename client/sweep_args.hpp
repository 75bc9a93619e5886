// dem-client sweep's --set PATH=V1,V2,...: one parameter of the sweep, its dotted path into the
// spec and its values. Each value is read as JSON when it is JSON (1e5, true, "a", [0,0,-1]),
// else as a string; commas inside brackets or quotes do not split.
#pragma once

#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>
#include <utility>

namespace dem::client {

struct SetOptionError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// "model.kn=1e5,1e6" -> {"model.kn", [1e5, 1e6]}. Throws SetOptionError naming what is wrong.
std::pair<std::string, nlohmann::json> parse_set_option(const std::string& text);

} // namespace dem::client
