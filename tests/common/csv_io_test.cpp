// CSV reading (header, numbers, errors naming file:line:col and the column,
// comments, CRLF, empty cells only when asked), the writer's bit-exact
// shortest round trip, and atomic writes that leave no temporary file.
#include "common/csv_io.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/error.hpp"
#include "tests/common/test_util.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

using test::input_error;

std::uint64_t bits(double d) {
  std::uint64_t u;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

class CsvFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("griplab_csv_test_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::vector<std::string> listing() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir_)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }
  static std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  fs::path dir_;
};

TEST(CsvRead, HeaderAndNumbers) {
  CsvTable t = parse_csv("t,vx_true, fx_fl_true\n0,27.5,-1e3\n0.001,+27.4,  2.5e-1 \n", "s.csv");
  ASSERT_EQ(t.header, (std::vector<std::string>{"t", "vx_true", "fx_fl_true"}));
  ASSERT_EQ(t.rows(), 2u);
  EXPECT_EQ(t.col("t")[1], 0.001);
  EXPECT_EQ(t.col("vx_true")[0], 27.5);
  EXPECT_EQ(t.col("vx_true")[1], 27.4);
  EXPECT_EQ(t.col("fx_fl_true")[0], -1000.0);
  EXPECT_EQ(t.col("fx_fl_true")[1], 0.25);
  EXPECT_EQ(t.find("vx_true"), 1);
  EXPECT_EQ(t.find("nope"), -1);
  EXPECT_EQ(input_error([&] { t.col("vy_true"); }), "s.csv: missing required column 'vy_true'");
  // nan and infinities as the writer writes them.
  CsvTable n = parse_csv("a,b,c\nnan,inf,-inf\n", "n.csv");
  EXPECT_TRUE(std::isnan(n.col("a")[0]));
  EXPECT_EQ(n.col("b")[0], std::numeric_limits<double>::infinity());
  EXPECT_EQ(n.col("c")[0], -std::numeric_limits<double>::infinity());
  // A header alone is an empty table; no trailing newline is fine.
  EXPECT_EQ(parse_csv("a,b", "h.csv").rows(), 0u);
  EXPECT_EQ(parse_csv("a,b\n1,2", "h.csv").col("b")[0], 2.0);
}

TEST(CsvRead, NonNumberNamesFileLineColumnAndColumnName) {
  // The bad cell starts at column 9 of line 3.
  EXPECT_EQ(input_error([] { parse_csv("t,ax,ay\n0,1,2\n0.1,0.5,x1\n", "log.csv"); }),
            "log.csv:3:9: expected a number in column 'ay', got 'x1'");
  EXPECT_EQ(input_error([] { parse_csv("t,ax\n0,1.5e\n", "log.csv"); }), "log.csv:2:3: expected a number in column 'ax', got '1.5e'");
  EXPECT_EQ(input_error([] { parse_csv("t,ax\n0,1..5\n", "log.csv"); }), "log.csv:2:3: expected a number in column 'ax', got '1..5'");
  EXPECT_EQ(input_error([] { parse_csv("t,ax\n0,0x10\n", "log.csv"); }), "log.csv:2:3: expected a number in column 'ax', got '0x10'");
  EXPECT_EQ(input_error([] { parse_csv("t,ax\n0,1 2\n", "log.csv"); }), "log.csv:2:3: expected a number in column 'ax', got '1 2'");
}

TEST(CsvRead, WrongFieldCount) {
  EXPECT_EQ(input_error([] { parse_csv("t,ax\n0,1\n0.1,2,3\n", "log.csv"); }), "log.csv:3: expected 2 fields, got 3");
  EXPECT_EQ(input_error([] { parse_csv("t,ax,ay\n0,1\n", "log.csv"); }), "log.csv:2: expected 3 fields, got 2");
}

TEST(CsvRead, EmptyCellsOnlyWhenAsked) {
  const std::string text = "t,vx\n0,\n0.1,3\n";
  EXPECT_EQ(input_error([&] { parse_csv(text, "e.csv"); }), "e.csv:2:3: empty value in column 'vx', expected a number");
  CsvReadOptions opt;
  opt.allow_empty_cells = true;
  CsvTable t = parse_csv(text, "e.csv", opt);
  ASSERT_EQ(t.rows(), 2u);
  EXPECT_TRUE(std::isnan(t.col("vx")[0]));
  EXPECT_EQ(t.col("vx")[1], 3.0);
  EXPECT_EQ(input_error([&] { parse_csv("t, ,b\n", "e.csv"); }), "e.csv:1:3: empty column name in header");
  EXPECT_EQ(input_error([&] { parse_csv("t,a,a\n", "e.csv"); }), "e.csv:1:5: duplicate column 'a'");
}

TEST(CsvRead, CommentAndBlankLinesKeepLineNumbers) {
  const std::string text = "# made by a test\nt,a\n\n# a comment\n0,1\n0.1,bad\n";
  EXPECT_EQ(input_error([&] { parse_csv(text, "c.csv"); }), "c.csv:6:5: expected a number in column 'a', got 'bad'");
  CsvTable t = parse_csv("# c\nt,a\n# c\n0,1\n\n1,2\n", "c.csv");
  EXPECT_EQ(t.rows(), 2u);
  EXPECT_EQ(t.col("a")[1], 2.0);
  CsvReadOptions opt;
  opt.comment = '%';
  EXPECT_EQ(parse_csv("% c\nt\n5\n", "c.csv", opt).col("t")[0], 5.0);
}

TEST(CsvRead, CrlfLineEnds) {
  CsvTable t = parse_csv("t,a\r\n0,1.5\r\n1,2.5\r\n", "w.csv");
  ASSERT_EQ(t.header, (std::vector<std::string>{"t", "a"}));  // no '\r' in the last name
  EXPECT_EQ(t.col("a")[1], 2.5);
  EXPECT_EQ(input_error([] { parse_csv("t,a\r\n0,z\r\n", "w.csv"); }), "w.csv:2:3: expected a number in column 'a', got 'z'");
}

TEST_F(CsvFiles, ReadFileAndMissingFile) {
  const fs::path p = dir_ / "x.csv";
  std::ofstream(p) << "t,a\n0,1\n";
  EXPECT_EQ(read_csv(p.string()).col("a")[0], 1.0);
  EXPECT_EQ(read_csv(p.string()).file, p.string());
  const std::string missing = (dir_ / "none.csv").string();
  EXPECT_EQ(input_error([&] { read_csv(missing); }), missing + ": cannot open file");
  std::ofstream(dir_ / "empty.csv") << "";
  EXPECT_EQ(input_error([&] { read_csv((dir_ / "empty.csv").string()); }), (dir_ / "empty.csv").string() + ": empty file, expected a header row");
}

// The shortest printf %g rendering of `v` that reads back to exactly `v`.
std::string shortest_g(double v) {
  char buf[512];
  for (int p = 1; p <= 17; ++p) {
    std::snprintf(buf, sizeof buf, "%.*g", p, v);
    if (bits(std::strtod(buf, nullptr)) == bits(v)) return buf;
  }
  return buf;
}

TEST(CsvWrite, RoundTripIsBitExactAndShortest) {
  std::mt19937_64 rng(20261212);
  std::vector<double> values = {0.0, -0.0, 1.0, -1.0, 0.1, 1.0 / 3.0, 2.0 / 3.0, 1e-300, 5e-324 /* smallest subnormal */,
                                std::numeric_limits<double>::min(), std::numeric_limits<double>::max(),
                                -std::numeric_limits<double>::max(), std::numeric_limits<double>::epsilon(),
                                std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(), 27.77777777777778,
                                123456789012345678.0, 9007199254740993.0};
  std::uniform_real_distribution<double> u(-1e4, 1e4);
  for (int i = 0; i < 3000; ++i) {
    // Raw bit patterns cover every exponent; uniform values the usual magnitudes.
    std::uint64_t b = rng();
    double d;
    std::memcpy(&d, &b, sizeof d);
    if (!std::isnan(d)) values.push_back(d);
    values.push_back(u(rng));
  }
  if (values.size() % 2) values.pop_back();
  CsvWriter w({"a", "b"});
  w.reserve_rows(values.size() / 2);
  for (std::size_t i = 0; i < values.size(); i += 2) w.row(&values[i], 2);
  CsvTable t = parse_csv(w.text(), "mem.csv");
  ASSERT_EQ(t.rows(), values.size() / 2);
  for (std::size_t i = 0; i < values.size(); ++i) {
    const double back = t.columns[i % 2][i / 2];
    ASSERT_EQ(bits(back), bits(values[i])) << "value " << i << " = " << values[i];
  }
  // Shortest: never longer than the shortest %g text that reads back exactly
  // (it may be shorter: "-20406860228545048" beats "-2.040686022854505e+16").
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    std::string s;
    append_number(s, v);
    const std::string g = shortest_g(v);
    ASSERT_LE(s.size(), g.size()) << s << " is longer than " << g;
  }
  std::string s;
  append_number(s, 0.1);
  EXPECT_EQ(s, "0.1");
  s.clear();
  append_number(s, std::nan(""));
  EXPECT_EQ(s, "nan");
}

