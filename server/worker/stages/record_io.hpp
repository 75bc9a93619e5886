// A stage record's place in a checkpoint: each kind lists its fields once, in a function
// template `fields(io, record)` that the Writer runs to save and the Reader to load, so that the
// two directions cannot drift apart. Field by field, no padding bytes: numbers and trivially
// copyable structs as they are, strings and vectors with their length, flags as a byte, an optional
// number as a byte and the number, (engine/state_io.hpp), enumerations as int32 checked on reading.
#pragma once

#include "engine/state_io.hpp"

#include <cstdint>
#include <istream>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace dem::server::record_io {

template <class T>
struct is_vector : std::false_type {};
template <class T>
struct is_vector<std::vector<T>> : std::true_type {};

class Writer {
public:
    explicit Writer(std::ostream& out) : out_(out) {}

    template <class T>
    void operator()(const T& v) {
        using engine::state_io::put;
        if constexpr (std::is_same_v<T, bool>) {
            put(out_, static_cast<std::uint8_t>(v ? 1 : 0));
        } else if constexpr (std::is_same_v<T, std::optional<double>>) {
            put(out_, static_cast<std::uint8_t>(v ? 1 : 0));
            put(out_, v.value_or(0.0));
        } else if constexpr (is_vector<T>::value) {
            engine::state_io::put_vec(out_, v);
        } else if constexpr (std::is_same_v<T, std::string>) {
            engine::state_io::put_string(out_, v);
        } else {
            static_assert(!std::is_enum_v<T>, "an enumeration goes through enumeration()");
            put(out_, v);
        }
    }
    template <class E>
    void enumeration(const E& e, E) {
        engine::state_io::put(out_, static_cast<std::int32_t>(e));
    }

private:
    std::ostream& out_;
};

class Reader {
public:
    explicit Reader(std::istream& in) : in_(in) {}

    template <class T>
    void operator()(T& v) {
        using engine::state_io::get;
        if constexpr (std::is_same_v<T, bool>) {
            std::uint8_t b = 0;
            get(in_, b);
            v = b != 0;
        } else if constexpr (std::is_same_v<T, std::optional<double>>) {
            std::uint8_t has = 0;
            double x = 0;
            get(in_, has);
            get(in_, x);
            v = has != 0 ? std::optional<double>(x) : std::nullopt;
        } else if constexpr (is_vector<T>::value) {
            engine::state_io::get_vec(in_, v);
        } else if constexpr (std::is_same_v<T, std::string>) {
            v = engine::state_io::get_string(in_);
        } else {
            static_assert(!std::is_enum_v<T>, "an enumeration goes through enumeration()");
            get(in_, v);
        }
    }
    // An enumeration whose values run from 0 to `last`.
    template <class E>
    void enumeration(E& e, E last) {
        std::int32_t v = 0;
        engine::state_io::get(in_, v);
        if (v < 0 || v > static_cast<std::int32_t>(last))
            throw std::runtime_error("checkpoint corrupt: enumeration value " + std::to_string(v));
        e = static_cast<E>(v);
    }

private:
    std::istream& in_;
};

// Throws unless every column has the length of the first (a damaged checkpoint).
template <class... Columns>
void same_lengths(const char* what, const Columns&... columns) {
    const std::size_t sizes[] = {columns.size()...};
    for (const std::size_t n : sizes)
        if (n != sizes[0])
            throw std::runtime_error(std::string("checkpoint corrupt: ") + what);
}

} // namespace dem::server::record_io
