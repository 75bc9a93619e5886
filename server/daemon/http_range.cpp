#include "server/daemon/http_range.hpp"

#include <limits>
#include <optional>

namespace dem::server::daemon {

namespace {

std::string_view trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t'))
        s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t'))
        s.remove_suffix(1);
    return s;
}

std::optional<std::uint64_t> number(std::string_view s) {
    if (s.empty() || s.size() > 19)
        return std::nullopt;
    std::uint64_t v = 0;
    for (const char c : s) {
        if (c < '0' || c > '9')
            return std::nullopt;
        v = v * 10 + static_cast<std::uint64_t>(c - '0');
    }
    return v;
}

} // namespace

RangeRequest parse_range(std::string_view header, std::uint64_t size) {
    RangeRequest none;
    header = trim(header);
    constexpr std::string_view unit = "bytes=";
    if (header.size() < unit.size())
        return none;
    for (std::size_t i = 0; i < unit.size(); ++i) {
        const char c = header[i];
        const char lower = (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
        if (lower != unit[i])
            return none;
    }
    const std::string_view spec = trim(header.substr(unit.size()));
    if (spec.find(',') != std::string_view::npos)
        return none; // several ranges: serve the whole file
    const std::size_t dash = spec.find('-');
    if (dash == std::string_view::npos)
        return none;
    const std::string_view a = trim(spec.substr(0, dash)), b = trim(spec.substr(dash + 1));
    RangeRequest r;
    r.kind = RangeRequest::Kind::partial;
    if (a.empty()) { // suffix: the last N bytes
        const auto n = number(b);
        if (!n)
            return none;
        if (*n == 0 || size == 0) {
            r.kind = RangeRequest::Kind::unsatisfiable;
            return r;
        }
        r.first = *n >= size ? 0 : size - *n;
        r.last = size - 1;
        return r;
    }
    const auto first = number(a);
    if (!first)
        return none;
    std::uint64_t last = std::numeric_limits<std::uint64_t>::max();
    if (!b.empty()) {
        const auto l = number(b);
        if (!l || *l < *first)
            return none;
        last = *l;
    }
    if (*first >= size) {
        r.kind = RangeRequest::Kind::unsatisfiable;
        return r;
    }
    r.first = *first;
    r.last = last >= size ? size - 1 : last;
    return r;
}

} // namespace dem::server::daemon
