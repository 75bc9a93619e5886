#include "server/daemon/http_server.hpp"
#include "proto/version.hpp"

#include "server/daemon/assets.hpp"
#include "server/daemon/file_response.hpp"
#include "server/daemon/http_range.hpp"
#include "server/daemon/http_routes.hpp"
#include "server/daemon/jsonrpc.hpp"
#include "server/daemon/log.hpp"
#include "server/daemon/sse_session.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <array>
#include <chrono>

namespace dem::server::daemon {

namespace beast = boost::beast;
namespace http = beast::http;
using nlohmann::json;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

namespace {

// The Server header: "demd/VERSION".
const std::string server_name = std::string("demd/") + proto::version();

std::chrono::milliseconds ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

// The answer to a request that could not be read; nullopt: the connection just closes (the
// client closed it, went silent, or sent what is not HTTP at all).
std::optional<ApiError> read_error(beast::error_code ec, const Config& config) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::operation_aborted || ec == asio::error::connection_reset)
        return std::nullopt;
    if (ec == http::error::body_limit)
        return ApiError(ErrorCode::limit_exceeded,
                        "request body larger than the limit of " +
                            std::to_string(config.max_request_bytes) +
                            " bytes (limit max_request_bytes)",
                        {{"limit", "max_request_bytes"}, {"value", config.max_request_bytes}}, 413);
    if (ec == http::error::header_limit)
        return ApiError(ErrorCode::limit_exceeded, "request header too large",
                        {{"limit", "header_bytes"}}, 431);
    if (ec.category() == beast::http::make_error_code(http::error::bad_target).category())
        return ApiError(ErrorCode::invalid_request, "malformed HTTP request: " + ec.message());
    return std::nullopt;
}

// The health check and the embedded files (the dashboard's pages sign in themselves) are
// answered without a token; an error route needs none to be refused.
bool needs_token(HttpRoute::Kind kind) {
    return kind != HttpRoute::Kind::error && kind != HttpRoute::Kind::health &&
           kind != HttpRoute::Kind::asset;
}

// The token of an "Authorization: Bearer TOKEN" header, or nullopt.
template <class Fields>
std::optional<std::string> bearer_token(const Fields& req) {
    const auto it = req.find(http::field::authorization);
    if (it == req.end())
        return std::nullopt;
    std::string_view v(it->value().data(), it->value().size());
    if (v.size() < 7)
        return std::nullopt;
    std::string scheme(v.substr(0, 7));
    for (char& c : scheme)
        c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (scheme != "bearer ")
        return std::nullopt;
    v.remove_prefix(7);
    while (!v.empty() && v.front() == ' ')
        v.remove_prefix(1);
    while (!v.empty() && v.back() == ' ')
        v.remove_suffix(1);
    return std::string(v);
}

// The origin allowed to call the API from a browser, when the request comes from it.
template <class Fields>
std::string cors_origin(const Config& config, const Fields& req) {
    if (config.cors_origin.empty())
        return "";
    const auto it = req.find(http::field::origin);
    if (it == req.end())
        return "";
    if (config.cors_origin == "*" || it->value() == config.cors_origin)
        return config.cors_origin;
    return "";
}

// The CORS headers of an answer to req.
template <class Message, class Fields>
void set_cors(Message& res, const Config& config, const Fields& req) {
    if (config.cors_origin.empty())
        return;
    res.set(http::field::vary, "Origin");
    const std::string origin = cors_origin(config, req);
    if (origin.empty())
        return;
    res.set(http::field::access_control_allow_origin, origin);
    res.set(http::field::access_control_expose_headers,
            "Content-Range, Content-Length, ETag, Last-Modified, Accept-Ranges");
}

class HttpSession : public std::enable_shared_from_this<HttpSession> {
public:
    HttpSession(tcp::socket socket, Api& api, const Config& config, Metrics& metrics,
                ConnectionSlot slot, SessionTable& table, ByteBudget& bodies)
        : stream_(std::move(socket)), api_(api), config_(config), metrics_(metrics),
          slot_(std::move(slot)), table_(table), bodies_(bodies) {}

