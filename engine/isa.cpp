#include "engine/isa.hpp"

#include <atomic>
#include <cstdlib>

namespace dem::engine {

namespace {

// -1: not chosen yet; else the Isa's value.
std::atomic<int> chosen{-1};

} // namespace

const char* to_string(Isa isa) {
    switch (isa) {
    case Isa::portable:
        return "portable";
    case Isa::avx2:
        return "avx2";
    case Isa::avx512:
        return "avx512";
    }
    return "portable";
}

std::optional<Isa> isa_from_string(std::string_view name) {
    for (const Isa isa : {Isa::portable, Isa::avx2, Isa::avx512})
        if (name == to_string(isa))
            return isa;
    return std::nullopt;
}

bool cpu_has(Isa isa) {
    switch (isa) {
    case Isa::portable:
        return true;
#if defined(__x86_64__)
    // libgcc's checks include the OS's support for the wider registers (XCR0).
    case Isa::avx2:
        return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
               __builtin_cpu_supports("bmi2");
    case Isa::avx512:
        return cpu_has(Isa::avx2) && __builtin_cpu_supports("avx512f") &&
               __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bw") &&
               __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512cd");
#else
    case Isa::avx2:
    case Isa::avx512:
        return false;
#endif
    }
    return false;
}

std::vector<Isa> available_isas() {
    std::vector<Isa> out;
    for (const Isa isa : {Isa::portable, Isa::avx2, Isa::avx512})
        if (cpu_has(isa))
            out.push_back(isa);
    return out;
}

Isa best_isa() {
    return available_isas().back();
}

void use_isa(Isa isa) {
    if (!cpu_has(isa))
        throw IsaError(std::string("the ") + to_string(isa) +
                       " path needs a CPU this one is not (it has: " +
                       [] {
                           std::string names;
                           for (const Isa a : available_isas())
                               names += (names.empty() ? "" : ", ") + std::string(to_string(a));
                           return names;
                       }() +
                       ")");
    chosen.store(static_cast<int>(isa));
}

Isa active_isa() {
    const int c = chosen.load();
    if (c >= 0)
        return static_cast<Isa>(c);
    const char* env = std::getenv("DEM_ISA");
    if (env == nullptr || *env == '\0') {
        use_isa(best_isa());
    } else {
        const auto isa = isa_from_string(env);
        if (!isa)
            throw IsaError(std::string("DEM_ISA=") + env +
                           ": not a vector path (portable, avx2 or avx512)");
        try {
            use_isa(*isa);
        } catch (const IsaError& e) {
            throw IsaError(std::string("DEM_ISA=") + env + ": " + e.what());
        }
    }
    return static_cast<Isa>(chosen.load());
}

} // namespace dem::engine
