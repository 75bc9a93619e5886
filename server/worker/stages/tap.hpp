// The tap stage's record (docs/experiments.md): the driver's state (the taps so far and their
// measurements), and per sample the tap under way and the vessel's displacement and
// acceleration.
#pragma once

#include "engine/protocol/tap.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/stages/stage_record.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace dem::server {

struct TapRecord {
    using Spec = proto::TapStage;
    engine::TapState state;
    std::vector<std::int64_t> tap;                                // per sample: the tap under way
    std::vector<double> vessel_displacement, vessel_acceleration; // per sample
};

void begin(TapRecord& r, const proto::TapStage& spec, StageContext& context);
StageOutcome run(TapRecord& r, const proto::TapStage& spec, const StageRun& run);
// The tap under way at the last sample.
std::optional<StageQuantity> quantity(const TapRecord& r, const proto::TapStage& spec);
// By the taps done over the taps asked for.
double fraction(const TapRecord& r, const proto::TapStage& spec, const FractionInput& in);
// taps (each tap's measurements after its relaxation) and before_taps.
void summarise(const TapRecord& r, nlohmann::json& stage);
// series/{tap, vessel_*}, and one entry per tap: tap_number, tap_step, packing_fraction,
// tap_mean_height, contact_number.
void write(const TapRecord& r, H5File& h5, const std::string& series_group);
void save(std::ostream& out, const TapRecord& r);
void load(std::istream& in, TapRecord& r);

} // namespace dem::server