    void start() {
        auto self = shared_from_this();
        table_id_ = table_.add([weak = std::weak_ptr<HttpSession>(self)] {
            if (auto s = weak.lock())
                asio::post(s->stream_.get_executor(), [s] { s->close(); });
        });
        metrics_.connection_opened("http");
        asio::post(stream_.get_executor(), [self] { self->read(); });
    }

private:
    void read() {
        if (closed_)
            return;
        release_body();
        parser_.emplace();
        parser_->body_limit(config_.max_request_bytes);
        parser_->header_limit(64 * 1024);
        stream_.expires_after(ms(config_.request_timeout));
        http::async_read_header(
            stream_, buffer_, *parser_,
            [self = shared_from_this()](beast::error_code ec, std::size_t) {
                if (ec) {
                    self->on_read(ec);
                    return;
                }
                if (!self->admit())
                    return; // answered without reading the body
                // A client that waits for "100 Continue" before sending a large body (curl
                // does) gets it at once instead of after its own timeout.
                const auto& h = self->parser_->get();
                const auto expect = h.find(http::field::expect);
                if (expect != h.end() && beast::iequals(expect->value(), "100-continue") &&
                    !self->parser_->is_done()) {
                    auto cont = std::make_shared<std::string>("HTTP/1.1 100 Continue\r\n\r\n");
                    asio::async_write(self->stream_, asio::buffer(*cont),
                                      [self, cont](beast::error_code e, std::size_t) {
                                          if (e) {
                                              self->close();
                                              return;
                                          }
                                          self->read_body();
                                      });
                    return;
                }
                self->read_body();
            });
    }

    void read_body() {
        if (parser_->is_done()) {
            on_read({});
            return;
        }
        http::async_read(
            stream_, buffer_, *parser_,
            [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_read(ec); });
    }

    void on_read(beast::error_code ec) {
        if (closed_)
            return;
        if (ec) {
            const std::optional<ApiError> e = read_error(ec, config_);
            if (!e) {
                close();
                return;
            }
            t0_ = Clock::now();
            pattern_ = "unknown";
            respond_error(*e, false);
            return;
        }
        t0_ = Clock::now();
        req_ = parser_->release();
        handle();
    }

    // After the headers, before the body: a request that needs the token and lacks it, or whose
    // body would pass the budget of all bodies being received, is answered at once and its body
    // never read (the connection then closes).
    bool admit() {
        const auto& h = parser_->get();
        const HttpRoute route =
            route_request(std::string(h.method_string()), std::string(h.target()));
        t0_ = Clock::now();
        head_request_ = h.method() == http::verb::head;
        if (needs_token(route.kind) && api_.token_required() && !api_.authorized(bearer_token(h))) {
            pattern_ = route.pattern;
            respond_error(ApiError(ErrorCode::unauthorized,
                                   "missing or wrong token: send 'Authorization: Bearer TOKEN'"),
                          false);
            return false;
        }
        if (parser_->is_done())
            return true;
        const auto length = parser_->content_length();
        const std::size_t want = length ? static_cast<std::size_t>(std::min<std::uint64_t>(
                                              *length, config_.max_request_bytes))
                                        : config_.max_request_bytes;
        if (!bodies_.try_reserve(want)) {
            pattern_ = route.pattern;
            respond_error(ApiError(ErrorCode::limit_exceeded,
                                   "the request bodies being received pass the limit of " +
                                       std::to_string(bodies_.max()) +
                                       " bytes: try again shortly (limit max_buffered_bytes)",
                                   {{"limit", "max_buffered_bytes"}, {"value", bodies_.max()}},
                                   503),
                          false);
            return false;
        }
        reserved_ = want;
        return true;
    }

    void release_body() {
        if (reserved_ > 0)
            bodies_.release(reserved_);
        reserved_ = 0;
    }

