// Small pure helpers of the daemon: base64, SHA-256, RFC 3339 time stamps, random ids and a
// constant-time comparison. No I/O besides sha256_file and random bytes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace dem::server::daemon {

// RFC 4648 base64 with padding. decode returns nullopt for anything that is not canonical
// base64 (bad characters, bad padding, whitespace).
std::string base64_encode(std::string_view bytes);
std::optional<std::string> base64_decode(std::string_view text);

// Incremental SHA-256 (OpenSSL EVP). hex() finishes the digest; update after it throws.
class Sha256 {
public:
    Sha256();
    ~Sha256();
    Sha256(Sha256&&) noexcept;
    Sha256& operator=(Sha256&&) noexcept;
    Sha256(const Sha256&) = delete;
    Sha256& operator=(const Sha256&) = delete;

    void update(const void* data, std::size_t size);
    void update(std::string_view s) { update(s.data(), s.size()); }
    std::array<unsigned char, 32> digest();
    std::string hex();

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

std::string sha256_hex(std::string_view bytes);
// SHA-256 of a whole file; throws std::runtime_error when it cannot be read.
std::string sha256_file(const std::string& path);

std::string to_hex(const unsigned char* data, std::size_t size);

// Milliseconds since the Unix epoch (system clock).
std::int64_t now_ms();
// "2024-05-01T12:34:56.789Z" (UTC, millisecond precision).
std::string format_rfc3339(std::int64_t ms_since_epoch);
// Parses RFC 3339 date-times ("...Z" or "...+02:00", optional fraction); nullopt when invalid.
std::optional<std::int64_t> parse_rfc3339(std::string_view text);

// n random bytes from the kernel (getrandom), as 2n lower-case hex digits.
std::string random_hex(std::size_t bytes);

// Equal contents, in time that depends only on the lengths of the inputs' SHA-256 digests (the
// inputs are hashed first, so the comparison does not leak the length or a matching prefix).
bool constant_time_equal(std::string_view a, std::string_view b);

} // namespace dem::server::daemon
