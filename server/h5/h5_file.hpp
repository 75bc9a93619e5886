// Thin RAII wrapper of the HDF5 C API for writing and reading result files (docs/results.md).
//
// The serial HDF5 library is not thread-safe: use HDF5 (through this wrapper or otherwise) from
// one thread at a time.
#pragma once

#include <hdf5.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace dem::server {

// Any failure of an HDF5 call (or of the file-system calls around it). what() names the file
// and the object path and carries the HDF5 error-stack details.
class H5Error : public std::runtime_error {
public:
    H5Error(const std::string& message, std::string file, std::string object);
    const std::string& file() const noexcept { return file_; }
    const std::string& object() const noexcept { return object_; }

private:
    std::string file_;
    std::string object_;
};

// What an hid_t is, so the right H5?close is called on it.
enum class H5Kind { file, group, object, dataset, dataspace, datatype, attribute, property_list };

// Sole owner of one hid_t. Movable, not copyable. An invalid handle holds a negative id.
class H5Handle {
public:
    H5Handle() noexcept = default;
    H5Handle(hid_t id, H5Kind kind) noexcept : id_(id), kind_(kind) {}
    ~H5Handle() { reset(); }
    H5Handle(H5Handle&& other) noexcept;
    H5Handle& operator=(H5Handle&& other) noexcept;
    H5Handle(const H5Handle&) = delete;
    H5Handle& operator=(const H5Handle&) = delete;

    hid_t get() const noexcept { return id_; }
    bool valid() const noexcept { return id_ >= 0; }
    explicit operator bool() const noexcept { return valid(); }
    // Closes the id (if any) and returns the status of the close call (0 when none was held).
    herr_t reset() noexcept;

private:
    hid_t id_ = H5I_INVALID_HID;
    H5Kind kind_ = H5Kind::object;
};

// One open HDF5 file. Paths are absolute ("/series/time") or relative to the root.
class H5File {
public:
    static H5File create(const std::string& path);    // truncates an existing file
    static H5File open_read(const std::string& path); // read-only

    ~H5File();
    H5File(H5File&&) noexcept = default;
    H5File& operator=(H5File&&) noexcept = default;
    H5File(const H5File&) = delete;
    H5File& operator=(const H5File&) = delete;

    // 1-D datasets of shape (v.size()); intermediate groups are created. Throws if the dataset
    // exists. Datasets over 64 KiB are chunked and shuffle+gzip(4) compressed when available.
    void write(const std::string& path, const std::vector<double>& v);
    void write_scalar(const std::string& path, double v); // a scalar (rank 0) dataset
    void write_rows(const std::string& path, const std::int64_t* data, std::size_t rows,
                    std::size_t cols);
    void write(const std::string& path, const std::vector<std::int64_t>& v);
    void write(const std::string& path, const std::vector<std::int32_t>& v);
    void write(const std::string& path, const std::vector<std::uint8_t>& v);
    // 2-D dataset of shape (rows, cols) from row-major data (data may be null when rows*cols==0).
    void write_rows(const std::string& path, const double* data, std::size_t rows,
                    std::size_t cols);

    // Scalar attributes on an existing group or dataset ("/" is the root group); an existing
    // attribute of that name is replaced. Strings are variable-length UTF-8 (h5py reads str);
    // a value containing '\0' is rejected.
    void write_attribute(const std::string& object_path, const std::string& name,
                         const std::string& value);
    void write_attribute(const std::string& object_path, const std::string& name, double value);
    void write_attribute(const std::string& object_path, const std::string& name,
                         std::int64_t value); // a 64-bit signed integer (h5py: numpy.int64)

    // Reading (for tests and tools).
    std::vector<double> read_doubles(const std::string& path);     // any rank, flattened row-major
    std::vector<std::int64_t> read_int64(const std::string& path); // integer datasets only
    std::vector<std::size_t> shape(const std::string& path);       // () for a scalar
    // Variable- or fixed-length string attribute.
    std::string read_string_attribute(const std::string& object_path, const std::string& name);
    double read_double_attribute(const std::string& object_path, const std::string& name);
    // An integer attribute (a floating-point one is refused).
    std::int64_t read_int64_attribute(const std::string& object_path, const std::string& name);
    // Whether a group or dataset exists at path ("/" always does while open).
    bool exists(const std::string& path);

    const std::string& path() const noexcept { return path_; }
    bool is_open() const noexcept { return file_.valid(); }
    // Flushes and closes the file; idempotent. Any later operation throws H5Error.
    void close();

private:
    H5File(std::string path, H5Handle file) : path_(std::move(path)), file_(std::move(file)) {}

    void write_dataset(const std::string& path, hid_t file_type, hid_t mem_type,
                       std::size_t elem_size, const void* data, std::size_t rows, std::size_t cols,
                       int rank);
    // Opens a dataset for reading and returns its number of elements.
    std::size_t open_dataset(const std::string& path, H5Handle& dataset, bool integer_only);
    void read_all(const std::string& path, const H5Handle& dataset, hid_t mem_type, void* out);
    H5Handle open_object(const std::string& object_path, const char* what);
    // A scalar attribute (replaced when it exists) of the given file and memory types.
    void write_scalar_attribute(const std::string& object_path, const std::string& name,
                                hid_t file_type, hid_t memory_type, const void* value);
    H5Handle open_attribute(const std::string& object_path, const std::string& name);
    [[noreturn]] void fail(const std::string& what, const std::string& object) const;
    void require_open(const std::string& object) const;

    std::string path_;
    H5Handle file_;
};

// Writes a whole file atomically: calls fill(file) on "<path>.tmp", closes it, fsyncs it, then
// renames it to path (and fsyncs the directory). On an exception the .tmp is removed, an existing
// file at path is left as it was, and the exception propagates.
void write_file_atomically(const std::string& path, const std::function<void(H5File&)>& fill);

} // namespace dem::server
