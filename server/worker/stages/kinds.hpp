// Every kind of stage the worker runs: the one place that names them. A kind is its proto struct
// (proto/job_spec.hpp), its driver (engine/protocol/<kind>) and its record's file here; its record
// type names its proto struct as `Spec`, and the alternatives below follow proto::StageKind's.
#pragma once

#include "server/worker/stages/compress.hpp"
#include "server/worker/stages/relax.hpp"
#include "server/worker/stages/tap.hpp"
#include "server/worker/stages/tilt.hpp"

#include <cstddef>
#include <type_traits>
#include <variant>

namespace dem::server {

using KindRecord = std::variant<RelaxRecord, TiltRecord, CompressRecord, TapRecord>;

namespace detail {
template <std::size_t... I>
constexpr bool follows_proto(std::index_sequence<I...>) {
    return std::variant_size_v<KindRecord> == std::variant_size_v<proto::StageKind> &&
           (std::is_same_v<typename std::variant_alternative_t<I, KindRecord>::Spec,
                           std::variant_alternative_t<I, proto::StageKind>> &&
            ...);
}
} // namespace detail
static_assert(detail::follows_proto(std::make_index_sequence<std::variant_size_v<KindRecord>>()),
              "KindRecord's alternatives follow proto::StageKind's, one record per kind");

} // namespace dem::server
