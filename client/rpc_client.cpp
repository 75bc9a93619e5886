#include "client/rpc_client.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/write.hpp>

#include <istream>

namespace dem::client {

namespace asio = boost::asio;
using nlohmann::json;

ServerAddress parse_server(const std::string& text) {
    ServerAddress a;
    if (!text.empty() && text.front() == '[') {
        const auto close = text.find(']');
        if (close == std::string::npos || close + 2 > text.size() || text[close + 1] != ':')
            throw std::invalid_argument("server address '" + text + "': expected [HOST]:PORT");
        a.host = text.substr(1, close - 1);
        a.port = text.substr(close + 2);
    } else {
        const auto colon = text.rfind(':');
        if (colon == std::string::npos)
            throw std::invalid_argument("server address '" + text + "': expected HOST:PORT");
        a.host = text.substr(0, colon);
        a.port = text.substr(colon + 1);
    }
    if (a.host.empty() || a.port.empty())
        throw std::invalid_argument("server address '" + text + "': expected HOST:PORT");
    return a;
}

RpcClient::RpcClient(ServerAddress address, std::optional<std::string> token)
    : address_(std::move(address)), token_(std::move(token)) {}

void RpcClient::connect() {
    boost::system::error_code ec;
    asio::ip::tcp::resolver resolver(io_);
    const auto endpoints = resolver.resolve(address_.host, address_.port, ec);
    if (ec)
        throw ConnectionError("cannot resolve " + address_.host + ": " + ec.message());
    socket_ = asio::ip::tcp::socket(io_);
    asio::connect(socket_, endpoints, ec);
    if (ec)
        throw ConnectionError("cannot connect to demd at " + address_.host + ":" + address_.port +
                              ": " + ec.message());
    socket_.set_option(asio::ip::tcp::no_delay(true), ec);
    in_.consume(in_.size());
    connected_ = true;
}

json RpcClient::read_message() {
    boost::system::error_code ec;
    const std::size_t n = asio::read_until(socket_, in_, '\n', ec);
    if (ec) {
        connected_ = false;
        throw ConnectionError(ec == asio::error::eof ? "demd closed the connection"
                                                     : "connection to demd lost: " + ec.message());
    }
    std::string line(asio::buffers_begin(in_.data()),
                     asio::buffers_begin(in_.data()) + static_cast<std::ptrdiff_t>(n));
    in_.consume(n);
    try {
        return json::parse(line);
    } catch (const json::exception& e) {
        throw ConnectionError(std::string("demd sent something that is not JSON: ") + e.what());
    }
}

json RpcClient::call(const std::string& method, const json& params,
                     const std::function<void(const json&)>& on_notification) {
    if (!connected_)
        connect();
    const std::int64_t id = next_id_++;
    json request = {{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", params}};
    if (token_)
        request["token"] = *token_;
    const std::string line = request.dump() + "\n";
    boost::system::error_code ec;
    asio::write(socket_, asio::buffer(line), ec);
    if (ec) {
        connected_ = false;
        throw ConnectionError("cannot send to demd: " + ec.message());
    }
    for (;;) {
        json m = read_message();
        if (m.is_object() && m.contains("method") && !m.contains("id")) {
            if (on_notification)
                on_notification(m);
            continue;
        }
        if (!m.is_object() || !m.contains("id"))
            continue;
        if (m["id"] != id && !m["id"].is_null())
            continue; // not ours (cannot happen with one call at a time)
        if (m.contains("error")) {
            const json& e = m["error"];
            const json data = e.value("data", json::object());
            throw RemoteError(
                e.value("code", 0), data.is_object() ? data.value("code", "error") : "error",
                e.value("message", "error"),
                data.is_object() ? data.value("details", json::object()) : json::object());
        }
        return m.value("result", json(nullptr));
    }
}

} // namespace dem::client
