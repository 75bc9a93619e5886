// HTTP/1.1 (Boost.Beast): the routes of http_routes.hpp. One session per connection on its own
// strand, a deadline on every read and write (request_timeout), one request at a time per
// connection (keep-alive), bodies up to max_request_bytes, files streamed in chunks with
// Range support, Server-Sent Events for job progress.
#pragma once

#include "server/daemon/api.hpp"
#include "server/daemon/config.hpp"
#include "server/daemon/connections.hpp"
#include "server/daemon/metrics.hpp"

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

namespace dem::server::daemon {

class HttpServer {
public:
    HttpServer(asio::io_context& io, Api& api, const Config& config, Metrics& metrics,
               ConnectionLimiter& limiter);
    void listen(const Endpoint& at); // throws boost::system::system_error
    std::uint16_t port() const { return port_; }
    void stop_accepting();
    void close_all() { sessions_.close_all(); }

private:
    void accept();

    asio::io_context& io_;
    Api& api_;
    const Config& config_;
    Metrics& metrics_;
    ConnectionLimiter& limiter_;
    asio::strand<asio::io_context::executor_type> strand_;
    asio::ip::tcp::acceptor acceptor_;
    asio::steady_timer backoff_;
    SessionTable sessions_;
    std::uint16_t port_ = 0;
    bool stopped_ = false;
};

} // namespace dem::server::daemon
