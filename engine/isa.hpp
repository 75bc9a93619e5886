// The vector paths of the engine's kernels (docs/engine.md, "Vector paths"). One binary holds a
// portable path (x86-64 baseline, or whatever the target is off x86), AVX2 + FMA (x86-64-v3) and
// AVX-512 (x86-64-v4), and runs the best one the CPU has, or the one DEM_ISA names. Every path
// gives the same bits: the same operations in the same order, no fused multiply-adds.
#pragma once

#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace dem::engine {

enum class Isa { portable, avx2, avx512 };

// A path the CPU lacks, or a DEM_ISA that names none.
struct IsaError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

const char* to_string(Isa isa);
std::optional<Isa> isa_from_string(std::string_view name);

// Compiled into this binary and supported by this CPU and its OS.
bool cpu_has(Isa isa);
// The paths cpu_has, portable first.
std::vector<Isa> available_isas();
Isa best_isa();

// The path the kernels run: set by use_isa, else DEM_ISA (read once; an unknown name or a path
// the CPU lacks throws IsaError), else best_isa().
Isa active_isa();
// Chooses the path from here on (tests, the bench); throws IsaError when !cpu_has(isa).
void use_isa(Isa isa);

} // namespace dem::engine
