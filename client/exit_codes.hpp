// dem-client's exit codes (docs/service.md, "dem-client exit codes"): a public contract, scripts
// test them. Which code a server error and a job's end state give.
#pragma once

#include "client/rpc_client.hpp"

#include <string>

namespace dem::client {

enum Exit : int {
    exit_ok = 0,
    exit_error = 1,         // any other error (internal server error, I/O, ...)
    exit_bad_spec = 2,      // the spec or packing is invalid (bad_spec, bad_packing)
    exit_job_failed = 3,    // the job ended failed
    exit_job_cancelled = 4, // the job ended cancelled
    exit_not_found = 5,     // no such job, input or file
    exit_connection = 6,    // cannot reach demd, or the connection broke
    exit_unauthorized = 7,  // missing or wrong token
    exit_refused = 8,       // a limit, a conflict, or demd is shutting down
    exit_checksum = 9,      // a fetched file does not match its sha256
    exit_usage = 64,        // bad command line
};

int exit_for(const RemoteError& e);
int exit_for_state(const std::string& state);

} // namespace dem::client
