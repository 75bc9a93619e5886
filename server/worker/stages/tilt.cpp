#include "server/worker/stages/tilt.hpp"

#include "server/worker/stages/record_io.hpp"

#include <algorithm>

namespace dem::server {

namespace {

using nlohmann::json;

engine::TiltSettings settings_of(const proto::TiltStage& t) {
    engine::TiltSettings s;
    s.axis = {t.axis[0], t.axis[1], t.axis[2]};
    s.rate = t.rate;
    s.max_angle = t.max_angle;
    s.avalanche_kinetic_energy = t.avalanche_kinetic_energy;
    s.precursor_kinetic_energy = t.precursor_kinetic_energy;
    s.after_avalanche = t.after_avalanche;
    return s;
}

} // namespace

void begin(TiltRecord& r, const proto::TiltStage&, StageContext& c) {
    r.state = engine::begin_tilt(c.sim);
}

StageOutcome run(TiltRecord& r, const proto::TiltStage& spec, const StageRun& run) {
    const engine::TiltSettings settings = settings_of(spec);
    engine::Tilt stage{settings, r.state};
    return drive_recorded(stage, run, [&](const engine::TiltSample& t) {
        r.angle.push_back(t.angle);
        r.sliding_fraction.push_back(t.sliding_fraction);
    });
}

std::optional<StageQuantity> quantity(const TiltRecord& r, const proto::TiltStage&) {
    if (r.angle.empty())
        return std::nullopt;
    return StageQuantity{"angle", r.angle.back()};
}

double fraction(const TiltRecord& r, const proto::TiltStage& t, const FractionInput& in) {
    const engine::TiltState& s = r.state;
    if (s.avalanche_angle)
        return 0.95 + 0.05 * std::min(1.0, (in.sample.time - s.avalanche_time) /
                                               std::max(t.after_avalanche, 1e-9));
    return 0.95 * (in.quantity ? in.quantity->value : 0.0) / t.max_angle;
}

void summarise(const TiltRecord& r, json& o) {
    const engine::TiltState& t = r.state;
    o["avalanche_angle"] = optional_json(t.avalanche_angle);
    o["sliding_fraction_before"] = optional_json(t.sliding_fraction_before);
    json precursors = json::array();
    for (const engine::Precursor& p : t.precursors)
        precursors.push_back({{"angle", p.angle}, {"kinetic_energy", p.kinetic_energy}});
    o["precursors"] = std::move(precursors);
    o["final_angle"] = r.angle.empty() ? json(nullptr) : json(r.angle.back());
}

void write(const TiltRecord& r, H5File& h5, const std::string& series) {
    h5.write(series + "angle", r.angle);
    h5.write(series + "sliding_fraction", r.sliding_fraction);
}

namespace {

// The record's fields in the checkpoint, in order (record_io.hpp).
template <class Io, class Record>
void fields(Io& io, Record& r) {
    auto& t = r.state;
    io(t.start_step);
    io(t.start_time);
    io(t.gravity0);
    io(t.avalanche_angle);
    io(t.avalanche_time);
    io(t.sliding_fraction_before);
    io(t.last_sliding_fraction);
    io(t.in_burst);
    io(t.burst);
    io(t.precursors);
    io(t.reached_max_angle);
    io(r.angle);
    io(r.sliding_fraction);
}

} // namespace

void save(std::ostream& out, const TiltRecord& r) {
    record_io::Writer w(out);
    fields(w, r);
}

void load(std::istream& in, TiltRecord& r) {
    record_io::Reader reader(in);
    fields(reader, r);
    record_io::same_lengths("tilt series", r.angle, r.sliding_fraction);
}

} // namespace dem::server
