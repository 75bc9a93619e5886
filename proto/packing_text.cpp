#include "proto/packing_text.hpp"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>

namespace dem::proto {

namespace {

// Shortest text that reads back as the same double ("-0.5", "2.1e-07", "nan", "inf").
std::string format_number(double v) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

// A distance for a message: 6 significant digits are enough and avoid 2.0999999999999997e-07.
std::string format_distance(double v) {
    char buf[64];
    const int n = std::snprintf(buf, sizeof buf, "%.6g", v);
    return std::string(buf, static_cast<std::size_t>(std::max(n, 0)));
}

// A token from the input, quoted for a message: control bytes escaped, long tokens cut.
std::string printable(std::string_view token) {
    constexpr std::size_t max_shown = 40;
    std::string out;
    const std::size_t shown = std::min(token.size(), max_shown);
    for (std::size_t i = 0; i < shown; ++i) {
        const auto c = static_cast<unsigned char>(token[i]);
        if (c < 0x20 || c == 0x7f) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\x%02x", c);
            out += buf;
        } else {
            out += static_cast<char>(c);
        }
    }
    if (token.size() > max_shown) {
        out += "...";
    }
    return out;
}

constexpr const char* column_names[3] = {"x", "y", "z"};

constexpr bool is_space(char c) noexcept {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

std::string too_many_spheres(std::size_t count, std::size_t limit) {
    return std::to_string(count) + " spheres exceed the limit of " + std::to_string(limit) +
           " (limit max_spheres)";
}

// How errors name sphere i: by source line when known, else by 1-based sphere number.
class SphereNames {
public:
    SphereNames(const PackingData& p, const std::vector<std::size_t>* source_lines)
        : lines_(source_lines) {
        if (lines_ == nullptr && !p.lines.empty() && p.lines.size() == p.positions.size()) {
            lines_ = &p.lines;
        }
        if (lines_ != nullptr && lines_->size() != p.positions.size()) {
            throw std::invalid_argument("validate_packing: " + std::to_string(lines_->size()) +
                                        " source lines for " + std::to_string(p.positions.size()) +
                                        " spheres");
        }
    }
    std::size_t number(std::size_t i) const { return lines_ != nullptr ? (*lines_)[i] : i + 1; }
    std::string one(std::size_t i) const {
        return (lines_ != nullptr ? "line " : "sphere ") + std::to_string(number(i));
    }
    std::string two(std::size_t i, std::size_t j) const {
        return (lines_ != nullptr ? "lines " : "spheres ") + std::to_string(number(i)) + " and " +
               std::to_string(number(j));
    }
    [[noreturn]] void fail(std::size_t i, std::string reason) const {
        throw PackingError(one(i), number(i), 0, std::move(reason));
    }

private:
    const std::vector<std::size_t>* lines_;
};

// Hash of an integer cell (ix, iy, iz); the table size is a power of two, take the high bits.
inline std::uint64_t cell_hash(std::int64_t ix, std::int64_t iy, std::int64_t iz) noexcept {
    std::uint64_t h = static_cast<std::uint64_t>(ix) * 0x9E3779B97F4A7C15ULL;
    h ^= static_cast<std::uint64_t>(iy) * 0xC2B2AE3D27D4EB4FULL;
    h ^= static_cast<std::uint64_t>(iz) * 0x165667B19E3779F9ULL;
    h ^= h >> 29;
    h *= 0xBF58476D1CE4E5B9ULL;
    h ^= h >> 32;
    return h;
}

// The first pair (i, j), i < j in sphere order, with |r_i - r_j| < min_sep, or {n, n} if none.
//
// Cells of side h >= 2.5 min_sep, hashed into a table of buckets (counting sort, so the spheres
// of a bucket are in sphere order). A partner of sphere i lies within min_sep <= 0.4 h of it
// along every axis, hence in i's own cell or the neighbour cell on the side of the nearer face:
// the 2 x 2 x 2 block of cells around i's nearest cell corner. (0.4 rather than 0.5 leaves a
// margin far larger than the rounding of x / h.) Every pair is seen from its first sphere; hash
// collisions only add candidates, the distance test decides.
std::pair<std::size_t, std::size_t> first_close_pair(const PackingData& p, double min_sep) {
    const std::size_t n = p.positions.size();
    if (n < 2 || !(min_sep > 0)) {
        return {n, n};
    }
    double max_abs = 0;
    for (const auto& r : p.positions) {
        for (double c : r) {
            max_abs = std::max(max_abs, std::abs(c));
        }
    }
    // Keep |x / h| <= 1e13, so that its rounding error (~1e-3) stays well inside the margin and
    // cell indices are far from int64 overflow: with coordinates that large relative to min_sep
    // the cells are just bigger, still correct.
    constexpr double max_cells_per_axis = 1e13;
    const double h = std::max(2.5 * min_sep, max_abs / max_cells_per_axis);
    const double inv_h = 1 / h;

    if (n > (std::size_t{1} << 30)) {
        throw std::length_error("validate_packing: too many spheres for the close-centre search");
    }
    const std::size_t table_size = std::bit_ceil(2 * n);
    const int shift = 64 - std::countr_zero(table_size);
    auto bucket_of = [&](std::int64_t ix, std::int64_t iy, std::int64_t iz) {
        return static_cast<std::size_t>(cell_hash(ix, iy, iz) >> shift);
    };
    auto cell_of = [&](double c) { return static_cast<std::int64_t>(std::floor(c * inv_h)); };

    std::vector<std::uint32_t> start(table_size + 1, 0);
    std::vector<std::uint32_t> bucket(n);
    for (std::size_t i = 0; i < n; ++i) {
        const auto& r = p.positions[i];
        bucket[i] =
            static_cast<std::uint32_t>(bucket_of(cell_of(r[0]), cell_of(r[1]), cell_of(r[2])));
        ++start[bucket[i] + 1];
    }
    for (std::size_t b = 0; b < table_size; ++b) {
        start[b + 1] += start[b];
    }
    std::vector<std::uint32_t> order(n);
    {
        std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
        for (std::size_t i = 0; i < n; ++i) {
            order[fill[bucket[i]]++] = static_cast<std::uint32_t>(i);
        }
    }

    const double min_sep2 = min_sep * min_sep;
    for (std::size_t i = 0; i < n; ++i) {
        const auto& ri = p.positions[i];
        std::int64_t cell[3][2];
        for (int a = 0; a < 3; ++a) {
            const double s = ri[a] * inv_h;
            const double f = std::floor(s);
            cell[a][0] = static_cast<std::int64_t>(f);
            cell[a][1] = cell[a][0] + (s - f < 0.5 ? -1 : 1);
        }
        std::size_t best = n;
        for (int k = 0; k < 8; ++k) {
            const std::size_t b = bucket_of(cell[0][k & 1], cell[1][(k >> 1) & 1], cell[2][k >> 2]);
            // Two of the 8 cells may share a bucket (a hash collision): scanning it twice only
            // repeats distance tests.
            for (std::uint32_t q = start[b]; q < start[b + 1]; ++q) {
                const std::size_t j = order[q];
                if (j <= i || j >= best) {
                    continue;
                }
                const auto& rj = p.positions[j];
                const double dx = ri[0] - rj[0];
                const double dy = ri[1] - rj[1];
                const double dz = ri[2] - rj[2];
                if (dx * dx + dy * dy + dz * dz < min_sep2) {
                    best = j;
                }
            }
        }
        if (best < n) {
            return {i, best};
        }
    }
    return {n, n};
}

} // namespace

PackingError::PackingError(std::size_t line_, std::string reason_)
    : std::runtime_error(line_ == 0 ? reason_ : "line " + std::to_string(line_) + ": " + reason_),
      line(line_), reason(std::move(reason_)) {}

PackingError::PackingError(const std::string& location, std::size_t line_, std::size_t other_line_,
                           std::string reason_)
    : std::runtime_error(location.empty() ? reason_ : location + ": " + reason_), line(line_),
      other_line(other_line_), reason(std::move(reason_)) {}

ColumnLayout parse_column_layout(const std::vector<std::string>& names) {
    if (names.size() < 3 || names.size() > max_columns) {
        throw std::invalid_argument("expected 3 to " + std::to_string(max_columns) +
                                    " column names, got " + std::to_string(names.size()));
    }
    ColumnLayout layout;
    int seen[4] = {0, 0, 0, 0};
    for (std::size_t k = 0; k < names.size(); ++k) {
        const std::string& n = names[k];
        Column c = Column::skip;
        if (n == "x") {
            c = Column::x;
        } else if (n == "y") {
            c = Column::y;
        } else if (n == "z") {
            c = Column::z;
        } else if (n == "d") {
            c = Column::d;
        } else if (n != "_" && n != "id") {
            throw std::invalid_argument("column " + std::to_string(k + 1) + " '" + printable(n) +
                                        "': the names are x, y, z, d, and _ or id to skip one");
        }
        if (c != Column::skip && ++seen[static_cast<int>(c)] > 1) {
            throw std::invalid_argument("'" + n + "' named twice");
        }
        layout.push_back(c);
    }
    for (const char* axis : {"x", "y", "z"}) {
        if (std::find(names.begin(), names.end(), axis) == names.end()) {
            throw std::invalid_argument(std::string("no '") + axis + "' column");
        }
    }
    return layout;
}

namespace {

// The layouts that a file without packing.columns may have, by its column count.
const ColumnLayout xyz = {Column::x, Column::y, Column::z};
const ColumnLayout xyzd = {Column::x, Column::y, Column::z, Column::d};

// A default layout that the values show to be another one: an "x" column of consecutive
// integers (an id column), or a "d" column whose spread no bead set has (a coordinate). Both
// are told to the user with the layout they look like and the packing.columns that reads it.
void check_default_layout(const PackingData& p) {
    const std::size_t n = p.positions.size();
    if (p.diameters.empty() || n < 3) {
        return;
    }
    bool counting = true;
    for (std::size_t i = 0; i < n && counting; ++i) {
        const double v = p.positions[i][0];
        counting = v == std::floor(v) && (i == 0 || v == p.positions[i - 1][0] + 1);
    }
    if (counting) {
        throw PackingError(p.lines.empty() ? 0 : p.lines[0],
                           "the first column counts 1 by 1 (" + format_number(p.positions[0][0]) +
                               ", " + format_number(p.positions[1][0]) + ", " +
                               format_number(p.positions[2][0]) +
                               ", ...): it looks like an id column, \"id x y z\", not \"x y z "
                               "d\"; give packing.columns, e.g. [\"id\", \"x\", \"y\", \"z\"]");
    }
    double mean = 0;
    for (const double d : p.diameters) {
        mean += d;
    }
    mean /= static_cast<double>(n);
    double var = 0;
    for (const double d : p.diameters) {
        var += (d - mean) * (d - mean);
    }
    const double cv = std::sqrt(var / static_cast<double>(n)) / mean;
    if (cv > max_diameter_variation) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.2f", cv);
        throw PackingError(0, "the fourth column varies too much for diameters (coefficient of "
                              "variation " +
                                  std::string(buf) + ", above " +
                                  format_distance(max_diameter_variation) +
                                  "): it looks like a coordinate, as in \"id x y z\"; give "
                                  "packing.columns, e.g. [\"id\", \"x\", \"y\", \"z\"] or "
                                  "[\"x\", \"y\", \"z\", \"_\"]");
    }
}

} // namespace

