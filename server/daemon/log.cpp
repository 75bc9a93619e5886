#include "server/daemon/log.hpp"

#include "server/daemon/util.hpp"

#include <cstdio>
#include <mutex>

namespace dem::server::daemon {

namespace {

std::mutex log_mutex;

void write(const char* level, const std::string& message) {
    const std::string line = format_rfc3339(now_ms()) + " demd[" + level + "] " + message + "\n";
    std::lock_guard lock(log_mutex);
    std::fwrite(line.data(), 1, line.size(), stderr);
    std::fflush(stderr);
}

} // namespace

void log_info(const std::string& message) {
    write("info", message);
}
void log_warning(const std::string& message) {
    write("warning", message);
}
void log_error(const std::string& message) {
    write("error", message);
}

} // namespace dem::server::daemon
