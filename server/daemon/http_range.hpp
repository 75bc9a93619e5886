// The HTTP Range header (RFC 7233), single byte ranges only: "bytes=A-B", "bytes=A-",
// "bytes=-N". Multiple ranges and syntactically invalid headers are ignored (the whole file is
// served, as RFC 7233 allows); a valid range that starts beyond the end answers 416.
#pragma once

#include <cstdint>
#include <string_view>

namespace dem::server::daemon {

struct RangeRequest {
    enum class Kind {
        none,          // no Range header (or one to ignore): 200 with the whole file
        partial,       // 206 with bytes [first, last]
        unsatisfiable, // 416 with Content-Range: bytes */size
    };
    Kind kind = Kind::none;
    std::uint64_t first = 0; // inclusive
    std::uint64_t last = 0;  // inclusive
    std::uint64_t length() const { return last - first + 1; }
};

RangeRequest parse_range(std::string_view header, std::uint64_t file_size);

} // namespace dem::server::daemon
