// dem-client's JSON-RPC 2.0 connection to demd: newline-delimited requests over TCP, blocking.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/streambuf.hpp>
#include <nlohmann/json.hpp>

#include <functional>
#include <optional>
#include <stdexcept>
#include <string>

namespace dem::client {

// The server could not be reached, or the connection broke.
struct ConnectionError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// The server answered with a JSON-RPC error.
struct RemoteError : std::runtime_error {
    RemoteError(int rpc_code_, std::string code_, std::string message_, nlohmann::json details_)
        : std::runtime_error(message_), rpc_code(rpc_code_), code(std::move(code_)),
          message(std::move(message_)), details(std::move(details_)) {}
    int rpc_code;
    std::string code; // "bad_spec", "not_found", ...
    std::string message;
    nlohmann::json details;
};

// "host:port" or "[v6]:port".
struct ServerAddress {
    std::string host;
    std::string port;
};
ServerAddress parse_server(const std::string& text);

class RpcClient {
public:
    RpcClient(ServerAddress address, std::optional<std::string> token);

    void connect(); // throws ConnectionError
    // One call; notifications that arrive before the answer go to on_notification. Throws
    // RemoteError or ConnectionError.
    nlohmann::json call(const std::string& method, const nlohmann::json& params,
                        const std::function<void(const nlohmann::json&)>& on_notification = {});

private:
    nlohmann::json read_message();

    ServerAddress address_;
    std::optional<std::string> token_;
    boost::asio::io_context io_;
    boost::asio::ip::tcp::socket socket_{io_};
    boost::asio::streambuf in_;
    bool connected_ = false;
    std::int64_t next_id_ = 1;
};

} // namespace dem::client
