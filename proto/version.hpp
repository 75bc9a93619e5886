// The project's version (CMakeLists.txt's PROJECT_VERSION), which demd, dem-client and
// dem-worker print and report: given to the build once, in proto/CMakeLists.txt.
#pragma once

namespace dem::proto {

const char* version();

} // namespace dem::proto
