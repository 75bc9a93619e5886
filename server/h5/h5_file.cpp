#include "server/h5/h5_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>

namespace dem::server {

namespace {

// Datasets larger than this are chunked and compressed (when the filter is available).
constexpr std::size_t kCompressThresholdBytes = 64 * 1024;
// Target size of one chunk (below HDF5's default 1 MiB chunk cache).
constexpr std::size_t kChunkBytes = 256 * 1024;
constexpr unsigned kDeflateLevel = 4;

// HDF5 prints its error stack to stderr by default; we turn it into exceptions instead.
// (Per thread in a thread-safe build, global otherwise: cheap, so done before every operation.)
void quiet_errors() noexcept {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

herr_t collect_error(unsigned /*n*/, const H5E_error2_t* err, void* data) {
    auto* out = static_cast<std::vector<std::string>*>(data);
    if (err->desc != nullptr && err->desc[0] != '\0' &&
        (out->empty() || out->back() != err->desc)) {
        out->emplace_back(err->desc);
    }
    return 0;
}

// The outermost and innermost descriptions on the current HDF5 error stack (the ones in between
// are mostly "traversal failed"), which is then cleared.
std::string take_error_stack() {
    std::vector<std::string> entries;
    H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, collect_error, &entries);
    H5Eclear2(H5E_DEFAULT);
    std::string out;
    if (!entries.empty()) {
        out = entries.front();
        if (entries.size() > 1) {
            out += "; " + entries.back();
        }
    }
    std::replace(out.begin(), out.end(), '\n', ' ');
    return out;
}

[[noreturn]] void throw_error(const std::string& what, const std::string& file,
                              const std::string& object, const std::string& detail) {
    std::string message = what;
    if (!object.empty()) {
        message += " '" + object + "' in";
    }
    message += " HDF5 file '" + file + "'";
    if (!detail.empty()) {
        message += ": " + detail;
    }
    throw H5Error(message, file, object);
}

[[noreturn]] void throw_hdf5_error(const std::string& what, const std::string& file,
                                   const std::string& object) {
    throw_error(what, file, object, take_error_stack());
}

[[noreturn]] void throw_errno_error(const std::string& what, const std::string& file, int err) {
    throw_error(what, file, "", std::strerror(err));
}

bool deflate_available() {
    if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0) {
        return false;
    }
    unsigned info = 0;
    if (H5Zget_filter_info(H5Z_FILTER_DEFLATE, &info) < 0) {
        H5Eclear2(H5E_DEFAULT);
        return false;
    }
    return (info & H5Z_FILTER_CONFIG_ENCODE_ENABLED) != 0;
}

std::string attribute_label(const std::string& object_path, const std::string& name) {
    return object_path + "' attribute '" + name;
}

void fsync_path(const std::string& path, bool directory) {
    const int flags = O_RDONLY | O_CLOEXEC | (directory ? O_DIRECTORY : 0);
    const int fd = ::open(path.c_str(), flags);
    if (fd < 0) {
        throw_errno_error("cannot open for fsync", path, errno);
    }
    const int rc = ::fsync(fd);
    const int err = errno;
    ::close(fd);
    // Some file systems cannot fsync a directory; that is not an error of ours.
    if (rc != 0 && !(directory && (err == EINVAL || err == ENOTSUP))) {
        throw_errno_error("cannot fsync", path, err);
    }
}

} // namespace

// ---------------------------------------------------------------------------------------------

H5Error::H5Error(const std::string& message, std::string file, std::string object)
    : std::runtime_error(message), file_(std::move(file)), object_(std::move(object)) {}

// ---------------------------------------------------------------------------------------------

H5Handle::H5Handle(H5Handle&& other) noexcept : id_(other.id_), kind_(other.kind_) {
    other.id_ = H5I_INVALID_HID;
}

H5Handle& H5Handle::operator=(H5Handle&& other) noexcept {
    if (this != &other) {
        reset();
        id_ = other.id_;
        kind_ = other.kind_;
        other.id_ = H5I_INVALID_HID;
    }
    return *this;
}

herr_t H5Handle::reset() noexcept {
    if (id_ < 0) {
        return 0;
    }
    const hid_t id = id_;
    id_ = H5I_INVALID_HID;
    switch (kind_) {
    case H5Kind::file:
        return H5Fclose(id);
    case H5Kind::group:
        return H5Gclose(id);
    case H5Kind::object:
        return H5Oclose(id);
    case H5Kind::dataset:
        return H5Dclose(id);
    case H5Kind::dataspace:
        return H5Sclose(id);
    case H5Kind::datatype:
        return H5Tclose(id);
    case H5Kind::attribute:
        return H5Aclose(id);
    case H5Kind::property_list:
        return H5Pclose(id);
    }
    return -1;
}