    void handle() {
        const std::string verb(req_.method_string());
        const std::string target(req_.target());
        HttpRoute route = route_request(verb, target);
        pattern_ = route.pattern;
        keep_alive_ = req_.keep_alive();
        if (verb == "OPTIONS" && !cors_origin(config_, req_).empty() && route.error &&
            route.error->code == ErrorCode::method_not_allowed) {
            respond_preflight(route.error->details["allow"].get<std::string>());
            return;
        }
        if (route.kind == HttpRoute::Kind::error) {
            respond_error(*route.error, keep_alive_);
            return;
        }
        if (route.kind == HttpRoute::Kind::asset) {
            respond_asset(route.file);
            return;
        }
        if (needs_token(route.kind) && api_.token_required() &&
            !api_.authorized(bearer_token(req_))) {
            respond_error(ApiError(ErrorCode::unauthorized,
                                   "missing or wrong token: send 'Authorization: Bearer TOKEN'"),
                          keep_alive_);
            return;
        }
        auto self = shared_from_this();
        const auto ex = stream_.get_executor();
        switch (route.kind) {
        case HttpRoute::Kind::health:
            api_.health([self, ex](Outcome o) {
                asio::post(ex, [self, o = std::move(o)] { self->respond(o); });
            });
            return;
        case HttpRoute::Kind::metrics:
            api_.metrics_text([self, ex](std::string text) {
                asio::post(ex, [self, text = std::move(text)] {
                    self->respond_text(200, "text/plain; version=0.0.4; charset=utf-8", text);
                });
            });
            return;
        case HttpRoute::Kind::file:
            api_.open_job_file(route.id, route.file,
                               [self, ex, head = route.head, name = route.file](
                                   std::optional<ApiError> e, std::optional<OpenFile> f) {
                                   asio::post(ex, [self, e, f, head, name] {
                                       if (e)
                                           self->respond_error(*e, self->keep_alive_);
                                       else
                                           self->send_file(*f, name, head);
                                   });
                               });
            return;
        case HttpRoute::Kind::events:
            start_events(route.id);
            return;
        case HttpRoute::Kind::api:
            break;
        case HttpRoute::Kind::asset:
        case HttpRoute::Kind::error:
            return;
        }
        json params = route.params;
        if (route.body == HttpRoute::Body::json_params) {
            try {
                params = parse_request_json(req_.body());
            } catch (const ApiError& e) {
                respond_error(e, keep_alive_);
                return;
            }
            if (!params.is_object()) {
                respond_error(ApiError(ErrorCode::invalid_request,
                                       "the body must be a JSON object {\"spec\": {...}, "
                                       "\"priority\": 0, \"idempotency_key\": \"...\"}"),
                              keep_alive_);
                return;
            }
            const auto key = req_.find("Idempotency-Key");
            if (key != req_.end() && !params.contains("idempotency_key"))
                params["idempotency_key"] = std::string(key->value());
        } else if (route.body == HttpRoute::Body::packing_text) {
            params["text"] = std::move(req_.body()); // beside the query's name and columns
        }
        const bool csv = route.answer == HttpRoute::Answer::csv;
        api_.call(route.method, params, [self, ex, csv](Outcome o) {
            asio::post(ex, [self, o = std::move(o), csv] {
                if (csv && !o.error && o.result.contains("csv"))
                    self->respond_text(200, "text/csv; charset=utf-8",
                                       o.result["csv"].get<std::string>());
                else
                    self->respond(o);
            });
        });
    }

    void respond(const Outcome& o) {
        if (o.error) {
            respond_error(*o.error, keep_alive_);
            return;
        }
        respond_json(o.http_status, o.result, keep_alive_);
    }

    void respond_error(const ApiError& e, bool keep_alive) {
        http::response<http::string_body> res{static_cast<http::status>(e.status()),
                                              req_.version() ? req_.version() : 11};
        if (e.code == ErrorCode::unauthorized)
            res.set(http::field::www_authenticate, "Bearer realm=\"demd\"");
        if (e.code == ErrorCode::method_not_allowed && e.details.contains("allow"))
            res.set(http::field::allow, e.details["allow"].get<std::string>());
        send_string(std::move(res), to_line(http_error_body(e)), "application/json", keep_alive,
                    error_name(e.code));
    }

    void respond_json(int status, const json& body, bool keep_alive) {
        http::response<http::string_body> res{static_cast<http::status>(status), req_.version()};
        send_string(std::move(res), to_line(body), "application/json", keep_alive,
                    std::to_string(status));
    }

    void respond_text(int status, const std::string& type, std::string body) {
        http::response<http::string_body> res{static_cast<http::status>(status), req_.version()};
        send_string(std::move(res), std::move(body), type, keep_alive_, std::to_string(status));
    }