TEST(CsvWrite, HeaderRowAndNanCells) {
  CsvWriter w({"t", "mu_fl_est"});
  EXPECT_EQ(w.columns(), 2u);
  w.row({0.0, std::nan("")});
  w.row({0.5, 0.25});
  EXPECT_EQ(w.text(), "t,mu_fl_est\n0,nan\n0.5,0.25\n");
  CsvTable t = parse_csv(w.text(), "w.csv");
  EXPECT_TRUE(std::isnan(t.col("mu_fl_est")[0]));
  EXPECT_THROW(w.row({1.0}), std::logic_error);
}

TEST_F(CsvFiles, AtomicWriteLeavesNoTemporaryFile) {
  const fs::path p = dir_ / "signals.csv";
  CsvWriter w({"t", "x"});
  w.row({0.0, 1.0});
  w.write(p.string());
  EXPECT_EQ(listing(), (std::vector<std::string>{"signals.csv"}));
  EXPECT_EQ(slurp(p), "t,x\n0,1\n");
  // Overwriting replaces the content whole.
  write_file_atomic(p.string(), "replaced");
  EXPECT_EQ(slurp(p), "replaced");
  EXPECT_EQ(listing(), (std::vector<std::string>{"signals.csv"}));
  // A directory that does not exist: an error, and nothing left behind.
  EXPECT_THROW(write_file_atomic((dir_ / "no" / "f.csv").string(), "x"), std::runtime_error);
  EXPECT_EQ(listing(), (std::vector<std::string>{"signals.csv"}));
}

TEST_F(CsvFiles, ConcurrentWritersOfOnePathNeverMix) {
  // Threads of one process (compare --jobs) writing the same file: every write
  // succeeds and the file is always exactly one writer's content.
  const fs::path p = dir_ / "metrics.json";
  const int kThreads = 4, kWrites = 40;
  std::vector<std::string> contents;
  for (int i = 0; i < kThreads; ++i) contents.push_back(std::string(200000, static_cast<char>('a' + i)));
  std::vector<int> failures(kThreads, 0);
  std::vector<std::thread> th;
  for (int i = 0; i < kThreads; ++i)
    th.emplace_back([&, i] {
      for (int k = 0; k < kWrites; ++k) {
        try {
          write_file_atomic(p.string(), contents[i]);
        } catch (const std::exception&) {
          ++failures[i];
        }
      }
    });
  for (auto& t : th) t.join();
  for (int i = 0; i < kThreads; ++i) EXPECT_EQ(failures[i], 0) << "thread " << i;
  const std::string got = slurp(p);
  EXPECT_NE(std::find(contents.begin(), contents.end(), got), contents.end()) << "mixed content";
  EXPECT_EQ(listing(), (std::vector<std::string>{"metrics.json"}));
}

}  // namespace
}  // namespace griplab
