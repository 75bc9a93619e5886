#include "server/daemon/util.hpp"

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <sys/random.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace dem::server::daemon {

namespace {

constexpr char b64_alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

int b64_value(char c) {
    if (c >= 'A' && c <= 'Z')
        return c - 'A';
    if (c >= 'a' && c <= 'z')
        return c - 'a' + 26;
    if (c >= '0' && c <= '9')
        return c - '0' + 52;
    if (c == '+')
        return 62;
    if (c == '/')
        return 63;
    return -1;
}

// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's days_from_civil).
std::int64_t days_from_civil(std::int64_t y, unsigned m, unsigned d) {
    y -= m <= 2 ? 1 : 0;
    const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
    const auto yoe = static_cast<unsigned>(y - era * 400);
    const unsigned doy = (153 * (m > 2 ? m - 3 : m + 9) + 2) / 5 + d - 1;
    const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

struct Civil {
    std::int64_t y;
    unsigned m, d;
};

Civil civil_from_days(std::int64_t z) {
    z += 719468;
    const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
    const auto doe = static_cast<unsigned>(z - era * 146097);
    const unsigned yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    const std::int64_t y = static_cast<std::int64_t>(yoe) + era * 400;
    const unsigned doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    const unsigned mp = (5 * doy + 2) / 153;
    const unsigned d = doy - (153 * mp + 2) / 5 + 1;
    const unsigned m = mp < 10 ? mp + 3 : mp - 9;
    return {m <= 2 ? y + 1 : y, m, d};
}

bool is_leap(std::int64_t y) {
    return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
}

unsigned days_in_month(std::int64_t y, unsigned m) {
    static constexpr unsigned days[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    return m == 2 && is_leap(y) ? 29 : days[m - 1];
}

} // namespace

std::string base64_encode(std::string_view bytes) {
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    std::size_t i = 0;
    for (; i + 3 <= bytes.size(); i += 3) {
        const auto v = (static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i])) << 16) |
                       (static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i + 1])) << 8) |
                       static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i + 2]));
        out += b64_alphabet[(v >> 18) & 63];
        out += b64_alphabet[(v >> 12) & 63];
        out += b64_alphabet[(v >> 6) & 63];
        out += b64_alphabet[v & 63];
    }
    const std::size_t rest = bytes.size() - i;
    if (rest > 0) {
        std::uint32_t v = static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i])) << 16;
        if (rest == 2)
            v |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[i + 1])) << 8;
        out += b64_alphabet[(v >> 18) & 63];
        out += b64_alphabet[(v >> 12) & 63];
        out += rest == 2 ? b64_alphabet[(v >> 6) & 63] : '=';
        out += '=';
    }
    return out;
}

std::optional<std::string> base64_decode(std::string_view text) {
    if (text.size() % 4 != 0)
        return std::nullopt;
    std::string out;
    out.reserve(text.size() / 4 * 3);
    for (std::size_t i = 0; i < text.size(); i += 4) {
        const bool last = i + 4 == text.size();
        int v[4];
        int pad = 0;
        for (int k = 0; k < 4; ++k) {
            const char c = text[i + static_cast<std::size_t>(k)];
            if (c == '=' && last && k >= 2) {
                v[k] = 0;
                ++pad;
                continue;
            }
            if (pad > 0) // data after padding
                return std::nullopt;
            v[k] = b64_value(c);
            if (v[k] < 0)
                return std::nullopt;
        }
        const auto n = (static_cast<std::uint32_t>(v[0]) << 18) |
                       (static_cast<std::uint32_t>(v[1]) << 12) |
                       (static_cast<std::uint32_t>(v[2]) << 6) | static_cast<std::uint32_t>(v[3]);
        // Canonical: the bits dropped by the padding must be zero.
        if ((pad == 1 && (n & 0xff) != 0) || (pad == 2 && (n & 0xffff) != 0))
            return std::nullopt;
        out += static_cast<char>((n >> 16) & 0xff);
        if (pad < 2)
            out += static_cast<char>((n >> 8) & 0xff);
        if (pad < 1)
            out += static_cast<char>(n & 0xff);
    }
    return out;
}

struct Sha256::Impl {
    EVP_MD_CTX* ctx = nullptr;
    bool finished = false;
    ~Impl() { EVP_MD_CTX_free(ctx); }
};

Sha256::Sha256() : impl_(std::make_unique<Impl>()) {
    impl_->ctx = EVP_MD_CTX_new();
    if (impl_->ctx == nullptr || EVP_DigestInit_ex(impl_->ctx, EVP_sha256(), nullptr) != 1)
        throw std::runtime_error("sha256: cannot initialise the OpenSSL digest");
}
Sha256::~Sha256() = default;
Sha256::Sha256(Sha256&&) noexcept = default;
Sha256& Sha256::operator=(Sha256&&) noexcept = default;

void Sha256::update(const void* data, std::size_t size) {
    if (impl_->finished)
        throw std::logic_error("sha256: update after digest");
    if (size > 0 && EVP_DigestUpdate(impl_->ctx, data, size) != 1)
        throw std::runtime_error("sha256: digest update failed");
}

std::array<unsigned char, 32> Sha256::digest() {
    if (impl_->finished)
        throw std::logic_error("sha256: digest taken twice");
    std::array<unsigned char, 32> out{};
    unsigned int n = 0;
    if (EVP_DigestFinal_ex(impl_->ctx, out.data(), &n) != 1 || n != out.size())
        throw std::runtime_error("sha256: digest failed");
    impl_->finished = true;
    return out;
}