    // A CORS preflight (OPTIONS) of a route the origin may call: 204 with what it may send.
    void respond_preflight(const std::string& allow) {
        http::response<http::string_body> res{http::status::no_content, req_.version()};
        res.set(http::field::access_control_allow_methods, allow);
        res.set(http::field::access_control_allow_headers,
                "Authorization, Content-Type, Idempotency-Key, Range");
        res.set(http::field::access_control_max_age, "600");
        send_string(std::move(res), "", "text/plain", keep_alive_, "204");
    }

    // An embedded file (the dashboard, the OpenAPI document): 304 when the client has it.
    void respond_asset(const std::string& name) {
        const Asset* a = find_asset(name);
        if (a == nullptr) {
            respond_error(
                ApiError(ErrorCode::not_found, "no file " + quoted(name) + " in the dashboard"),
                keep_alive_);
            return;
        }
        const auto match = req_.find(http::field::if_none_match);
        const bool fresh = match != req_.end() && match->value() == a->etag;
        http::response<http::string_body> res{fresh ? http::status::not_modified : http::status::ok,
                                              req_.version()};
        res.set(http::field::etag, a->etag);
        res.set(http::field::cache_control, "no-cache");
        send_string(std::move(res), fresh ? std::string() : std::string(a->bytes),
                    std::string(a->content_type), keep_alive_, "");
    }

    void count(int status) {
        metrics_.count_request("http", pattern_, std::to_string(status),
                               std::chrono::duration<double>(Clock::now() - t0_).count());
    }

    void send_string(http::response<http::string_body> res, std::string body,
                     const std::string& type, bool keep_alive, const std::string&) {
        res.set(http::field::server, server_name);
        res.set(http::field::content_type, type);
        if (res.find(http::field::cache_control) == res.end())
            res.set(http::field::cache_control, "no-store");
        set_cors(res, config_, req_);
        res.keep_alive(keep_alive);
        res.body() = std::move(body);
        res.prepare_payload();
        const int status = res.result_int();
        if (status == 204 || status == 304) {
            res.erase(http::field::content_length);
        } else if (head_request_) {
            // The headers a GET would get, without the body (RFC 9110, 9.3.2).
            const std::size_t length = res.body().size();
            res.body().clear();
            res.content_length(length);
        }
        count(res.result_int());
        auto sp = std::make_shared<http::response<http::string_body>>(std::move(res));
        stream_.expires_after(ms(config_.request_timeout));
        http::async_write(stream_, *sp,
                          [self = shared_from_this(), sp](beast::error_code ec, std::size_t) {
                              self->after_write(ec, sp->keep_alive());
                          });
    }

    void after_write(beast::error_code ec, bool keep_alive) {
        if (ec) {
            close();
            return;
        }
        if (!keep_alive) {
            linger_close();
            return;
        }
        read();
    }

    // Closing while the client is still sending (a body over the limit) would reset the
    // connection before it reads our answer: stop sending, read and drop what still comes for
    // up to 2 s, then close.
    void linger_close() {
        beast::error_code ignored;
        stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
        stream_.expires_after(std::chrono::seconds(2));
        drain();
    }

    void drain() {
        stream_.async_read_some(asio::buffer(drained_),
                                [self = shared_from_this()](beast::error_code ec, std::size_t) {
                                    if (ec) {
                                        self->close();
                                        return;
                                    }
                                    self->drain();
                                });
    }

    void send_file(const OpenFile& f, const std::string& name, bool head) {
        const auto range_it = req_.find(http::field::range);
        RangeRequest range;
        if (range_it != req_.end())
            range = parse_range(
                std::string_view(range_it->value().data(), range_it->value().size()), f.size);
        if (range.kind == RangeRequest::Kind::unsatisfiable) {
            http::response<http::string_body> res{http::status::range_not_satisfiable,
                                                  req_.version()};
            res.set(http::field::content_range, "bytes */" + std::to_string(f.size));
            const ApiError e(ErrorCode::range_not_satisfiable,
                             "range not satisfiable: " + name + " has " + std::to_string(f.size) +
                                 " bytes",
                             {{"size", f.size}});
            send_string(std::move(res), to_line(http_error_body(e)), "application/json",
                        keep_alive_, "416");
            return;
        }
        FileResponse res = file_response(f, name, range, req_.version(), keep_alive_);
        res.set(http::field::server, server_name);
        set_cors(res, config_, req_);
        count(res.result_int());
        write_file_response(stream_, std::move(res), head, ms(config_.request_timeout),
                            [self = shared_from_this(), keep_alive = keep_alive_](
                                beast::error_code ec) { self->after_write(ec, keep_alive); });
    }

