// The tilt stage's record (docs/experiments.md): the driver's state (avalanche, precursors), and
// per sample the angle and the sliding fraction.
#pragma once

#include "engine/protocol/tilt.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/stages/stage_record.hpp"

#include <nlohmann/json.hpp>

#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace dem::server {

struct TiltRecord {
    using Spec = proto::TiltStage;
    engine::TiltState state;
    std::vector<double> angle, sliding_fraction; // per sample
};

void begin(TiltRecord& r, const proto::TiltStage& spec, StageContext& context);
StageOutcome run(TiltRecord& r, const proto::TiltStage& spec, const StageRun& run);
// The angle (degrees) of the last sample.
std::optional<StageQuantity> quantity(const TiltRecord& r, const proto::TiltStage& spec);
// By its angle over max_angle (to 0.95), then its time after the avalanche.
double fraction(const TiltRecord& r, const proto::TiltStage& spec, const FractionInput& in);
// avalanche_angle, sliding_fraction_before, precursors, final_angle.
void summarise(const TiltRecord& r, nlohmann::json& stage);
// series/angle, series/sliding_fraction.
void write(const TiltRecord& r, H5File& h5, const std::string& series_group);
void save(std::ostream& out, const TiltRecord& r);
void load(std::istream& in, TiltRecord& r);

} // namespace dem::server
