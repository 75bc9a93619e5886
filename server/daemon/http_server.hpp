// HTTP/1.1 (Boost.Beast): the routes of http_routes.hpp. One session per connection on its own
// strand, a deadline on every read and write (request_timeout), one request at a time per
// connection (keep-alive), bodies up to max_request_bytes, files streamed in chunks with
// Range support, Server-Sent Events for job progress.
#pragma once

#include "server/daemon/api.hpp"
#include "server/daemon/config.hpp"
#include "server/daemon/connections.hpp"
#include "server/daemon/listener.hpp"
#include "server/daemon/metrics.hpp"

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

namespace dem::server::daemon {

class HttpServer {
public:
    HttpServer(asio::io_context& io, Api& api, const Config& config, Metrics& metrics,
               ConnectionLimiter& limiter);
    // Binds and starts accepting; throws boost::system::system_error.
    void listen(const Endpoint& at) { listener_.listen(at); }
    std::uint16_t port() const { return listener_.port(); }
    void stop_accepting() { listener_.stop_accepting(); }
    void close_all() { sessions_.close_all(); }

private:
    SessionTable sessions_; // before listener_: its sessions are added here
    ByteBudget bodies_;     // the bodies its sessions are receiving
    Listener listener_;
};

} // namespace dem::server::daemon
