// A job file's answer over HTTP (GET or HEAD /v1/jobs/{id}/files/{name}): 200 with the whole
// file or 206 with one Range, streamed from the open file in 64 KiB pieces, each written with
// its own deadline so that a large download is not cut by request_timeout.
#pragma once

#include "server/daemon/files.hpp"
#include "server/daemon/http_range.hpp"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace dem::server::daemon {

// A body that streams [offset, offset + length) of an open file.
struct FileRangeBody {
    struct value_type {
        std::shared_ptr<UniqueFd> fd;
        std::uint64_t offset = 0;
        std::uint64_t length = 0;
    };

    static std::uint64_t size(const value_type& v) { return v.length; }

    class writer {
    public:
        using const_buffers_type = boost::asio::const_buffer;

        template <bool isRequest, class Fields>
        writer(const boost::beast::http::header<isRequest, Fields>&, const value_type& body)
            : body_(body) {}

        void init(boost::beast::error_code& ec) { ec = {}; }
        boost::optional<std::pair<const_buffers_type, bool>> get(boost::beast::error_code& ec);

    private:
        const value_type& body_;
        std::uint64_t done_ = 0;
        std::array<char, 64 * 1024> buf_{};
    };
};

using FileResponse = boost::beast::http::response<FileRangeBody>;

// The answer's status, headers (all but Server and CORS) and body for range (none or partial)
// of the file f named name.
FileResponse file_response(const OpenFile& f, const std::string& name, const RangeRequest& range,
                           unsigned version, bool keep_alive);

// Writes res on stream (only its header when head), then calls done once with the first error
// or none. The caller keeps stream alive until then.
void write_file_response(boost::beast::tcp_stream& stream, FileResponse res, bool head,
                         std::chrono::milliseconds piece_timeout,
                         std::function<void(boost::beast::error_code)> done);

} // namespace dem::server::daemon