// ---------------------------------------------------------------------------------------------

namespace {

// A file-access property list that makes H5Fclose really close the file (and every object
// still open in it), so that the bytes are on their way to disk when close() returns.
H5Handle file_access_plist(const std::string& path) {
    H5Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Kind::property_list);
    if (!fapl || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0) {
        throw_hdf5_error("cannot make the file-access property list for", path, "");
    }
    return fapl;
}

} // namespace

H5File H5File::create(const std::string& path) {
    quiet_errors();
    const H5Handle fapl = file_access_plist(path);
    H5Handle file(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Kind::file);
    if (!file) {
        throw_hdf5_error("cannot create", path, "");
    }
    return H5File(path, std::move(file));
}

H5File H5File::open_read(const std::string& path) {
    quiet_errors();
    const H5Handle fapl = file_access_plist(path);
    H5Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Kind::file);
    if (!file) {
        throw_hdf5_error("cannot open", path, "");
    }
    return H5File(path, std::move(file));
}

H5File::~H5File() {
    if (file_) {
        quiet_errors();
        file_.reset();
        H5Eclear2(H5E_DEFAULT);
    }
}

void H5File::close() {
    if (!file_) {
        return;
    }
    quiet_errors();
    if (file_.reset() < 0) {
        throw_hdf5_error("cannot close", path_, "");
    }
}

void H5File::fail(const std::string& what, const std::string& object) const {
    throw_hdf5_error(what, path_, object);
}

void H5File::require_open(const std::string& object) const {
    quiet_errors();
    if (!file_) {
        throw_error("file is closed; cannot access", path_, object, "");
    }
}

// ---------------------------------------------------------------------------------------------
// Writing

void H5File::write_dataset(const std::string& path, hid_t file_type, hid_t mem_type,
                           std::size_t elem_size, const void* data, std::size_t rows,
                           std::size_t cols, int rank) {
    require_open(path);
    constexpr std::size_t kMax = std::numeric_limits<std::size_t>::max();
    if (cols != 0 && rows > kMax / cols) {
        throw_error("too many elements for dataset", path_, path, "");
    }
    const std::size_t count = rows * cols;
    if (count > kMax / elem_size) {
        throw_error("too many bytes for dataset", path_, path, "");
    }
    if (count != 0 && data == nullptr) {
        throw_error("null data for dataset", path_, path, "");
    }
    if (exists(path)) {
        throw_error("dataset already exists:", path_, path, "");
    }

    const hsize_t dims[2] = {rows, cols};
    // Rank 0 is a scalar dataset (one element).
    const H5Handle space(rank == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(rank, dims, nullptr),
                         H5Kind::dataspace);
    if (!space) {
        fail("cannot make the dataspace of", path);
    }
    const H5Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Kind::property_list);
    if (!lcpl || H5Pset_create_intermediate_group(lcpl.get(), 1) < 0) {
        fail("cannot make the link-creation property list of", path);
    }
    const H5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Kind::property_list);
    if (!dcpl) {
        fail("cannot make the dataset-creation property list of", path);
    }
    const std::size_t bytes = count * elem_size;
    if (bytes > kCompressThresholdBytes && deflate_available()) {
        const std::size_t row_bytes = cols * elem_size;
        const std::size_t chunk_rows = std::clamp<std::size_t>(kChunkBytes / row_bytes, 1, rows);
        const hsize_t chunk[2] = {chunk_rows, cols};
        if (H5Pset_chunk(dcpl.get(), rank, chunk) < 0) {
            fail("cannot set chunking of", path);
        }
        if (H5Zfilter_avail(H5Z_FILTER_SHUFFLE) > 0 && H5Pset_shuffle(dcpl.get()) < 0) {
            fail("cannot set the shuffle filter of", path);
        }
        if (H5Pset_deflate(dcpl.get(), kDeflateLevel) < 0) {
            fail("cannot set the deflate filter of", path);
        }
    }
    const H5Handle dset(H5Dcreate2(file_.get(), path.c_str(), file_type, space.get(), lcpl.get(),
                                   dcpl.get(), H5P_DEFAULT),
                        H5Kind::dataset);
    if (!dset) {
        fail("cannot create dataset", path);
    }
    if (count != 0 && H5Dwrite(dset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
        fail("cannot write dataset", path);
    }
}

