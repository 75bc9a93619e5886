// What job.series and job.analysis read from a job's folder (docs/service.md, "Time series and
// analyses"): the samples so far, from the worker's series.csv while it runs and from
// result.h5's /series once that exists, and the analyses of result.h5's /analysis as JSON.
// Called on the file pool; HDF5 calls are serialised here (the library is not thread-safe).
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dem::server::daemon {

struct SeriesQuery {
    std::int64_t since = -1; // samples with step > since
    // The columns besides step (always answered): indices into proto::series::columns, in
    // order; nullopt: all of them.
    std::optional<std::vector<std::size_t>> columns;
    std::size_t limit = 100'000; // at most this many samples, the first ones
};

// {"step": [...], "<column>": [...], ...}: step always, then the columns asked for, in
// proto::series::columns order. A folder with neither file (a queued job) has no samples.
nlohmann::json read_job_series(const std::string& dir, const SeriesQuery& q);
// The columns of the samples in series.csv text (its header checked) with step > q.since.
nlohmann::json series_from_text(const std::string& text, const SeriesQuery& q);

// result.h5's /analysis without the per-sphere datasets; throws ApiError not_found (naming
// the job and its state) when the folder has no result.h5.
nlohmann::json read_job_analysis(const std::string& dir, const std::string& id,
                                 const std::string& state);

} // namespace dem::server::daemon
