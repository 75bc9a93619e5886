// Small helpers of the daemon: the SHA-256 of a file and a constant-time
// comparison.
#pragma once

#include "proto/codec.hpp"
#include "proto/rfc3339.hpp"

#include <nlohmann/json.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace dem::server::daemon {

// base64, SHA-256, hex, random ids and RFC 3339 times are proto's (shared with dem-client and
// dem-worker).
using proto::base64_decode;
using proto::base64_encode;
using proto::random_hex;
using proto::Sha256;
using proto::sha256_hex;
using proto::to_hex;

// A stored JSON text parsed, or null when absent or not JSON (a damaged record shows as null).
nlohmann::json parse_json_or_null(const std::optional<std::string>& text);

// SHA-256 of a whole file; throws std::runtime_error when it cannot be read.
std::string sha256_file(const std::string& path);

// Milliseconds since the Unix epoch (system clock).
std::int64_t now_ms();
using proto::format_rfc3339; // proto/rfc3339.hpp
using proto::parse_rfc3339;

// Equal contents, in time that depends only on the lengths of the inputs' SHA-256 digests (the
// inputs are hashed first, so the comparison does not leak the length or a matching prefix).
bool constant_time_equal(std::string_view a, std::string_view b);

} // namespace dem::server::daemon