std::string Sha256::hex() {
    const auto d = digest();
    return to_hex(d.data(), d.size());
}

std::string sha256_hex(std::string_view bytes) {
    Sha256 h;
    h.update(bytes);
    return h.hex();
}

std::string sha256_file(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot open '" + path + "'");
    Sha256 h;
    std::vector<char> buf(1 << 16);
    while (f) {
        f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        h.update(buf.data(), static_cast<std::size_t>(f.gcount()));
    }
    if (f.bad())
        throw std::runtime_error("cannot read '" + path + "'");
    return h.hex();
}

std::string to_hex(const unsigned char* data, std::size_t size) {
    static constexpr char digits[] = "0123456789abcdef";
    std::string out;
    out.reserve(2 * size);
    for (std::size_t i = 0; i < size; ++i) {
        out += digits[data[i] >> 4];
        out += digits[data[i] & 15];
    }
    return out;
}

std::int64_t now_ms() {
    using namespace std::chrono;
    return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

std::string format_rfc3339(std::int64_t ms) {
    std::int64_t days = ms / 86'400'000;
    std::int64_t rem = ms % 86'400'000;
    if (rem < 0) {
        rem += 86'400'000;
        --days;
    }
    const Civil c = civil_from_days(days);
    const auto h = rem / 3'600'000, mi = rem / 60'000 % 60, s = rem / 1000 % 60, f = rem % 1000;
    char buf[40];
    std::snprintf(buf, sizeof buf, "%04lld-%02u-%02uT%02lld:%02lld:%02lld.%03lldZ",
                  static_cast<long long>(c.y), c.m, c.d, static_cast<long long>(h),
                  static_cast<long long>(mi), static_cast<long long>(s), static_cast<long long>(f));
    return buf;
}

std::optional<std::int64_t> parse_rfc3339(std::string_view t) {
    std::size_t p = 0;
    auto digits = [&](std::size_t n) -> std::optional<std::int64_t> {
        if (p + n > t.size())
            return std::nullopt;
        std::int64_t v = 0;
        for (std::size_t k = 0; k < n; ++k) {
            const char c = t[p + k];
            if (c < '0' || c > '9')
                return std::nullopt;
            v = v * 10 + (c - '0');
        }
        p += n;
        return v;
    };
    auto expect = [&](char a, char b = '\0') {
        if (p < t.size() && (t[p] == a || (b != '\0' && t[p] == b))) {
            ++p;
            return true;
        }
        return false;
    };
    const auto y = digits(4);
    if (!y || !expect('-'))
        return std::nullopt;
    const auto mo = digits(2);
    if (!mo || !expect('-'))
        return std::nullopt;
    const auto d = digits(2);
    if (!d || !expect('T', 't'))
        return std::nullopt;
    const auto h = digits(2);
    if (!h || !expect(':'))
        return std::nullopt;
    const auto mi = digits(2);
    if (!mi || !expect(':'))
        return std::nullopt;
    const auto s = digits(2);
    if (!s)
        return std::nullopt;
    if (*mo < 1 || *mo > 12 || *d < 1 || *d > days_in_month(*y, static_cast<unsigned>(*mo)) ||
        *h > 23 || *mi > 59 || *s > 60)
        return std::nullopt;
    std::int64_t frac_ms = 0;
    if (expect('.')) {
        std::size_t n = 0;
        std::int64_t scale = 100;
        while (p < t.size() && t[p] >= '0' && t[p] <= '9') {
            frac_ms += (t[p] - '0') * scale;
            scale /= 10;
            ++p;
            ++n;
        }
        if (n == 0)
            return std::nullopt;
    }
    std::int64_t offset_min = 0;
    if (expect('Z', 'z')) {
    } else if (p < t.size() && (t[p] == '+' || t[p] == '-')) {
        const int sign = t[p] == '-' ? -1 : 1;
        ++p;
        const auto oh = digits(2);
        if (!oh || !expect(':'))
            return std::nullopt;
        const auto om = digits(2);
        if (!om || *oh > 23 || *om > 59)
            return std::nullopt;
        offset_min = sign * (*oh * 60 + *om);
    } else {
        return std::nullopt;
    }
    if (p != t.size())
        return std::nullopt;
    const std::int64_t days =
        days_from_civil(*y, static_cast<unsigned>(*mo), static_cast<unsigned>(*d));
    const std::int64_t secs = days * 86400 + *h * 3600 + *mi * 60 + std::min<std::int64_t>(*s, 59);
    return (secs - offset_min * 60) * 1000 + frac_ms;
}

std::string random_hex(std::size_t bytes) {
    std::vector<unsigned char> buf(bytes);
    std::size_t got = 0;
    while (got < bytes) {
        const ssize_t n = getrandom(buf.data() + got, bytes - got, 0);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            throw std::runtime_error(std::string("getrandom: ") + std::strerror(errno));
        }
        got += static_cast<std::size_t>(n);
    }
    return to_hex(buf.data(), buf.size());
}

bool constant_time_equal(std::string_view a, std::string_view b) {
    Sha256 ha, hb;
    ha.update(a);
    hb.update(b);
    const auto da = ha.digest(), db = hb.digest();
    return CRYPTO_memcmp(da.data(), db.data(), da.size()) == 0;
}

} // namespace dem::server::daemon
