#include "proto/version.hpp"

namespace dem::proto {

const char* version() {
    return DEM_VERSION;
}

} // namespace dem::proto
