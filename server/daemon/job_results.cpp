#include "server/daemon/job_results.hpp"

#include "proto/series_text.hpp"
#include "server/daemon/errors.hpp"
#include "server/h5/h5_file.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>

namespace dem::server::daemon {

using nlohmann::json;
namespace series = proto::series;
namespace fs = std::filesystem;

namespace {

std::mutex& hdf5_mutex() {
    static std::mutex m;
    return m;
}

// The columns to answer besides step.
std::vector<std::size_t> columns_of(const SeriesQuery& q) {
    if (q.columns)
        return *q.columns;
    std::vector<std::size_t> all;
    for (std::size_t k = 1; k < series::column_count; ++k)
        all.push_back(k);
    return all;
}

// The answer's columns, empty, in column order (step first).
json empty_columns(const std::vector<std::size_t>& columns) {
    json out = json::object();
    out["step"] = json::array();
    for (const std::size_t k : columns)
        out[std::string(series::columns[k])] = json::array();
    return out;
}

// The stage of each step of an older result.h5 without /series/stage, from the end steps of
// its summary's stages, by the worker's rule.
std::vector<std::int64_t> stages_from_summary(const std::string& summary_text,
                                              const std::vector<std::int64_t>& steps) {
    const json summary = json::parse(summary_text, nullptr, false);
    std::vector<std::int64_t> ends;
    if (summary.is_object() && summary.contains("stages") && summary["stages"].is_array())
        for (const json& st : summary["stages"])
            ends.push_back(st.value("end_step", std::int64_t{0}));
    std::vector<std::int64_t> out;
    out.reserve(steps.size());
    for (const std::int64_t step : steps)
        out.push_back(series::stage_of_step(ends, ends.size(), step));
    return out;
}

json series_from_h5(const std::string& path, const SeriesQuery& q) {
    const std::vector<std::size_t> columns = columns_of(q);
    json out = empty_columns(columns);
    std::lock_guard lock(hdf5_mutex());
    H5File f = H5File::open_read(path);
    const std::vector<std::int64_t> steps = f.read_int64("/series/step");
    const auto first = static_cast<std::size_t>(
        std::upper_bound(steps.begin(), steps.end(), q.since) - steps.begin());
    const std::size_t last = first + std::min(q.limit, steps.size() - first);
    for (std::size_t i = first; i < last; ++i)
        out["step"].push_back(steps[i]);
    for (const std::size_t k : columns) {
        const std::string name(series::columns[k]);
        if (name == "stage") {
            const std::vector<std::int64_t> v =
                f.exists("/series/stage")
                    ? f.read_int64("/series/stage")
                    : stages_from_summary(f.read_string_attribute("/", "summary"), steps);
            for (std::size_t i = first; i < last && i < v.size(); ++i)
                out[name].push_back(v[i]);
        } else {
            const std::vector<double> v = f.read_doubles("/series/" + name);
            for (std::size_t i = first; i < last && i < v.size(); ++i)
                out[name].push_back(v[i]);
        }
    }
    return out;
}

} // namespace

json series_from_text(const std::string& text, const SeriesQuery& q) {
    const std::vector<std::size_t> columns = columns_of(q);
    json out = empty_columns(columns);
    const std::string header = series::header_line();
    if (text.size() < header.size())
        return out; // the worker is writing it
    if (text.compare(0, header.size(), header) != 0)
        throw ApiError(ErrorCode::internal, "series.csv has other columns than this demd reads");
    // Only whole lines (ending in '\n') count; the steps rise, so the first line after `since`
    // is found by bisection over the line starts.
    const std::size_t end = text.rfind('\n') + 1;
    auto line_start_at_or_after = [&](std::size_t at) {
        if (at <= header.size())
            return header.size();
        const std::size_t nl = text.find('\n', at - 1);
        return nl == std::string::npos || nl + 1 > end ? end : nl + 1;
    };
    auto step_at = [&](std::size_t start) {
        const std::size_t comma = text.find(',', start);
        return std::stoll(text.substr(start, comma - start));
    };
    std::size_t lo = header.size(), hi = end; // lines before lo: step <= since; from hi: >
    while (lo < hi) {
        std::size_t mid = line_start_at_or_after(lo + (hi - lo) / 2);
        if (mid >= hi)
            mid = lo;
        if (step_at(mid) > q.since)
            hi = mid;
        else
            lo = text.find('\n', mid) + 1;
    }
    std::size_t count = 0;
    for (std::size_t at = lo; at < end && count < q.limit; ++count) {
        const std::size_t nl = text.find('\n', at);
        const auto row = series::parse_row(std::string_view(text).substr(at, nl - at));
        if (!row)
            throw ApiError(ErrorCode::internal,
                           "series.csv: a line is not a sample (byte " + std::to_string(at) + ")");
        out["step"].push_back(static_cast<std::int64_t>((*row)[0]));
        for (const std::size_t k : columns) {
            json& col = out[std::string(series::columns[k])];
            if (series::is_integer_column(k))
                col.push_back(static_cast<std::int64_t>((*row)[k]));
            else
                col.push_back((*row)[k]);
        }
        at = nl + 1;
    }
    return out;
}

json read_job_series(const std::string& dir, const SeriesQuery& q) {
    const std::string h5 = dir + "/result.h5";
    std::error_code ec;
    if (fs::exists(h5, ec))
        return series_from_h5(h5, q);
    std::ifstream in(dir + "/" + std::string(series::file_name), std::ios::binary);
    if (!in)
        return empty_columns(columns_of(q));
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    return series_from_text(text, q);
}

json read_job_analysis(const std::string& dir, const std::string& id, const std::string& state) {
    const std::string path = dir + "/result.h5";
    std::error_code ec;
    if (!fs::exists(path, ec))
        throw ApiError(ErrorCode::not_found,
                       "job " + id + " has no result.h5 (state " + state +
                           "): the analyses come with it, at the end of a run that did not "
                           "blow up",
                       {{"id", id}, {"state", state}});
    std::lock_guard lock(hdf5_mutex());
    H5File f = H5File::open_read(path);
    auto doubles = [&](const std::string& p) { return json(f.read_doubles("/analysis/" + p)); };
    auto scalar = [&](const std::string& p) {
        const std::vector<double> v = f.read_doubles("/analysis/" + p);
        return v.empty() ? json() : json(v[0]);
    };
    auto integers = [&](const std::string& p) { return json(f.read_int64("/analysis/" + p)); };
    json out = {
        {"neighbours",
         {{"r", doubles("neighbours/r")},
          {"initial", doubles("neighbours/initial")},
          {"final", doubles("neighbours/final")}}},
        {"rdf",
         {{"r", doubles("rdf/r")},
          {"initial", doubles("rdf/initial")},
          {"final", doubles("rdf/final")},
          {"peaks", doubles("rdf/peaks")}}},
        {"neighbour_jump",
         {{"eps", doubles("neighbour_jump/eps")},
          {"initial", doubles("neighbour_jump/initial")},
          {"final", doubles("neighbour_jump/final")}}},
        {"coordination",
         {{"histogram_mobile", integers("coordination/histogram_mobile")},
          {"histogram_interior", integers("coordination/histogram_interior")},
          {"mean_mobile", scalar("coordination/mean_mobile")},
          {"mean_interior", scalar("coordination/mean_interior")}}},
        {"force_distribution",
         {{"x", doubles("force_distribution/x")},
          {"p", doubles("force_distribution/p")},
          {"mean", scalar("force_distribution/mean")}}},
        {"packing_fraction",
         {{"initial", scalar("packing_fraction/initial")},
          {"final", scalar("packing_fraction/final")}}},
        {"interior", {{"volume", scalar("interior/volume")}}},
    };
    if (f.exists("/analysis/stress/sigma")) {
        const std::vector<double> s = f.read_doubles("/analysis/stress/sigma");
        json sigma = json::array();
        for (std::size_t a = 0; a < 3 && s.size() == 9; ++a)
            sigma.push_back({s[3 * a], s[3 * a + 1], s[3 * a + 2]});
        out["stress"] = {{"sigma", sigma},
                         {"pressure", scalar("stress/pressure")},
                         {"q", scalar("stress/q")},
                         {"volume", scalar("stress/volume")}};
    }
    return out;
}

} // namespace dem::server::daemon
