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

namespace {

// The record's fields in the checkpoint, in order (record_io.hpp).
template <class Io, class Record>
void fields(Io& io, Record& r) {
    auto& c = r.state;
    io.enumeration(c.phase, engine::CompressState::Phase::done);
    io(c.start_step);
    io(c.start_time);
    io(c.piston.up);
    io(c.piston.bottom);
    io(c.piston.area);
    io(c.piston_wall);
    io(c.height0);
    io(c.length0);
    io(c.held);
    io(c.last_stress);
    io(c.strain_at_target);
    io(c.loaded_strain);
    io(c.loaded_stress);
    io(c.residual_strain);
    io(c.loading_strain);
    io(c.loading_stress);
    io(r.strain);
    io(r.stress);
    io(r.packing_fraction);
    io(r.contact_number);
    io(r.stress_tensor);
}

} // namespace

void save(std::ostream& out, const CompressRecord& r) {
    record_io::Writer w(out);
    fields(w, r);
}

void load(std::istream& in, CompressRecord& r) {
    record_io::Reader reader(in);
    fields(reader, r);
    record_io::same_lengths("compress loading branch", r.state.loading_strain,
                            r.state.loading_stress);
    record_io::same_lengths("compress series", r.strain, r.stress, r.packing_fraction,
                            r.contact_number);
    if (r.stress_tensor.size() != 6 * r.strain.size())
        throw std::runtime_error("checkpoint corrupt: compress stress tensor");
}

} // namespace dem::server
