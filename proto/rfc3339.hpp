// RFC 3339 date-times in UTC, as demd and dem-worker write and read them.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace dem::proto {

// "2024-05-01T12:34:56.789Z" (UTC, millisecond precision).
std::string format_rfc3339(std::int64_t ms_since_epoch);
// Parses RFC 3339 date-times ("...Z" or "...+02:00", optional fraction) to milliseconds since
// the epoch; nullopt when invalid (not a real calendar date; second 60, a leap second, counts as
// 59).
std::optional<std::int64_t> parse_rfc3339(std::string_view text);
// Whether text is an RFC 3339 date-time in UTC as the worker's --created-at takes it:
// YYYY-MM-DDTHH:MM:SS, optionally a '.' and 1 to 9 digits, then 'Z' (upper case).
bool is_rfc3339_utc(std::string_view text);

} // namespace dem::proto
