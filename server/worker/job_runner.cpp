#include "server/worker/job_runner.hpp"

#include "server/worker/job_run.hpp"

#include <chrono>
#include <cstdio>

#include "dem_build_version.hpp"

namespace dem::server {

const char* engine_version() {
    return DEM_GIT_DESCRIBE;
}

std::string format_rfc3339_utc(std::chrono::system_clock::time_point t) {
    using namespace std::chrono;
    const auto ms = floor<milliseconds>(t);
    const auto day = floor<days>(ms);
    const year_month_day ymd{day};
    const hh_mm_ss<milliseconds> hms{ms - day};
    char buf[40];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02uT%02lld:%02lld:%02lld.%03lldZ",
                  static_cast<int>(ymd.year()), static_cast<unsigned>(ymd.month()),
                  static_cast<unsigned>(ymd.day()), static_cast<long long>(hms.hours().count()),
                  static_cast<long long>(hms.minutes().count()),
                  static_cast<long long>(hms.seconds().count()),
                  static_cast<long long>(hms.subseconds().count()));
    return buf;
}

bool is_rfc3339_utc(std::string_view t) {
    std::size_t p = 0;
    auto number = [&](std::size_t n, int& v) {
        v = 0;
        for (std::size_t k = 0; k < n; ++k, ++p) {
            if (p >= t.size() || t[p] < '0' || t[p] > '9')
                return false;
            v = v * 10 + (t[p] - '0');
        }
        return true;
    };
    auto next = [&](char c) { return p < t.size() && t[p++] == c; };
    int y = 0, mo = 0, d = 0, h = 0, mi = 0, sec = 0;
    if (!number(4, y) || !next('-') || !number(2, mo) || !next('-') || !number(2, d) ||
        !next('T') || !number(2, h) || !next(':') || !number(2, mi) || !next(':') ||
        !number(2, sec))
        return false;
    const std::chrono::year_month_day date{std::chrono::year{y},
                                           std::chrono::month{static_cast<unsigned>(mo)},
                                           std::chrono::day{static_cast<unsigned>(d)}};
    if (!date.ok() || h > 23 || mi > 59 || sec > 60)
        return false;
    if (p < t.size() && t[p] == '.') {
        const std::size_t first = ++p;
        while (p < t.size() && t[p] >= '0' && t[p] <= '9')
            ++p;
        if (p == first || p - first > 9)
            return false;
    }
    return next('Z') && p == t.size();
}

JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event) {
    JobRun run(spec, std::move(job), out_dir, options, on_event);
    run.begin();
    run.resume();
    run.run_stages();
    return run.finish();
}

} // namespace dem::server
