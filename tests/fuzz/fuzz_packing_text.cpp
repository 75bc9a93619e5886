// libFuzzer target: a packing text file (x y z [d] per line, # comments), parsed and validated
// as dem-worker and the upload do.
#include "proto/packing_text.hpp"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace dem::proto;
    const PackingLimits limits{10'000};
    try {
        const PackingData p =
            parse_packing_text(std::string_view(reinterpret_cast<const char*>(data), size), limits);
        const double unit = resolve_length_unit(std::nullopt, p);
        validate_packing(p, min_separation_per_length_unit * unit, limits);
    } catch (const PackingError&) {
    }
    return 0;
}
