// How a worker's end becomes the job's state (docs/service.md, "Job states").
#include "server/daemon/service.hpp"

#include "server/daemon/worker_process.hpp"

#include <csignal>
#include <cstdio>
#include <string>

namespace dem::server::daemon {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace wp = proto::worker;

namespace {

std::optional<std::string> string_member(const std::optional<json>& j, const char* key) {
    if (j && j->is_object()) {
        const auto it = j->find(key);
        if (it != j->end() && it->is_string())
            return it->get<std::string>();
    }
    return std::nullopt;
}

} // namespace

ExitDecision classify_worker_exit(const WorkerExit& w) {
    ExitDecision d;
    JobOutcome& o = d.outcome;
    if (w.summary)
        o.summary = w.summary->dump();
    o.stop_reason = string_member(w.summary, "stop_reason");
    const std::optional<std::string> event_message =
        w.error_event ? std::optional<std::string>(w.error_event->message) : std::nullopt;
    auto fail = [&](const char* code, std::string message) {
        o.state = state::failed;
        o.error_code = code;
        o.error_message = std::move(message);
        d.label = code;
    };
    auto cancelled = [&] {
        o.state = state::cancelled;
        o.stop_reason = "cancelled";
        d.label = "cancelled";
    };
    if (!w.exited) {
        o.exit_code = std::nullopt;
        if (w.cancel_requested) {
            cancelled();
        } else if (w.stalled) {
            char seconds[32];
            std::snprintf(seconds, sizeof seconds, "%g", w.stalled_seconds);
            fail("worker_stalled", std::string("dem-worker wrote nothing for ") + seconds +
                                       " s (stopped or hung) and was killed (limit "
                                       "worker_stall_seconds)");
            o.summary.reset();
        } else if (w.suspend_requested) {
            d.requeue = true;
            d.label = "suspended";
        } else {
            std::string m = "dem-worker was killed by " + signal_name(w.code) +
                            (w.core_dumped ? " (core dumped)" : "");
            if (w.code == SIGKILL)
                m += " (killed from outside demd, or out of memory)";
            if (!w.stderr_tail.empty())
                m += "; its last output: " + w.stderr_tail;
            fail("worker_crashed", m);
            o.summary.reset();
        }
        return d;
    }
    o.exit_code = w.code;
    const std::optional<wp::Exit> exit = wp::exit_from_code(w.code);
    if (!exit) {
        fail("worker_crashed", "dem-worker exited with unexpected code " + std::to_string(w.code) +
                                   (w.stderr_tail.empty() ? "" : ": " + w.stderr_tail));
    } else {
        switch (*exit) {
        case wp::Exit::ok:
            o.state = state::succeeded;
            d.label = "succeeded";
            break;
        case wp::Exit::cap_reached:
            fail("cap_reached",
                 string_member(w.summary, "stop_message")
                     .value_or("the step or wall-clock cap was reached before the stop criterion"));
            break;
        case wp::Exit::cancelled:
            if (w.suspend_requested && !w.cancel_requested) {
                // SIGTERM from outside while demd was stopping (e.g. a service manager signalling
                // the whole group): not a user's cancel; run it again from its last checkpoint.
                d.requeue = true;
                d.label = "suspended";
            } else {
                cancelled();
            }
            break;
        case wp::Exit::blow_up: {
            std::string m = "numerical blow-up";
            if (w.summary && w.summary->contains("error")) {
                const json& e = (*w.summary)["error"];
                m = e.is_string() ? e.get<std::string>()
                    : e.is_object() && e.contains("message") && e["message"].is_string()
                        ? e["message"].get<std::string>()
                        : e.dump();
            } else if (event_message) {
                m = *event_message;
            }
            fail("blow_up", m);
            break;
        }
        case wp::Exit::bad_input:
            fail("bad_input", event_message.value_or("the worker rejected the job's input"));
            break;
        case wp::Exit::internal:
            fail("internal", event_message.value_or(w.stderr_tail.empty()
                                                        ? "dem-worker failed (exit code 1)"
                                                        : "dem-worker failed: " + w.stderr_tail));
            break;
        case wp::Exit::suspended:
            if (w.cancel_requested) {
                cancelled();
            } else {
                d.requeue = true;
                d.label = "suspended";
            }
            break;
        }
    }
    if (w.cancel_requested && o.state == state::failed && w.code != 0) {
        // Stopped on the way out after a cancel: it is what the user asked for.
        cancelled();
        o.error_code.reset();
        o.error_message.reset();
    }
    return d;
}

} // namespace dem::server::daemon
