#include "proto/series_text.hpp"

#include <algorithm>
#include <charconv>
#include <cstdio>

namespace dem::proto::series {

bool is_integer_column(std::size_t k) {
    return k == 0 || k == column_count - 1;
}

std::optional<std::size_t> column_index(std::string_view name) {
    for (std::size_t k = 0; k < column_count; ++k)
        if (columns[k] == name)
            return k;
    return std::nullopt;
}

std::int64_t stage_of_step(const std::vector<std::int64_t>& ended_at, std::size_t stages,
                           std::int64_t step) {
    std::size_t k = 0;
    while (k < ended_at.size() && step > ended_at[k])
        ++k;
    return static_cast<std::int64_t>(stages == 0 ? 0 : std::min(k, stages - 1));
}

std::string header_line() {
    std::string s;
    for (std::size_t k = 0; k < column_count; ++k) {
        s += k ? "," : "";
        s += columns[k];
    }
    return s + "\n";
}

std::string format_row(const Row& row) {
    std::string s;
    char buf[40];
    for (std::size_t k = 0; k < column_count; ++k) {
        if (is_integer_column(k))
            std::snprintf(buf, sizeof buf, "%s%lld", k ? "," : "", static_cast<long long>(row[k]));
        else
            std::snprintf(buf, sizeof buf, "%s%.17g", k ? "," : "", row[k]);
        s += buf;
    }
    return s + "\n";
}

std::optional<Row> parse_row(std::string_view line) {
    Row row{};
    std::size_t at = 0;
    for (std::size_t k = 0; k < column_count; ++k) {
        const std::size_t comma = line.find(',', at);
        const bool last = k + 1 == column_count;
        if (last != (comma == std::string_view::npos))
            return std::nullopt;
        const std::string_view field = line.substr(at, last ? line.size() - at : comma - at);
        const char* end = field.data() + field.size();
        if (is_integer_column(k)) {
            long long v = 0;
            const auto r = std::from_chars(field.data(), end, v);
            if (r.ec != std::errc() || r.ptr != end)
                return std::nullopt;
            row[k] = static_cast<double>(v);
        } else {
            // from_chars for doubles also reads "inf" and "nan", which %.17g writes.
            const auto r = std::from_chars(field.data(), end, row[k]);
            if (r.ec != std::errc() || r.ptr != end)
                return std::nullopt;
        }
        at = comma + 1;
    }
    return row;
}

} // namespace dem::proto::series