    // ---- Server-Sent Events: subscribed here, streamed by an SseSession from the header on ----

    void start_events(const std::string& id) {
        events_job_ = id;
        auto self = shared_from_this();
        const auto ex = stream_.get_executor();
        api_.watch(
            {{"id", id}},
            [self, ex](const std::string& kind, const json& job) {
                asio::post(ex, [self, kind, job] { self->job_event(kind, job); });
            },
            [self, ex](std::optional<ApiError> e, std::uint64_t token) {
                asio::post(ex, [self, e, token] {
                    if (e) {
                        if (!self->sse_)
                            self->respond_error(*e, self->keep_alive_);
                        return;
                    }
                    if (self->closed_ || (self->sse_ && self->sse_->ended())) {
                        self->api_.unwatch(token);
                        return;
                    }
                    self->watch_token_ = token;
                });
            });
    }

    // The first event answers the request: the stream's header, then its events.
    void job_event(const std::string& kind, const json& job) {
        if (closed_)
            return;
        if (!sse_) {
            count(200);
            std::string fields;
            if (const std::string origin = cors_origin(config_, req_); !origin.empty())
                fields = "Access-Control-Allow-Origin: " + origin + "\r\nVary: Origin\r\n";
            auto self = shared_from_this();
            sse_ = std::make_shared<SseSession>(stream_, self, api_, config_, events_job_,
                                                server_name, std::move(fields),
                                                [weak = std::weak_ptr<HttpSession>(self)] {
                                                    if (auto s = weak.lock())
                                                        s->close();
                                                });
            sse_->begin();
        }
        sse_->event(kind, job);
    }

    void close() {
        if (closed_)
            return;
        closed_ = true;
        beast::error_code ignored;
        stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
        stream_.close();
        if (sse_) {
            sse_->stop();
            sse_.reset(); // it holds this session while its handlers run
        }
        if (watch_token_ != 0)
            api_.unwatch(watch_token_);
        watch_token_ = 0;
        slot_.reset();
        release_body();
        metrics_.connection_closed("http");
        table_.remove(table_id_);
    }

    beast::tcp_stream stream_;
    Api& api_;
    const Config& config_;
    Metrics& metrics_;
    ConnectionSlot slot_;
    SessionTable& table_;
    std::uint64_t table_id_ = 0;
    ByteBudget& bodies_;
    std::size_t reserved_ = 0; // of bodies_, for the request being read

    beast::flat_buffer buffer_;
    std::optional<http::request_parser<http::string_body>> parser_;
    http::request<http::string_body> req_;
    std::string pattern_ = "unknown";
    bool keep_alive_ = true;
    bool head_request_ = false; // the request being answered is a HEAD
    bool closed_ = false;
    Clock::time_point t0_{};

    std::string events_job_;          // the job whose events this connection asked for
    std::uint64_t watch_token_ = 0;   // its job.watch subscription
    std::shared_ptr<SseSession> sse_; // the event stream, once its header is due
    std::array<char, 512> drained_{}; // what linger_close reads and drops
};

} // namespace

HttpServer::HttpServer(asio::io_context& io, Api& api, const Config& config, Metrics& metrics,
                       ConnectionLimiter& limiter)
    : bodies_(config.max_buffered_bytes),
      listener_(io, metrics, limiter,
                Transport{"http",
                          [](const ApiError& e) {
                              const std::string body = to_line(http_error_body(e));
                              return "HTTP/1.1 503 Service Unavailable\r\nServer: " +
                                     std::string(server_name) +
                                     "\r\nContent-Type: application/json\r\nRetry-After: "
                                     "1\r\nConnection: close\r\nContent-Length: " +
                                     std::to_string(body.size()) + "\r\n\r\n" + body;
                          },
                          [this, &api, &config, &metrics](tcp::socket socket, ConnectionSlot slot) {
                              std::make_shared<HttpSession>(std::move(socket), api, config, metrics,
                                                            std::move(slot), sessions_, bodies_)
                                  ->start();
                          }}) {}

} // namespace dem::server::daemon
