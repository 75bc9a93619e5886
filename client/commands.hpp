// dem-client's commands as one table: each row a command's name, its arguments, a line of help
// and its handler. main() dispatches through it and --help is generated from it.
#pragma once

#include "client/options.hpp"
#include "client/rpc_client.hpp"

#include <span>
#include <string>
#include <string_view>

namespace dem::client {

// What a command runs with: the command line and the connection to demd.
struct Session {
    const Options& options;
    RpcClient& rpc;
};

struct Command {
    std::string_view name;     // "submit"
    std::string_view synopsis; // its arguments, "SPEC [--packing FILE] ..."; empty: none
    std::string_view summary;  // what it does, for --help (wrapped there)
    int (*run)(Session&);      // the exit code; throws UsageError, RemoteError, ConnectionError
};

// Every command, in --help's order.
std::span<const Command> commands();

// The command of that name, or nullptr.
const Command* find_command(std::string_view name);

// --help: the command line, a row per command, the options and the exit codes.
std::string usage_text();

} // namespace dem::client
