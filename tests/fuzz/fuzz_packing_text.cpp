// libFuzzer target: a packing text file (x y z [d] per line, # comments), parsed and validated
// as dem-worker and the upload do, in the default layout or (chosen by the input's length) in a
// packing.columns layout.
#include "proto/packing_text.hpp"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace dem::proto;
    const PackingLimits limits{10'000};
    static const ColumnLayout layouts[] = {{},
                                           parse_column_layout({"id", "x", "y", "z", "d"}),
                                           parse_column_layout({"_", "z", "y", "x"})};
    try {
        const PackingData p = parse_packing_text(
            std::string_view(reinterpret_cast<const char*>(data), size), limits, layouts[size % 3]);
        const double unit = resolve_length_unit(std::nullopt, p);
        validate_packing(p, min_separation_per_length_unit * unit, limits);
    } catch (const PackingError&) {
    }
    return 0;
}
