#include "server/daemon/listener.hpp"

#include "server/daemon/log.hpp"

#include <boost/asio/post.hpp>
#include <boost/asio/write.hpp>

#include <chrono>
#include <memory>

namespace dem::server::daemon {

using tcp = asio::ip::tcp;

Listener::Listener(asio::io_context& io, Metrics& metrics, ConnectionLimiter& limiter,
                   Transport transport)
    : io_(io), metrics_(metrics), limiter_(limiter), transport_(std::move(transport)),
      strand_(asio::make_strand(io)), acceptor_(strand_), backoff_(strand_) {}

void Listener::listen(const Endpoint& at) {
    const tcp::endpoint ep(asio::ip::make_address(at.host), at.port);
    acceptor_.open(ep.protocol());
    acceptor_.set_option(tcp::acceptor::reuse_address(true));
    acceptor_.bind(ep);
    acceptor_.listen(asio::socket_base::max_listen_connections);
    port_ = acceptor_.local_endpoint().port();
    asio::post(strand_, [this] { accept(); });
}

void Listener::stop_accepting() {
    asio::post(strand_, [this] {
        stopped_ = true;
        boost::system::error_code ignored;
        acceptor_.close(ignored);
        backoff_.cancel();
    });
}

void Listener::accept() {
    if (stopped_)
        return;
    acceptor_.async_accept(
        asio::make_strand(io_), [this](const boost::system::error_code& ec, tcp::socket socket) {
            if (ec == asio::error::operation_aborted || stopped_)
                return;
            if (ec) {
                log_warning(transport_.name + " accept: " + ec.message());
                backoff_.expires_after(std::chrono::milliseconds(100));
                backoff_.async_wait([this](const boost::system::error_code& e) {
                    if (!e)
                        accept();
                });
                return;
            }
            boost::system::error_code ignored;
            socket.set_option(tcp::no_delay(true), ignored);
            if (limiter_.try_acquire())
                transport_.start_session(std::move(socket), ConnectionSlot(&limiter_));
            else
                refuse(std::move(socket));
            accept();
        });
}

void Listener::refuse(tcp::socket socket) {
    metrics_.connection_rejected(transport_.name);
    const ApiError e(
        ErrorCode::limit_exceeded,
        "too many connections (limit max_connections = " + std::to_string(limiter_.max()) + ")",
        {{"limit", "max_connections"}, {"value", limiter_.max()}}, 503);
    auto s = std::make_shared<tcp::socket>(std::move(socket));
    auto text = std::make_shared<std::string>(transport_.refusal(e));
    asio::async_write(*s, asio::buffer(*text),
                      [s, text](const boost::system::error_code&, std::size_t) {
                          boost::system::error_code ignored;
                          s->shutdown(tcp::socket::shutdown_both, ignored);
                          s->close(ignored);
                      });
}

} // namespace dem::server::daemon
