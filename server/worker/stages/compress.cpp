#include "server/worker/stages/compress.hpp"

#include "server/worker/stages/record_io.hpp"

#include <algorithm>
#include <stdexcept>

namespace dem::server {

namespace {

using nlohmann::json;

engine::CompressSettings settings_of(const proto::CompressStage& c, const StageContext& context) {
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

json last_of(const std::vector<double>& v) {
    return v.empty() ? json(nullptr) : json(v.back());
}

} // namespace

void begin(CompressRecord& r, const proto::CompressStage& spec, StageContext& c) {
    r.state = engine::begin_compress(c.sim, settings_of(spec, c));
}

StageOutcome run(CompressRecord& r, const proto::CompressStage& spec, const StageRun& run) {
    const engine::CompressSettings settings = settings_of(spec, run.context);
    engine::Compress stage(run.context.sim, settings, run.controls, r.state);
    return drive_recorded(stage, run, [&](const engine::CompressSample& x) {
        r.strain.push_back(x.strain);
        r.stress.push_back(x.stress);
        r.stress_tensor.insert(r.stress_tensor.end(), x.stress_tensor.begin(),
                               x.stress_tensor.end());
        r.packing_fraction.push_back(x.packing_fraction);
        r.contact_number.push_back(x.contact_number);
    });
}

std::optional<StageQuantity> quantity(const CompressRecord& r, const proto::CompressStage& c) {
    const std::vector<double>& v = c.target_strain ? r.strain : r.stress;
    if (v.empty())
        return std::nullopt;
    return StageQuantity{c.target_strain ? "strain" : "stress", v.back()};
}

double fraction(const CompressRecord& r, const proto::CompressStage& c, const FractionInput& in) {
    using Phase = engine::CompressState::Phase;
    const engine::CompressState& st = r.state;
    const double target = c.target_strain ? *c.target_strain : *c.target_stress;
    const double toward = std::clamp((in.quantity ? in.quantity->value : 0.0) / target, 0.0, 1.0);
    switch (st.phase) {
    case Phase::loading:
        return 0.6 * toward;
    case Phase::holding:
        return 0.7;
    case Phase::unloading: {
        const double loaded = st.loaded_stress.value_or(0);
        return 0.7 + 0.25 * (loaded > 0 ? std::clamp(1 - st.last_stress / loaded, 0.0, 1.0) : 0.0);
    }
    case Phase::done:
        return 0.99;
    }
    return 0;
}

void summarise(const CompressRecord& r, json& o) {
    const engine::CompressState& c = r.state;
    o["final_strain"] = last_of(r.strain);
    o["final_stress"] = last_of(r.stress);
    o["tangent_modulus"] = optional_json(engine::tangent_modulus(c));
    o["strain_at_target"] = optional_json(c.strain_at_target);
    o["loaded_strain"] = optional_json(c.loaded_strain);
    o["loaded_stress"] = optional_json(c.loaded_stress);
    o["residual_strain"] = optional_json(c.residual_strain);
}

void write(const CompressRecord& r, H5File& h5, const std::string& series) {
    h5.write(series + "strain", r.strain);
    h5.write(series + "stress", r.stress);
    h5.write_rows(series + "stress_tensor", r.stress_tensor.data(), r.stress_tensor.size() / 6, 6);
    h5.write(series + "packing_fraction", r.packing_fraction);
    h5.write(series + "contact_number", r.contact_number);
}

void save(std::ostream& out, const CompressRecord& r) {
    using namespace record_io;
    const engine::CompressState& c = r.state;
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
    for (const std::vector<double>* v :
         {&r.strain, &r.stress, &r.packing_fraction, &r.contact_number, &r.stress_tensor})
        put_vec(out, *v);
}

void load(std::istream& in, CompressRecord& r) {
    using namespace record_io;
    engine::CompressState& c = r.state;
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
    for (std::vector<double>* v :
         {&r.strain, &r.stress, &r.packing_fraction, &r.contact_number, &r.stress_tensor})
        get_vec(in, *v);
    if (r.stress.size() != r.strain.size() || r.stress_tensor.size() != 6 * r.strain.size())
        throw std::runtime_error("checkpoint corrupt: compress series");
}

} // namespace dem::server