void H5File::write_scalar(const std::string& path, double v) {
    write_dataset(path, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double), &v, 1, 1, 0);
}

void H5File::write_rows(const std::string& path, const std::int64_t* data, std::size_t rows,
                        std::size_t cols) {
    write_dataset(path, H5T_STD_I64LE, H5T_NATIVE_INT64, sizeof(std::int64_t), data, rows, cols, 2);
}

void H5File::write(const std::string& path, const std::vector<double>& v) {
    write_dataset(path, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double), v.data(), v.size(), 1,
                  1);
}

void H5File::write(const std::string& path, const std::vector<std::int64_t>& v) {
    write_dataset(path, H5T_STD_I64LE, H5T_NATIVE_INT64, sizeof(std::int64_t), v.data(), v.size(),
                  1, 1);
}

void H5File::write(const std::string& path, const std::vector<std::int32_t>& v) {
    write_dataset(path, H5T_STD_I32LE, H5T_NATIVE_INT32, sizeof(std::int32_t), v.data(), v.size(),
                  1, 1);
}

void H5File::write(const std::string& path, const std::vector<std::uint8_t>& v) {
    write_dataset(path, H5T_STD_U8LE, H5T_NATIVE_UINT8, sizeof(std::uint8_t), v.data(), v.size(), 1,
                  1);
}

void H5File::write_rows(const std::string& path, const double* data, std::size_t rows,
                        std::size_t cols) {
    write_dataset(path, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, sizeof(double), data, rows, cols, 2);
}

H5Handle H5File::open_object(const std::string& object_path, const char* what) {
    require_open(object_path);
    H5Handle obj(H5Oopen(file_.get(), object_path.c_str(), H5P_DEFAULT), H5Kind::object);
    if (!obj) {
        fail(what, object_path);
    }
    return obj;
}

