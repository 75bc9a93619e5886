#include "server/worker/stages.hpp"

#include "engine/state_io.hpp"
#include "server/worker/vec3_rows.hpp"

#include <stdexcept>

namespace dem::server {

using engine::Vec3;
using nlohmann::json;

void StageSeries::add(const engine::Sample& s) {
    step.push_back(s.step);
    time.push_back(s.time);
    kinetic_energy.push_back(s.obs.kinetic_energy_per_sphere);
    mean_height.push_back(s.obs.mean_height);
}

void StageSeries::add(const engine::TiltSample& s) {
    add(s.sample);
    angle.push_back(s.angle);
    sliding_fraction.push_back(s.sliding_fraction);
}

engine::TiltSettings tilt_settings(const proto::TiltStage& t) {
    engine::TiltSettings s;
    s.axis = {t.axis[0], t.axis[1], t.axis[2]};
    s.rate = t.rate;
    s.max_angle = t.max_angle;
    s.avalanche_kinetic_energy = t.avalanche_kinetic_energy;
    s.precursor_kinetic_energy = t.precursor_kinetic_energy;
    s.after_avalanche = t.after_avalanche;
    return s;
}

json stage_summary(const StageRecord& s) {
    json o = {{"kind", s.kind},
              {"name", s.name},
              {"steps", s.end_step - s.start_step},
              {"start_step", s.start_step},
              {"end_step", s.end_step},
              {"stop_reason", s.stop_reason},
              {"mean_displacement", s.mean_displacement},
              {"max_displacement", s.max_displacement}};
    if (s.kind == "tilt") {
        const engine::TiltState& t = s.tilt;
        o["avalanche_angle"] = t.avalanche_angle ? json(*t.avalanche_angle) : json(nullptr);
        o["sliding_fraction_before"] =
            t.sliding_fraction_before ? json(*t.sliding_fraction_before) : json(nullptr);
        json precursors = json::array();
        for (const engine::Precursor& p : t.precursors)
            precursors.push_back({{"angle", p.angle}, {"kinetic_energy", p.kinetic_energy}});
        o["precursors"] = std::move(precursors);
        o["final_angle"] = s.series.angle.empty() ? json(nullptr) : json(s.series.angle.back());
    }
    return o;
}

void write_stage(H5File& h5, std::size_t k, const StageRecord& s) {
    const std::string g = "/stages/" + std::to_string(k);
    h5.write(g + "/series/step", s.series.step);
    h5.write(g + "/series/time", s.series.time);
    h5.write(g + "/series/kinetic_energy", s.series.kinetic_energy);
    h5.write(g + "/series/mean_height", s.series.mean_height);
    if (s.kind == "tilt") {
        h5.write(g + "/series/angle", s.series.angle);
        h5.write(g + "/series/sliding_fraction", s.series.sliding_fraction);
    }
    write_rows3(h5, g + "/final/position", s.final_position);
    h5.write_attribute(g, "kind", s.kind);
    h5.write_attribute(g, "name", s.name);
    h5.write_attribute(g, "stop_reason", s.stop_reason);
}

namespace {

using namespace engine::state_io;

void put_optional(std::ostream& out, const std::optional<double>& v) {
    put(out, static_cast<std::uint8_t>(v ? 1 : 0));
    put(out, v.value_or(0.0));
}

std::optional<double> get_optional(std::istream& in) {
    std::uint8_t has = 0;
    double v = 0;
    get(in, has);
    get(in, v);
    return has != 0 ? std::optional<double>(v) : std::nullopt;
}

void put_flag(std::ostream& out, bool b) {
    put(out, static_cast<std::uint8_t>(b ? 1 : 0));
}

bool get_flag(std::istream& in) {
    std::uint8_t b = 0;
    get(in, b);
    return b != 0;
}

} // namespace

void save_stages(std::ostream& out, const std::vector<StageRecord>& stages, std::size_t current) {
    put(out, static_cast<std::uint64_t>(stages.size()));
    put(out, static_cast<std::uint64_t>(current));
    for (const StageRecord& s : stages) {
        put_flag(out, s.started);
        put_flag(out, s.ended);
        put_string(out, s.kind);
        put_string(out, s.name);
        put(out, s.start_step);
        put(out, s.end_step);
        put_string(out, s.stop_reason);
        put(out, s.mean_displacement);
        put(out, s.max_displacement);
        put_vec(out, s.start_position);
        put_vec(out, s.final_position);
        put_vec(out, s.series.step);
        put_vec(out, s.series.time);
        put_vec(out, s.series.kinetic_energy);
        put_vec(out, s.series.mean_height);
        put_vec(out, s.series.angle);
        put_vec(out, s.series.sliding_fraction);
        const engine::TiltState& t = s.tilt;
        put(out, t.start_step);
        put(out, t.start_time);
        put(out, t.gravity0);
        put_optional(out, t.avalanche_angle);
        put(out, t.avalanche_time);
        put_optional(out, t.sliding_fraction_before);
        put(out, t.last_sliding_fraction);
        put_flag(out, t.in_burst);
        put(out, t.burst);
        put_vec(out, t.precursors);
        put_flag(out, t.reached_max_angle);
    }
}

std::size_t load_stages(std::istream& in, std::vector<StageRecord>& stages) {
    std::uint64_t n = 0, current = 0;
    get(in, n);
    get(in, current);
    if (n != stages.size() || current > n)
        throw std::runtime_error("checkpoint corrupt: its protocol has " + std::to_string(n) +
                                 " stages, the spec's " + std::to_string(stages.size()));
    for (StageRecord& s : stages) {
        s.started = get_flag(in);
        s.ended = get_flag(in);
        s.kind = get_string(in);
        s.name = get_string(in);
        get(in, s.start_step);
        get(in, s.end_step);
        s.stop_reason = get_string(in);
        get(in, s.mean_displacement);
        get(in, s.max_displacement);
        get_vec(in, s.start_position);
        get_vec(in, s.final_position);
        get_vec(in, s.series.step);
        get_vec(in, s.series.time);
        get_vec(in, s.series.kinetic_energy);
        get_vec(in, s.series.mean_height);
        get_vec(in, s.series.angle);
        get_vec(in, s.series.sliding_fraction);
        engine::TiltState& t = s.tilt;
        get(in, t.start_step);
        get(in, t.start_time);
        get(in, t.gravity0);
        t.avalanche_angle = get_optional(in);
        get(in, t.avalanche_time);
        t.sliding_fraction_before = get_optional(in);
        get(in, t.last_sliding_fraction);
        t.in_burst = get_flag(in);
        get(in, t.burst);
        get_vec(in, t.precursors);
        t.reached_max_angle = get_flag(in);
    }
    return static_cast<std::size_t>(current);
}

} // namespace dem::server
