// The Slurm executor: sbatch, the events file, squeue/sacct polls, scancel, and re-attaching
// to a batch job after a restart (slurm_executor.hpp).
#include "server/daemon/slurm_executor.hpp"

#include "server/daemon/log.hpp"
#include "server/daemon/running_job.hpp"
#include "server/daemon/service_internal.hpp"
#include "server/daemon/util.hpp"
#include "server/daemon/worker_process.hpp"

#include <boost/asio/post.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <set>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

namespace {

constexpr double command_timeout = 60; // seconds for one sbatch, squeue, sacct or scancel

// Slurm states after which the batch job runs no more (sacct's).
bool is_final_state(const std::string& s) {
    static const std::set<std::string> final_states = {
        "COMPLETED", "FAILED",    "CANCELLED",     "TIMEOUT",  "NODE_FAIL",
        "PREEMPTED", "BOOT_FAIL", "OUT_OF_MEMORY", "DEADLINE", "REVOKED"};
    return final_states.count(s) > 0;
}

// Ends of a batch job that say nothing of its worker (its node died, Slurm took the node back, the
// time limit passed): it is run again from its last checkpoint. "gone": known to neither squeue
// nor sacct.
bool ended_under_the_worker(const std::string& s) {
    static const std::set<std::string> states = {"NODE_FAIL", "PREEMPTED", "BOOT_FAIL", "TIMEOUT",
                                                 "gone"};
    return states.count(s) > 0;
}

std::string first_line(const std::string& text) {
    const std::string line = text.substr(0, text.find('\n'));
    return line.empty() ? "(no output)" : line;
}

} // namespace

SlurmExecutor::SlurmExecutor(Strand& strand, const Config& config, ExecutorHost& host)
    : strand_(strand), config_(config), host_(host), timer_(strand) {}

void SlurmExecutor::check() {
    // The tools must be there, and the data folder writable: the compute nodes write into it.
    const CommandResult v = run_command({"sbatch", "--version"}, command_timeout);
    if (v.status != 0)
        throw std::runtime_error("--executor slurm: 'sbatch --version' failed (" +
                                 first_line(v.err) +
                                 "): install Slurm's client tools, or use --executor local");
    const std::string probe = config_.data_dir + "/jobs/.slurm-probe";
    {
        std::ofstream f(probe);
        f << "demd\n";
        if (!f.flush())
            throw std::runtime_error("--executor slurm: cannot write in " + config_.data_dir +
                                     "/jobs, where the batch jobs write their results");
    }
    std::error_code ignored;
    fs::remove(probe, ignored);
    log_info("executor slurm (" + first_line(v.out) + "): the data folder " + config_.data_dir +
             " is writable here; the compute nodes must see it at the same path, and " +
             config_.slurm.worker + " as their dem-worker");
}

void SlurmExecutor::run() {
    poll_slurm();
}

void SlurmExecutor::stop() {
    stopped_ = true;
    timer_.cancel();
}

void SlurmExecutor::start(const JobRecord& r, WorkerLaunch launch) {
    try {
        submit(r, std::move(launch));
    } catch (const std::exception& e) {
        throw std::runtime_error(std::string("cannot hand the job to Slurm: ") + e.what());
    }
}

void SlurmExecutor::submit(const JobRecord& r, WorkerLaunch launch) {
    const std::string dir = host_.job_dir(r.id);
    std::vector<std::string>& argv = launch.argv;
    argv[0] = config_.slurm.worker;
    // Always --resume: a batch job Slurm starts again (requeued, its node died) continues from
    // its last checkpoint; SIGTERM then checkpoints instead of cancelling.
    if (std::find(argv.begin(), argv.end(), wp::flag::resume) == argv.end())
        argv.emplace_back(wp::flag::resume);
    argv.emplace_back(wp::flag::term_suspends);
    {
        const std::string script = slurm::file_in(dir, slurm::script_file);
        std::ofstream f(script, std::ios::trunc);
        f << slurm::batch_script(argv, dir);
        if (!f.flush())
            throw std::runtime_error("cannot write " + script);
        fs::permissions(script, fs::perms::owner_all, fs::perm_options::add);
    }
    std::error_code ignored;
    fs::remove(slurm::file_in(dir, slurm::exit_file), ignored);

    const auto j = follow_batch_job(r, "");
    // The events of earlier attempts were read then.
    const std::string events = slurm::file_in(dir, slurm::events_file);
    std::get<BatchHandle>(j->handle).events_read = fs::exists(events) ? fs::file_size(events) : 0;
    std::vector<std::string> cmd = {"sbatch"};
    const auto args = slurm::sbatch_args(
        config_.slurm, r.id, dir, launch.threads,
        slurm::time_limit_minutes(launch.max_wall_seconds, config_.slurm.signal_seconds));
    cmd.insert(cmd.end(), args.begin(), args.end());
    const std::int64_t attempt = r.attempts + 1;
    asio::post(pool_, [this, j, cmd, attempt] {
        const CommandResult res = run_command(cmd, command_timeout);
        asio::post(strand_, [this, j, res, attempt] {
            guarded("sbatch", [&] { on_sbatch(j, res, attempt); });
        });
    });
}

