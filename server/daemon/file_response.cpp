// A job file's answer over HTTP: its headers, and the writing of its body in pieces.
#include "server/daemon/file_response.hpp"

#include <unistd.h>

#include <cerrno>
#include <ctime>

namespace dem::server::daemon {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;

namespace {

std::string http_date(std::int64_t ms_since_epoch) {
    const std::time_t t = static_cast<std::time_t>(ms_since_epoch / 1000);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[64];
    std::strftime(buf, sizeof buf, "%a, %d %b %Y %H:%M:%S GMT", &tm);
    return buf;
}

// One piece after another, each with its deadline, until the serializer is done.
void write_piece(beast::tcp_stream& stream, const std::shared_ptr<FileResponse>& res,
                 const std::shared_ptr<http::response_serializer<FileRangeBody>>& sr,
                 std::chrono::milliseconds timeout,
                 const std::shared_ptr<std::function<void(beast::error_code)>>& done) {
    stream.expires_after(timeout);
    http::async_write_some(stream, *sr,
                           [&stream, res, sr, timeout, done](beast::error_code ec, std::size_t) {
                               if (ec || sr->is_done()) {
                                   (*done)(ec);
                                   return;
                               }
                               write_piece(stream, res, sr, timeout, done);
                           });
}

} // namespace

boost::optional<std::pair<FileRangeBody::writer::const_buffers_type, bool>>
FileRangeBody::writer::get(beast::error_code& ec) {
    if (done_ >= body_.length) {
        ec = {};
        return boost::none;
    }
    const std::size_t want =
        static_cast<std::size_t>(std::min<std::uint64_t>(buf_.size(), body_.length - done_));
    ssize_t n;
    do {
        n = ::pread(body_.fd->get(), buf_.data(), want, static_cast<off_t>(body_.offset + done_));
    } while (n < 0 && errno == EINTR);
    if (n <= 0) { // read error, or the file shrank under us
        ec = beast::errc::make_error_code(beast::errc::io_error);
        return boost::none;
    }
    done_ += static_cast<std::uint64_t>(n);
    ec = {};
    return {{asio::const_buffer(buf_.data(), static_cast<std::size_t>(n)), done_ < body_.length}};
}

FileResponse file_response(const OpenFile& f, const std::string& name, const RangeRequest& range,
                           unsigned version, bool keep_alive) {
    const bool partial = range.kind == RangeRequest::Kind::partial;
    FileResponse res{partial ? http::status::partial_content : http::status::ok, version};
    res.set(http::field::content_type, content_type_of(name));
    res.set(http::field::accept_ranges, "bytes");
    res.set(http::field::etag, f.etag);
    res.set(http::field::last_modified, http_date(f.modified_ms));
    res.set(http::field::content_disposition, "attachment; filename=\"" + name + "\"");
    if (partial)
        res.set(http::field::content_range, "bytes " + std::to_string(range.first) + "-" +
                                                std::to_string(range.last) + "/" +
                                                std::to_string(f.size));
    res.body().fd = f.fd;
    res.body().offset = partial ? range.first : 0;
    res.body().length = partial ? range.length() : f.size;
    res.keep_alive(keep_alive);
    res.content_length(res.body().length);
    return res;
}

void write_file_response(beast::tcp_stream& stream, FileResponse res, bool head,
                         std::chrono::milliseconds piece_timeout,
                         std::function<void(beast::error_code)> done) {
    auto r = std::make_shared<FileResponse>(std::move(res));
    auto sr = std::make_shared<http::response_serializer<FileRangeBody>>(*r);
    if (head) {
        stream.expires_after(piece_timeout);
        http::async_write_header(
            stream, *sr,
            [r, sr, done = std::move(done)](beast::error_code ec, std::size_t) { done(ec); });
        return;
    }
    write_piece(stream, r, sr, piece_timeout,
                std::make_shared<std::function<void(beast::error_code)>>(std::move(done)));
}

} // namespace dem::server::daemon
