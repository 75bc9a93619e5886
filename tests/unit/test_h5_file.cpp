#include "server/h5/h5_file.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using dem::server::H5Error;
using dem::server::H5File;
using dem::server::H5Handle;
using dem::server::H5Kind;
using dem::server::write_file_atomically;

namespace {

class H5FileTest : public ::testing::Test {
protected:
    void SetUp() override {
        std::string tmpl = (fs::temp_directory_path() / "test_h5_file_XXXXXX").string();
        ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
        dir_ = tmpl;
    }
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }
    std::string file(const std::string& name) const { return (dir_ / name).string(); }

    fs::path dir_;
};

// Layout of a dataset, read with the C API directly.
H5D_layout_t layout_of(const std::string& path, const std::string& dataset) {
    H5Handle f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Kind::file);
    H5Handle d(H5Dopen2(f.get(), dataset.c_str(), H5P_DEFAULT), H5Kind::dataset);
    H5Handle p(H5Dget_create_plist(d.get()), H5Kind::property_list);
    return H5Pget_layout(p.get());
}

// (class, size, signed) of a dataset's stored type.
struct TypeInfo {
    H5T_class_t cls;
    std::size_t size;
    H5T_sign_t sign;
};
TypeInfo type_of(const std::string& path, const std::string& dataset) {
    H5Handle f(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Kind::file);
    H5Handle d(H5Dopen2(f.get(), dataset.c_str(), H5P_DEFAULT), H5Kind::dataset);
    H5Handle t(H5Dget_type(d.get()), H5Kind::datatype);
    const H5T_class_t cls = H5Tget_class(t.get());
    return {cls, H5Tget_size(t.get()), cls == H5T_INTEGER ? H5Tget_sign(t.get()) : H5T_SGN_ERROR};
}

} // namespace

TEST_F(H5FileTest, RoundTripsEachType) {
    const std::string path = file("types.h5");
    const std::vector<double> d{0.0, -1.5, 3.25, 1e300, -1e-300};
    const std::vector<std::int64_t> i64{0, -1, 42, INT64_MAX, INT64_MIN};
    const std::vector<std::int32_t> i32{0, -7, 123456, INT32_MAX, INT32_MIN};
    const std::vector<std::uint8_t> u8{0, 1, 127, 128, 255};
    {
        H5File f = H5File::create(path);
        f.write("/d", d);
        f.write("/i64", i64);
        f.write("/i32", i32);
        f.write("/u8", u8);
        f.close();
        f.close(); // idempotent
    }
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_doubles("/d"), d);
    EXPECT_EQ(f.read_int64("/i64"), i64);
    EXPECT_EQ(f.read_int64("/i32"), std::vector<std::int64_t>(i32.begin(), i32.end()));
    EXPECT_EQ(f.read_int64("/u8"), std::vector<std::int64_t>(u8.begin(), u8.end()));
    EXPECT_EQ(f.read_doubles("/i32"), std::vector<double>(i32.begin(), i32.end()));
    for (const char* name : {"/d", "/i64", "/i32", "/u8"}) {
        EXPECT_EQ(f.shape(name), std::vector<std::size_t>{5}) << name;
    }
    f.close();

    const TypeInfo td = type_of(path, "/d");
    EXPECT_EQ(td.cls, H5T_FLOAT);
    EXPECT_EQ(td.size, 8u);
    const TypeInfo t64 = type_of(path, "/i64");
    EXPECT_EQ(t64.size, 8u);
    EXPECT_EQ(t64.sign, H5T_SGN_2);
    const TypeInfo t32 = type_of(path, "/i32");
    EXPECT_EQ(t32.size, 4u);
    EXPECT_EQ(t32.sign, H5T_SGN_2);
    const TypeInfo tu8 = type_of(path, "/u8");
    EXPECT_EQ(tu8.size, 1u);
    EXPECT_EQ(tu8.sign, H5T_SGN_NONE);
    EXPECT_EQ(layout_of(path, "/d"), H5D_CONTIGUOUS);
}

TEST_F(H5FileTest, ReadInt64RejectsFloatingPoint) {
    const std::string path = file("float.h5");
    H5File f = H5File::create(path);
    f.write("/d", std::vector<double>{1.5});
    EXPECT_THROW(f.read_int64("/d"), H5Error);
}