PackingData parse_packing_text(std::string_view text, const PackingLimits& limits,
                               const ColumnLayout& columns) {
    PackingData out;
    if (text.starts_with("\xEF\xBB\xBF")) {
        text.remove_prefix(3);
    }
    {
        // One reservation instead of log(N) regrowths; a line per sphere at most.
        const std::size_t lines =
            static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n')) + 1;
        const std::size_t guess = std::min(lines, limits.max_spheres + 1);
        out.positions.reserve(guess);
        out.lines.reserve(guess);
    }

    const bool given = !columns.empty();
    const ColumnLayout* layout = given ? &columns : nullptr;   // default: chosen at the first line
    std::size_t columns_expected = given ? columns.size() : 0; // 0 until the first data line
    std::size_t first_data_line = 0;
    std::size_t line_no = 0;
    std::size_t pos = 0;
    const auto role_name = [](Column c) {
        return c == Column::d ? std::string("diameter")
                              : std::string(1, "xyz"[static_cast<int>(c)]);
    };
    while (pos <= text.size()) { // a text ending in '\n' gets an empty last line: harmless
        std::size_t end = text.find('\n', pos);
        if (end == std::string_view::npos) {
            end = text.size();
        }
        ++line_no;
        std::string_view line = text.substr(pos, end - pos);
        pos = end + 1;
        if (const std::size_t hash = line.find('#'); hash != std::string_view::npos) {
            line = line.substr(0, hash);
        }

        // The line's tokens first (their count decides the default layout), then their values.
        std::string_view tokens[max_columns];
        std::size_t count = 0;
        bool comma_pending = false; // a comma was read and no value after it yet
        std::size_t i = 0;
        const std::size_t len = line.size();
        while (true) {
            while (i < len && is_space(line[i])) {
                ++i;
            }
            if (i == len) {
                break;
            }
            if (line[i] == ',') {
                if (count == 0 || comma_pending) {
                    throw PackingError(line_no, "empty column " + std::to_string(count + 1) +
                                                    " (a comma must stand between two values)");
                }
                comma_pending = true;
                ++i;
                continue;
            }
            const std::size_t token_start = i;
            while (i < len && !is_space(line[i]) && line[i] != ',') {
                ++i;
            }
            if (count < max_columns) {
                tokens[count] = line.substr(token_start, i - token_start);
            }
            comma_pending = false;
            ++count; // counted beyond max_columns for the message below
        }
        if (comma_pending) {
            throw PackingError(line_no, "empty column " + std::to_string(count + 1) +
                                            " (a comma must stand between two values)");
        }
        if (count == 0) {
            continue; // blank or comment line
        }
        if (columns_expected == 0) {
            if (count < 3 || count > 4) {
                // A first column that is no number is a header line; name that first.
                double v = 0;
                const auto r =
                    std::from_chars(tokens[0].data(), tokens[0].data() + tokens[0].size(), v);
                if (r.ec != std::errc() || r.ptr != tokens[0].data() + tokens[0].size()) {
                    throw PackingError(line_no, "column 1 '" + printable(tokens[0]) +
                                                    "' is not a number (start header lines "
                                                    "with '#')");
                }
                throw PackingError(
                    line_no, "3 or 4 columns expected (x y z [d]), got " + std::to_string(count) +
                                 (count > 4 ? "; another layout needs packing.columns" : ""));
            }
            layout = count == 3 ? &xyz : &xyzd;
        }
        if (first_data_line == 0) {
            first_data_line = line_no;
            if (columns_expected == 0) {
                columns_expected = count;
            }
        }
        if (count != columns_expected) {
            throw PackingError(line_no,
                               std::to_string(columns_expected) + " columns expected (" +
                                   (given ? std::string("packing.columns")
                                          : "as on line " + std::to_string(first_data_line)) +
                                   "), got " + std::to_string(count));
        }
        double values[4] = {0, 0, 0, 0}; // x, y, z, d
        for (std::size_t k = 0; k < count; ++k) {
            const Column role = (*layout)[k];
            if (role == Column::skip) {
                continue;
            }
            const std::string_view token = tokens[k];
            std::string_view digits = token;
            if (digits.size() > 1 && digits[0] == '+' && digits[1] != '-' && digits[1] != '+') {
                digits.remove_prefix(1);
            }
            double v = 0;
            const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), v);
            const auto column = [&] {
                return "column " + std::to_string(k + 1) + " '" + printable(token) + "'";
            };
            if (r.ec == std::errc::result_out_of_range) {
                throw PackingError(line_no, column() + " is out of range for a double");
            }
            if (r.ec != std::errc() || r.ptr != digits.data() + digits.size()) {
                std::string reason = column() + " is not a number";
                if (line_no == first_data_line && k == 0) {
                    reason += " (start header lines with '#')";
                }
                throw PackingError(line_no, std::move(reason));
            }
            if (!std::isfinite(v)) {
                throw PackingError(line_no, role_name(role) + " is " + printable(token));
            }
            if (role == Column::d && !(v > 0)) {
                throw PackingError(line_no, "diameter " + printable(token) + " must be positive");
            }
            values[static_cast<int>(role)] = v;
        }
        if (out.positions.size() >= limits.max_spheres) {
            throw PackingError(line_no, "sphere " + std::to_string(out.positions.size() + 1) +
                                            " exceeds the limit of " +
                                            std::to_string(limits.max_spheres) +
                                            " spheres (limit max_spheres)");
        }
        out.positions.push_back({values[0], values[1], values[2]});
        if (std::find(layout->begin(), layout->end(), Column::d) != layout->end()) {
            out.diameters.push_back(values[3]);
        }
        out.lines.push_back(line_no);
    }
    if (out.positions.empty()) {
        throw PackingError(0, "empty packing: no sphere lines");
    }
    if (!given) {
        check_default_layout(out);
    }
    return out;
}

