// libFuzzer target: raw bytes as an HTTP request, parsed by Beast as demd's sessions parse them
// (same header and body limits), routed by route_request, and the error answer it would send
// built: request in, response out, no sockets.
#include "server/daemon/errors.hpp"
#include "server/daemon/http_routes.hpp"
#include "server/daemon/jsonrpc.hpp"

#include <boost/beast/http.hpp>

#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    namespace http = boost::beast::http;
    using namespace dem::server::daemon;
    http::request_parser<http::string_body> parser;
    parser.header_limit(64 * 1024);
    parser.body_limit(1 << 20);
    parser.eager(true);
    boost::beast::error_code ec;
    parser.put(boost::asio::buffer(data, size), ec);
    if (ec && ec != http::error::need_more)
        return 0; // answered 400 / 413 / 431 by the session
    if (!parser.is_header_done())
        return 0;
    const auto& req = parser.get();
    const HttpRoute route =
        route_request(std::string(req.method_string()), std::string(req.target()));
    if (route.error)
        (void)to_line(http_error_body(*route.error));
    if (route.body == HttpRoute::Body::json_params && parser.is_done()) {
        try {
            (void)parse_request_json(req.body());
        } catch (const ApiError& e) {
            (void)to_line(http_error_body(e));
        }
    }
    return 0;
}
