// Bookkeeping shared by both listeners: the connection limit (both APIs together) and the
// table of open sessions, so that a stop can close them all.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>

namespace dem::server::daemon {

class ConnectionLimiter {
public:
    explicit ConnectionLimiter(std::size_t max) : max_(max) {}
    bool try_acquire() {
        std::size_t n = count_.load();
        while (n < max_)
            if (count_.compare_exchange_weak(n, n + 1))
                return true;
        return false;
    }
    void release() { --count_; }
    std::size_t max() const { return max_; }

private:
    std::atomic<std::size_t> count_{0};
    std::size_t max_;
};

// Bytes held by all connections together (HTTP bodies being received), against a limit.
class ByteBudget {
public:
    explicit ByteBudget(std::size_t max) : max_(max) {}
    bool try_reserve(std::size_t n) {
        std::size_t used = used_.load();
        while (n <= max_ && used <= max_ - n)
            if (used_.compare_exchange_weak(used, used + n))
                return true;
        return false;
    }
    void release(std::size_t n) { used_ -= n; }
    std::size_t max() const { return max_; }

private:
    std::atomic<std::size_t> used_{0};
    std::size_t max_;
};

// Holds one acquired slot; gives it back when destroyed or reset.
class ConnectionSlot {
public:
    ConnectionSlot() = default;
    explicit ConnectionSlot(ConnectionLimiter* l) : limiter_(l) {}
    ~ConnectionSlot() { reset(); }
    ConnectionSlot(ConnectionSlot&& o) noexcept : limiter_(o.limiter_) { o.limiter_ = nullptr; }
    ConnectionSlot& operator=(ConnectionSlot&& o) noexcept {
        if (this != &o) {
            reset();
            limiter_ = o.limiter_;
            o.limiter_ = nullptr;
        }
        return *this;
    }
    ConnectionSlot(const ConnectionSlot&) = delete;
    ConnectionSlot& operator=(const ConnectionSlot&) = delete;
    void reset() {
        if (limiter_ != nullptr)
            limiter_->release();
        limiter_ = nullptr;
    }

private:
    ConnectionLimiter* limiter_ = nullptr;
};

// Open sessions by number: close_all() calls each one's close function (which posts to the
// session's own strand).
class SessionTable {
public:
    std::uint64_t add(std::function<void()> close) {
        std::lock_guard lock(mutex_);
        const std::uint64_t id = next_++;
        sessions_[id] = std::move(close);
        return id;
    }
    void remove(std::uint64_t id) {
        std::lock_guard lock(mutex_);
        sessions_.erase(id);
    }
    void close_all() {
        std::map<std::uint64_t, std::function<void()>> copy;
        {
            std::lock_guard lock(mutex_);
            copy = sessions_;
        }
        for (auto& [id, close] : copy)
            close();
    }

private:
    std::mutex mutex_;
    std::map<std::uint64_t, std::function<void()>> sessions_;
    std::uint64_t next_ = 1;
};

} // namespace dem::server::daemon
