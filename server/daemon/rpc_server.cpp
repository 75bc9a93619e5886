#include "server/daemon/rpc_server.hpp"

#include "server/daemon/jsonrpc.hpp"
#include "server/daemon/log.hpp"

#include <boost/asio/write.hpp>

#include <array>
#include <chrono>
#include <deque>

namespace dem::server::daemon {

using nlohmann::json;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

namespace {

constexpr std::size_t max_backlog_bytes = 32u << 20; // unsent answers before reads pause
constexpr std::size_t max_backlog_droppable = 64;    // queued lines before progress is dropped

std::chrono::milliseconds ms(double seconds) {
    return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

std::string route_label(const std::string& method) {
    for (const auto& m : Api::methods())
        if (m == method)
            return m;
    return "unknown";
}

class RpcSession : public std::enable_shared_from_this<RpcSession> {
public:
    RpcSession(tcp::socket socket, Api& api, const Config& config, Metrics& metrics,
               ConnectionSlot slot, SessionTable& table)
        : socket_(std::move(socket)), timer_(socket_.get_executor()), api_(api), config_(config),
          metrics_(metrics), slot_(std::move(slot)), table_(table) {}

    void start() {
        auto self = shared_from_this();
        table_id_ = table_.add([weak = std::weak_ptr<RpcSession>(self)] {
            if (auto s = weak.lock())
                asio::post(s->socket_.get_executor(), [s] { s->close(); });
        });
        metrics_.connection_opened("jsonrpc");
        last_activity_ = connected_at_ = Clock::now();
        asio::post(socket_.get_executor(), [self] {
            self->tick();
            self->read();
        });
    }

private:
    struct Watch {
        json rpc_id;
        std::uint64_t token = 0;
        bool ended = false;
    };

    struct Batch {
        std::vector<json> answers;
        std::size_t pending = 0;
    };

    void read() {
        if (closed_ || reading_ || read_closed_ || paused())
            return;
        reading_ = true;
        socket_.async_read_some(
            asio::buffer(rbuf_),
            [self = shared_from_this()](const boost::system::error_code& ec, std::size_t n) {
                self->reading_ = false;
                if (ec) {
                    if (ec == asio::error::eof) {
                        self->read_closed_ = true;
                        // A last request without its newline before the half-close is still a
                        // request: answer it.
                        if (!self->inbuf_.empty() && !self->discarding_) {
                            std::string line = std::move(self->inbuf_);
                            self->inbuf_.clear();
                            if (!line.empty() && line.back() == '\r')
                                line.pop_back();
                            if (line.find_first_not_of(" \t") != std::string::npos)
                                self->handle_line(line);
                        }
                        self->maybe_close_after_eof();
                    } else {
                        self->close();
                    }
                    return;
                }
                self->on_data(std::string_view(self->rbuf_.data(), n));
                self->read();
            });
    }

    bool paused() const {
        return inflight_ >= config_.max_inflight || out_bytes_ > max_backlog_bytes;
    }

    void on_data(std::string_view chunk) {
        while (!chunk.empty() && !closed_) {
            if (discarding_) {
                const auto nl = chunk.find('\n');
                if (nl == std::string_view::npos)
                    return;
                chunk.remove_prefix(nl + 1);
                discarding_ = false;
                continue;
            }
            const auto nl = chunk.find('\n');
            if (nl == std::string_view::npos) {
                if (inbuf_.empty())
                    partial_since_ = Clock::now();
                if (inbuf_.size() + chunk.size() > config_.max_line_bytes) {
                    line_too_long();
                    discarding_ = true;
                    return;
                }
                inbuf_.append(chunk);
                return;
            }
            if (inbuf_.size() + nl > config_.max_line_bytes) {
                line_too_long();
                chunk.remove_prefix(nl + 1);
                continue;
            }
            inbuf_.append(chunk.substr(0, nl));
            chunk.remove_prefix(nl + 1);
            std::string line = std::move(inbuf_);
            inbuf_.clear();
            if (!line.empty() && line.back() == '\r')
                line.pop_back();
            if (line.find_first_not_of(" \t") != std::string::npos)
                handle_line(line);
        }
    }

    void line_too_long() {
        inbuf_.clear();
        const ApiError e(ErrorCode::limit_exceeded,
                         "request line longer than the limit of " +
                             std::to_string(config_.max_line_bytes) +
                             " bytes (limit max_line_bytes); for large packings use POST "
                             "/v1/inputs",
                         {{"limit", "max_line_bytes"}, {"value", config_.max_line_bytes}});
        metrics_.count_request("jsonrpc", "invalid", error_name(e.code), 0);
        send(to_line(rpc_error(nullptr, e)));
    }

    void handle_line(const std::string& line) {
        const auto t0 = Clock::now();
        // Only a request counts as activity: blank lines or a trickle of bytes keep no slot.
        last_activity_ = t0;
        served_ = true;
        RpcLine parsed = parse_rpc_line(line, config_.max_batch);
        if (!parsed.batch) {
            auto& item = parsed.items.front();
            if (auto* f = std::get_if<RpcFailure>(&item)) {
                metrics_.count_request("jsonrpc", "invalid", error_name(f->error.code), 0);
                send(to_line(rpc_error(f->id, f->error)));
                return;
            }
            RpcRequest& req = std::get<RpcRequest>(item);
            if (req.method == "job.watch" && authorized(req)) {
                start_watch(req, t0);
                return;
            }
            run(std::move(req), t0, [self = shared_from_this()](std::optional<json> answer) {
                if (answer)
                    self->send(to_line(*answer));
            });
            return;
        }
        auto batch = std::make_shared<Batch>();
        batch->answers.resize(parsed.items.size());
        batch->pending = parsed.items.size();
        auto finish_one = [self = shared_from_this(), batch](std::size_t i,
                                                             std::optional<json> answer) {
            if (answer)
                batch->answers[i] = std::move(*answer);
            if (--batch->pending > 0)
                return;
            json out = json::array();
            for (json& a : batch->answers)
                if (!a.is_null())
                    out.push_back(std::move(a));
            if (!out.empty())
                self->send(to_line(out));
        };
        for (std::size_t i = 0; i < parsed.items.size(); ++i) {
            auto& item = parsed.items[i];
            if (auto* f = std::get_if<RpcFailure>(&item)) {
                metrics_.count_request("jsonrpc", "invalid", error_name(f->error.code), 0);
                finish_one(i, rpc_error(f->id, f->error));
                continue;
            }
            run(std::move(std::get<RpcRequest>(item)), t0,
                [finish_one, i](std::optional<json> answer) { finish_one(i, std::move(answer)); });
        }
    }

    bool authorized(const RpcRequest& req) const {
        return !api_.token_required() || req.method == "ping" || api_.authorized(req.token);
    }

    static ApiError unauthorized_error() {
        return ApiError(ErrorCode::unauthorized,
                        "missing or wrong token: send the bearer token as the request's "
                        "top-level \"token\" member");
    }

    // Runs one request; done(answer) on this strand (nullopt for notifications).
    void run(RpcRequest req, Clock::time_point t0, std::function<void(std::optional<json>)> done) {
        const std::string label = route_label(req.method);
        if (!authorized(req)) {
            metrics_.count_request("jsonrpc", label, "unauthorized", 0);
            done(req.notification ? std::nullopt
                                  : std::optional<json>(rpc_error(req.id, unauthorized_error())));
            return;
        }
        ++inflight_;
        auto self = shared_from_this();
        api_.call(req.method, req.params,
                  [self, id = req.id, notification = req.notification, t0, label,
                   done = std::move(done)](Outcome o) {
                      asio::post(self->socket_.get_executor(), [self, id, notification, t0, label,
                                                                done, o = std::move(o)]() mutable {
                          --self->inflight_;
                          const double secs =
                              std::chrono::duration<double>(Clock::now() - t0).count();
                          self->metrics_.count_request(
                              "jsonrpc", label, o.error ? error_name(o.error->code) : "ok", secs);
                          if (notification)
                              done(std::nullopt);
                          else if (o.error)
                              done(rpc_error(id, *o.error));
                          else
                              done(rpc_result(id, std::move(o.result)));
                          self->read();
                          self->maybe_close_after_eof();
                      });
                  });
    }

    void start_watch(const RpcRequest& req, Clock::time_point t0) {
        if (watches_.size() >= config_.max_inflight) {
            send(to_line(rpc_error(
                req.id, ApiError(ErrorCode::limit_exceeded,
                                 "too many watches on this connection (limit max_inflight)",
                                 {{"limit", "max_inflight"}}))));
            return;
        }
        auto w = std::make_shared<Watch>();
        w->rpc_id = req.id;
        watches_.push_back(w);
        auto self = shared_from_this();
        const auto ex = socket_.get_executor();
        metrics_.count_request("jsonrpc", "job.watch", "ok",
                               std::chrono::duration<double>(Clock::now() - t0).count());
        api_.watch(
            req.params,
            [self, w, ex, notification = req.notification](const std::string& kind,
                                                           const json& job) {
                asio::post(ex, [self, w, kind, job, notification] {
                    if (w->ended || self->closed_)
                        return;
                    if (kind == "end") {
                        w->ended = true;
                        self->drop_watch(w);
                        if (!notification)
                            self->send(to_line(rpc_result(w->rpc_id, job)));
                        return;
                    }
                    self->send(
                        to_line(rpc_notification(
                            kind == "progress" ? "job.progress" : "job.state",
                            {{"id", job.value("id", "")}, {"watch", w->rpc_id}, {"job", job}})),
                        kind == "progress");
                });
            },
            [self, w, ex](std::optional<ApiError> error, std::uint64_t token) {
                asio::post(ex, [self, w, error, token] {
                    if (error) {
                        w->ended = true;
                        self->drop_watch(w);
                        self->send(to_line(rpc_error(w->rpc_id, *error)));
                        return;
                    }
                    if (w->ended || self->closed_) {
                        self->api_.unwatch(token);
                        return;
                    }
                    w->token = token;
                });
            });
    }

    void drop_watch(const std::shared_ptr<Watch>& w) {
        watches_.erase(std::remove(watches_.begin(), watches_.end(), w), watches_.end());
        maybe_close_after_eof();
    }

    void send(std::string line, bool droppable = false) {
        if (closed_)
            return;
        if (droppable && outq_.size() > max_backlog_droppable)
            return;
        out_bytes_ += line.size();
        outq_.push_back(std::move(line));
        if (!writing_)
            write_next();
    }

    void write_next() {
        if (outq_.empty() || closed_)
            return;
        writing_ = true;
        write_started_ = Clock::now();
        asio::async_write(
            socket_, asio::buffer(outq_.front()),
            [self = shared_from_this()](const boost::system::error_code& ec, std::size_t) {
                self->writing_ = false;
                // Closed meanwhile (a stop, a timeout): the write may still have completed,
                // but the session is over; close() left the queue for this handler to free.
                if (ec || self->closed_) {
                    self->close();
                    self->outq_.clear();
                    return;
                }
                self->out_bytes_ -= self->outq_.front().size();
                self->outq_.pop_front();
                self->last_activity_ = Clock::now();
                if (!self->outq_.empty())
                    self->write_next();
                else
                    self->maybe_close_after_eof();
                self->read();
            });
    }

    void maybe_close_after_eof() {
        if (read_closed_ && inflight_ == 0 && watches_.empty() && outq_.empty() && !writing_)
            close();
    }

    void tick() {
        if (closed_)
            return;
        const auto now = Clock::now();
        if (!served_ && inflight_ == 0 && now - connected_at_ > ms(config_.request_timeout)) {
            close(); // no whole request since it connected: it holds a slot others need
            return;
        }
        if (!inbuf_.empty() && now - partial_since_ > ms(config_.request_timeout)) {
            close(); // a request that does not finish arriving (slow client or attack)
            return;
        }
        if (writing_ && now - write_started_ > ms(config_.request_timeout)) {
            close(); // a client that does not read its answers
            return;
        }
        if (inflight_ == 0 && watches_.empty() && inbuf_.empty() && outq_.empty() &&
            now - last_activity_ > ms(config_.idle_timeout)) {
            close();
            return;
        }
        timer_.expires_after(std::chrono::seconds(1));
        timer_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
            if (!ec)
                self->tick();
        });
    }

