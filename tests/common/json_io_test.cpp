// JSON loading under the SPEC conventions: every bad input is an InputError
// whose one-line message names the file, the dotted key path or line:col,
// and what was expected.
#include "common/json_io.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "common/error.hpp"
#include "tests/common/test_util.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

using test::input_error;

bool one_line(const std::string& s) { return !s.empty() && s.find('\n') == std::string::npos && s.find('\r') == std::string::npos; }

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("griplab_json_test_" + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  }
  fs::path dir_;
};

TEST(JsonIo, SyntaxErrorGivesFileLineColumn) {
  // 'x' is on line 2, column 8.
  std::string m = input_error([] { parse_json_text("{\n  \"a\": x\n}", "s.json"); });
  EXPECT_EQ(m.rfind("s.json:2:8: invalid JSON: syntax error while parsing value - invalid literal", 0), 0u) << m;
  EXPECT_TRUE(one_line(m)) << m;
  // A trailing comma: the '}' at line 3, column 1.
  m = input_error([] { parse_json_text("{\n  \"a\": 1,\n}", "s.json"); });
  EXPECT_EQ(m, "s.json:3:1: invalid JSON: syntax error while parsing object key - unexpected '}'; expected string literal");
  // Text after the value.
  m = input_error([] { parse_json_text("{\"a\": 1}\n\n  ]", "s.json"); });
  EXPECT_EQ(m.rfind("s.json:3:3: invalid JSON: ", 0), 0u) << m;
}

TEST(JsonIo, NanAndInfinityAreRejected) {
  // JSON has no NaN literal: a syntax error at the N.
  std::string m = input_error([] { parse_json_text("{\"a\": NaN}", "n.json"); });
  EXPECT_EQ(m.rfind("n.json:1:7: invalid JSON: ", 0), 0u) << m;
  m = input_error([] { parse_json_text("{\"a\": Infinity}", "n.json"); });
  EXPECT_EQ(m.rfind("n.json:1:7: invalid JSON: ", 0), 0u) << m;
  // A literal beyond the double range is an input error with its position, not an internal failure.
  m = input_error([] { parse_json_text("{\n \"mass_kg\": 1e400\n}", "n.json"); });
  EXPECT_EQ(m, "n.json:2:13: invalid JSON: number out of range, expected a finite number, got 1e400");
  // A non-finite value put in by code (an override) is rejected by the reader.
  Json j = {{"a", std::numeric_limits<double>::infinity()}, {"b", std::nan("")}};
  JsonObject o(j, "n.json", "");
  EXPECT_EQ(input_error([&] { o.number("a"); }), "n.json: a: expected a finite number");
  EXPECT_EQ(input_error([&] { o.number("b"); }), "n.json: b: expected a finite number");
}

TEST_F(TempDir, EmptyAndMissingFiles) {
  const std::string empty = write("empty.json", "");
  EXPECT_EQ(input_error([&] { load_json_file(empty); }), empty + ": empty file, expected a JSON object");
  const std::string blank = write("blank.json", " \n\t\r\n");
  EXPECT_EQ(input_error([&] { load_json_file(blank); }), blank + ": empty file, expected a JSON object");
  const std::string missing = (dir_ / "nope.json").string();
  EXPECT_EQ(input_error([&] { load_json_file(missing); }), missing + ": cannot open file");
  const std::string bad = write("bad.json", "{\n\n   \"k\" 1}");
  EXPECT_EQ(input_error([&] { load_json_file(bad); }).rfind(bad + ":3:8: invalid JSON: ", 0), 0u);
  const std::string good = write("good.json", "{\"k\": [1, 2.5]}");
  EXPECT_EQ(load_json_file(good)["k"][1].get<double>(), 2.5);
}

TEST(JsonIo, UnknownKeyNamesFileAndDottedPath) {
  Json j = Json::parse(R"({"name": "x", "road": {"mu": 0.5, "patchs": [], "zeta": 1}, "typo_kph": 3})");
  JsonObject root(j, "scen.json", "");
  root.string("name");
  JsonObject road = root.object("road");
  EXPECT_EQ(road.number("mu"), 0.5);
  // Reported in key order; the first unread one.
  EXPECT_EQ(input_error([&] { road.finish(); }), "scen.json: road.patchs: unknown key");
  road.accept("patchs");
  EXPECT_EQ(input_error([&] { road.finish(); }), "scen.json: road.zeta: unknown key");
  EXPECT_EQ(input_error([&] { root.finish(); }), "scen.json: typo_kph: unknown key");
  // Optional keys that were asked for and absent, or present, are known.
  root.number_or("typo_kph", 0.0);
  EXPECT_EQ(input_error([&] { root.finish(); }), "");
  // Three levels deep.
  Json k = Json::parse(R"({"a": {"b": {"c": 1, "d": 2}}})");
  JsonObject ka(k, "k.json", "");
  JsonObject kb = ka.object("a").object("b");
  kb.number("c");
  EXPECT_EQ(input_error([&] { kb.finish(); }), "k.json: a.b.d: unknown key");
}

