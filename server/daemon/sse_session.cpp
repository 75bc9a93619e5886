// A job's Server-Sent Events after the response header (sse_session.hpp).
#include "server/daemon/sse_session.hpp"

#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

namespace dem::server::daemon {

namespace beast = boost::beast;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

std::chrono::milliseconds ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

} // namespace

SseSession::SseSession(beast::tcp_stream& stream, std::shared_ptr<void> owner, Api& api,
                       const Config& config, std::string job_id, std::string server,
                       std::string header_fields, std::function<void()> close)
    : stream_(stream), owner_(std::move(owner)), api_(api), config_(config),
      job_id_(std::move(job_id)), server_(std::move(server)),
      header_fields_(std::move(header_fields)), close_(std::move(close)),
      timer_(stream.get_executor()) {}

void SseSession::begin() {
    stream_.expires_never();
    queue("HTTP/1.1 200 OK\r\nServer: " + server_ +
          "\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
          "X-Accel-Buffering: no\r\nConnection: close\r\n" +
          header_fields_ + "\r\n");
    watch_close();
    tick();
}

void SseSession::stop() {
    stopped_ = true;
    ended_ = true;
    timer_.cancel();
}

void SseSession::event(const std::string& kind, const json& job) {
    if (stopped_ || ended_)
        return;
    if (kind == "end") {
        // The last samples first: the stream ends with the end event.
        end_job_ = job;
        end_pending_ = true;
        series();
        return;
    }
    if (kind == "progress" && out_.size() > 64)
        return; // a slow reader: skip intermediate progress
    send(kind, job);
    series();
}

void SseSession::send(const std::string& kind, const json& data) {
    queue("id: " + std::to_string(++seq_) + "\nevent: " + kind +
          "\ndata: " + data.dump(-1, ' ', false, json::error_handler_t::replace) + "\n\n");
}

// A series event with the samples after the last one sent, one query at a time; a slow reader
// gets them later, in one event, instead of a growing queue.
void SseSession::series() {
    if (series_busy_) {
        series_again_ = true;
        return;
    }
    if (out_.size() > 64 && !end_pending_)
        return;
    series_busy_ = true;
    series_again_ = false;
    const auto ex = stream_.get_executor();
    api_.call("job.series", {{"id", job_id_}, {"since", series_step_}},
              [self = shared_from_this(), ex](Outcome o) {
                  boost::asio::post(ex, [self, o = std::move(o)] { self->series_answer(o); });
              });
}

void SseSession::series_answer(const Outcome& o) {
    series_busy_ = false;
    if (stopped_ || ended_)
        return;
    bool more = false;
    if (!o.error && o.result.contains("step") && !o.result["step"].empty()) {
        series_step_ = o.result["step"].back().get<std::int64_t>();
        more = o.result["step"].size() >= config_.max_series_samples;
        send("series", o.result);
    }
    if (more || series_again_) {
        series();
        return;
    }
    if (end_pending_) {
        end_pending_ = false;
        send("end", end_job_);
        ended_ = true;
        close_after_write_ = true;
    }
}

void SseSession::queue(std::string s) {
    out_.push_back(std::move(s));
    if (!writing_)
        write();
}

void SseSession::write() {
    if (out_.empty() || stopped_) {
        if (close_after_write_ && out_.empty())
            close_();
        return;
    }
    writing_ = true;
    write_started_ = Clock::now();
    boost::asio::async_write(stream_.socket(), boost::asio::buffer(out_.front()),
                             [self = shared_from_this()](beast::error_code ec, std::size_t) {
                                 self->writing_ = false;
                                 if (ec) {
                                     self->close_();
                                     return;
                                 }
                                 self->out_.pop_front();
                                 self->write();
                             });
}

void SseSession::watch_close() {
    // Anything from the client, or its close, ends the stream.
    stream_.socket().async_read_some(
        boost::asio::buffer(in_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
            if (ec) {
                self->close_();
                return;
            }
            self->watch_close();
        });
}

void SseSession::tick() {
    timer_.expires_after(std::chrono::seconds(1));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
        if (ec || self->stopped_)
            return;
        const auto now = Clock::now();
        if (self->writing_ && now - self->write_started_ > ms(self->config_.request_timeout)) {
            self->close_();
            return;
        }
        if (++self->idle_ticks_ >= 15) {
            self->idle_ticks_ = 0;
            self->queue(": keep-alive\n\n");
        }
        self->tick();
    });
}

} // namespace dem::server::daemon
