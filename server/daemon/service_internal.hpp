// What the parts of Service and its executors share inside the daemon (not an interface): the
// helpers their strand's handlers use.
#pragma once

#include "server/daemon/log.hpp"

#include <chrono>
#include <cstdint>
#include <exception>
#include <string>

namespace dem::server::daemon {

// Runs one handler's work on the strand: an exception out of it (an error of the store, disk
// full or I/O) is logged, and the daemon goes on.
template <class F>
void guarded(const char* what, F&& f) noexcept {
    try {
        f();
    } catch (const std::exception& e) {
        log_error(std::string(what) + ": " + e.what());
    } catch (...) {
        log_error(std::string(what) + ": unknown exception");
    }
}

inline std::chrono::milliseconds to_ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

} // namespace dem::server::daemon
