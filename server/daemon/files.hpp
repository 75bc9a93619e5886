// Job result files: the fixed list of names clients may ask for, and blocking file work (stat,
// chunk reads, SHA-256 with a cache, packing parsing) on a small thread pool of its own, away
// from the I/O threads and the store's strand.
#pragma once

#include <boost/asio/post.hpp>
#include <boost/asio/thread_pool.hpp>

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>

namespace dem::server::daemon {

// The only names a client can fetch (docs/service.md), in listing order.
inline constexpr std::array<std::string_view, 6> job_file_names{
    "result.h5", "result.xdmf", "summary.json", "series.csv", "log.txt", "spec.json"};

bool is_job_file(std::string_view name);
std::string content_type_of(std::string_view name);

// An open file descriptor, closed by the destructor.
class UniqueFd {
public:
    UniqueFd() = default;
    explicit UniqueFd(int fd) : fd_(fd) {}
    ~UniqueFd();
    UniqueFd(UniqueFd&& o) noexcept : fd_(o.release()) {}
    UniqueFd& operator=(UniqueFd&& o) noexcept;
    UniqueFd(const UniqueFd&) = delete;
    UniqueFd& operator=(const UniqueFd&) = delete;
    int get() const { return fd_; }
    int release() {
        const int f = fd_;
        fd_ = -1;
        return f;
    }

private:
    int fd_ = -1;
};

struct OpenFile {
    std::shared_ptr<UniqueFd> fd;
    std::uint64_t size = 0;
    std::int64_t modified_ms = 0;
    std::string etag; // from inode, size and mtime
};

struct FileInfo {
    std::string name;
    std::uint64_t size = 0;
    std::int64_t modified_ms = 0;
    std::string sha256;
};

class FileService {
public:
    explicit FileService(std::size_t threads = 1);
    ~FileService();
    FileService(const FileService&) = delete;
    FileService& operator=(const FileService&) = delete;

    // Runs f on the pool.
    template <class F>
    void post(F&& f) {
        boost::asio::post(pool_, std::forward<F>(f));
    }
    void stop(); // waits for posted work

    // Blocking (call on the pool). nullopt when the file does not exist.
    std::optional<OpenFile> open(const std::string& path);
    // SHA-256 of the open file's contents, cached by (device, inode, size, mtime).
    std::string sha256(const OpenFile& f);
    // Reads up to length bytes at offset.
    std::string read(const OpenFile& f, std::uint64_t offset, std::uint64_t length);
    std::optional<FileInfo> info(const std::string& dir, std::string_view name);

private:
    boost::asio::thread_pool pool_;
    std::mutex mutex_;
    std::map<std::tuple<std::uint64_t, std::uint64_t, std::uint64_t, std::int64_t>, std::string>
        sha_cache_;
};

// Writes data to path atomically: path.tmp, fsync, rename, fsync of the folder.
void write_file_atomically(const std::string& path, std::string_view data);

} // namespace dem::server::daemon
