// The job's time series (result.h5's /series, docs/results.md), one entry per sample, and
// series.csv, the samples so far, which demd reads for the live series of a running job.
#pragma once

#include "engine/protocol/driver.hpp"
#include "proto/series_text.hpp"

#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace dem::server {

struct Series {
    std::vector<std::int64_t> step;
    std::vector<double> time, mean_height, mean_height_normalised, kinetic_energy,
        kinetic_energy_total, kinetic_translational, kinetic_rotational, max_velocity, max_force,
        mean_force, mean_displacement, max_overlap, wall_seconds;
    std::vector<std::int64_t> stage; // not in the checkpoint: stage_of_step gives it again

    void add(const engine::Sample& s, double overlap, std::int64_t stage_index);

    // Sample i as a line of series.csv, in proto::series::columns order.
    proto::series::Row row(std::size_t i) const;

    // f(column) for each column of doubles, in the checkpoint's order.
    template <class F>
    void for_each_column(F&& f) {
        each_column(*this, f);
    }
    template <class F>
    void for_each_column(F&& f) const {
        each_column(*this, f);
    }

private:
    template <class S, class F>
    static void each_column(S& s, F& f) {
        for (auto* v : {&s.time, &s.mean_height, &s.mean_height_normalised, &s.kinetic_energy,
                        &s.kinetic_energy_total, &s.kinetic_translational, &s.kinetic_rotational,
                        &s.max_velocity, &s.max_force, &s.mean_force, &s.mean_displacement,
                        &s.max_overlap, &s.wall_seconds})
            f(*v);
    }
};

// series.csv (proto/series_text.hpp): written whole when the run starts (a resume's samples come
// from its checkpoint), then a sample a line, flushed at each progress report. A failed write
// ends the file (logged once through `say`), not the run: result.h5 holds the series.
class SeriesLog {
public:
    SeriesLog(const std::string& path, const Series& series,
              std::function<void(const std::string&)> say);
    ~SeriesLog();
    SeriesLog(const SeriesLog&) = delete;
    SeriesLog& operator=(const SeriesLog&) = delete;

    void append_last(const Series& series);
    void flush();

private:
    void put(const std::string& line);
    void fail();

    std::string path_;
    std::function<void(const std::string&)> say_;
    std::FILE* file_ = nullptr;
};

} // namespace dem::server
