#include "server/worker/stages/tap.hpp"

#include "server/worker/stages/record_io.hpp"

#include <stdexcept>

namespace dem::server {

namespace {

using nlohmann::json;

engine::TapSettings settings_of(const proto::TapStage& t, const StageContext& c) {
    engine::TapSettings s;
    s.taps = t.taps;
    s.gamma = t.gamma;
    s.frequency = t.frequency;
    s.container = c.container;
    s.interior_margin = c.interior_margin;
    return s;
}

json record_json(const engine::TapRecord& t) {
    return json{{"step", t.step},
                {"packing_fraction", t.packing_fraction},
                {"mean_height", t.mean_height},
                {"contact_number", t.contact_number}};
}

} // namespace

void begin(TapRecord& r, const proto::TapStage& spec, StageContext& c) {
    r.state = engine::begin_tap(c.sim, settings_of(spec, c));
}

StageOutcome run(TapRecord& r, const proto::TapStage& spec, const StageRun& run) {
    const engine::TapSettings settings = settings_of(spec, run.context);
    engine::Tap stage(settings, run.controls, r.state);
    return drive_recorded(stage, run, [&](const engine::TapSample& t) {
        r.tap.push_back(t.tap);
        r.vessel_displacement.push_back(t.vessel_displacement);
        r.vessel_acceleration.push_back(t.vessel_acceleration);
    });
}

std::optional<StageQuantity> quantity(const TapRecord& r, const proto::TapStage&) {
    if (r.tap.empty())
        return std::nullopt;
    return StageQuantity{"tap", static_cast<double>(r.tap.back())};
}

double fraction(const TapRecord& r, const proto::TapStage& t, const FractionInput&) {
    return static_cast<double>(r.state.taps.size()) / static_cast<double>(t.taps);
}

void summarise(const TapRecord& r, json& o) {
    json taps = json::array();
    for (const engine::TapRecord& t : r.state.taps)
        taps.push_back(record_json(t));
    o["taps"] = std::move(taps);
    o["before_taps"] = record_json(r.state.before);
}

void write(const TapRecord& r, H5File& h5, const std::string& series) {
    h5.write(series + "tap", r.tap);
    h5.write(series + "vessel_displacement", r.vessel_displacement);
    h5.write(series + "vessel_acceleration", r.vessel_acceleration);
    std::vector<std::int64_t> number, step;
    std::vector<double> fraction, height, contacts;
    for (const engine::TapRecord& t : r.state.taps) {
        number.push_back(static_cast<std::int64_t>(number.size()) + 1);
        step.push_back(t.step);
        fraction.push_back(t.packing_fraction);
        height.push_back(t.mean_height);
        contacts.push_back(t.contact_number);
    }
    h5.write(series + "tap_number", number);
    h5.write(series + "tap_step", step);
    h5.write(series + "packing_fraction", fraction);
    h5.write(series + "tap_mean_height", height);
    h5.write(series + "contact_number", contacts);
}

namespace {

// The record's fields in the checkpoint, in order (record_io.hpp).
template <class Io, class Record>
void fields(Io& io, Record& r) {
    auto& t = r.state;
    io(t.start_step);
    io(t.start_time);
    io(t.gravity0);
    io(t.tap);
    io(t.shaking);
    io(t.shake_start);
    io(t.held);
    io(t.before);
    io(t.taps);
    io(r.tap);
    io(r.vessel_displacement);
    io(r.vessel_acceleration);
}

} // namespace

void save(std::ostream& out, const TapRecord& r) {
    record_io::Writer w(out);
    fields(w, r);
}

void load(std::istream& in, TapRecord& r) {
    record_io::Reader reader(in);
    fields(reader, r);
    record_io::same_lengths("tap series", r.tap, r.vessel_displacement, r.vessel_acceleration);
}

} // namespace dem::server
