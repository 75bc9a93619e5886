#include "proto/rfc3339.hpp"

#include <algorithm>
#include <cstdio>

namespace dem::proto {

namespace {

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

bool is_rfc3339_utc(std::string_view t) {
    const std::size_t dot = t.find('.');
    const std::size_t fraction = dot == std::string_view::npos ? 0 : t.size() - 1 - (dot + 1);
    return t.size() >= 20 && t[10] == 'T' && t.back() == 'Z' && fraction <= 9 &&
           parse_rfc3339(t).has_value();
}

} // namespace dem::proto
