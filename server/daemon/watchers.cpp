// The watchers of jobs (job.watch, SSE): who is told of what, and how often.
#include "server/daemon/service.hpp"

#include "server/daemon/running_job.hpp"
#include "server/daemon/service_internal.hpp"

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

void Service::notify_progress(const std::shared_ptr<RunningJob>& j) {
    if (watchers_.find(j->id) == watchers_.end())
        return;
    const auto now = Clock::now();
    const auto interval = to_ms(config_.watch_interval);
    if (now - j->last_notify >= interval) {
        j->last_notify = now;
        notify(j->id, "progress");
        return;
    }
    if (j->notify_pending)
        return;
    j->notify_pending = true;
    j->notify_timer.expires_at(j->last_notify + interval);
    j->notify_timer.async_wait([this, j](const boost::system::error_code& ec) {
        j->notify_pending = false;
        if (ec || j->finalized)
            return;
        j->last_notify = Clock::now();
        guarded("notify", [&] { notify(j->id, "progress"); });
    });
}

json Service::job_json(const JobRecord& r) {
    const auto it = running_.find(r.id);
    json j = it != running_.end() && !it->second->progress.is_null()
                 ? job_to_json(r, &it->second->progress)
                 : job_to_json(r);
    if (it != running_.end())
        it->second->executor.add_live_fields(*it->second, j);
    return j;
}

void Service::notify(const std::string& id, const std::string& kind) {
    const auto it = watchers_.find(id);
    if (it == watchers_.end())
        return;
    const auto r = store_->get(id);
    if (!r)
        return;
    const json job = job_json(*r);
    if (kind == "end" || is_terminal(r->state)) {
        end_watchers(id, job);
        return;
    }
    // Copy: a callback must not see the list change under it.
    const std::vector<Watcher> list = it->second;
    for (const Watcher& w : list)
        w.fn(kind, job);
}

void Service::end_watchers(const std::string& id, const json& job) {
    const auto it = watchers_.find(id);
    if (it == watchers_.end())
        return;
    const std::vector<Watcher> list = it->second; // the callbacks may watch again
    for (const Watcher& w : list)
        watch_jobs_.erase(w.token);
    watchers_.erase(id);
    for (const Watcher& w : list)
        w.fn("end", job);
}

std::uint64_t Service::watch(const std::string& id, WatchFn fn) {
    const auto r = store_->get(id);
    if (!r)
        throw ApiError(ErrorCode::not_found, "no job '" + id + "'", {{"id", id}});
    const json job = job_json(*r);
    if (is_terminal(r->state)) {
        fn("end", job);
        return 0;
    }
    const std::uint64_t token = next_token_++;
    watchers_[id].push_back({token, fn});
    watch_jobs_[token] = id;
    fn("state", job);
    return token;
}

void Service::unwatch(std::uint64_t token) {
    const auto it = watch_jobs_.find(token);
    if (it == watch_jobs_.end())
        return;
    auto w = watchers_.find(it->second);
    if (w != watchers_.end()) {
        auto& v = w->second;
        v.erase(std::remove_if(v.begin(), v.end(),
                               [token](const Watcher& x) { return x.token == token; }),
                v.end());
        if (v.empty())
            watchers_.erase(w);
    }
    watch_jobs_.erase(it);
}

} // namespace dem::server::daemon
