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

void save(std::ostream& out, const TapRecord& r) {
    using namespace record_io;
    static_assert(sizeof(engine::TapRecord) == sizeof(std::int64_t) + 3 * sizeof(double));
    const engine::TapState& t = r.state;
    put(out, t.start_step);
    put(out, t.start_time);
    put(out, t.gravity0);
    put(out, t.tap);
    put_flag(out, t.shaking);
    put(out, t.shake_start);
    put(out, t.held);
    put(out, t.before);
    put_vec(out, t.taps);
    put_vec(out, r.tap);
    put_vec(out, r.vessel_displacement);
    put_vec(out, r.vessel_acceleration);
}

void load(std::istream& in, TapRecord& r) {
    using namespace record_io;
    engine::TapState& t = r.state;
    get(in, t.start_step);
    get(in, t.start_time);
    get(in, t.gravity0);
    get(in, t.tap);
    t.shaking = get_flag(in);
    get(in, t.shake_start);
    get(in, t.held);
    get(in, t.before);
    get_vec(in, t.taps);
    get_vec(in, r.tap);
    get_vec(in, r.vessel_displacement);
    get_vec(in, r.vessel_acceleration);
    if (r.vessel_displacement.size() != r.tap.size() ||
        r.vessel_acceleration.size() != r.tap.size())
        throw std::runtime_error("checkpoint corrupt: tap series");
}

} // namespace dem::server