std::string read_packing_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        const int err = errno;
        throw PackingError(0, "cannot read '" + path +
                                  "': " + (err != 0 ? std::strerror(err) : "cannot open"));
    }
    in.seekg(0, std::ios::end);
    const std::streamoff size = in.tellg();
    in.seekg(0, std::ios::beg);
    std::string text;
    if (size > 0) {
        text.resize(static_cast<std::size_t>(size));
        in.read(text.data(), size);
    }
    if (!in) {
        throw PackingError(0, "cannot read '" + path + "': read error");
    }
    return text;
}

PackingData read_packing_file(const std::string& path, const PackingLimits& limits,
                              const ColumnLayout& columns) {
    return parse_packing_text(read_packing_bytes(path), limits, columns);
}

void validate_packing(const PackingData& p, double min_separation, const PackingLimits& limits,
                      const std::vector<std::size_t>* source_lines) {
    const std::size_t n = p.positions.size();
    const SphereNames names(p, source_lines);
    if (n == 0) {
        const bool text = source_lines != nullptr || !p.lines.empty();
        throw PackingError(0,
                           text ? "empty packing: no sphere lines" : "empty packing: no spheres");
    }
    if (n > limits.max_spheres) {
        throw PackingError(0, too_many_spheres(n, limits.max_spheres));
    }
    if (!p.diameters.empty() && p.diameters.size() != n) {
        throw PackingError(0, std::to_string(p.diameters.size()) + " diameters for " +
                                  std::to_string(n) + " positions");
    }
    for (std::size_t i = 0; i < n; ++i) {
        for (int a = 0; a < 3; ++a) {
            if (!std::isfinite(p.positions[i][a])) {
                names.fail(i, std::string(column_names[a]) + " is " +
                                  format_number(p.positions[i][a]));
            }
        }
    }
    for (std::size_t i = 0; i < p.diameters.size(); ++i) {
        const double d = p.diameters[i];
        if (!std::isfinite(d)) {
            names.fail(i, "diameter is " + format_number(d));
        }
        if (!(d > 0)) {
            names.fail(i, "diameter " + format_number(d) + " must be positive");
        }
    }
    const auto [i, j] = first_close_pair(p, min_separation);
    if (i < n) {
        const auto& a = p.positions[i];
        const auto& b = p.positions[j];
        const double dist = std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        throw PackingError(names.two(i, j), names.number(i), names.number(j),
                           "centres " + format_distance(dist) + " apart (closer than " +
                               format_distance(min_separation) + ")");
    }
}

double resolve_length_unit(std::optional<double> given_length_unit, const PackingData& p) {
    if (given_length_unit) {
        if (!(*given_length_unit > 0) || !std::isfinite(*given_length_unit)) {
            throw std::invalid_argument("length unit must be a positive number, got " +
                                        format_number(*given_length_unit));
        }
        return *given_length_unit;
    }
    if (p.diameters.empty()) {
        return 1.0;
    }
    double sum = 0;
    for (double d : p.diameters) {
        sum += d;
    }
    return sum / static_cast<double>(p.diameters.size());
}

} // namespace dem::proto
