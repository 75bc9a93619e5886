// Sphere packings as the lab hands them over: the "x y z [d]" text format and the checks every
// packing goes through, whatever its source (text file, inline text, JSON arrays).
//
// Text format (docs/job-spec.md, "Packing text format"):
//   - one sphere per line: x y z, optionally followed by the diameter d;
//   - columns are separated by whitespace and/or commas; every comma must stand between two
//     values (no empty, leading or trailing column);
//   - '#' starts a comment, on its own line or after the values; blank lines are ignored;
//   - every data line has the same number of columns, 3 or 4 (any other layout, e.g.
//     "id x y z d", is read with packing.columns);
//   - numbers as strtod reads them in the "C" locale (a leading '+' is allowed), finite;
//     diameters > 0. A UTF-8 byte order mark at the start is skipped.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace dem::proto {

struct PackingData {
    std::vector<std::array<double, 3>> positions; // input units
    std::vector<double> diameters;                // empty when the source had no diameter column
    std::vector<std::size_t> lines;               // 1-based source line of each sphere (text only)

    bool operator==(const PackingData&) const = default;
};

// A packing that cannot be used. what() is a complete message for a human, naming where:
//   "line 12: column 3 'abc' is not a number"      (text: 1-based line in the source)
//   "sphere 17: diameter -0.5 must be positive"    (arrays: 1-based sphere number)
//   "lines 3 and 8: centres 2.1e-07 apart (closer than 1e-06)"
//   "empty packing: no sphere lines"               (not tied to a line: line == 0)
struct PackingError : std::runtime_error {
    // what() == "line N: reason", or just reason when line == 0.
    PackingError(std::size_t line, std::string reason);
    // what() == location + ": " + reason (location e.g. "sphere 17", "lines 3 and 8").
    PackingError(const std::string& location, std::size_t line, std::size_t other_line,
                 std::string reason);

    std::size_t line;           // line (or sphere number, for arrays) of the error; 0 = none
    std::size_t other_line = 0; // the second line/sphere of a pair of close centres, else 0
    std::string reason;         // the message without its location
};

struct PackingLimits {
    std::size_t max_spheres = 2'000'000;
};

// What a column of a packing text holds: a coordinate, the diameter, or nothing to read (an id,
// a label); the order is that of PackingData's values.
enum class Column { x, y, z, d, skip };
// One role per column (packing.columns). Empty: the default, "x y z" or "x y z d" by the count.
using ColumnLayout = std::vector<Column>;
inline constexpr std::size_t max_columns = 16;
// A fourth column whose coefficient of variation is above this is no bead set's diameters.
inline constexpr double max_diameter_variation = 0.5;

// The layout of packing.columns names: "x", "y", "z" once each, "d" at most once, "_" or "id"
// for a column to skip; 3 to max_columns names. Throws std::invalid_argument naming the problem.
ColumnLayout parse_column_layout(const std::vector<std::string>& names);

// Parses the text format above, in the columns of `columns` when given (every data line then
// has exactly that many columns; skipped columns are not read). Rejects on the spot what a
// single line shows (non-numeric or empty column, wrong column count, NaN/inf, non-positive
// diameter), a sphere beyond limits.max_spheres, and a text without any sphere line. Without
// `columns`, a 4-column text whose values show another layout is refused, naming the layout it
// looks like and suggesting packing.columns: a first column that counts up 1 by 1 (an id
// column) or a fourth column too varied for diameters (coefficient of variation above
// max_diameter_variation). Records each sphere's source line in PackingData::lines. Does not
// look for close centres: call validate_packing for that. Throws PackingError.
PackingData parse_packing_text(std::string_view text, const PackingLimits& limits = {},
                               const ColumnLayout& columns = {});

// The bytes of a packing text file, as read_packing_file reads them (same errors).
std::string read_packing_bytes(const std::string& path);

// Reads a packing text file and parses it (parse_packing_text). A file that cannot be read
// throws PackingError with line 0 ("cannot read 'cyl.txt': No such file or directory").
PackingData read_packing_file(const std::string& path, const PackingLimits& limits = {},
                              const ColumnLayout& columns = {});

// Checks a packing from any source: empty packing, more spheres than limits.max_spheres,
// diameters.size() != positions.size() (when diameters is not empty), NaN/inf coordinates or
// diameters, non-positive diameters, and two centres closer than min_separation (input units;
// the job setup passes min_separation_per_length_unit * length unit; 0 disables the check).
// The close-centre search is O(N) (hashed cell binning). When two or more pairs are too close,
// the reported pair is the first (i, j), i < j, in sphere order.
//
// Errors name the sphere by source line: source_lines[i] when given, else p.lines[i] when
// p.lines has one entry per sphere ("line 12"), else by 1-based sphere number ("sphere 17").
// Throws PackingError.
void validate_packing(const PackingData& p, double min_separation, const PackingLimits& limits,
                      const std::vector<std::size_t>* source_lines = nullptr);

// Centres closer than this many length units are rejected (two spheres in one place).
inline constexpr double min_separation_per_length_unit = 1e-6;

// docs/physics.md: the length unit is the one the job gives, else the mean diameter of the packing,
// else 1. Throws std::invalid_argument for a non-positive given length unit.
double resolve_length_unit(std::optional<double> given_length_unit, const PackingData& p);

} // namespace dem::proto