TEST(JsonIo, WrongTypeNamesKeyAndExpectedType) {
  Json j = Json::parse(R"({"m": "1093", "s": 3, "b": 1, "i": 2.5, "big": 3000000000, "arr": [1, "x"], "o": [1], "n": null,
                           "neg": -2, "zero": 0})");
  JsonObject o(j, "v.json", "");
  EXPECT_EQ(input_error([&] { o.number("m"); }), "v.json: m: expected a number, got a string");
  EXPECT_EQ(input_error([&] { o.positive("m"); }), "v.json: m: expected a number, got a string");
  EXPECT_EQ(input_error([&] { o.string("s"); }), "v.json: s: expected a string, got a number");
  EXPECT_EQ(input_error([&] { o.boolean_or("b", false); }), "v.json: b: expected a boolean, got a number");
  EXPECT_EQ(input_error([&] { o.integer_or("i", 0); }), "v.json: i: expected an integer, got 2.5");
  EXPECT_EQ(input_error([&] { o.integer_or("s", 0); }), "");
  EXPECT_EQ(o.integer_or("s", 0), 3);
  EXPECT_EQ(input_error([&] { o.integer_or("big", 0); }), "v.json: big: expected an integer between -2147483648 and 2147483647, got 3000000000");
  EXPECT_EQ(input_error([&] { o.numbers("arr"); }), "v.json: arr[1]: expected a number, got a string");
  EXPECT_EQ(input_error([&] { o.numbers("m"); }), "v.json: m: expected an array of numbers, got a string");
  EXPECT_EQ(input_error([&] { o.object("o"); }), "v.json: o: expected an object, got an array");
  EXPECT_EQ(input_error([&] { o.number("n"); }), "v.json: n: expected a number, got null");
  EXPECT_EQ(input_error([&] { o.positive("neg"); }), "v.json: neg: expected a positive number, got -2");
  EXPECT_EQ(input_error([&] { o.positive("zero"); }), "v.json: zero: expected a positive number, got 0");
  EXPECT_EQ(input_error([&] { o.nonnegative_or("neg", 1.0); }), "v.json: neg: expected a number >= 0, got -2");
  EXPECT_EQ(o.nonnegative_or("zero", 1.0), 0.0);
  EXPECT_EQ(input_error([&] { o.number("absent"); }), "v.json: absent: missing required key, expected a number");
  EXPECT_EQ(input_error([&] { o.string("absent"); }), "v.json: absent: missing required key, expected a string");
  EXPECT_EQ(input_error([&] { o.object("absent"); }), "v.json: absent: missing required key, expected an object");
  // Defaults for absent optional keys.
  EXPECT_EQ(o.number_or("absent2", 4.5), 4.5);
  EXPECT_EQ(o.positive_or("absent3", 2.0), 2.0);
  EXPECT_EQ(o.string_or("absent4", "d"), "d");
  EXPECT_TRUE(o.boolean_or("absent5", true));
  // Nested objects name their own path.
  Json n = Json::parse(R"({"maneuver": {"pressure_bar": "high"}})");
  JsonObject root(n, "s.json", "");
  JsonObject man = root.object("maneuver");
  EXPECT_EQ(input_error([&] { man.number("pressure_bar"); }), "s.json: maneuver.pressure_bar: expected a number, got a string");
}

TEST(JsonIo, TopLevelMustBeAnObject) {
  Json j = Json::parse("[1, 2]");
  EXPECT_EQ(input_error([&] { JsonObject o(j, "t.json", ""); }), "t.json: (top level): expected an object, got an array");
  Json s = Json::parse("\"x\"");
  EXPECT_EQ(input_error([&] { JsonObject o(s, "t.json", "road"); }), "t.json: road: expected an object, got a string");
}

TEST(JsonIo, ResolvePathIsRelativeToTheNamingFile) {
  EXPECT_EQ(resolve_path("/a/b/scen.json", "../v/sedan.json"), "/a/v/sedan.json");
  EXPECT_EQ(resolve_path("/a/b/scen.json", "/abs/x.tir"), "/abs/x.tir");
  EXPECT_EQ(resolve_path("/a/b/scen.json", "./t.tir"), "/a/b/t.tir");
  // A relative naming file resolves against the working directory, to an absolute path.
  EXPECT_TRUE(fs::path(resolve_path("rel/scen.json", "x.tir")).is_absolute());
  EXPECT_EQ(fs::path(resolve_path("rel/scen.json", "x.tir")), (fs::current_path() / "rel/x.tir").lexically_normal());
}

TEST(ErrorFormat, OneLineAndEmptyPartsLeftOut) {
  EXPECT_EQ(format_location("f.json", "a.b", "unknown key"), "f.json: a.b: unknown key");
  EXPECT_EQ(format_location("", "a", "m"), "a: m");
  EXPECT_EQ(format_location("f", "", "m"), "f: m");
  EXPECT_EQ(format_location("f", "k", "two\nlines\r\n"), "f: k: two lines  ");
  EXPECT_EQ(input_error([] { throw_input_error("f", "k", "bad"); }), "f: k: bad");
}

}  // namespace
}  // namespace griplab
