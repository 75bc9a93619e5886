// The TCP listener of both transports: binds, accepts on its own strand, backs off on accept
// errors (EMFILE and the like) instead of spinning or dying, holds each connection to the
// shared max_connections, and sends a connection over the limit the transport's refusal (a
// JSON-RPC error line, an HTTP 503) before closing it.
#pragma once

#include "server/daemon/config.hpp"
#include "server/daemon/connections.hpp"
#include "server/daemon/errors.hpp"
#include "server/daemon/metrics.hpp"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include <cstdint>
#include <functional>
#include <string>

namespace dem::server::daemon {

namespace asio = boost::asio;

struct Transport {
    std::string name; // "jsonrpc" or "http": metrics and logs
    // The bytes a connection over max_connections gets before it is closed.
    std::function<std::string(const ApiError&)> refusal;
    // Starts a session on an accepted connection (on its own strand) that holds a slot.
    std::function<void(asio::ip::tcp::socket, ConnectionSlot)> start_session;
};

class Listener {
public:
    Listener(asio::io_context& io, Metrics& metrics, ConnectionLimiter& limiter,
             Transport transport);
    // Binds and starts accepting; throws boost::system::system_error.
    void listen(const Endpoint& at);
    std::uint16_t port() const { return port_; }
    void stop_accepting();

private:
    void accept();
    void refuse(asio::ip::tcp::socket socket);

    asio::io_context& io_;
    Metrics& metrics_;
    ConnectionLimiter& limiter_;
    Transport transport_;
    asio::strand<asio::io_context::executor_type> strand_;
    asio::ip::tcp::acceptor acceptor_;
    asio::steady_timer backoff_;
    std::uint16_t port_ = 0;
    bool stopped_ = false;
};

} // namespace dem::server::daemon
