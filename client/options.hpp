// dem-client's command line: the options before the command (server, token, --json), the
// command and its arguments, and the usage error a bad one raises (exit 64).
#pragma once

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace dem::client {

struct UsageError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

struct Options {
    std::string server;
    bool json_output = false;
    std::optional<std::string> token;
    std::string command;
    std::vector<std::string> args;
};

// The server from --server, else $DEM_SERVER, else 127.0.0.1:8740; the token from --token-file,
// else $DEM_TOKEN. --help and -h set the command "help", --version "client-version".
Options parse_options(int argc, char** argv);

// An option's integer value, or a usage error naming the option and what was given.
std::int64_t integer_option(const std::string& option, const std::string& value);

// A whole file (the token file, a spec, a packing); throws std::runtime_error naming it.
std::string read_file(const std::string& path);

} // namespace dem::client
