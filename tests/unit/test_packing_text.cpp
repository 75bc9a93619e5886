// The packing text format and the packing checks (proto/packing_text.hpp).
#include "proto/packing_text.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace dem::proto {
namespace {

using Vec = std::array<double, 3>;

// The PackingError a call throws (fails the test when it throws none).
template <typename F>
PackingError error_of(F&& f) {
    try {
        f();
    } catch (const PackingError& e) {
        return e;
    }
    ADD_FAILURE() << "no PackingError thrown";
    return PackingError(0, "<none>");
}

PackingError parse_error(std::string_view text, PackingLimits limits = {}) {
    return error_of([&] { parse_packing_text(text, limits); });
}

PackingError validate_error(const PackingData& p, double min_sep = 1e-6, PackingLimits limits = {},
                            const std::vector<std::size_t>* lines = nullptr) {
    return error_of([&] { validate_packing(p, min_sep, limits, lines); });
}

std::string shortest(double v) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

// ---------------------------------------------------------------------------------------------
// Parsing

TEST(PackingText, WhitespaceSeparated) {
    const auto p = parse_packing_text("1 2 3\n4\t5  6\n  -7.5e-1 +8 9.25  \n");
    ASSERT_EQ(p.positions.size(), 3u);
    EXPECT_EQ(p.positions[0], (Vec{1, 2, 3}));
    EXPECT_EQ(p.positions[1], (Vec{4, 5, 6}));
    EXPECT_EQ(p.positions[2], (Vec{-0.75, 8, 9.25}));
    EXPECT_TRUE(p.diameters.empty());
    EXPECT_EQ(p.lines, (std::vector<std::size_t>{1, 2, 3}));
}

TEST(PackingText, CommaSeparated) {
    const auto p = parse_packing_text("1,2,3,0.5\n4,5,6,0.75");
    ASSERT_EQ(p.positions.size(), 2u);
    EXPECT_EQ(p.positions[1], (Vec{4, 5, 6}));
    EXPECT_EQ(p.diameters, (std::vector<double>{0.5, 0.75}));
}

TEST(PackingText, MixedSeparatorsAndCrLf) {
    const auto p = parse_packing_text("1, 2 ,3\t, 4\r\n5 ,6,  7 8\r\n");
    ASSERT_EQ(p.positions.size(), 2u);
    EXPECT_EQ(p.positions[0], (Vec{1, 2, 3}));
    EXPECT_EQ(p.positions[1], (Vec{5, 6, 7}));
    EXPECT_EQ(p.diameters, (std::vector<double>{4, 8}));
}

TEST(PackingText, CommentsAndBlankLines) {
    const std::string text = "# units: mm\n"
                             "\n"
                             "   # indented comment\n"
                             "1 2 3 1 # trailing comment with 5 6 7 columns\n"
                             "\t\n"
                             "4 5 6 1#no space before it\n"
                             "# the end";
    const auto p = parse_packing_text(text);
    ASSERT_EQ(p.positions.size(), 2u);
    EXPECT_EQ(p.positions[1], (Vec{4, 5, 6}));
    EXPECT_EQ(p.diameters, (std::vector<double>{1, 1}));
    EXPECT_EQ(p.lines, (std::vector<std::size_t>{4, 6}));
}

TEST(PackingText, ByteOrderMarkSkipped) {
    const auto p = parse_packing_text("\xEF\xBB\xBF"
                                      "1 2 3\n");
    EXPECT_EQ(p.positions.at(0), (Vec{1, 2, 3}));
}

TEST(PackingText, ThreeAndFourColumns) {
    EXPECT_TRUE(parse_packing_text("0 0 0\n2 0 0\n").diameters.empty());
    EXPECT_EQ(parse_packing_text("0 0 0 1.5\n2 0 0 1\n").diameters.size(), 2u);
}

TEST(PackingText, ValuesRoundTripExactly) {
    const double tricky[] = {
        0.1,  1.0 / 3.0, -2.2250738585072014e-308, 1.7976931348623157e308, 123456789.123456789,
        -0.0, 5e-324};
    std::string text;
    for (double v : tricky) {
        text += shortest(v) + " " + shortest(-v) + " " + shortest(v * 0.5) + "\n";
    }
    const auto p = parse_packing_text(text);
    ASSERT_EQ(p.positions.size(), std::size(tricky));
    for (std::size_t i = 0; i < std::size(tricky); ++i) {
        EXPECT_EQ(p.positions[i][0], tricky[i]);
        EXPECT_EQ(p.positions[i][1], -tricky[i]);
        EXPECT_EQ(p.positions[i][2], tricky[i] * 0.5);
    }
}

// ---------------------------------------------------------------------------------------------
// Layouts: packing.columns, and the 4-column texts whose values show another layout.

TEST(PackingColumns, AGivenLayoutReadsItsColumns) {
    const ColumnLayout layout = parse_column_layout({"id", "x", "y", "z", "d"});
    const PackingData p = parse_packing_text("7 0.5 0 0 1.2\n8 2 0 0 1.1\n", {}, layout);
    ASSERT_EQ(p.positions.size(), 2u);
    EXPECT_EQ(p.positions[1][0], 2);
    EXPECT_EQ(p.diameters, (std::vector<double>{1.2, 1.1}));
    // Skipped columns are not read (labels are fine); the order of x, y, z is the layout's.
    const PackingData q =
        parse_packing_text("A1 3 2 1\nB2 6 5 4\n", {}, parse_column_layout({"_", "z", "y", "x"}));
    EXPECT_EQ(q.positions[0], (std::array<double, 3>{1, 2, 3}));
    EXPECT_TRUE(q.diameters.empty());
    // Every data line has the layout's count.
    const PackingError e =
        error_of([&] { parse_packing_text("1 0 0 0 1\n2 0 0 0\n", {}, layout); });
    EXPECT_EQ(std::string(e.what()), "line 2: 5 columns expected (packing.columns), got 4");
}

TEST(PackingColumns, LayoutNamesAreChecked) {
    const auto message = [](const std::vector<std::string>& names) {
        try {
            parse_column_layout(names);
        } catch (const std::invalid_argument& e) {
            return std::string(e.what());
        }
        return std::string("accepted");
    };
    EXPECT_EQ(message({"x", "y"}), "expected 3 to 16 column names, got 2");
    EXPECT_EQ(message({"x", "y", "w"}), "column 3 'w': the names are x, y, z, d, and _ or id to "
                                        "skip one");
    EXPECT_EQ(message({"x", "y", "x", "z"}), "'x' named twice");
    EXPECT_EQ(message({"id", "x", "y", "d"}), "no 'z' column");
    EXPECT_EQ(message({"x", "y", "z", "_", "_"}), "accepted");
}

TEST(PackingColumns, AnIdColumnIsNotReadAsX) {
    // "id x y z", read as "x y z d", would put the ids in x and z in the diameter.
    const PackingError e = parse_error("# id x y z\n1 0.5 0.5 0.7\n2 1.6 0.5 0.5\n3 2.7 0.5 0.6\n");
    EXPECT_EQ(e.line, 2u);
    const std::string what = e.what();
    EXPECT_NE(what.find("the first column counts 1 by 1 (1, 2, 3, ...)"), std::string::npos)
        << what;
    EXPECT_NE(what.find("[\"id\", \"x\", \"y\", \"z\"]"), std::string::npos) << what;
}

TEST(PackingColumns, AFourthColumnTooVariedForDiametersIsRefused) {
    // The z of a bed (0.5 to 20) as a diameter: a spread no bead set has.
    std::string text;
    for (int k = 0; k < 40; ++k) {
        text += std::to_string(0.1 * k) + " " + std::to_string(0.3 * (k % 7)) + " 0.5 " +
                std::to_string(0.5 + 0.5 * k) + "\n";
    }
    const std::string what = parse_error(text).what();
    EXPECT_NE(what.find("the fourth column varies too much for diameters (coefficient of "
                        "variation 0.56, above 0.5)"),
              std::string::npos)
        << what;
    EXPECT_NE(what.find("packing.columns"), std::string::npos) << what;
    // Real beads (2 % spread) and a binary mixture of 1 and 2 d pass.
    EXPECT_EQ(parse_packing_text("0 0 0 1.02\n2 0 0 0.98\n4 0 0 1.0\n").diameters.size(), 3u);
    EXPECT_EQ(parse_packing_text("0 0 0 1\n2 0 0 2\n4 0 0 1\n6 0 0 2\n").diameters.size(), 4u);
    // Three columns keep their meaning whatever the values (a row of spheres at x = 0, 1, 2).
    EXPECT_EQ(parse_packing_text("0 0 0\n1 0 0\n2 0 0\n").positions.size(), 3u);
}

// ---------------------------------------------------------------------------------------------
// Parse errors: the line number and the offending token are in the message.

struct ParseCase {
    const char* label;
    std::string text;
    std::size_t line;
    std::vector<std::string> in_message;
};

class PackingTextErrors : public ::testing::TestWithParam<ParseCase> {};

TEST_P(PackingTextErrors, NameLineAndToken) {
    const ParseCase& c = GetParam();
    const PackingError e = parse_error(c.text);
    EXPECT_EQ(e.line, c.line) << e.what();
    const std::string what = e.what();
    if (c.line != 0) {
        EXPECT_EQ(what.rfind("line " + std::to_string(c.line) + ": ", 0), 0u) << what;
    }
    for (const auto& s : c.in_message) {
        EXPECT_NE(what.find(s), std::string::npos) << "'" << s << "' not in: " << what;
    }
}

const std::string good3 = "0 0 0\n1 1 1\n2 2 2\n";

INSTANTIATE_TEST_SUITE_P(
    All, PackingTextErrors,
    ::testing::Values(
        ParseCase{"not_a_number", good3 + "# c\n1 2 abc\n", 5, {"column 3 'abc' is not a number"}},
        ParseCase{"trailing_garbage", "1 2 3\n1.5x 2 3\n", 2, {"column 1 '1.5x'"}},
        ParseCase{"header_line", "x y z d\n1 2 3 1\n", 1, {"'x' is not a number", "'#'"}},
        ParseCase{"double_sign", "1 2 3\n1 +-2 3\n", 2, {"'+-2' is not a number"}},
        ParseCase{"column_count_grows",
                  "# h\n\n\n0 0 0\n" + good3 + "1 2 3 4 5\n",
                  8,
                  {"3 columns expected (as on line 4), got 5"}},
        ParseCase{"column_count_shrinks",
                  "1 2 3 1\n1 2 3\n",
                  2,
                  {"4 columns expected (as on line 1), got 3"}},
        ParseCase{"too_few_columns", "# c\n1 2\n", 2, {"3 or 4 columns expected", "got 2"}},
        ParseCase{"too_many_columns", "1 2 3 4 5 6\n", 1, {"got 6"}},
        ParseCase{"negative_diameter",
                  "0 0 0 1\n1 1 1 1\n\n\n\n\n2 2 2 -0.5\n",
                  7,
                  {"diameter -0.5 must be positive"}},
        ParseCase{"zero_diameter", "0 0 0 0\n", 1, {"diameter 0 must be positive"}},
        ParseCase{"nan_coordinate", "0 0 0\n1 1 1\n\n\n\n\n\n\n1 2 nan\n", 9, {"z is nan"}},
        ParseCase{"inf_coordinate", "-inf 0 0\n", 1, {"x is -inf"}},
        ParseCase{"nan_diameter", "0 0 0 1\n1 1 1 NaN\n", 2, {"diameter is NaN"}},
        ParseCase{"out_of_range", "0 1e999 0\n", 1, {"column 2 '1e999' is out of range"}},
        ParseCase{"double_comma", "1,2,3\n1,,2,3\n", 2, {"empty column 2"}},
        ParseCase{"leading_comma", "1 2 3\n\n, 1 2 3\n", 3, {"empty column 1"}},
        ParseCase{"trailing_comma", "1,2,3,\n", 1, {"empty column 4"}},
        ParseCase{"control_byte_escaped", std::string("1 2 3\n1 2 \x01z\n"), 2, {"'\\x01z'"}},
        ParseCase{"empty_text", "", 0, {"empty packing: no sphere lines"}},
        ParseCase{"only_comments", "# a\n\n   \n# b\n", 0, {"empty packing: no sphere lines"}}),
    [](const auto& case_info) { return std::string(case_info.param.label); });

TEST(PackingText, SphereLimitStopsAtTheFirstSphereBeyondIt) {
    std::string text = "# header\n";
    for (int i = 0; i < 20; ++i) {
        text += std::to_string(2 * i) + " 0 0\n";
    }
    EXPECT_EQ(parse_packing_text(text, PackingLimits{20}).positions.size(), 20u);
    const PackingError e = parse_error(text, PackingLimits{19});
    EXPECT_EQ(e.line, 21u); // sphere 20 is on line 21
    EXPECT_NE(std::string(e.what()).find("sphere 20 exceeds the limit of 19 spheres"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("max_spheres"), std::string::npos);
}

TEST(PackingText, ReadFile) {
    const std::string path = ::testing::TempDir() + "/dem_packing_text_test.txt";
    {
        std::ofstream out(path);
        out << "# c\n1 2 3 1\n4 5 6 1\n";
    }
    const auto p = read_packing_file(path);
    EXPECT_EQ(p.positions.size(), 2u);
    EXPECT_EQ(p.lines, (std::vector<std::size_t>{2, 3}));
    std::remove(path.c_str());
    const PackingError e = error_of([&] { read_packing_file(path); });
    EXPECT_EQ(e.line, 0u);
    EXPECT_NE(std::string(e.what()).find("cannot read '" + path + "'"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// validate_packing

PackingData grid(int n, double spacing, bool with_diameters, double origin = 0) {
    PackingData p;
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            for (int k = 0; k < n; ++k) {
                p.positions.push_back(
                    {origin + i * spacing, origin + j * spacing, origin + k * spacing});
                if (with_diameters) {
                    p.diameters.push_back(1.0);
                }
            }
        }
    }
    return p;
}

TEST(ValidatePacking, AcceptsAGoodPacking) {
    EXPECT_NO_THROW(validate_packing(grid(10, 1.0, true), 1e-6, {}));
    EXPECT_NO_THROW(validate_packing(grid(10, 1.0, false), 1e-6, {}));
}

TEST(ValidatePacking, Empty) {
    const PackingError e = validate_error(PackingData{});
    EXPECT_EQ(std::string(e.what()), "empty packing: no spheres");
    EXPECT_EQ(e.line, 0u);
}

TEST(ValidatePacking, SphereLimit) {
    PackingData p = grid(3, 1.0, false); // 27 spheres
    EXPECT_NO_THROW(validate_packing(p, 1e-6, PackingLimits{27}));
    EXPECT_EQ(std::string(validate_error(p, 1e-6, PackingLimits{26}).what()),
              "27 spheres exceed the limit of 26 (limit max_spheres)");
}

TEST(ValidatePacking, DiameterCountMismatch) {
    PackingData p = grid(2, 1.0, true);
    p.diameters.pop_back();
    EXPECT_EQ(std::string(validate_error(p).what()), "7 diameters for 8 positions");
}

TEST(ValidatePacking, NonFiniteCoordinatesNameTheSphere) {
    PackingData p = grid(3, 1.0, true);
    p.positions[16][2] = std::numeric_limits<double>::quiet_NaN();
    PackingError e = validate_error(p);
    EXPECT_EQ(std::string(e.what()), "sphere 17: z is nan");
    EXPECT_EQ(e.line, 17u);

    p.positions[16][2] = 0;
    p.positions[3][0] = -std::numeric_limits<double>::infinity();
    EXPECT_EQ(std::string(validate_error(p).what()), "sphere 4: x is -inf");
}

TEST(ValidatePacking, BadDiameters) {
    PackingData p = grid(3, 1.0, true);
    p.diameters[6] = -0.5;
    EXPECT_EQ(std::string(validate_error(p).what()), "sphere 7: diameter -0.5 must be positive");
    p.diameters[6] = 0;
    EXPECT_EQ(std::string(validate_error(p).what()), "sphere 7: diameter 0 must be positive");
    p.diameters[6] = std::numeric_limits<double>::infinity();
    EXPECT_EQ(std::string(validate_error(p).what()), "sphere 7: diameter is inf");
}

TEST(ValidatePacking, SourceLinesNameTheLine) {
    PackingData p = grid(2, 1.0, true);
    p.diameters[5] = -2;
    std::vector<std::size_t> lines;
    for (std::size_t i = 0; i < p.positions.size(); ++i) {
        lines.push_back(10 + 3 * i);
    }
    EXPECT_EQ(std::string(validate_error(p, 1e-6, {}, &lines).what()),
              "line 25: diameter -2 must be positive");
    // The lines a parsed text carries are used when none are passed.
    p.lines = lines;
    EXPECT_EQ(std::string(validate_error(p).what()), "line 25: diameter -2 must be positive");
    // A source line map of the wrong size is a programming error.
    lines.pop_back();
    EXPECT_THROW(validate_packing(p, 1e-6, {}, &lines), std::invalid_argument);
}

TEST(ValidatePacking, CloseCentresFromText) {
    const std::string text = "0 0 0\n"
                             "# comment\n"
                             "5 5 5\n"
                             "1 0 0\n"
                             "2 0 0\n"
                             "\n"
                             "3 0 0\n"
                             "5 5 5.00000021\n";
    const PackingData p = parse_packing_text(text);
    const PackingError e = validate_error(p, 1e-6);
    EXPECT_EQ(std::string(e.what()), "lines 3 and 8: centres 2.1e-07 apart (closer than 1e-06)");
    EXPECT_EQ(e.line, 3u);
    EXPECT_EQ(e.other_line, 8u);
    // A threshold below their distance accepts them.
    EXPECT_NO_THROW(validate_packing(p, 2e-7, {}));
    // 0 disables the check.
    EXPECT_NO_THROW(validate_packing(p, 0, {}));
}

TEST(ValidatePacking, DuplicateCentresInArrays) {
    PackingData p = grid(4, 1.0, false);
    p.positions.push_back(p.positions[9]);
    const PackingError e = validate_error(p);
    EXPECT_EQ(std::string(e.what()), "spheres 10 and 65: centres 0 apart (closer than 1e-06)");
}

// Two centres 1e-9 apart on either side of x = 0 (and of y, z = 0): a cell boundary whatever
// the cell size, so the pair sits in different cells along one, two and three axes.
TEST(ValidatePacking, CloseCentresAcrossCellBoundaries) {
    const double h = 0.5e-9;
    const std::vector<std::pair<Vec, Vec>> pairs = {
        {{-h, 0.3, 0.3}, {h, 0.3, 0.3}}, {{0.3, -h, 0.3}, {0.3, h, 0.3}},
        {{0.3, 0.3, -h}, {0.3, 0.3, h}}, {{-h, -h, 0.3}, {h, h, 0.3}},
        {{-h, -h, -h}, {h, h, h}},       {{h, -h, h}, {-h, h, -h}},
    };
    for (double scale : {1.0, 1e3, 1e-3}) {
        for (double min_sep : {1e-6, 1e-8, 3.7e-9}) {
            for (const auto& [a, b] : pairs) {
                PackingData p = grid(3, 2.0, false, 1.0);
                p.positions.push_back({a[0] * scale, a[1] * scale, a[2] * scale});
                p.positions.push_back({b[0] * scale, b[1] * scale, b[2] * scale});
                const double dist = std::hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]) * scale;
                if (dist >= min_sep) {
                    EXPECT_NO_THROW(validate_packing(p, min_sep, {}));
                    continue;
                }
                const PackingError e = validate_error(p, min_sep);
                EXPECT_EQ(e.line, 28u) << "scale " << scale << " min_sep " << min_sep;
                EXPECT_EQ(e.other_line, 29u);
            }
        }
    }
}

// The hashed cell search against brute force, on clustered points near the threshold, at
// several coordinate offsets (cell boundaries land everywhere).
TEST(ValidatePacking, CloseCentreSearchMatchesBruteForce) {
    std::mt19937_64 rng(12345);
    std::uniform_real_distribution<double> unit(0, 1);
    int found = 0;
    for (int trial = 0; trial < 300; ++trial) {
        const double min_sep = 1e-3;
        const double offset = (unit(rng) - 0.5) * 1e4;
        const std::size_t n = 2 + static_cast<std::size_t>(unit(rng) * 60);
        const double box = min_sep * (1 + unit(rng) * 12);
        PackingData p;
        for (std::size_t i = 0; i < n; ++i) {
            p.positions.push_back(
                {offset + unit(rng) * box, -offset + unit(rng) * box, unit(rng) * box});
        }
        std::pair<std::size_t, std::size_t> expected{0, 0};
        for (std::size_t i = 0; i < n && expected.second == 0; ++i) {
            for (std::size_t j = i + 1; j < n; ++j) {
                const auto& a = p.positions[i];
                const auto& b = p.positions[j];
                const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
                if (dx * dx + dy * dy + dz * dz < min_sep * min_sep) {
                    expected = {i + 1, j + 1};
                    break;
                }
            }
        }
        if (expected.second == 0) {
            EXPECT_NO_THROW(validate_packing(p, min_sep, {})) << "trial " << trial;
        } else {
            ++found;
            const PackingError e = validate_error(p, min_sep);
            EXPECT_EQ(e.line, expected.first) << "trial " << trial;
            EXPECT_EQ(e.other_line, expected.second) << "trial " << trial;
        }
    }
    EXPECT_GT(found, 50); // both outcomes are exercised
    EXPECT_LT(found, 290);
}

TEST(ValidatePacking, HugeCoordinatesDoNotOverflowCells) {
    PackingData p;
    p.positions = {{1e300, -1e300, 0}, {-1e300, 1e300, 1e300}, {0, 0, 0}, {1, 0, 0}};
    EXPECT_NO_THROW(validate_packing(p, 1e-6, {}));
    p.positions.push_back({1e300, -1e300, 0});
    EXPECT_EQ(validate_error(p).other_line, 5u);
}

// ---------------------------------------------------------------------------------------------
// A tomography-sized packing: 36k spheres, values written as the shortest round-trip text.

struct Generated {
    std::string text;
    std::vector<Vec> positions;
    std::vector<double> diameters;
};

Generated random_packing(std::size_t n) {
    Generated g;
    std::mt19937_64 rng(36461);
    std::uniform_real_distribution<double> xy(-15.2, 15.2), z(0, 42.6), d(0.92, 1.08);
    g.text = "# synthetic: x y z d\n";
    for (std::size_t i = 0; i < n; ++i) {
        const Vec r{xy(rng), xy(rng), z(rng)};
        const double di = d(rng);
        g.positions.push_back(r);
        g.diameters.push_back(di);
        const char* sep = (i % 3 == 0) ? " " : (i % 3 == 1 ? ", " : "\t");
        g.text += shortest(r[0]) + sep + shortest(r[1]) + sep + shortest(r[2]) + sep +
                  shortest(di) + (i % 7 == 0 ? " # note\n" : "\n");
        if (i % 1000 == 0) {
            g.text += "\n# block\n";
        }
    }
    return g;
}

TEST(PackingText, LargePackingParsesAndRoundTrips) {
    const std::size_t n = 36461;
    const Generated g = random_packing(n);

    const auto t0 = std::chrono::steady_clock::now();
    const PackingData p = parse_packing_text(g.text);
    const auto t1 = std::chrono::steady_clock::now();
    // Random centres in a cylinder-sized box: no pair within 1e-6.
    validate_packing(p, 1e-6, {});
    const auto t2 = std::chrono::steady_clock::now();

    ASSERT_EQ(p.positions.size(), n);
    EXPECT_EQ(p.positions, g.positions);
    EXPECT_EQ(p.diameters, g.diameters);
    ASSERT_EQ(p.lines.size(), n);
    EXPECT_EQ(p.lines.front(), 2u);
    EXPECT_EQ(p.lines[1], 5u); // after the first "\n# block\n"

    const double parse_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    const double validate_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
    RecordProperty("parse_ms", std::to_string(parse_ms));
    RecordProperty("validate_ms", std::to_string(validate_ms));
}

// The close-centre search on a dense tomography-like packing (a jittered lattice at spacing 1
// with min_separation 1e-6) of 300k spheres: finds the one close pair (its time is recorded,
// not asserted; a quadratic search would make this test take minutes).
TEST(ValidatePacking, LinearOnLargePackings) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> jitter(-0.01, 0.01);
    PackingData p;
    const int n = 67; // 300763 spheres
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            for (int k = 0; k < n; ++k) {
                p.positions.push_back({i + jitter(rng), j + jitter(rng), k + jitter(rng)});
            }
        }
    }
    const auto t0 = std::chrono::steady_clock::now();
    validate_packing(p, 1e-6, {});
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    RecordProperty("validate_ms", std::to_string(ms));
    // The last sphere moved onto the first one is found.
    p.positions.back() = p.positions.front();
    EXPECT_EQ(validate_error(p).other_line, p.positions.size());
}

TEST(ResolveLengthUnit, GivenElseMeanDiameterElseOne) {
    PackingData p = grid(2, 1.0, false);
    EXPECT_EQ(resolve_length_unit(std::nullopt, p), 1.0);
    p.diameters = {1, 2, 3, 4, 1, 2, 3, 4};
    EXPECT_EQ(resolve_length_unit(std::nullopt, p), 2.5);
    EXPECT_EQ(resolve_length_unit(1.81, p), 1.81);
    EXPECT_THROW(resolve_length_unit(0.0, p), std::invalid_argument);
}

} // namespace
} // namespace dem::proto
