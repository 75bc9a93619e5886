// libFuzzer target: a job spec as text, through the reader demd and dem-worker use, and the
// spec it accepted written back and read again (it must read back to the same spec).
#include "proto/job_spec.hpp"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace dem::proto;
    SpecLimits limits;
    limits.max_spheres = 10'000;
    limits.max_text_bytes = 1 << 20;
    try {
        const JobSpec spec = parse_job_spec_text(
            std::string_view(reinterpret_cast<const char*>(data), size), limits);
        const nlohmann::json written = to_json(spec);
        if (!(parse_job_spec(written, limits) == spec))
            std::abort(); // an accepted spec must read back unchanged
    } catch (const SpecError&) {
    } catch (const PackingError&) {
    } catch (const std::invalid_argument&) {
    }
    return 0;
}