TEST_F(H5FileTest, EmptyDatasets) {
    const std::string path = file("empty.h5");
    {
        H5File f = H5File::create(path);
        f.write("/d", std::vector<double>{});
        f.write("/i64", std::vector<std::int64_t>{});
        f.write("/i32", std::vector<std::int32_t>{});
        f.write("/u8", std::vector<std::uint8_t>{});
        f.write_rows("/contacts/point", static_cast<const double*>(nullptr), 0, 3);
    }
    H5File f = H5File::open_read(path);
    EXPECT_TRUE(f.read_doubles("/d").empty());
    EXPECT_TRUE(f.read_int64("/i64").empty());
    EXPECT_TRUE(f.read_int64("/i32").empty());
    EXPECT_TRUE(f.read_int64("/u8").empty());
    EXPECT_EQ(f.shape("/d"), std::vector<std::size_t>{0});
    EXPECT_EQ(f.shape("/u8"), std::vector<std::size_t>{0});
    EXPECT_EQ(f.shape("/contacts/point"), (std::vector<std::size_t>{0, 3}));
    EXPECT_TRUE(f.read_doubles("/contacts/point").empty());
}

TEST_F(H5FileTest, LargeCompressibleDatasetIsChunkedAndSmaller) {
    const std::string path = file("large.h5");
    const std::size_t n = 1'000'000;
    std::vector<double> v(n);
    for (std::size_t k = 0; k < n; ++k) {
        v[k] = static_cast<double>(k % 1000) * 0.5; // highly compressible
    }
    {
        H5File f = H5File::create(path);
        f.write("/series/time", v);
    }
    const auto raw_bytes = static_cast<std::uintmax_t>(n * sizeof(double));
    EXPECT_LT(fs::file_size(path), raw_bytes / 4);
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.shape("/series/time"), std::vector<std::size_t>{n});
    EXPECT_EQ(f.read_doubles("/series/time"), v);
    f.close();
    if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) {
        EXPECT_EQ(layout_of(path, "/series/time"), H5D_CHUNKED);
    }
}

TEST_F(H5FileTest, LargeIncompressibleDatasetRoundTrips) {
    const std::string path = file("random.h5");
    std::mt19937_64 rng(12345);
    std::uniform_real_distribution<double> dist(-1.0, 1.0);
    std::vector<double> v(300'001);
    for (auto& x : v) {
        x = dist(rng);
    }
    std::vector<std::int64_t> ids(100'003);
    for (std::size_t k = 0; k < ids.size(); ++k) {
        ids[k] = static_cast<std::int64_t>(k) * 7 - 3;
    }
    {
        H5File f = H5File::create(path);
        f.write("/a/random", v);
        f.write("/a/ids", ids);
    }
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_doubles("/a/random"), v);
    EXPECT_EQ(f.read_int64("/a/ids"), ids);
}

TEST_F(H5FileTest, RowsShapeAndOrder) {
    const std::string path = file("rows.h5");
    const std::size_t rows = 4;
    std::vector<double> data(rows * 3);
    for (std::size_t k = 0; k < data.size(); ++k) {
        data[k] = static_cast<double>(k);
    }
    // Large N x 3 too, so that a chunked 2-D dataset is exercised.
    const std::size_t big_rows = 50'000;
    std::vector<double> big(big_rows * 3);
    for (std::size_t k = 0; k < big.size(); ++k) {
        big[k] = std::sin(static_cast<double>(k));
    }
    {
        H5File f = H5File::create(path);
        f.write_rows("/particles/final/position", data.data(), rows, 3);
        f.write_rows("/particles/final/velocity", big.data(), big_rows, 3);
    }
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.shape("/particles/final/position"), (std::vector<std::size_t>{4, 3}));
    EXPECT_EQ(f.read_doubles("/particles/final/position"), data);
    EXPECT_EQ(f.shape("/particles/final/velocity"), (std::vector<std::size_t>{big_rows, 3}));
    EXPECT_EQ(f.read_doubles("/particles/final/velocity"), big);
}

TEST_F(H5FileTest, NestedGroupsAreCreated) {
    const std::string path = file("nested.h5");
    H5File f = H5File::create(path);
    f.write("/analysis/neighbours/r", std::vector<double>{0.1, 0.2});
    f.write("/analysis/neighbours/initial", std::vector<double>{1.0, 2.0});
    f.write("series/step", std::vector<std::int64_t>{0, 10}); // relative to the root
    EXPECT_TRUE(f.exists("/"));
    EXPECT_TRUE(f.exists("/analysis"));
    EXPECT_TRUE(f.exists("/analysis/neighbours"));
    EXPECT_TRUE(f.exists("/analysis/neighbours/r"));
    EXPECT_TRUE(f.exists("/series/step"));
    EXPECT_FALSE(f.exists("/analysis/rdf"));
    EXPECT_FALSE(f.exists("/missing/deeper/still"));
    EXPECT_FALSE(f.exists("/analysis/neighbours/r/inside_a_dataset"));
    EXPECT_FALSE(f.exists(""));
    // A dataset cannot be written twice.
    EXPECT_THROW(f.write("/analysis/neighbours/r", std::vector<double>{}), H5Error);
    f.close();

    H5File g = H5File::open_read(path);
    EXPECT_EQ(g.read_doubles("/analysis/neighbours/initial"), (std::vector<double>{1.0, 2.0}));
    EXPECT_EQ(g.read_int64("/series/step"), (std::vector<std::int64_t>{0, 10}));
}

