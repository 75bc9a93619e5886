#include "server/daemon/files.hpp"

#include <system_error>

#include "server/daemon/util.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <vector>

namespace dem::server::daemon {

bool is_job_file(std::string_view name) {
    for (const auto n : job_file_names)
        if (n == name)
            return true;
    return false;
}

std::string content_type_of(std::string_view name) {
    if (name.ends_with(".json"))
        return "application/json";
    if (name.ends_with(".h5"))
        return "application/x-hdf5";
    if (name.ends_with(".xdmf"))
        return "application/xml";
    if (name.ends_with(".txt"))
        return "text/plain; charset=utf-8";
    if (name.ends_with(".csv"))
        return "text/csv; charset=utf-8";
    return "application/octet-stream";
}

UniqueFd::~UniqueFd() {
    if (fd_ >= 0)
        ::close(fd_);
}

UniqueFd& UniqueFd::operator=(UniqueFd&& o) noexcept {
    if (this != &o) {
        if (fd_ >= 0)
            ::close(fd_);
        fd_ = o.release();
    }
    return *this;
}

FileService::FileService(std::size_t threads) : pool_(threads) {}

FileService::~FileService() {
    stop();
}

void FileService::stop() {
    pool_.join();
}

std::optional<OpenFile> FileService::open(const std::string& path) {
    // A job file that is a symbolic link (put there by someone with access to the data folder)
    // is not served: it could point anywhere.
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0) {
        if (errno == ENOENT || errno == ENOTDIR || errno == ELOOP)
            return std::nullopt;
        throw std::runtime_error("cannot open '" + path + "': " + std::strerror(errno));
    }
    OpenFile f;
    f.fd = std::make_shared<UniqueFd>(fd);
    struct stat st {};
    if (::fstat(fd, &st) != 0)
        throw std::runtime_error("cannot stat '" + path + "': " + std::strerror(errno));
    if (!S_ISREG(st.st_mode))
        return std::nullopt;
    f.size = static_cast<std::uint64_t>(st.st_size);
    f.modified_ms =
        static_cast<std::int64_t>(st.st_mtim.tv_sec) * 1000 + st.st_mtim.tv_nsec / 1'000'000;
    // (Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on a chain of operator+.)
    f.etag.reserve(64);
    f.etag += '"';
    f.etag += std::to_string(st.st_ino);
    f.etag += '-';
    f.etag += std::to_string(st.st_size);
    f.etag += '-';
    f.etag += std::to_string(st.st_mtim.tv_sec);
    f.etag += '.';
    f.etag += std::to_string(st.st_mtim.tv_nsec);
    f.etag += '"';
    return f;
}

std::string FileService::sha256(const OpenFile& f) {
    struct stat st {};
    if (::fstat(f.fd->get(), &st) != 0)
        throw std::runtime_error(std::string("fstat: ") + std::strerror(errno));
    const auto key = std::make_tuple(
        static_cast<std::uint64_t>(st.st_dev), static_cast<std::uint64_t>(st.st_ino),
        static_cast<std::uint64_t>(st.st_size),
        static_cast<std::int64_t>(st.st_mtim.tv_sec) * 1'000'000'000 + st.st_mtim.tv_nsec);
    {
        std::lock_guard lock(mutex_);
        if (const auto it = sha_cache_.find(key); it != sha_cache_.end())
            return it->second;
    }
    Sha256 h;
    std::vector<char> buf(1 << 20);
    std::uint64_t off = 0;
    for (;;) {
        const ssize_t n = ::pread(f.fd->get(), buf.data(), buf.size(), static_cast<off_t>(off));
        if (n < 0) {
            if (errno == EINTR)
                continue;
            throw std::runtime_error(std::string("read: ") + std::strerror(errno));
        }
        if (n == 0)
            break;
        h.update(buf.data(), static_cast<std::size_t>(n));
        off += static_cast<std::uint64_t>(n);
    }
    std::string hex = h.hex();
    std::lock_guard lock(mutex_);
    if (sha_cache_.size() > 4096)
        sha_cache_.clear();
    sha_cache_[key] = hex;
    return hex;
}

std::string FileService::read(const OpenFile& f, std::uint64_t offset, std::uint64_t length) {
    if (offset >= f.size)
        return {};
    length = std::min(length, f.size - offset);
    std::string out(static_cast<std::size_t>(length), '\0');
    std::size_t got = 0;
    while (got < out.size()) {
        const ssize_t n = ::pread(f.fd->get(), out.data() + got, out.size() - got,
                                  static_cast<off_t>(offset + got));
        if (n < 0) {
            if (errno == EINTR)
                continue;
            throw std::runtime_error(std::string("read: ") + std::strerror(errno));
        }
        if (n == 0)
            break;
        got += static_cast<std::size_t>(n);
    }
    out.resize(got);
    return out;
}

std::optional<FileInfo> FileService::info(const std::string& dir, std::string_view name) {
    auto f = open(dir + "/" + std::string(name));
    if (!f)
        return std::nullopt;
    return FileInfo{std::string(name), f->size, f->modified_ms, sha256(*f)};
}

void write_file_atomically(const std::string& path, std::string_view data) {
    const std::string tmp = path + ".tmp";
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
    if (fd < 0)
        throw std::system_error(errno, std::generic_category(), "cannot create '" + tmp + "'");
    UniqueFd guard(fd);
    std::size_t done = 0;
    while (done < data.size()) {
        const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            const int e = errno;
            ::unlink(tmp.c_str());
            throw std::system_error(e, std::generic_category(), "cannot write '" + tmp + "'");
        }
        done += static_cast<std::size_t>(n);
    }
    if (::fsync(fd) != 0) {
        const int e = errno;
        ::unlink(tmp.c_str());
        throw std::system_error(e, std::generic_category(), "cannot sync '" + tmp + "'");
    }
    guard = UniqueFd();
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        const int e = errno;
        ::unlink(tmp.c_str());
        throw std::system_error(e, std::generic_category(), "cannot rename '" + tmp + "'");
    }
    const std::string dir = std::filesystem::path(path).parent_path().string();
    const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
        ::fsync(dfd);
        ::close(dfd);
    }
}

} // namespace dem::server::daemon
