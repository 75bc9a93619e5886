#include "server/worker/stages.hpp"

#include "server/worker/stages/record_io.hpp"
#include "server/worker/vec3_rows.hpp"

#include <algorithm>
#include <stdexcept>
#include <type_traits>
#include <variant>

namespace dem::server {

using nlohmann::json;

namespace {

// f(kind's record, kind's spec) for the stage's kind.
template <class Record, class F>
decltype(auto) visit_kind(const proto::StageSpec& stage, Record& record, F&& f) {
    return std::visit(
        [&](auto& own) -> decltype(auto) {
            using Own = std::remove_const_t<std::remove_reference_t<decltype(own)>>;
            return f(own, std::get<typename Own::Spec>(stage.kind));
        },
        record.own);
}

// The record of the kind at `index` of proto::StageKind (kinds.hpp: the same order).
template <std::size_t I = 0>
KindRecord record_of_kind(std::size_t index) {
    if constexpr (I < std::variant_size_v<KindRecord>) {
        if (index == I)
            return KindRecord(std::in_place_index<I>);
        return record_of_kind<I + 1>(index);
    } else {
        throw std::logic_error("no stage record of kind " + std::to_string(index));
    }
}

} // namespace

proto::worker::StageProgress stage_progress(const proto::StageSpec& stage, std::size_t index,
                                            const StageRecord& rec) {
    proto::worker::StageProgress p{
        static_cast<std::int64_t>(index), std::string(kind_name(rec)), rec.name, {}, 0.0};
    const std::optional<StageQuantity> q = visit_kind(
        stage, rec, [](const auto& own, const auto& spec) { return quantity(own, spec); });
    if (q) {
        p.quantity = q->name;
        p.value = q->value;
    }
    return p;
}

std::string_view kind_name(const StageRecord& record) {
    return proto::stage_kind_names[record.own.index()];
}

void StageSeries::add(const engine::Sample& s) {
    step.push_back(s.step);
    time.push_back(s.time);
    kinetic_energy.push_back(s.obs.kinetic_energy_per_sphere);
    mean_height.push_back(s.obs.mean_height);
}

StageRecord make_stage_record(const proto::StageSpec& stage) {
    StageRecord r;
    r.own = record_of_kind(stage.kind.index());
    return r;
}

void begin_stage(const proto::StageSpec& stage, StageRecord& rec, StageContext& c) {
    visit_kind(stage, rec, [&](auto& own, const auto& spec) { begin(own, spec, c); });
}

StageOutcome run_stage(const proto::StageSpec& stage, std::size_t index, StageRecord& rec,
                       StageContext& c, const engine::RunControls& controls,
                       const StageHooks& hooks) {
    StageRun run{c, controls,
                 [&](const engine::Sample& s) {
                     rec.series.add(s);
                     hooks.on_sample(s, stage_progress(stage, index, rec));
                 },
                 hooks.on_step};
    return visit_kind(stage, rec,
                      [&](auto& own, const auto& spec) { return server::run(own, spec, run); });
}

double stage_fraction(const proto::StageSpec& stage, const StageRecord& rec,
                      const engine::Sample& s, const std::optional<proto::StopSpec>& stop,
                      double steps_fraction, double& energy_peak) {
    const double own = visit_kind(stage, rec, [&](const auto& r, const auto& spec) {
        return fraction(r, spec, FractionInput{s, quantity(r, spec), stop, energy_peak});
    });
    return std::clamp(std::max(steps_fraction, own), 0.0, 1.0);
}

json stage_summary(const StageRecord& s) {
    json o = {{"kind", kind_name(s)},
              {"name", s.name},
              {"steps", s.end_step - s.start_step},
              {"start_step", s.start_step},
              {"end_step", s.end_step},
              {"stop_reason", s.stop_reason},
              {"mean_displacement", s.mean_displacement},
              {"max_displacement", s.max_displacement}};
    std::visit([&](const auto& own) { summarise(own, o); }, s.own);
    return o;
}

void write_stage(H5File& h5, std::size_t k, const StageRecord& s) {
    const std::string g = "/stages/" + std::to_string(k);
    const std::string series = g + "/series/";
    h5.write(series + "step", s.series.step);
    h5.write(series + "time", s.series.time);
    h5.write(series + "kinetic_energy", s.series.kinetic_energy);
    h5.write(series + "mean_height", s.series.mean_height);
    std::visit([&](const auto& own) { write(own, h5, series); }, s.own);
    write_rows3(h5, g + "/final/position", s.final_position);
    h5.write_attribute(g, "kind", std::string(kind_name(s)));
    h5.write_attribute(g, "name", s.name);
    h5.write_attribute(g, "stop_reason", s.stop_reason);
}

namespace {

// A record's common fields in the checkpoint, in order (stages/record_io.hpp).
template <class Io, class Record>
void common_fields(Io& io, Record& s) {
    io(s.started);
    io(s.ended);
    io(s.name);
    io(s.start_step);
    io(s.end_step);
    io(s.stop_reason);
    io(s.mean_displacement);
    io(s.max_displacement);
    io(s.start_position);
    io(s.final_position);
    io(s.series.step);
    io(s.series.time);
    io(s.series.kinetic_energy);
    io(s.series.mean_height);
}

} // namespace

void save_stages(std::ostream& out, const std::vector<StageRecord>& stages, std::size_t current) {
    record_io::Writer w(out);
    w(static_cast<std::uint64_t>(stages.size()));
    w(static_cast<std::uint64_t>(current));
    for (const StageRecord& s : stages) {
        common_fields(w, s);
        w(static_cast<std::uint32_t>(s.own.index()));
        std::visit([&](const auto& own) { save(out, own); }, s.own);
    }
}

std::size_t load_stages(std::istream& in, std::vector<StageRecord>& stages) {
    record_io::Reader r(in);
    std::uint64_t n = 0, current = 0;
    r(n);
    r(current);
    if (n != stages.size() || current > n)
        throw std::runtime_error("checkpoint corrupt: its protocol has " + std::to_string(n) +
                                 " stages, the spec's " + std::to_string(stages.size()));
    for (StageRecord& s : stages) {
        common_fields(r, s);
        record_io::same_lengths("stage series", s.series.step, s.series.time,
                                s.series.kinetic_energy, s.series.mean_height);
        std::uint32_t kind = 0;
        r(kind);
        if (kind != s.own.index())
            throw std::runtime_error("checkpoint corrupt: stage '" + s.name + "' of kind " +
                                     std::to_string(kind) + ", the spec's is " +
                                     std::to_string(s.own.index()));
        std::visit([&](auto& own) { load(in, own); }, s.own);
    }
    return static_cast<std::size_t>(current);
}

} // namespace dem::server
