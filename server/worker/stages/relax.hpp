// The relax stage's record (docs/experiments.md): the stop rule's state; no columns of its own.
#pragma once

#include "engine/protocol/relax.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/stages/stage_record.hpp"

#include <nlohmann/json.hpp>

#include <istream>
#include <optional>
#include <ostream>
#include <string>

namespace dem::server {

struct RelaxRecord {
    using Spec = proto::RelaxStage;
    engine::RelaxState state;
};

void begin(RelaxRecord& r, const proto::RelaxStage& spec, StageContext& context);
StageOutcome run(RelaxRecord& r, const proto::RelaxStage& spec, const StageRun& run);
// No quantity: the relaxation's progress is its kinetic energy's.
std::optional<StageQuantity> quantity(const RelaxRecord& r, const proto::RelaxStage& spec);
// By the kinetic energy's way from its peak down to the stop threshold on a log scale.
double fraction(const RelaxRecord& r, const proto::RelaxStage& spec, const FractionInput& in);
void summarise(const RelaxRecord& r, nlohmann::json& stage);
void write(const RelaxRecord& r, H5File& h5, const std::string& series_group);
void save(std::ostream& out, const RelaxRecord& r);
void load(std::istream& in, RelaxRecord& r);

} // namespace dem::server