void H5File::write_attribute(const std::string& object_path, const std::string& name,
                             const std::string& value) {
    const std::string label = attribute_label(object_path, name);
    require_open(label);
    if (value.find('\0') != std::string::npos) {
        throw_error("string contains a NUL character; cannot write", path_, label, "");
    }
    const H5Handle obj = open_object(object_path, "cannot open object");
    const htri_t found = H5Aexists(obj.get(), name.c_str());
    if (found < 0 || (found > 0 && H5Adelete(obj.get(), name.c_str()) < 0)) {
        fail("cannot replace", label);
    }
    const H5Handle type(H5Tcopy(H5T_C_S1), H5Kind::datatype);
    if (!type || H5Tset_size(type.get(), H5T_VARIABLE) < 0 ||
        H5Tset_cset(type.get(), H5T_CSET_UTF8) < 0) {
        fail("cannot make the string type of", label);
    }
    const H5Handle space(H5Screate(H5S_SCALAR), H5Kind::dataspace);
    const H5Handle attr(
        H5Acreate2(obj.get(), name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
        H5Kind::attribute);
    if (!space || !attr) {
        fail("cannot create", label);
    }
    const char* p = value.c_str();
    if (H5Awrite(attr.get(), type.get(), static_cast<const void*>(&p)) < 0) {
        fail("cannot write", label);
    }
}

void H5File::write_attribute(const std::string& object_path, const std::string& name,
                             double value) {
    write_scalar_attribute(object_path, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value);
}

void H5File::write_attribute(const std::string& object_path, const std::string& name,
                             std::int64_t value) {
    write_scalar_attribute(object_path, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &value);
}

void H5File::write_scalar_attribute(const std::string& object_path, const std::string& name,
                                    hid_t file_type, hid_t memory_type, const void* value) {
    const std::string label = attribute_label(object_path, name);
    require_open(label);
    const H5Handle obj = open_object(object_path, "cannot open object");
    const htri_t found = H5Aexists(obj.get(), name.c_str());
    if (found < 0 || (found > 0 && H5Adelete(obj.get(), name.c_str()) < 0)) {
        fail("cannot replace", label);
    }
    const H5Handle space(H5Screate(H5S_SCALAR), H5Kind::dataspace);
    const H5Handle attr(
        H5Acreate2(obj.get(), name.c_str(), file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
        H5Kind::attribute);
    if (!space || !attr) {
        fail("cannot create", label);
    }
    if (H5Awrite(attr.get(), memory_type, value) < 0) {
        fail("cannot write", label);
    }
}

// ---------------------------------------------------------------------------------------------
// Reading

std::size_t H5File::open_dataset(const std::string& path, H5Handle& dataset, bool integer_only) {
    require_open(path);
    dataset = H5Handle(H5Dopen2(file_.get(), path.c_str(), H5P_DEFAULT), H5Kind::dataset);
    if (!dataset) {
        fail("cannot open dataset", path);
    }
    const H5Handle type(H5Dget_type(dataset.get()), H5Kind::datatype);
    if (!type) {
        fail("cannot get the type of dataset", path);
    }
    const H5T_class_t cls = H5Tget_class(type.get());
    const bool ok = cls == H5T_INTEGER || (!integer_only && cls == H5T_FLOAT);
    if (!ok) {
        throw_error(integer_only ? "not an integer dataset:" : "not a numeric dataset:", path_,
                    path, "");
    }
    const H5Handle space(H5Dget_space(dataset.get()), H5Kind::dataspace);
    const hssize_t n = space ? H5Sget_simple_extent_npoints(space.get()) : -1;
    if (n < 0) {
        fail("cannot get the size of dataset", path);
    }
    return static_cast<std::size_t>(n);
}

void H5File::read_all(const std::string& path, const H5Handle& dataset, hid_t mem_type, void* out) {
    if (H5Dread(dataset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0) {
        fail("cannot read dataset", path);
    }
}

std::vector<double> H5File::read_doubles(const std::string& path) {
    H5Handle dset;
    std::vector<double> out(open_dataset(path, dset, false));
    if (!out.empty()) {
        read_all(path, dset, H5T_NATIVE_DOUBLE, out.data());
    }
    return out;
}

std::vector<std::int64_t> H5File::read_int64(const std::string& path) {
    H5Handle dset;
    std::vector<std::int64_t> out(open_dataset(path, dset, true));
    if (!out.empty()) {
        read_all(path, dset, H5T_NATIVE_INT64, out.data());
    }
    return out;
}

std::vector<std::size_t> H5File::shape(const std::string& path) {
    require_open(path);
    const H5Handle dset(H5Dopen2(file_.get(), path.c_str(), H5P_DEFAULT), H5Kind::dataset);
    if (!dset) {
        fail("cannot open dataset", path);
    }
    const H5Handle space(H5Dget_space(dset.get()), H5Kind::dataspace);
    const int rank = space ? H5Sget_simple_extent_ndims(space.get()) : -1;
    if (rank < 0) {
        fail("cannot get the shape of dataset", path);
    }
    std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
    if (rank > 0 && H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0) {
        fail("cannot get the shape of dataset", path);
    }
    return {dims.begin(), dims.end()};
}

H5Handle H5File::open_attribute(const std::string& object_path, const std::string& name) {
    const H5Handle obj = open_object(object_path, "cannot open object");
    H5Handle attr(H5Aopen(obj.get(), name.c_str(), H5P_DEFAULT), H5Kind::attribute);
    if (!attr) {
        fail("cannot open", attribute_label(object_path, name));
    }
    return attr;
}

std::string H5File::read_string_attribute(const std::string& object_path, const std::string& name) {
    const std::string label = attribute_label(object_path, name);
    const H5Handle attr = open_attribute(object_path, name);
    const H5Handle type(H5Aget_type(attr.get()), H5Kind::datatype);
    const H5Handle space(H5Aget_space(attr.get()), H5Kind::dataspace);
    if (!type || !space) {
        fail("cannot inspect", label);
    }
    if (H5Tget_class(type.get()) != H5T_STRING) {
        throw_error("not a string attribute:", path_, label, "");
    }
    if (H5Sget_simple_extent_npoints(space.get()) != 1) {
        throw_error("not a single-string attribute:", path_, label, "");
    }
    const H5T_cset_t cset = H5Tget_cset(type.get());
    const htri_t variable = H5Tis_variable_str(type.get());
    if (variable < 0 || cset < 0) {
        fail("cannot inspect", label);
    }
    const H5Handle mem(H5Tcopy(H5T_C_S1), H5Kind::datatype);
    if (!mem || H5Tset_cset(mem.get(), cset) < 0) {
        fail("cannot make the memory type for", label);
    }
    if (variable > 0) {
        if (H5Tset_size(mem.get(), H5T_VARIABLE) < 0) {
            fail("cannot make the memory type for", label);
        }
        char* buf = nullptr;
        if (H5Aread(attr.get(), mem.get(), static_cast<void*>(&buf)) < 0) {
            fail("cannot read", label);
        }
        std::string out = buf != nullptr ? std::string(buf) : std::string();
#if H5_VERSION_GE(1, 12, 0)
        H5Treclaim(mem.get(), space.get(), H5P_DEFAULT, static_cast<void*>(&buf));
#else
        H5Dvlen_reclaim(mem.get(), space.get(), H5P_DEFAULT, static_cast<void*>(&buf));
#endif
        return out;
    }
    // Fixed length: read into one more byte, null-terminated, whatever the stored padding.
    const std::size_t size = H5Tget_size(type.get());
    if (size == 0 || H5Tset_size(mem.get(), size + 1) < 0 ||
        H5Tset_strpad(mem.get(), H5T_STR_NULLTERM) < 0) {
        fail("cannot make the memory type for", label);
    }
    std::vector<char> buf(size + 1, '\0');
    if (H5Aread(attr.get(), mem.get(), buf.data()) < 0) {
        fail("cannot read", label);
    }
    return std::string(buf.data());
}

double H5File::read_double_attribute(const std::string& object_path, const std::string& name) {
    const std::string label = attribute_label(object_path, name);
    const H5Handle attr = open_attribute(object_path, name);
    const H5Handle type(H5Aget_type(attr.get()), H5Kind::datatype);
    const H5Handle space(H5Aget_space(attr.get()), H5Kind::dataspace);
    if (!type || !space) {
        fail("cannot inspect", label);
    }
    const H5T_class_t cls = H5Tget_class(type.get());
    if (cls != H5T_FLOAT && cls != H5T_INTEGER) {
        throw_error("not a numeric attribute:", path_, label, "");
    }
    if (H5Sget_simple_extent_npoints(space.get()) != 1) {
        throw_error("not a single-number attribute:", path_, label, "");
    }
    double value = 0.0;
    if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
        fail("cannot read", label);
    }
    return value;
}

std::int64_t H5File::read_int64_attribute(const std::string& object_path, const std::string& name) {
    const std::string label = attribute_label(object_path, name);
    const H5Handle attr = open_attribute(object_path, name);
    const H5Handle type(H5Aget_type(attr.get()), H5Kind::datatype);
    const H5Handle space(H5Aget_space(attr.get()), H5Kind::dataspace);
    if (!type || !space) {
        fail("cannot inspect", label);
    }
    if (H5Tget_class(type.get()) != H5T_INTEGER) {
        throw_error("not an integer attribute:", path_, label, "");
    }
    if (H5Sget_simple_extent_npoints(space.get()) != 1) {
        throw_error("not a single-number attribute:", path_, label, "");
    }
    std::int64_t value = 0;
    if (H5Aread(attr.get(), H5T_NATIVE_INT64, &value) < 0) {
        fail("cannot read", label);
    }
    return value;
}

bool H5File::exists(const std::string& path) {
    require_open(path);
    if (path.empty()) {
        return false;
    }
    // H5Lexists needs every intermediate link to exist, so walk the path one component at a time.
    std::string prefix;
    std::size_t pos = 0;
    while (pos < path.size()) {
        const std::size_t next = std::min(path.find('/', pos), path.size());
        if (next > pos) {
            prefix += '/';
            prefix.append(path, pos, next - pos);
            if (H5Lexists(file_.get(), prefix.c_str(), H5P_DEFAULT) <= 0 ||
                H5Oexists_by_name(file_.get(), prefix.c_str(), H5P_DEFAULT) <= 0) {
                H5Eclear2(H5E_DEFAULT); // e.g. a component is a dataset, not a group
                return false;
            }
        }
        pos = next + 1;
    }
    return true;
}

// ---------------------------------------------------------------------------------------------

void write_file_atomically(const std::string& path, const std::function<void(H5File&)>& fill) {
    const std::string tmp = path + ".tmp";
    try {
        {
            H5File file = H5File::create(tmp);
            fill(file);
            file.close();
        }
        fsync_path(tmp, false);
        if (std::rename(tmp.c_str(), path.c_str()) != 0) {
            throw_errno_error("cannot rename '" + tmp + "' to", path, errno);
        }
    } catch (...) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        throw;
    }
    // Make the rename durable. The file itself is complete, so this is best effort.
    try {
        const std::filesystem::path parent = std::filesystem::path(path).parent_path();
        fsync_path(parent.empty() ? std::string(".") : parent.string(), true);
    } catch (const H5Error&) {
    }
}

} // namespace dem::server
