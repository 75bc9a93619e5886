#include "client/exit_codes.hpp"

namespace dem::client {

int exit_for(const RemoteError& e) {
    if (e.code == "bad_spec" || e.code == "bad_packing")
        return exit_bad_spec;
    if (e.code == "not_found" || e.code == "bad_file")
        return exit_not_found;
    if (e.code == "unauthorized")
        return exit_unauthorized;
    if (e.code == "limit_exceeded" || e.code == "conflict" || e.code == "unavailable")
        return e.details.contains("limit") &&
                       (e.details["limit"] == "max_spheres" || e.details["limit"] == "max_steps")
                   ? exit_bad_spec
                   : exit_refused;
    return exit_error;
}

int exit_for_state(const std::string& state) {
    if (state == "succeeded")
        return exit_ok;
    if (state == "cancelled")
        return exit_job_cancelled;
    return exit_job_failed;
}

} // namespace dem::client
