// The shipped example folders and their specs, for the physics tests.
#pragma once

#include "proto/job_spec.hpp"

#include <fstream>
#include <sstream>
#include <string>

namespace dem::test {

inline const std::string example_dir = std::string(DEM_SOURCE_DIR) + "/examples/cylinder-2k";
inline const std::string paper_dir = std::string(DEM_SOURCE_DIR) + "/examples/paper-36k";

// The spec.json of an example folder, parsed.
inline proto::JobSpec example_spec(const std::string& dir = example_dir) {
    std::ifstream f(dir + "/spec.json");
    std::ostringstream s;
    s << f.rdbuf();
    return proto::parse_job_spec_text(s.str());
}

} // namespace dem::test
