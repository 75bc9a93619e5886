// series.csv: the job's time series as dem-worker writes it while it runs, one line a sample
// (docs/results.md, "series.csv"), read back by demd for the live series. Its columns are
// result.h5's /series datasets, in the same order, and `stage`.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dem::proto::series {

// The columns, in file order: `step` (int64), the doubles, then `stage` (int64: the index of the
// protocol stage the sample was taken in).
inline constexpr std::array<std::string_view, 15> columns = {
    "step",
    "time",
    "mean_height",
    "mean_height_normalised",
    "kinetic_energy",
    "kinetic_energy_total",
    "kinetic_energy_translational",
    "kinetic_energy_rotational",
    "max_velocity",
    "max_force",
    "mean_force",
    "mean_displacement",
    "max_overlap",
    "wall_seconds",
    "stage",
};
inline constexpr std::size_t column_count = columns.size();
// Whether a column holds integers (step, stage) rather than doubles.
bool is_integer_column(std::size_t k);
// The column's index, or nullopt for a name that is not one.
std::optional<std::size_t> column_index(std::string_view name);

constexpr std::string_view file_name = "series.csv";

// One sample: every column as a double (the integers are exact below 2^53).
using Row = std::array<double, column_count>;

// The `stage` of a sample at `step`, of a protocol of `stages` stages whose first
// ended_at.size() have ended, at those steps: the first stage not ended before the step (the
// sample where one stage ends and the next begins is the ending stage's last), at most the last.
std::int64_t stage_of_step(const std::vector<std::int64_t>& ended_at, std::size_t stages,
                           std::int64_t step);

// The first line: the column names, comma-separated, then '\n'.
std::string header_line();
// A sample's line: integers as integers, doubles with 17 significant digits (they read back
// to the same bits), then '\n'.
std::string format_row(const Row& row);
// A line without its '\n'; nullopt unless it has exactly column_count numbers.
std::optional<Row> parse_row(std::string_view line);

} // namespace dem::proto::series
