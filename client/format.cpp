#include "client/format.hpp"

#include <algorithm>
#include <cstdio>
#include <iostream>

namespace dem::client {

using nlohmann::json;

std::string str(const json& j, const char* key) {
    const auto it = j.find(key);
    if (it == j.end() || it->is_null())
        return "-";
    return it->is_string() ? it->get<std::string>() : it->dump();
}

std::string human_duration(double s) {
    if (!std::isfinite(s) || s < 0)
        return "?";
    const auto t = static_cast<long long>(std::llround(s));
    char buf[32];
    if (t >= 3600)
        std::snprintf(buf, sizeof buf, "%lldh%02lldm", t / 3600, t / 60 % 60);
    else if (t >= 60)
        std::snprintf(buf, sizeof buf, "%lldm%02llds", t / 60, t % 60);
    else
        std::snprintf(buf, sizeof buf, "%llds", t);
    return buf;
}

std::string human_bytes(double b) {
    char buf[32];
    if (b >= 1 << 30)
        std::snprintf(buf, sizeof buf, "%.1f GiB", b / (1 << 30));
    else if (b >= 1 << 20)
        std::snprintf(buf, sizeof buf, "%.1f MiB", b / (1 << 20));
    else if (b >= 1 << 10)
        std::snprintf(buf, sizeof buf, "%.1f KiB", b / (1 << 10));
    else
        std::snprintf(buf, sizeof buf, "%.0f B", b);
    return buf;
}

double num(const json& j, const char* key, double def) {
    const auto it = j.find(key);
    return it != j.end() && it->is_number() ? it->get<double>() : def;
}

std::string progress_line(const json& job, bool with_id) {
    const json p = job.value("progress", json(nullptr));
    std::string s = with_id ? str(job, "id") + " " + str(job, "state") : str(job, "state");
    if (!p.is_object())
        return s;
    const double f = std::clamp(num(p, "fraction", 0), 0.0, 1.0);
    const int width = 24, filled = static_cast<int>(std::lround(f * width));
    char buf[256];
    std::snprintf(buf, sizeof buf, " [%s%s] %5.1f%%  step %lld  E/N %.3e  h/h0 %.5f  ETA %s",
                  std::string(static_cast<std::size_t>(filled), '#').c_str(),
                  std::string(static_cast<std::size_t>(width - filled), '.').c_str(), 100 * f,
                  static_cast<long long>(num(p, "step", 0)), num(p, "kinetic_energy"),
                  num(p, "mean_height_normalised"), human_duration(num(p, "eta_seconds")).c_str());
    s += buf;
    // A protocol's stage: "  stage 2 tilt 'tilt' angle 12.5", "  stage 1 compress 'piston' strain
    // 0.0031"
    if (const auto st = p.find("stage"); st != p.end() && st->is_object()) {
        s += "  stage " + std::to_string(st->value("index", 0)) + " " + str(*st, "kind") + " '" +
             str(*st, "name") + "'";
        for (const auto& [key, value] : st->items())
            if (key != "index" && key != "kind" && key != "name" && value.is_number()) {
                std::snprintf(buf, sizeof buf, " %s %.4g", key.c_str(), value.get<double>());
                s += buf;
            }
    }
    return s;
}

void print_job(const json& job) {
    std::cout << "id            " << str(job, "id") << "\n"
              << "name          " << str(job, "name") << "\n"
              << "state         " << str(job, "state") << "\n"
              << "priority      " << str(job, "priority") << "\n"
              << "submitted     " << str(job, "submitted_at") << "\n"
              << "started       " << str(job, "started_at") << "\n"
              << "finished      " << str(job, "finished_at") << "\n";
    if (job.contains("executor") && job["executor"].is_string())
        std::cout << "executor      " << str(job, "executor")
                  << (job.value("slurm_job_id", json()).is_string()
                          ? " (Slurm job " + str(job, "slurm_job_id") +
                                (job.value("slurm_state", json()).is_string()
                                     ? ", " + str(job, "slurm_state")
                                     : std::string()) +
                                ")"
                          : std::string())
                  << "\n";
    if (job.contains("progress") && job["progress"].is_object())
        std::cout << "progress      " << progress_line(job, false) << "\n";
    std::cout << "stop reason   " << str(job, "stop_reason") << "\n";
    if (job.contains("error") && job["error"].is_object())
        std::cout << "error         " << str(job["error"], "code") << ": "
                  << str(job["error"], "message") << "\n";
    if (job.contains("summary") && job["summary"].is_object()) {
        const json& s = job["summary"];
        std::cout << "summary       steps " << str(s, "steps") << ", h/h0 "
                  << str(s, "final_mean_height_normalised") << ", contacts/mobile "
                  << str(s, "contact_number_mobile") << ", wall " << str(s, "wall_seconds")
                  << " s\n";
    }
}

} // namespace dem::client
