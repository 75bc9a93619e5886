// The pieces of a stage record's checkpoint: optional numbers and flags, field by field (no
// padding bytes in the file), beside engine/state_io.hpp's numbers, vectors and strings.
#pragma once

#include "engine/state_io.hpp"

#include <cstdint>
#include <istream>
#include <optional>
#include <ostream>

namespace dem::server::record_io {

using engine::state_io::get;
using engine::state_io::get_string;
using engine::state_io::get_vec;
using engine::state_io::put;
using engine::state_io::put_string;
using engine::state_io::put_vec;

inline void put_optional(std::ostream& out, const std::optional<double>& v) {
    put(out, static_cast<std::uint8_t>(v ? 1 : 0));
    put(out, v.value_or(0.0));
}

inline std::optional<double> get_optional(std::istream& in) {
    std::uint8_t has = 0;
    double v = 0;
    get(in, has);
    get(in, v);
    return has != 0 ? std::optional<double>(v) : std::nullopt;
}

inline void put_flag(std::ostream& out, bool b) {
    put(out, static_cast<std::uint8_t>(b ? 1 : 0));
}

inline bool get_flag(std::istream& in) {
    std::uint8_t b = 0;
    get(in, b);
    return b != 0;
}

} // namespace dem::server::record_io
