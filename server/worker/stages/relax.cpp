#include "server/worker/stages/relax.hpp"

#include "server/worker/stages/record_io.hpp"

#include <algorithm>
#include <cmath>

namespace dem::server {

void begin(RelaxRecord& r, const proto::RelaxStage&, StageContext&) {
    r.state = {};
}

StageOutcome run(RelaxRecord& r, const proto::RelaxStage&, const StageRun& run) {
    engine::Relax stage{run.controls.stop, r.state};
    StageOutcome out = drive_recorded(stage, run, [](const engine::Sample&) {});
    out.ran_as_asked = !run.controls.stop && out.reason == engine::StopReason::max_steps;
    return out;
}

std::optional<StageQuantity> quantity(const RelaxRecord&, const proto::RelaxStage&) {
    return std::nullopt;
}

double fraction(const RelaxRecord&, const proto::RelaxStage&, const FractionInput& in) {
    const double e = in.sample.obs.kinetic_energy_per_sphere;
    in.energy_peak = std::max(in.energy_peak, e);
    if (!in.stop || !in.stop->kinetic_energy_per_sphere)
        return 0;
    const double target = *in.stop->kinetic_energy_per_sphere;
    // (Only once the packing has moved: at rest from the start it has no way.)
    if (!(in.energy_peak > target))
        return 0;
    return e <= target ? 0.99 : std::log(in.energy_peak / e) / std::log(in.energy_peak / target);
}

void summarise(const RelaxRecord&, nlohmann::json&) {}

void write(const RelaxRecord&, H5File&, const std::string&) {}

namespace {

// The record's fields in the checkpoint, in order (record_io.hpp).
template <class Io, class Record>
void fields(Io& io, Record& r) {
    io(r.state.held);
}

} // namespace

void save(std::ostream& out, const RelaxRecord& r) {
    record_io::Writer w(out);
    fields(w, r);
}

void load(std::istream& in, RelaxRecord& r) {
    record_io::Reader reader(in);
    fields(reader, r);
}

} // namespace dem::server
