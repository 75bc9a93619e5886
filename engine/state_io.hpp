// Binary (de)serialisation of plain vectors and scalars for checkpoints: native byte order,
// lengths as uint64. A checkpoint is read back by the same build on the same machine kind.
#pragma once

#include <cstddef>
#include <cstdint>
#include <istream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace dem::engine::state_io {

template <class T>
void put(std::ostream& o, const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    o.write(reinterpret_cast<const char*>(&v), sizeof(T));
}

template <class T>
void get(std::istream& in, T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (!in.read(reinterpret_cast<char*>(&v), sizeof(T)))
        throw std::runtime_error("checkpoint truncated");
}

// The first n elements of v, read back by get_vec as a vector of n.
template <class T>
void put_prefix(std::ostream& o, const std::vector<T>& v, std::size_t n) {
    if (n > v.size())
        throw std::logic_error("put_prefix: more elements than the vector has");
    put(o, static_cast<std::uint64_t>(n));
    if (n > 0)
        o.write(reinterpret_cast<const char*>(v.data()),
                static_cast<std::streamsize>(n * sizeof(T)));
}

template <class T>
void put_vec(std::ostream& o, const std::vector<T>& v) {
    put_prefix(o, v, v.size());
}

template <class T>
void get_vec(std::istream& in, std::vector<T>& v, std::uint64_t max_size = 1ull << 34) {
    std::uint64_t n = 0;
    get(in, n);
    if (n > max_size)
        throw std::runtime_error("checkpoint corrupt: vector of " + std::to_string(n));
    v.resize(static_cast<std::size_t>(n));
    if (n > 0 &&
        !in.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(n * sizeof(T))))
        throw std::runtime_error("checkpoint truncated");
}

inline void put_string(std::ostream& o, const std::string& s) {
    put_vec(o, std::vector<char>(s.begin(), s.end()));
}

inline std::string get_string(std::istream& in) {
    std::vector<char> v;
    get_vec(in, v);
    return std::string(v.begin(), v.end());
}

} // namespace dem::engine::state_io
