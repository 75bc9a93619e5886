// A job's Server-Sent Events (GET /v1/jobs/{id}/events) from the response header on: an event
// for each state change and progress (a slow reader skips progress), a series event with the
// samples after the last one sent (job.series), a comment every 15 s, and the end event last,
// after which the connection closes. Anything from the client, or its close, ends the stream.
// The HTTP session that took the request keeps the connection and the job.watch subscription
// and hands each event over here.
#pragma once

#include "server/daemon/api.hpp"
#include "server/daemon/config.hpp"

#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>

namespace dem::server::daemon {

class SseSession : public std::enable_shared_from_this<SseSession> {
public:
    // owner keeps stream alive; close closes the connection (and calls stop). header_fields:
    // more header lines ("Name: value\r\n"), such as CORS's.
    SseSession(boost::beast::tcp_stream& stream, std::shared_ptr<void> owner, Api& api,
               const Config& config, std::string job_id, std::string server,
               std::string header_fields, std::function<void()> close);

    // Writes the response header and starts watching the client and the keep-alive clock.
    void begin();
    // kind: "state", "progress" or "end" (job.watch's).
    void event(const std::string& kind, const nlohmann::json& job);
    bool ended() const { return ended_; }
    // The connection is closing: nothing more is written.
    void stop();

private:
    void send(const std::string& kind, const nlohmann::json& data);
    void series();
    void series_answer(const Outcome& o);
    void queue(std::string s);
    void write();
    void watch_close();
    void tick();

    boost::beast::tcp_stream& stream_;
    std::shared_ptr<void> owner_;
    Api& api_;
    const Config& config_;
    std::string job_id_;
    std::string server_;
    std::string header_fields_;
    std::function<void()> close_;
    boost::asio::steady_timer timer_;

    bool stopped_ = false;
    bool ended_ = false;
    bool writing_ = false;
    bool close_after_write_ = false;
    std::uint64_t seq_ = 0;
    std::int64_t series_step_ = -1; // the last sample sent
    bool series_busy_ = false;      // a job.series query is under way
    bool series_again_ = false;     // progress came during it: ask again after
    bool end_pending_ = false;      // the job ended: its end event follows the last samples
    nlohmann::json end_job_;
    int idle_ticks_ = 0;
    std::deque<std::string> out_;
    std::array<char, 512> in_{};
    std::chrono::steady_clock::time_point write_started_{};
};

} // namespace dem::server::daemon
