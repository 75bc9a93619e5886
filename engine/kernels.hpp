// The engine's hot loops, once per vector path (engine/isa.hpp): the pair kernel of a step and
// of an evaluation, with and without hertzian damping, and the neighbour search's candidate
// scan. kernels.cpp compiles each for its path's target; the force loop and the neighbour list
// call them through this table.
#pragma once

#include "engine/candidate_scan.hpp"
#include "engine/isa.hpp"
#include "engine/pair_kernel.hpp"

namespace dem::engine {

struct Kernels {
    using StepBlock = double (*)(const ContactParams&, double, const PairLoop<double>&,
                                 std::ptrdiff_t, std::ptrdiff_t, BlockResults&) noexcept;
    using EvalBlock = double (*)(const ContactParams&, double, const PairLoop<const double>&,
                                 std::ptrdiff_t, std::ptrdiff_t, BlockResults&) noexcept;
    using Scan = std::size_t (*)(const CandidateRows&, std::uint32_t, std::uint32_t, double, double,
                                 double, double, std::int32_t, std::uint32_t*,
                                 std::size_t) noexcept;
    StepBlock step_block[2]; // [hertzian]: pair_block<hertzian, true>
    EvalBlock eval_block[2]; // [hertzian]: pair_block<hertzian, false>
    Scan scan_candidates;
};

// The kernels of one path (whether or not the CPU has it: call only those it has).
const Kernels& kernels_for(Isa isa);
// The kernels of active_isa().
const Kernels& active_kernels();

} // namespace dem::engine
