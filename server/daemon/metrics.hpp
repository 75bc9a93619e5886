// Counters for /metrics (Prometheus text exposition format 0.0.4). Thread-safe: requests are
// counted from the I/O threads; job gauges come from the service as a snapshot.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

namespace dem::server::daemon {

struct ServiceSnapshot {
    std::map<std::string, std::int64_t> jobs_by_state;
    std::int64_t queue_length = 0;
    std::int64_t running_workers = 0;
    std::int64_t worker_slots = 0;
    double steps_per_second = 0; // sum over running jobs
    std::vector<std::pair<std::string, double>> job_steps_per_second;
};

class Metrics {
public:
    Metrics();
    // api: "http" or "jsonrpc"; route: the route pattern or method; status: HTTP status or
    // JSON-RPC outcome ("ok" or the error code).
    void count_request(std::string_view api, std::string_view route, std::string_view status,
                       double seconds);
    void connection_opened(std::string_view api);
    void connection_closed(std::string_view api);
    void connection_rejected(std::string_view api);
    void worker_exit(std::string_view outcome);

    std::string render(const ServiceSnapshot& s) const;

    static constexpr std::array<double, 13> buckets{
        0.0002, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5};

private:
    struct Histogram {
        std::array<std::uint64_t, buckets.size()> counts{};
        std::uint64_t count = 0;
        double sum = 0;
    };
    mutable std::mutex mutex_;
    std::map<std::tuple<std::string, std::string, std::string>, std::uint64_t> requests_;
    std::map<std::string, Histogram> latency_;
    std::map<std::string, std::int64_t> connections_;
    std::map<std::string, std::uint64_t> connections_total_;
    std::map<std::string, std::uint64_t> connections_rejected_;
    std::map<std::string, std::uint64_t> worker_exits_;
    std::int64_t started_ms_;
};

// Prometheus label value escaping (backslash, quote, newline).
std::string prometheus_escape(std::string_view v);

} // namespace dem::server::daemon
