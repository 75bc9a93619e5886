// dem-client's human-readable text: a field of an answer, durations and sizes, a job's progress
// line and its status block. (--json prints the answers as they come instead.)
#pragma once

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

namespace dem::client {

// j[key] as text: a string as it is, another value as JSON, "-" when missing or null.
std::string str(const nlohmann::json& j, const char* key);

// j[key] when it is a number, else def.
double num(const nlohmann::json& j, const char* key, double def = NAN);

std::string human_duration(double s); // "45s", "1m23s", "2h05m"; "?" when unknown
std::string human_bytes(double b);    // "512 B", "1.5 KiB", ...

// "[##########..........]  50.0%  step 12000  E/N 1.2e-07  h/h0 0.99912  ETA 1m23s"
std::string progress_line(const nlohmann::json& job, bool with_id = true);

// dem-client status: id, name, state, times, executor, progress, stop reason, error, summary.
void print_job(const nlohmann::json& job);

} // namespace dem::client
