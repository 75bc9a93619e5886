// libFuzzer target: one JSON-RPC line as demd's reader sees it (parse, envelope checks, batch
// limit), and the answer it would write for each item.
#include "server/daemon/jsonrpc.hpp"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace dem::server::daemon;
    const std::string_view line(reinterpret_cast<const char*>(data), size);
    const RpcLine parsed = parse_rpc_line(line, 64);
    for (const auto& item : parsed.items) {
        if (const auto* f = std::get_if<RpcFailure>(&item)) {
            (void)to_line(rpc_error(f->id, f->error));
        } else {
            const auto& r = std::get<RpcRequest>(item);
            (void)to_line(rpc_result(r.id, r.params));
        }
    }
    return 0;
}