TEST_F(H5FileTest, StringDoubleAndIntegerAttributes) {
    const std::string path = file("attrs.h5");
    const std::string spec =
        R"({"particles": {"count": 1000, "diameter": 0.001}, "name": "caf\u00e9 \"run\"",)"
        "\n"
        R"( "utf8": "Å∂ß", "list": [1, 2.5e-3, null, true]})";
    const std::string long_text(200'000, 'x'); // larger than the 64 KiB compact-attribute limit
    {
        H5File f = H5File::create(path);
        f.write("/series/time", std::vector<double>{0.0, 1.0});
        f.write_attribute("/", "spec", spec);
        f.write_attribute("/", "engine_version", std::string("0.1.0"));
        f.write_attribute("/", "empty", std::string());
        f.write_attribute("/", "long", long_text);
        f.write_attribute("/", "wall_time_s", 12.5);
        f.write_attribute("/series", "dt", 1e-6);
        f.write_attribute("/", "threads", std::int64_t{16});
        f.write_attribute("/", "big", std::int64_t{-(std::int64_t{1} << 62)});
        f.write_attribute("/series/time", "units", std::string("s"));
        f.write_attribute("/", "engine_version", std::string("0.2.0")); // replaces
        EXPECT_THROW(f.write_attribute("/", "nul", std::string("a\0b", 3)), H5Error);
        EXPECT_THROW(f.write_attribute("/nowhere", "x", 1.0), H5Error);
    }
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_string_attribute("/", "spec"), spec);
    EXPECT_EQ(f.read_string_attribute("/", "engine_version"), "0.2.0");
    EXPECT_EQ(f.read_string_attribute("/", "empty"), "");
    EXPECT_EQ(f.read_string_attribute("/", "long"), long_text);
    EXPECT_EQ(f.read_string_attribute("/series/time", "units"), "s");
    EXPECT_DOUBLE_EQ(f.read_double_attribute("/", "wall_time_s"), 12.5);
    EXPECT_DOUBLE_EQ(f.read_double_attribute("/series", "dt"), 1e-6);
    EXPECT_THROW(f.read_string_attribute("/", "wall_time_s"), H5Error);
    EXPECT_THROW(f.read_double_attribute("/", "spec"), H5Error);
    EXPECT_EQ(f.read_int64_attribute("/", "threads"), 16);
    EXPECT_EQ(f.read_int64_attribute("/", "big"), -(std::int64_t{1} << 62));
    EXPECT_DOUBLE_EQ(f.read_double_attribute("/", "threads"), 16.0);
    EXPECT_THROW(f.read_int64_attribute("/", "wall_time_s"), H5Error);
    EXPECT_THROW(f.read_int64_attribute("/", "spec"), H5Error);
    try {
        f.read_string_attribute("/", "no_such_attribute");
        FAIL() << "expected H5Error";
    } catch (const H5Error& e) {
        EXPECT_NE(std::string(e.what()).find("no_such_attribute"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST_F(H5FileTest, ReadsFixedLengthStringAttribute) {
    const std::string path = file("fixed.h5");
    {
        H5File f = H5File::create(path);
        f.write("/x", std::vector<double>{1.0});
    }
    {
        // Written with the C API: a fixed-length, null-padded string of exactly its length.
        const std::string value = "fixed text";
        H5Handle file(H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT), H5Kind::file);
        ASSERT_TRUE(file.valid());
        H5Handle type(H5Tcopy(H5T_C_S1), H5Kind::datatype);
        H5Tset_size(type.get(), value.size());
        H5Tset_strpad(type.get(), H5T_STR_NULLPAD);
        H5Handle space(H5Screate(H5S_SCALAR), H5Kind::dataspace);
        H5Handle attr(
            H5Acreate2(file.get(), "label", type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
            H5Kind::attribute);
        ASSERT_TRUE(attr.valid());
        ASSERT_GE(H5Awrite(attr.get(), type.get(), value.data()), 0);
    }
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_string_attribute("/", "label"), "fixed text");
}

TEST_F(H5FileTest, AtomicWriteLeavesNoTmp) {
    const std::string path = file("result.h5");
    // A stale .tmp from an earlier crash is replaced.
    { H5File stale = H5File::create(path + ".tmp"); }
    write_file_atomically(path, [](H5File& f) {
        f.write("/particles/id", std::vector<std::int64_t>{1, 2, 3});
        f.write_attribute("/", "spec", std::string("{}"));
    });
    EXPECT_TRUE(fs::exists(path));
    EXPECT_FALSE(fs::exists(path + ".tmp"));
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_int64("/particles/id"), (std::vector<std::int64_t>{1, 2, 3}));
    EXPECT_EQ(f.read_string_attribute("/", "spec"), "{}");
}

TEST_F(H5FileTest, AtomicWriteExceptionLeavesNothing) {
    const std::string path = file("result.h5");
    EXPECT_THROW(write_file_atomically(path,
                                       [](H5File& f) {
                                           f.write("/a", std::vector<double>(100'000, 1.0));
                                           throw std::runtime_error("boom");
                                       }),
                 std::runtime_error);
    EXPECT_FALSE(fs::exists(path));
    EXPECT_FALSE(fs::exists(path + ".tmp"));

    // An HDF5 failure inside fill propagates as H5Error, also leaving nothing.
    EXPECT_THROW(write_file_atomically(path,
                                       [](H5File& f) {
                                           f.write("/a", std::vector<double>{1.0});
                                           f.write("/a", std::vector<double>{2.0});
                                       }),
                 H5Error);
    EXPECT_FALSE(fs::exists(path));
    EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST_F(H5FileTest, AtomicWriteFailureKeepsExistingFile) {
    const std::string path = file("result.h5");
    write_file_atomically(path, [](H5File& f) { f.write("/v", std::vector<double>{1.0}); });
    EXPECT_THROW(write_file_atomically(path,
                                       [](H5File& f) {
                                           f.write("/v", std::vector<double>{2.0});
                                           throw std::runtime_error("boom");
                                       }),
                 std::runtime_error);
    EXPECT_FALSE(fs::exists(path + ".tmp"));
    H5File f = H5File::open_read(path);
    EXPECT_EQ(f.read_doubles("/v"), std::vector<double>{1.0});
}

TEST_F(H5FileTest, OpeningMissingFileThrowsNamingPath) {
    const std::string path = file("does_not_exist.h5");
    try {
        H5File f = H5File::open_read(path);
        FAIL() << "expected H5Error";
    } catch (const H5Error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        EXPECT_EQ(e.file(), path);
    }
    EXPECT_THROW(H5File::create(file("no_such_dir/x.h5")), H5Error);
}

TEST_F(H5FileTest, ErrorsNameFileAndObject) {
    const std::string path = file("errors.h5");
    H5File f = H5File::create(path);
    f.write("/series/time", std::vector<double>{1.0});
    try {
        f.read_doubles("/series/missing");
        FAIL() << "expected H5Error";
    } catch (const H5Error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find(path), std::string::npos) << what;
        EXPECT_NE(what.find("/series/missing"), std::string::npos) << what;
        EXPECT_EQ(e.object(), "/series/missing");
    }
    EXPECT_THROW(f.shape("/nope"), H5Error);
}

TEST_F(H5FileTest, MoveAndClose) {
    const std::string path = file("move.h5");
    H5File a = H5File::create(path);
    a.write("/x", std::vector<double>{1.0, 2.0});
    H5File b = std::move(a);
    EXPECT_TRUE(b.is_open());
    b.write("/y", std::vector<double>{3.0});
    H5File c = H5File::create(file("other.h5"));
    c = std::move(b); // closes other.h5, takes over move.h5
    EXPECT_EQ(c.read_doubles("/y"), std::vector<double>{3.0});
    c.close();
    EXPECT_FALSE(c.is_open());
    EXPECT_THROW(c.write("/z", std::vector<double>{}), H5Error);
    EXPECT_THROW(c.exists("/x"), H5Error);
    c.close(); // idempotent

    H5File r = H5File::open_read(path);
    EXPECT_EQ(r.read_doubles("/x"), (std::vector<double>{1.0, 2.0}));
    EXPECT_THROW(r.write("/w", std::vector<double>{1.0}), H5Error); // read-only
    H5File o = H5File::open_read(file("other.h5"));
    EXPECT_TRUE(o.exists("/"));
}
