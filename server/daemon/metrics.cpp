#include "server/daemon/metrics.hpp"

#include "server/daemon/util.hpp"

#include <cstdio>
#include <sstream>

namespace dem::server::daemon {

namespace {

std::string number(double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

} // namespace

std::string prometheus_escape(std::string_view v) {
    std::string out;
    for (const char c : v) {
        if (c == '\\')
            out += "\\\\";
        else if (c == '"')
            out += "\\\"";
        else if (c == '\n')
            out += "\\n";
        else
            out += c;
    }
    return out;
}

Metrics::Metrics() : started_ms_(now_ms()) {}

void Metrics::count_request(std::string_view api, std::string_view route, std::string_view status,
                            double seconds) {
    std::lock_guard lock(mutex_);
    ++requests_[{std::string(api), std::string(route), std::string(status)}];
    Histogram& h = latency_[std::string(api)];
    for (std::size_t i = 0; i < buckets.size(); ++i)
        if (seconds <= buckets[i])
            ++h.counts[i];
    ++h.count;
    h.sum += seconds;
}

void Metrics::connection_opened(std::string_view api) {
    std::lock_guard lock(mutex_);
    ++connections_[std::string(api)];
    ++connections_total_[std::string(api)];
}

void Metrics::connection_closed(std::string_view api) {
    std::lock_guard lock(mutex_);
    --connections_[std::string(api)];
}

void Metrics::connection_rejected(std::string_view api) {
    std::lock_guard lock(mutex_);
    ++connections_rejected_[std::string(api)];
}

void Metrics::worker_exit(std::string_view outcome) {
    std::lock_guard lock(mutex_);
    ++worker_exits_[std::string(outcome)];
}

std::string Metrics::render(const ServiceSnapshot& s) const {
    std::ostringstream o;
    o << "# HELP demd_jobs Jobs in the store by state.\n# TYPE demd_jobs gauge\n";
    for (const auto& [state, n] : s.jobs_by_state)
        o << "demd_jobs{state=\"" << prometheus_escape(state) << "\"} " << n << '\n';
    o << "# HELP demd_queue_length Jobs waiting for a worker.\n# TYPE demd_queue_length gauge\n"
      << "demd_queue_length " << s.queue_length << '\n';
    o << "# HELP demd_workers_running Worker processes running.\n"
         "# TYPE demd_workers_running gauge\ndemd_workers_running "
      << s.running_workers << '\n';
    o << "# HELP demd_worker_slots Configured worker slots.\n"
         "# TYPE demd_worker_slots gauge\ndemd_worker_slots "
      << s.worker_slots << '\n';
    o << "# HELP demd_steps_per_second DEM steps per second, all running jobs.\n"
         "# TYPE demd_steps_per_second gauge\ndemd_steps_per_second "
      << number(s.steps_per_second) << '\n';
    o << "# HELP demd_job_steps_per_second DEM steps per second of one running job.\n"
         "# TYPE demd_job_steps_per_second gauge\n";
    for (const auto& [id, v] : s.job_steps_per_second)
        o << "demd_job_steps_per_second{job=\"" << prometheus_escape(id) << "\"} " << number(v)
          << '\n';

    std::lock_guard lock(mutex_);
    o << "# HELP demd_requests_total Requests by API, route and status.\n"
         "# TYPE demd_requests_total counter\n";
    for (const auto& [key, n] : requests_) {
        const auto& [api, route, status] = key;
        o << "demd_requests_total{api=\"" << prometheus_escape(api) << "\",route=\""
          << prometheus_escape(route) << "\",status=\"" << prometheus_escape(status) << "\"} " << n
          << '\n';
    }
    o << "# HELP demd_request_duration_seconds Time from a whole request to its answer.\n"
         "# TYPE demd_request_duration_seconds histogram\n";
    for (const auto& [api, h] : latency_) {
        const std::string a = prometheus_escape(api);
        for (std::size_t i = 0; i < buckets.size(); ++i)
            o << "demd_request_duration_seconds_bucket{api=\"" << a << "\",le=\""
              << number(buckets[i]) << "\"} " << h.counts[i] << '\n';
        o << "demd_request_duration_seconds_bucket{api=\"" << a << "\",le=\"+Inf\"} " << h.count
          << '\n';
        o << "demd_request_duration_seconds_sum{api=\"" << a << "\"} " << number(h.sum) << '\n';
        o << "demd_request_duration_seconds_count{api=\"" << a << "\"} " << h.count << '\n';
    }
    o << "# HELP demd_connections Open connections.\n# TYPE demd_connections gauge\n";
    for (const auto& [api, n] : connections_)
        o << "demd_connections{api=\"" << prometheus_escape(api) << "\"} " << n << '\n';
    o << "# HELP demd_connections_total Accepted connections.\n"
         "# TYPE demd_connections_total counter\n";
    for (const auto& [api, n] : connections_total_)
        o << "demd_connections_total{api=\"" << prometheus_escape(api) << "\"} " << n << '\n';
    o << "# HELP demd_connections_rejected_total Connections refused at the limit.\n"
         "# TYPE demd_connections_rejected_total counter\n";
    for (const auto& [api, n] : connections_rejected_)
        o << "demd_connections_rejected_total{api=\"" << prometheus_escape(api) << "\"} " << n
          << '\n';
    o << "# HELP demd_worker_exits_total Worker processes ended, by outcome.\n"
         "# TYPE demd_worker_exits_total counter\n";
    for (const auto& [k, n] : worker_exits_)
        o << "demd_worker_exits_total{outcome=\"" << prometheus_escape(k) << "\"} " << n << '\n';
    o << "# HELP demd_uptime_seconds Seconds since demd started.\n"
         "# TYPE demd_uptime_seconds gauge\ndemd_uptime_seconds "
      << number(static_cast<double>(now_ms() - started_ms_) / 1000.0) << '\n';
    return o.str();
}

} // namespace dem::server::daemon
