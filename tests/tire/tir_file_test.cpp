// The .tir reader: every shipped file loads with the right version and side;
// defaults (missing coefficient 0, scaling factor 1); bad inputs give the
// exact one-line message "file:line: what".
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>

#include "common/error.hpp"
#include "tire/tir_file.hpp"

namespace griplab {
namespace {

const std::string kTires = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/";

std::string read(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string error_of(const std::string& text, const std::string& origin = "bad.tir") {
  try {
    parse_tir_text(text, origin);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// A minimal valid file, to which each bad-input test adds one defect.
const std::string kMinimal =
    "[MODEL]\n"                 // 1
    "FITTYP = 61\n"             // 2
    "LONGVL = 16.7 $ speed\n"   // 3
    "[DIMENSION]\n"             // 4
    "UNLOADED_RADIUS = 0.3\n"   // 5
    "[VERTICAL]\n"              // 6
    "FNOMIN = 4000\n"           // 7
    "[LONGITUDINAL_COEFFICIENTS]\n"  // 8
    "PCX1 = 1.6\n"              // 9
    "PDX1 = 1.0\n"              // 10
    "PKX1 = 20\n"               // 11
    "[LATERAL_COEFFICIENTS]\n"  // 12
    "PCY1 = 1.3\n"              // 13
    "PDY1 = 0.9\n"              // 14
    "PKY1 = -15\n";             // 15

struct Expected {
  const char* file;
  int fittyp;
  bool left;
};

TEST(TirFile, EveryShippedFileLoads) {
  const Expected files[] = {
      {"Chrono_Sedan_Pac02Tire.tir", 6, true},        {"MFevaljl_MagicFormula52_Parameters.tir", 6, true},
      {"MFevaljl_MagicFormula61_Parameters.tir", 61, false}, {"MFevaljl_MagicFormula62_Parameters.tir", 62, false},
      {"PacejkaBook_Defaults.tir", 61, true},          {"Sedan_Pac02Tire_for_vectors.tir", 6, true},
      {"TNO_car205_60R15.tir", 62, true},              {"reference_tire_tvd3.tir", 61, true},
  };
  for (const auto& e : files) {
    const TirFile t = load_tir_file(kTires + e.file);
    EXPECT_EQ(t.fittyp, e.fittyp) << e.file;
    EXPECT_EQ(t.tyreside_left, e.left) << e.file;
    EXPECT_GT(t.FNOMIN, 0.0) << e.file;
    EXPECT_GT(t.UNLOADED_RADIUS, 0.1) << e.file;
    EXPECT_LT(t.UNLOADED_RADIUS, 0.6) << e.file;
    // No model key is reported as unused, and no key twice.
    for (const auto& k : t.unused_keys) {
      EXPECT_EQ(std::count(tir_model_keys().begin(), tir_model_keys().end(), k), 0) << k;
      EXPECT_EQ(std::count(t.unused_keys.begin(), t.unused_keys.end(), k), 1) << k;
    }
  }
}

TEST(TirFile, ChronoPac2002ValuesSectionsAndDefaults) {
  const TirFile t = load_tir_file(kTires + "Chrono_Sedan_Pac02Tire.tir");
  EXPECT_EQ(t.property_file_format, "PAC2002");  // no FITTYP: version from the format
  EXPECT_DOUBLE_EQ(t.FNOMIN, 4850.0);
  EXPECT_DOUBLE_EQ(t.LONGVL, 16.6);
  EXPECT_DOUBLE_EQ(t.PDX1, 1.1739);
  EXPECT_DOUBLE_EQ(t.LFZO, 0.81);
  EXPECT_DOUBLE_EQ(t.VERTICAL_STIFFNESS, 280835.2941);  // after the [SHAPE] table
  EXPECT_DOUBLE_EQ(t.FZMAX, 10125.0);
  // Missing coefficients are 0, missing scaling factors 1 (LMUV 0), Q_RE0 1.
  EXPECT_FALSE(t.has("RBX1"));
  EXPECT_EQ(t.RBX1, 0.0);
  EXPECT_EQ(t.QSX1, 0.0);
  EXPECT_FALSE(t.has("LKYC"));
  EXPECT_EQ(t.LKYC, 1.0);
  EXPECT_EQ(t.LMUV, 0.0);
  EXPECT_EQ(t.Q_RE0, 1.0);
  EXPECT_EQ(t.PKY4, 2.0);  // the fixed factor of the MF 5.2 cornering stiffness
  // Keys of the file the model does not read are listed, not fatal.
  EXPECT_NE(std::find(t.unused_keys.begin(), t.unused_keys.end(), "USE_MODE"), t.unused_keys.end());
  EXPECT_NE(std::find(t.unused_keys.begin(), t.unused_keys.end(), "MESSAGES"), t.unused_keys.end());
}

TEST(TirFile, MinimalParsesAndGetSetByName) {
  TirFile t = parse_tir_text(kMinimal, "min.tir");
  EXPECT_EQ(t.fittyp, 61);
  EXPECT_DOUBLE_EQ(t.get("PKY1"), -15.0);
  t.set("PDX1", 1.25);
  EXPECT_DOUBLE_EQ(t.PDX1, 1.25);
  EXPECT_THROW(t.get("NOT_A_KEY"), InputError);
}

TEST(TirFile, NumbersCommentsAndQuotes) {
  const TirFile t = parse_tir_text(kMinimal +
                                       "PEX1 = 1.5D-01 ! Fortran exponent\n"
                                       "! a comment line with = sign\n"
                                       "$ another\n"
                                       "TYRESIDE = 'Right' $ quoted, mixed case\n"
                                       "FUNCTION_NAME = 'lib::TYR815 $ not a comment'\n"
                                       "[SHAPE]\n{radial width}\n 1.0 0.0\n 0.9 1.0\n",
                                   "ok.tir");
  EXPECT_DOUBLE_EQ(t.PEX1, 0.15);
  EXPECT_FALSE(t.tyreside_left);
  EXPECT_NE(std::find(t.unused_keys.begin(), t.unused_keys.end(), "FUNCTION_NAME"), t.unused_keys.end());
}

TEST(TirFile, TruncatedFile) {
  const std::string full = read(kTires + "Chrono_Sedan_Pac02Tire.tir");
  // Cut before the lateral coefficients: a required key is missing; the
  // message names the last line read.
  const std::string cut = full.substr(0, full.find("[LATERAL_COEFFICIENTS]"));
  const long lines = std::count(cut.begin(), cut.end(), '\n');
  EXPECT_EQ(error_of(cut, "cut.tir"),
            "cut.tir:" + std::to_string(lines) + ": missing required key PCY1 (truncated file?)");
  // Cut inside a line: "KEY =" with nothing after it.
  EXPECT_EQ(error_of(kMinimal + "PDY2 =", "cut.tir"), "cut.tir:16: PDY2: missing value");
  // Cut inside a key name.
  EXPECT_EQ(error_of(kMinimal + "PDY", "cut.tir"), "cut.tir:16: malformed line 'PDY' (expected KEY = VALUE)");
}

TEST(TirFile, BadInputsGiveFileLineWhat) {
  EXPECT_EQ(error_of(kMinimal + "PDX2 = abc\n"), "bad.tir:16: PDX2: expected a number, got 'abc'");
  EXPECT_EQ(error_of(kMinimal + "PDX2 = 1.0.0\n"), "bad.tir:16: PDX2: expected a number, got '1.0.0'");
  EXPECT_EQ(error_of(kMinimal + "PDX2 0.1\n"), "bad.tir:16: malformed line 'PDX2 0.1' (expected KEY = VALUE)");
  EXPECT_EQ(error_of(kMinimal + "[ALIGNING\n"), "bad.tir:16: malformed section header '[ALIGNING' (expected [NAME])");
  EXPECT_EQ(error_of(kMinimal + "TYRESIDE = 'LEFT\n"), "bad.tir:16: unterminated quoted string");
  EXPECT_EQ(error_of(kMinimal + "TYRESIDE = 'UP'\n"), "bad.tir:16: TYRESIDE: expected 'LEFT' or 'RIGHT', got 'UP'");
  EXPECT_EQ(error_of(kMinimal + "PDX1 = 1.1\n"), "bad.tir:16: PDX1: given twice (first at line 10)");
  EXPECT_EQ(error_of(kMinimal + "P DX2 = 1\n"), "bad.tir:16: malformed key 'P DX2' (expected KEY = VALUE)");
  EXPECT_EQ(error_of("[UNITS]\nLENGTH = 'mm'\n" + kMinimal),
            "bad.tir:2: LENGTH: unsupported unit 'mm' (GripLab reads SI .tir files: meter, newton, radian, kg, second)");
  std::string v5 = kMinimal;
  v5.replace(v5.find("FITTYP = 61"), 11, "FITTYP = 5");
  EXPECT_EQ(error_of(v5), "bad.tir:2: FITTYP: unsupported Magic Formula version 5 (expected 6, 21, 61 or 62)");
  std::string neg = kMinimal;
  neg.replace(neg.find("FNOMIN = 4000"), 13, "FNOMIN = -4000");
  EXPECT_EQ(error_of(neg), "bad.tir:7: FNOMIN: expected a positive number, got -4000");
  std::string nofit = kMinimal;
  nofit.replace(nofit.find("FITTYP = 61"), 11, "X_KEY = 1");
  EXPECT_EQ(error_of(nofit),
            "bad.tir:15: FITTYP missing and PROPERTY_FILE_FORMAT '' names no Magic Formula version (expected FITTYP = 6, 21, 61 or 62)");
  try {
    load_tir_file("/nonexistent/x.tir");
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/x.tir: cannot open tire property file");
  }
}

TEST(TirFile, ReplaceValuesKeepsTheRest) {
  const std::string base = read(kTires + "TNO_car205_60R15.tir");
  const std::string out = replace_tir_values(base, {{"PDX1", 1.5}, {"pky1", -20.25}, {"QTZ9", 3.0}});
  const TirFile a = parse_tir_text(base, "a.tir");
  const TirFile b = parse_tir_text(out, "b.tir");
  EXPECT_DOUBLE_EQ(b.PDX1, 1.5);
  EXPECT_DOUBLE_EQ(b.PKY1, -20.25);
  for (const auto& k : tir_model_keys()) {
    if (k != "PDX1" && k != "PKY1") {
      EXPECT_EQ(a.get(k), b.get(k)) << k;
    }
  }
  EXPECT_NE(out.find("$Longitudinal friction Mux at Fznom"), std::string::npos);  // comment kept
  EXPECT_NE(out.find("QTZ9 = 3"), std::string::npos);                                // new key appended
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), std::count(base.begin(), base.end(), '\n') + 1);
}

}  // namespace
}  // namespace griplab