void SlurmExecutor::on_sbatch(const std::shared_ptr<RunningJob>& j, const CommandResult& res,
                              std::int64_t attempt) {
    if (j->finalized)
        return;
    const auto id = res.status == 0 ? slurm::parse_sbatch_id(res.out) : std::nullopt;
    if (!id) {
        const std::string message = "sbatch failed (status " + std::to_string(res.status) +
                                    "): " + first_line(res.err.empty() ? res.out : res.err);
        log_error("job " + j->id + ": " + message);
        j->error_event = wp::ErrorEvent{"internal", message, json::object()};
        end_batch_job(j, W_EXITCODE(1, 0));
        return;
    }
    std::get<BatchHandle>(j->handle).slurm_id = *id;
    host_.store().set_executor(j->id, to_string(ExecutorKind::slurm), *id);
    log_info("job " + j->id + ": Slurm job " + *id + " (attempt " + std::to_string(attempt) + ")");
    if (j->cancel_requested) // cancelled while sbatch ran
        signal(*j, SIGTERM);
    host_.job_changed(j->id);
}

bool SlurmExecutor::reattach(const JobRecord& r) {
    std::string sid = r.slurm_job_id.value_or("");
    if (sid.empty()) {
        // demd stopped between sbatch and recording its answer: find the batch job by name.
        const CommandResult q =
            run_command({"squeue", "-h", "-o", "%i %T", "--name=demd-" + r.id}, command_timeout);
        const auto found = slurm::parse_squeue(q.out);
        if (!found.empty())
            sid = found.begin()->first;
    }
    if (sid.empty()) {
        log_info("job " + r.id + ": no Slurm job found for it");
        return false;
    }
    follow_batch_job(r, sid); // its events file read from the start: the latest progress
    log_info("job " + r.id + ": re-attached to Slurm job " + sid);
    return true;
}

std::shared_ptr<RunningJob> SlurmExecutor::follow_batch_job(const JobRecord& r,
                                                            const std::string& slurm_id) {
    auto j = std::make_shared<RunningJob>(*this, strand_, std::in_place_type<BatchHandle>);
    j->id = r.id;
    j->dir = host_.job_dir(r.id);
    std::get<BatchHandle>(j->handle).slurm_id = slurm_id;
    j->cancel_requested = r.cancel_requested;
    j->last_store = j->last_output = Clock::now();
    if (r.progress)
        j->progress = parse_json_or_null(*r.progress);
    host_.follow(j);
    host_.store().set_executor(r.id, to_string(ExecutorKind::slurm),
                               slurm_id.empty() ? std::nullopt
                                                : std::optional<std::string>(slurm_id));
    return j;
}

void SlurmExecutor::end_batch_job(const std::shared_ptr<RunningJob>& j, int wait_status) {
    j->wait_status = wait_status;
    j->exited = true;
    j->finalized = true;
    host_.worker_ended(j);
}

