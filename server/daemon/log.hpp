// demd's log: one line per event on stderr ("2024-05-01T12:34:56.789Z demd[info] ..."), which
// systemd's journal captures. Thread-safe.
#pragma once

#include <string>

namespace dem::server::daemon {

void log_info(const std::string& message);
void log_warning(const std::string& message);
void log_error(const std::string& message);

} // namespace dem::server::daemon
