#include "server/worker/series.hpp"

#include <cerrno>
#include <cstring>

namespace dem::server {

void Series::add(const engine::Sample& s, double overlap, std::int64_t stage_index) {
    step.push_back(s.step);
    stage.push_back(stage_index);
    time.push_back(s.time);
    mean_height.push_back(s.obs.mean_height);
    mean_height_normalised.push_back(s.mean_height_normalised);
    kinetic_energy.push_back(s.obs.kinetic_energy_per_sphere);
    kinetic_energy_total.push_back(s.obs.kinetic_energy);
    kinetic_translational.push_back(s.obs.kinetic_translational);
    kinetic_rotational.push_back(s.obs.kinetic_rotational);
    max_velocity.push_back(s.obs.max_velocity);
    max_force.push_back(s.obs.max_force);
    mean_force.push_back(s.obs.mean_force);
    mean_displacement.push_back(s.obs.mean_displacement);
    max_overlap.push_back(overlap);
    wall_seconds.push_back(s.wall_seconds);
}

proto::series::Row Series::row(std::size_t i) const {
    return {static_cast<double>(step[i]),
            time[i],
            mean_height[i],
            mean_height_normalised[i],
            kinetic_energy[i],
            kinetic_energy_total[i],
            kinetic_translational[i],
            kinetic_rotational[i],
            max_velocity[i],
            max_force[i],
            mean_force[i],
            mean_displacement[i],
            max_overlap[i],
            wall_seconds[i],
            static_cast<double>(stage[i])};
}

SeriesLog::SeriesLog(const std::string& path, const Series& series,
                     std::function<void(const std::string&)> say)
    : path_(path), say_(std::move(say)), file_(std::fopen(path.c_str(), "w")) {
    if (!file_) {
        fail();
        return;
    }
    put(proto::series::header_line());
    for (std::size_t i = 0; i < series.step.size(); ++i)
        put(proto::series::format_row(series.row(i)));
    flush();
}

SeriesLog::~SeriesLog() {
    if (file_)
        std::fclose(file_);
}

void SeriesLog::append_last(const Series& series) {
    if (file_ && !series.step.empty())
        put(proto::series::format_row(series.row(series.step.size() - 1)));
}

void SeriesLog::flush() {
    if (file_ && std::fflush(file_) != 0)
        fail();
}

void SeriesLog::put(const std::string& line) {
    if (file_ && std::fwrite(line.data(), 1, line.size(), file_) != line.size())
        fail();
}

void SeriesLog::fail() {
    const int e = errno;
    say_(path_ + ": " + (e ? std::strerror(e) : "write failed") +
         "; the live series stops here (result.h5 will hold the whole series)");
    if (file_)
        std::fclose(file_);
    file_ = nullptr;
}

} // namespace dem::server