void SlurmExecutor::read_events(RunningJob& j) {
    BatchHandle& h = std::get<BatchHandle>(j.handle);
    const std::string path = slurm::file_in(j.dir, slurm::events_file);
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return;
    f.seekg(static_cast<std::streamoff>(h.events_read));
    std::string chunk((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    if (chunk.empty())
        return;
    h.events_read += chunk.size();
    std::string text = std::move(h.events_partial) + chunk;
    h.events_partial.clear();
    std::size_t at = 0;
    for (std::size_t nl; (nl = text.find('\n', at)) != std::string::npos; at = nl + 1)
        host_.worker_line(j, text.substr(at, nl + 1 - at));
    h.events_partial = text.substr(at);
}

void SlurmExecutor::poll_slurm() {
    timer_.expires_after(to_ms(config_.slurm.poll_seconds));
    timer_.async_wait([this](const boost::system::error_code& ec) {
        if (ec || stopped_)
            return;
        std::vector<std::string> ids;
        for (const auto& entry : host_.running()) {
            RunningJob& j = *entry.second;
            const auto* h = std::get_if<BatchHandle>(&j.handle);
            if (!h || j.finalized)
                continue;
            guarded("slurm events", [&] { read_events(j); });
            if (!h->slurm_id.empty())
                ids.push_back(h->slurm_id);
        }
        if (ids.empty() || polling_) {
            poll_slurm();
            return;
        }
        polling_ = true;
        asio::post(pool_, [this, ids] {
            const CommandResult q =
                run_command({"squeue", "-h", "-o", "%i %T", "--me"}, command_timeout);
            std::map<std::string, std::optional<slurm::SacctRecord>> gone;
            if (q.status == 0) {
                const auto listed = slurm::parse_squeue(q.out);
                for (const std::string& sid : ids)
                    if (!listed.count(sid))
                        gone[sid] =
                            slurm::parse_sacct(run_command({"sacct", "-n", "-P", "-X", "-o",
                                                            "JobID,State,ExitCode", "-j", sid},
                                                           command_timeout)
                                                   .out,
                                               sid);
                asio::post(strand_, [this, listed, gone] {
                    polling_ = false;
                    guarded("slurm poll", [&] { on_poll(listed, gone); });
                });
            } else {
                asio::post(strand_, [this, q] {
                    polling_ = false;
                    log_warning("squeue failed (status " + std::to_string(q.status) +
                                "): " + first_line(q.err) + "; asking again");
                });
            }
        });
        poll_slurm();
    });
}

void SlurmExecutor::on_poll(const std::map<std::string, std::string>& listed,
                            const std::map<std::string, std::optional<slurm::SacctRecord>>& gone) {
    std::vector<std::shared_ptr<RunningJob>> ended;
    for (const auto& [id, j] : host_.running()) {
        auto* h = std::get_if<BatchHandle>(&j->handle);
        if (!h || j->finalized || h->slurm_id.empty())
            continue;
        if (const auto it = listed.find(h->slurm_id); it != listed.end()) {
            const bool changed = h->slurm_state != it->second;
            h->slurm_state = it->second;
            h->slurm_misses = 0;
            if (changed) // PENDING -> RUNNING: a waiting job has no progress to tell it by
                host_.job_changed(id);
            continue;
        }
        const auto g = gone.find(h->slurm_id);
        if (g == gone.end())
            continue; // submitted after this poll began
        const bool final_in_sacct = g->second && is_final_state(g->second->state);
        // Neither queued nor known to accounting twice in a row: it ended (a cluster without
        // accounting, or one that forgot it).
        if (!final_in_sacct && ++h->slurm_misses < 2)
            continue;
        h->slurm_state = g->second ? g->second->state : "gone";
        ended.push_back(j);
    }
    for (const auto& j : ended)
        finish(j);
}

void SlurmExecutor::finish(const std::shared_ptr<RunningJob>& j) {
    BatchHandle& h = std::get<BatchHandle>(j->handle);
    read_events(*j);
    if (!h.events_partial.empty())
        host_.worker_line(*j, h.events_partial + "\n");
    h.events_partial.clear();
    std::ifstream f(slurm::file_in(j->dir, slurm::exit_file));
    int status = -1;
    int wait_status = 0;
    if (f >> status && status >= 0 && status < 256) {
        wait_status = W_EXITCODE(status, 0);
    } else if (j->cancel_requested) {
        wait_status = W_EXITCODE(wp::code(wp::Exit::cancelled), 0);
    } else if (ended_under_the_worker(h.slurm_state)) {
        log_warning("job " + j->id + ": Slurm job " + h.slurm_id + " ended " + h.slurm_state +
                    " without its worker's exit: queued to resume");
        wait_status = W_EXITCODE(wp::code(wp::Exit::suspended), 0);
    } else {
        const std::string message = "Slurm job " + h.slurm_id + " ended " + h.slurm_state +
                                    " without running dem-worker to its end: " +
                                    file_tail(slurm::file_in(j->dir, slurm::log_file), 300);
        j->error_event = wp::ErrorEvent{"internal", message, json::object()};
        wait_status = W_EXITCODE(1, 0);
    }
    log_info("job " + j->id + ": Slurm job " + h.slurm_id + " ended (" + h.slurm_state + ")");
    end_batch_job(j, wait_status);
}

void SlurmExecutor::signal(RunningJob& j, int sig) {
    const BatchHandle& h = std::get<BatchHandle>(j.handle);
    if (h.slurm_id.empty())
        return; // sbatch is under way: on_sbatch cancels it once it has an id
    // A cancel interrupts the worker (SIGINT: results written; SIGTERM would checkpoint, as
    // for a requeue); SIGKILL ends the batch job; the rest goes to the batch shell as is.
    std::vector<std::string> cmd = {"scancel"};
    if (sig == SIGTERM)
        cmd.insert(cmd.end(), {"--batch", "--signal=INT"});
    else if (sig != SIGKILL)
        cmd.insert(cmd.end(), {"--batch", "--signal=" + signal_name(sig).substr(3)});
    cmd.push_back(h.slurm_id);
    const std::string id = j.id;
    asio::post(pool_, [this, cmd, id] {
        const CommandResult r = run_command(cmd, command_timeout);
        if (r.status != 0)
            asio::post(strand_, [r, id] {
                log_warning("job " + id + ": scancel failed: " + first_line(r.err));
            });
    });
}

std::string SlurmExecutor::describe(const RunningJob& j) const {
    const std::string& sid = std::get<BatchHandle>(j.handle).slurm_id;
    return "Slurm job " + (sid.empty() ? std::string("(being submitted)") : sid);
}

std::string SlurmExecutor::describe_cancel(const RunningJob& j) const {
    return "scancel of Slurm job " + std::get<BatchHandle>(j.handle).slurm_id;
}

// A batch job's state in Slurm (PENDING, RUNNING, ...) while demd follows it.
void SlurmExecutor::add_live_fields(const RunningJob& j, json& job) const {
    const std::string& state = std::get<BatchHandle>(j.handle).slurm_state;
    if (!state.empty())
        job["slurm_state"] = state;
}

} // namespace dem::server::daemon
