// The compress stage's record (docs/experiments.md): the driver's state (phase, piston, loading
// branch, loaded and residual values), and per sample strain, stress, the stress tensor, the
// packing fraction and the contact number.
#pragma once

#include "engine/protocol/compress.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/stages/stage_record.hpp"

#include <nlohmann/json.hpp>

#include <istream>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace dem::server {

struct CompressRecord {
    using Spec = proto::CompressStage;
    engine::CompressState state;
    std::vector<double> strain, stress, packing_fraction, contact_number; // per sample
    std::vector<double> stress_tensor; // 6 a sample (xx, yy, zz, yz, xz, xy)
};

void begin(CompressRecord& r, const proto::CompressStage& spec, StageContext& context);
StageOutcome run(CompressRecord& r, const proto::CompressStage& spec, const StageRun& run);
// The quantity its target is given in ("strain" or "stress") at the last sample.
std::optional<StageQuantity> quantity(const CompressRecord& r, const proto::CompressStage& spec);
// Loading to the target: 0 to 0.6; the hold: 0.7; unloading: 0.7 to 0.95.
double fraction(const CompressRecord& r, const proto::CompressStage& spec, const FractionInput& in);
// final_strain, final_stress, tangent_modulus, strain_at_target, loaded_*, residual_strain.
void summarise(const CompressRecord& r, nlohmann::json& stage);
// series/{strain, stress, stress_tensor, packing_fraction, contact_number}.
void write(const CompressRecord& r, H5File& h5, const std::string& series_group);
void save(std::ostream& out, const CompressRecord& r);
void load(std::istream& in, CompressRecord& r);

} // namespace dem::server
