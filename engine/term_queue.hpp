// A force range's queued terms (see Simulation::compute_forces): the force and torque terms of
// spheres that a lower range adds to first. The range's thread appends them; after the force
// loop another thread (the first) adds them to the spheres.
//
// Each term fills one 64-byte cache line, written with streaming (non-temporal) stores. The lines
// were last read by the thread that adds the terms, on another core: an ordinary store must first
// take its line back from that core's cache, one after another as the store buffer fills (a long
// wait for each line where the cores share no cache), while a whole line written by streaming
// stores needs no read.
#pragma once

#include "engine/vec3.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace dem::engine {

struct alignas(64) QueuedTerm {
    std::uint32_t sphere;
    Vec3 force, torque;
};
static_assert(sizeof(QueuedTerm) == 64);

class TermQueue {
public:
    void clear() noexcept { size_ = 0; }

    void push(std::uint32_t sphere, const Vec3& force, const Vec3& torque) {
        if (size_ == capacity_)
            grow();
        const QueuedTerm term{sphere, force, torque};
        QueuedTerm* slot = data_.get() + size_++;
#if defined(__SSE2__)
        const auto* from = reinterpret_cast<const __m128i*>(&term);
        auto* to = reinterpret_cast<__m128i*>(slot);
        for (int q = 0; q < 4; ++q)
            _mm_stream_si128(to + q, _mm_load_si128(from + q));
#else
        *slot = term;
#endif
    }

    // Orders the streaming stores before the thread's next ones (the end of the force loop, after
    // which another thread reads the terms).
    void publish() const noexcept {
#if defined(__SSE2__)
        _mm_sfence();
#endif
    }

    const QueuedTerm* begin() const noexcept {
        return data_.get();
    }
    const QueuedTerm* end() const noexcept {
        return data_.get() + size_;
    }

private:
    void grow() {
        const std::size_t capacity = std::max<std::size_t>(1024, 2 * capacity_);
        std::unique_ptr<QueuedTerm[]> bigger(new QueuedTerm[capacity]);
        std::copy_n(data_.get(), size_, bigger.get());
        data_ = std::move(bigger);
        capacity_ = capacity;
    }

    std::unique_ptr<QueuedTerm[]> data_;
    std::size_t size_ = 0, capacity_ = 0;
};

} // namespace dem::engine
