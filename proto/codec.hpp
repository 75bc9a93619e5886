// Byte codecs shared by demd and dem-client: base64 (job.fetch chunks), SHA-256 (file checksums)
// and hex, random ids from the kernel, and a UTF-8 check. Pure functions over bytes; no files,
// no network.
#pragma once

#include <array>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace dem::proto {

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

std::string to_hex(const unsigned char* data, std::size_t size);

// n random bytes from the kernel (getrandom), as 2n lower-case hex digits.
std::string random_hex(std::size_t bytes);

// Well-formed UTF-8 (RFC 3629: no overlong forms, no surrogates, nothing above U+10FFFF).
bool is_valid_utf8(std::string_view bytes);

} // namespace dem::proto