    void close() {
        if (closed_)
            return;
        closed_ = true;
        boost::system::error_code ignored;
        socket_.shutdown(tcp::socket::shutdown_both, ignored);
        socket_.close(ignored);
        timer_.cancel();
        for (const auto& w : watches_) {
            w->ended = true;
            api_.unwatch(w->token);
        }
        watches_.clear();
        if (!writing_) // else the write in flight still points into the queue: its handler frees it
            outq_.clear();
        slot_.reset();
        metrics_.connection_closed("jsonrpc");
        table_.remove(table_id_);
    }

    tcp::socket socket_;
    asio::steady_timer timer_;
    Api& api_;
    const Config& config_;
    Metrics& metrics_;
    ConnectionSlot slot_;
    SessionTable& table_;
    std::uint64_t table_id_ = 0;

    std::array<char, 64 * 1024> rbuf_{};
    std::string inbuf_;
    bool discarding_ = false;
    bool reading_ = false;
    bool read_closed_ = false;
    bool writing_ = false;
    bool closed_ = false;
    std::size_t inflight_ = 0;
    std::deque<std::string> outq_;
    std::size_t out_bytes_ = 0;
    std::vector<std::shared_ptr<Watch>> watches_;
    bool served_ = false; // a whole request came in on this connection
    Clock::time_point connected_at_{}, partial_since_{}, last_activity_{}, write_started_{};
};

} // namespace

RpcServer::RpcServer(asio::io_context& io, Api& api, const Config& config, Metrics& metrics,
                     ConnectionLimiter& limiter)
    : listener_(io, metrics, limiter,
                Transport{"jsonrpc",
                          [](const ApiError& e) { return to_line(rpc_error(nullptr, e)); },
                          [this, &api, &config, &metrics](tcp::socket socket, ConnectionSlot slot) {
                              std::make_shared<RpcSession>(std::move(socket), api, config, metrics,
                                                           std::move(slot), sessions_)
                                  ->start();
                          }}) {}

} // namespace dem::server::daemon
