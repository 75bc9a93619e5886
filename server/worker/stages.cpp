#include "server/worker/stages.hpp"

#include "engine/state_io.hpp"
#include "server/worker/vec3_rows.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <type_traits>
#include <variant>

namespace dem::server {

using engine::Vec3;
using nlohmann::json;

namespace {

template <class... F>
struct overloaded : F... {
    using F::operator()...;
};
template <class... F>
overloaded(F...) -> overloaded<F...>; // (clang before 17 deduces no aggregate's arguments)

json optional_json(const std::optional<double>& v) {
    return v ? json(*v) : json(nullptr);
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

engine::CompressSettings compress_settings(const proto::CompressStage& c,
                                           const StageContext& context) {
    engine::CompressSettings s;
    s.mode = c.mode == proto::CompressStage::Mode::piston
                 ? engine::CompressSettings::Mode::piston
                 : engine::CompressSettings::Mode::isotropic;
    s.strain_rate = c.strain_rate;
    s.target_strain = c.target_strain;
    s.target_stress = c.target_stress;
    s.unload = c.unload;
    s.fixed_shell = context.fixed_shell;
    s.container = context.container;
    return s;
}

engine::TapSettings tap_settings(const proto::TapStage& t, const StageContext& c) {
    engine::TapSettings s;
    s.taps = t.taps;
    s.gamma = t.gamma;
    s.frequency = t.frequency;
    s.container = c.container;
    s.interior_margin = c.interior_margin;
    return s;
}

// The compress stage's main quantity: the one its target is given in.
const char* compress_quantity(const proto::CompressStage& c) {
    return c.target_strain ? "strain" : "stress";
}

} // namespace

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

void StageSeries::add(const engine::CompressSample& s) {
    add(s.sample);
    strain.push_back(s.strain);
    stress.push_back(s.stress);
    stress_tensor.insert(stress_tensor.end(), s.stress_tensor.begin(), s.stress_tensor.end());
    packing_fraction.push_back(s.packing_fraction);
    contact_number.push_back(s.contact_number);
}

void StageSeries::add(const engine::TapSample& s) {
    add(s.sample);
    tap.push_back(s.tap);
    vessel_displacement.push_back(s.vessel_displacement);
    vessel_acceleration.push_back(s.vessel_acceleration);
}

void begin_stage(const proto::StageSpec& stage, StageRecord& rec, StageContext& c) {
    std::visit(overloaded{[](const proto::RelaxStage&) {},
                          [&](const proto::TiltStage&) { rec.tilt = engine::begin_tilt(c.sim); },
                          [&](const proto::CompressStage& s) {
                              rec.compress = engine::begin_compress(c.sim, compress_settings(s, c));
                          },
                          [&](const proto::TapStage& s) {
                              rec.tap = engine::begin_tap(c.sim, tap_settings(s, c));
                          }},
               stage.kind);
}

StageOutcome run_stage(const proto::StageSpec& stage, std::size_t index, StageRecord& rec,
                       StageContext& c, const engine::RunControls& controls) {
    proto::worker::StageProgress progress{
        static_cast<std::int64_t>(index), rec.kind, rec.name, {}, 0.0};
    StageOutcome out;
    // The end of a driver of engine/protocol, whose result has these members.
    const auto ended = [&](const auto& r, const engine::Sample& last) {
        out.reason = r.reason;
        out.message = r.message;
        out.stop_reason = r.stop_reason;
        out.wall_seconds = r.wall_seconds;
        out.last = last;
    };
    const auto on_step = [&](const engine::Simulation& s, double wall) { c.on_step(s, wall, 0); };
    std::visit(overloaded{[&](const proto::RelaxStage&) {
                              engine::RelaxationCallbacks cb;
                              cb.on_sample = [&](const engine::Sample& s) {
                                  rec.series.add(s);
                                  c.on_sample(s, progress);
                              };
                              cb.on_step = c.on_step;
                              const engine::RelaxationResult r = engine::relax(
                                  c.sim, controls, c.reference, c.initial_mean_height, cb);
                              out.reason = r.reason;
                              out.message = r.message;
                              out.stop_reason = engine::to_string(r.reason);
                              out.wall_seconds = r.wall_seconds;
                              out.held = r.held;
                              out.last = r.last;
                          },
                          [&](const proto::TiltStage& s) {
                              progress.quantity = "angle";
                              engine::TiltCallbacks cb;
                              cb.on_sample = [&](const engine::TiltSample& t) {
                                  rec.series.add(t);
                                  progress.value = t.angle;
                                  c.on_sample(t.sample, progress);
                              };
                              cb.on_step = on_step;
                              const engine::TiltResult r =
                                  engine::tilt(c.sim, tilt_settings(s), controls, rec.tilt,
                                               c.reference, c.initial_mean_height, cb);
                              ended(r, r.last.sample);
                          },
                          [&](const proto::CompressStage& s) {
                              progress.quantity = compress_quantity(s);
                              engine::CompressCallbacks cb;
                              cb.on_sample = [&](const engine::CompressSample& x) {
                                  rec.series.add(x);
                                  progress.value = s.target_strain ? x.strain : x.stress;
                                  c.on_sample(x.sample, progress);
                              };
                              cb.on_step = on_step;
                              const engine::CompressResult r = engine::compress(
                                  c.sim, compress_settings(s, c), controls, rec.compress,
                                  c.reference, c.initial_mean_height, cb);
                              ended(r, r.last.sample);
                          },
                          [&](const proto::TapStage& s) {
                              progress.quantity = "tap";
                              engine::TapCallbacks cb;
                              cb.on_sample = [&](const engine::TapSample& t) {
                                  rec.series.add(t);
                                  progress.value = static_cast<double>(t.tap);
                                  c.on_sample(t.sample, progress);
                              };
                              cb.on_step = on_step;
                              const engine::TapResult r =
                                  engine::tap(c.sim, tap_settings(s, c), controls, rec.tap,
                                              c.reference, c.initial_mean_height, cb);
                              ended(r, r.last.sample);
                          }},
               stage.kind);
    return out;
}

double stage_fraction(const proto::StageSpec& stage, const StageRecord& rec,
                      const engine::Sample& s, const proto::worker::StageProgress& progress,
                      const std::optional<proto::StopSpec>& stop, double steps_fraction,
                      double& energy_peak) {
    double f = steps_fraction;
    std::visit(
        overloaded{
            [&](const proto::RelaxStage&) {
                const double e = s.obs.kinetic_energy_per_sphere;
                energy_peak = std::max(energy_peak, e);
                if (stop && stop->kinetic_energy_per_sphere) {
                    const double target = *stop->kinetic_energy_per_sphere;
                    // (Only once the packing has moved: at rest from the start it has no way.)
                    if (energy_peak > target)
                        f = std::max(f, e <= target ? 0.99
                                                    : std::log(energy_peak / e) /
                                                          std::log(energy_peak / target));
                }
            },
            [&](const proto::TiltStage& t) {
                const engine::TiltState& ts = rec.tilt;
                f = std::max(
                    f, ts.avalanche_angle
                           ? 0.95 + 0.05 * std::min(1.0, (s.time - ts.avalanche_time) /
                                                             std::max(t.after_avalanche, 1e-9))
                           : 0.95 * progress.value / t.max_angle);
            },
            [&](const proto::CompressStage& cs) {
                // Loading to the target: 0 to 0.6; the hold: 0.7; unloading: 0.7 to 0.95.
                using Phase = engine::CompressState::Phase;
                const engine::CompressState& st = rec.compress;
                const double target = cs.target_strain ? *cs.target_strain : *cs.target_stress;
                const double toward = std::clamp(progress.value / target, 0.0, 1.0);
                switch (st.phase) {
                case Phase::loading:
                    f = std::max(f, 0.6 * toward);
                    break;
                case Phase::holding:
                    f = std::max(f, 0.7);
                    break;
                case Phase::unloading: {
                    const double loaded = st.loaded_stress.value_or(0);
                    const double now = st.last_stress;
                    f = std::max(
                        f,
                        0.7 + 0.25 * (loaded > 0 ? std::clamp(1 - now / loaded, 0.0, 1.0) : 0.0));
                    break;
                }
                case Phase::done:
                    f = std::max(f, 0.99);
                    break;
                }
            },
            [&](const proto::TapStage& t) {
                f = std::max(f, static_cast<double>(rec.tap.taps.size()) /
                                    static_cast<double>(t.taps));
            }},
        stage.kind);
    return std::clamp(f, 0.0, 1.0);
}

proto::worker::StageProgress last_progress(const proto::StageSpec& stage, std::size_t index,
                                           const StageRecord& rec) {
    proto::worker::StageProgress p{static_cast<std::int64_t>(index), rec.kind, rec.name, {}, 0.0};
    const StageSeries& s = rec.series;
    std::visit(overloaded{[](const proto::RelaxStage&) {},
                          [&](const proto::TiltStage&) {
                              if (!s.angle.empty()) {
                                  p.quantity = "angle";
                                  p.value = s.angle.back();
                              }
                          },
                          [&](const proto::CompressStage& c) {
                              const std::vector<double>& v = c.target_strain ? s.strain : s.stress;
                              if (!v.empty()) {
                                  p.quantity = compress_quantity(c);
                                  p.value = v.back();
                              }
                          },
                          [&](const proto::TapStage&) {
                              if (!s.tap.empty()) {
                                  p.quantity = "tap";
                                  p.value = static_cast<double>(s.tap.back());
                              }
                          }},
               stage.kind);
    return p;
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
        o["avalanche_angle"] = optional_json(t.avalanche_angle);
        o["sliding_fraction_before"] = optional_json(t.sliding_fraction_before);
        json precursors = json::array();
        for (const engine::Precursor& p : t.precursors)
            precursors.push_back({{"angle", p.angle}, {"kinetic_energy", p.kinetic_energy}});
        o["precursors"] = std::move(precursors);
        o["final_angle"] = s.series.angle.empty() ? json(nullptr) : json(s.series.angle.back());
    } else if (s.kind == "compress") {
        const engine::CompressState& c = s.compress;
        const auto last = [](const std::vector<double>& v) {
            return v.empty() ? json(nullptr) : json(v.back());
        };
        o["final_strain"] = last(s.series.strain);
        o["final_stress"] = last(s.series.stress);
        o["tangent_modulus"] = optional_json(engine::tangent_modulus(c));
        o["strain_at_target"] = optional_json(c.strain_at_target);
        o["loaded_strain"] = optional_json(c.loaded_strain);
        o["loaded_stress"] = optional_json(c.loaded_stress);
        o["residual_strain"] = optional_json(c.residual_strain);
    } else if (s.kind == "tap") {
        const auto record = [](const engine::TapRecord& t) {
            return json{{"step", t.step},
                        {"packing_fraction", t.packing_fraction},
                        {"mean_height", t.mean_height},
                        {"contact_number", t.contact_number}};
        };
        json taps = json::array();
        for (const engine::TapRecord& t : s.tap.taps)
            taps.push_back(record(t));
        o["taps"] = std::move(taps);
        o["before_taps"] = record(s.tap.before);
    }
    return o;
}

void write_stage(H5File& h5, std::size_t k, const StageRecord& s) {
    const std::string g = "/stages/" + std::to_string(k);
    const std::string series = g + "/series/";
    h5.write(series + "step", s.series.step);
    h5.write(series + "time", s.series.time);
    h5.write(series + "kinetic_energy", s.series.kinetic_energy);
    h5.write(series + "mean_height", s.series.mean_height);
    if (s.kind == "tilt") {
        h5.write(series + "angle", s.series.angle);
        h5.write(series + "sliding_fraction", s.series.sliding_fraction);
    } else if (s.kind == "compress") {
        h5.write(series + "strain", s.series.strain);
        h5.write(series + "stress", s.series.stress);
        h5.write_rows(series + "stress_tensor", s.series.stress_tensor.data(),
                      s.series.stress_tensor.size() / 6, 6);
        h5.write(series + "packing_fraction", s.series.packing_fraction);
        h5.write(series + "contact_number", s.series.contact_number);
    } else if (s.kind == "tap") {
        h5.write(series + "tap", s.series.tap);
        h5.write(series + "vessel_displacement", s.series.vessel_displacement);
        h5.write(series + "vessel_acceleration", s.series.vessel_acceleration);
        // One entry per tap, after its relaxation.
        std::vector<std::int64_t> number, step;
        std::vector<double> fraction, height, contacts;
        for (const engine::TapRecord& t : s.tap.taps) {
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

// Each kind's state, field by field (no padding bytes in the file).
void put_state(std::ostream& out, const engine::TiltState& t) {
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

void get_state(std::istream& in, engine::TiltState& t) {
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

void put_state(std::ostream& out, const engine::CompressState& c) {
    put(out, static_cast<std::int32_t>(c.phase));
    put(out, c.start_step);
    put(out, c.start_time);
    put(out, c.piston.up);
    put(out, c.piston.bottom);
    put(out, c.piston.area);
    put(out, static_cast<std::uint64_t>(c.piston_wall));
    put(out, c.height0);
    put(out, c.length0);
    put(out, c.held);
    put(out, c.last_stress);
    put_optional(out, c.strain_at_target);
    put_optional(out, c.loaded_strain);
    put_optional(out, c.loaded_stress);
    put_optional(out, c.residual_strain);
    put_vec(out, c.loading_strain);
    put_vec(out, c.loading_stress);
}

void get_state(std::istream& in, engine::CompressState& c) {
    std::int32_t phase = 0;
    get(in, phase);
    if (phase < 0 || phase > static_cast<std::int32_t>(engine::CompressState::Phase::done))
        throw std::runtime_error("checkpoint corrupt: compress phase " + std::to_string(phase));
    c.phase = static_cast<engine::CompressState::Phase>(phase);
    get(in, c.start_step);
    get(in, c.start_time);
    get(in, c.piston.up);
    get(in, c.piston.bottom);
    get(in, c.piston.area);
    std::uint64_t wall = 0;
    get(in, wall);
    c.piston_wall = static_cast<std::size_t>(wall);
    get(in, c.height0);
    get(in, c.length0);
    get(in, c.held);
    get(in, c.last_stress);
    c.strain_at_target = get_optional(in);
    c.loaded_strain = get_optional(in);
    c.loaded_stress = get_optional(in);
    c.residual_strain = get_optional(in);
    get_vec(in, c.loading_strain);
    get_vec(in, c.loading_stress);
    if (c.loading_strain.size() != c.loading_stress.size())
        throw std::runtime_error("checkpoint corrupt: compress loading branch");
}

void put_state(std::ostream& out, const engine::TapState& t) {
    static_assert(sizeof(engine::TapRecord) == sizeof(std::int64_t) + 3 * sizeof(double));
    put(out, t.start_step);
    put(out, t.start_time);
    put(out, t.gravity0);
    put(out, t.tap);
    put_flag(out, t.shaking);
    put(out, t.shake_start);
    put(out, t.held);
    put(out, t.before);
    put_vec(out, t.taps);
}

void get_state(std::istream& in, engine::TapState& t) {
    get(in, t.start_step);
    get(in, t.start_time);
    get(in, t.gravity0);
    get(in, t.tap);
    t.shaking = get_flag(in);
    get(in, t.shake_start);
    get(in, t.held);
    get(in, t.before);
    get_vec(in, t.taps);
}

void put_series(std::ostream& out, const StageSeries& s) {
    put_vec(out, s.step);
    for (const std::vector<double>* v :
         {&s.time, &s.kinetic_energy, &s.mean_height, &s.angle, &s.sliding_fraction, &s.strain,
          &s.stress, &s.packing_fraction, &s.contact_number, &s.stress_tensor,
          &s.vessel_displacement, &s.vessel_acceleration})
        put_vec(out, *v);
    put_vec(out, s.tap);
}

void get_series(std::istream& in, StageSeries& s) {
    get_vec(in, s.step);
    for (std::vector<double>* v :
         {&s.time, &s.kinetic_energy, &s.mean_height, &s.angle, &s.sliding_fraction, &s.strain,
          &s.stress, &s.packing_fraction, &s.contact_number, &s.stress_tensor,
          &s.vessel_displacement, &s.vessel_acceleration})
        get_vec(in, *v);
    get_vec(in, s.tap);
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
        put_series(out, s.series);
        put_state(out, s.tilt);
        put_state(out, s.compress);
        put_state(out, s.tap);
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
        get_series(in, s.series);
        get_state(in, s.tilt);
        get_state(in, s.compress);
        get_state(in, s.tap);
    }
    return static_cast<std::size_t>(current);
}

} // namespace dem::server
