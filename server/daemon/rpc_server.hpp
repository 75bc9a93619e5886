// JSON-RPC 2.0 over TCP, one request (or batch) per line, each direction. One session per
// connection on its own strand; requests on a connection may be answered out of order (match
// them by id); job.watch answers with notifications ("job.state", "job.progress") and, when the
// job ends, its result. Back-pressure: a connection with max_inflight unanswered requests, or a
// large unsent backlog, is not read until it drains.
#pragma once

#include "server/daemon/api.hpp"
#include "server/daemon/config.hpp"
#include "server/daemon/connections.hpp"
#include "server/daemon/listener.hpp"
#include "server/daemon/metrics.hpp"

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

#include <memory>

namespace dem::server::daemon {

class RpcServer {
public:
    RpcServer(asio::io_context& io, Api& api, const Config& config, Metrics& metrics,
              ConnectionLimiter& limiter);
    // Binds and starts accepting; throws boost::system::system_error.
    void listen(const Endpoint& at) { listener_.listen(at); }
    std::uint16_t port() const { return listener_.port(); }
    void stop_accepting() { listener_.stop_accepting(); }
    void close_all() { sessions_.close_all(); }

private:
    SessionTable sessions_; // before listener_: its sessions are added here
    Listener listener_;
};

} // namespace dem::server::daemon
