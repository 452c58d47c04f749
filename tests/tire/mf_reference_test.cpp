// Magic Formula against MFeval.jl reference vectors for the Chrono sedan
// PAC2002 tire (tests/tire/data/mfevaljl_*.csv, copied from
// ../shared/data/reference with their source lines). Evaluated as the
// reference was: no limit checks, alpha* = tan(alpha), gamma* = sin(gamma),
// no turn slip, and MFeval's cos(alpha*) in Dr.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tire/magic_formula.hpp"

namespace griplab {
namespace {

const std::string kData = std::string(GRIPLAB_SOURCE_DIR) + "/tests/tire/data/";
const std::string kTire = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/Sedan_Pac02Tire_for_vectors.tir";

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::size_t col(const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return i;
    ADD_FAILURE() << "no column " << name;
    return 0;
  }
};

Table read_csv(const std::string& path) {
  Table t;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (t.header.empty()) t.header = cells;
    else t.rows.push_back(cells);
  }
  return t;
}

MagicFormula reference_model() {
  MfOptions o;
  o.limit_checks = false;
  o.alpha_star_tan = true;
  o.gamma_star_sin = true;
  o.dr_cos_alpha_star = true;
  return MagicFormula(load_tir_file(kTire), o);
}

// The tolerance: 1e-6 relative or 1e-3 absolute (N, N m, N/rad).
void expect_close(double got, double ref, const std::string& what) {
  const double tol = std::max(1e-6 * std::abs(ref), 1e-3);
  EXPECT_NEAR(got, ref, tol) << what;
}

void check_table(const Table& t, const MagicFormula& mf, bool with_stiffness) {
  const std::size_t cfz = t.col("fz"), ck = t.col("kappa"), ca = t.col("alpha"), cg = t.col("gamma"), cv = t.col("vx");
  const std::size_t cFx = t.col("Fx"), cFy = t.col("Fy"), cMz = t.col("Mz");
  ASSERT_GT(t.rows.size(), 30u);
  for (std::size_t i = 0; i < t.rows.size(); ++i) {
    const auto& r = t.rows[i];
    const double fz = std::stod(r[cfz]), k = std::stod(r[ck]), a = std::stod(r[ca]), g = std::stod(r[cg]), vx = std::stod(r[cv]);
    const auto out = mf.eval_d(fz, k, a, g, vx);
    const std::string at = "row " + std::to_string(i) + " (fz " + r[cfz] + ", kappa " + r[ck] + ", alpha " + r[ca] + ", gamma " + r[cg] + ")";
    expect_close(out.fx, std::stod(r[cFx]), "Fx " + at);
    expect_close(out.fy, std::stod(r[cFy]), "Fy " + at);
    expect_close(out.mz, std::stod(r[cMz]), "Mz " + at);
    if (with_stiffness) {
      const auto ch = mf.characteristics(fz, g);
      expect_close(ch.kxk, std::stod(r[t.col("Kxk")]), "Kxk " + at);
      expect_close(ch.kya, std::stod(r[t.col("Kya")]), "Kya " + at);
      EXPECT_NEAR(ch.mux, std::stod(r[t.col("mux")]), 1e-9) << "mux " << at;
      EXPECT_NEAR(ch.muy, std::stod(r[t.col("muy")]), 1e-9) << "muy " << at;
    }
  }
}

TEST(MagicFormulaReference, PureSlipSweepsMatchMfeval) {
  check_table(read_csv(kData + "mfevaljl_Sedan_Pac02Tire_sweeps.csv"), reference_model(), false);
}

TEST(MagicFormulaReference, RandomCombinedPointsMatchMfeval) {
  check_table(read_csv(kData + "mfevaljl_Sedan_Pac02Tire_random.csv"), reference_model(), true);
}

// The constants the sweep file states in its header (Fz = Fz0', Vx = LONGVL).
TEST(MagicFormulaReference, SweepConstantsMatchMfeval) {
  const MagicFormula mf = reference_model();
  const double fz = mf.fz_nominal();
  EXPECT_NEAR(fz, 3928.5, 1e-9);
  expect_close(mf.kxk(fz), 87617.33550000002, "Kxk");
  expect_close(mf.kya(fz), -68865.379508043, "Kya");
  const auto ch = mf.characteristics(fz);
  EXPECT_NEAR(ch.mux, 1.1739, 1e-12);
  EXPECT_NEAR(ch.muy, 1.0489, 1e-12);
  EXPECT_NEAR(mf.effective_rolling_radius(fz, 16.6 / 0.336), 0.33637681089149135, 1e-12);
}

// With the book's cos(alpha) in Dr (the default), only the residual moment
// changes, and by the factor cos(alpha)/cos(tan alpha) of its camber-free part.
TEST(MagicFormulaReference, BookDrDiffersOnlyInResidualMoment) {
  const MagicFormula ref = reference_model();
  MfOptions o = ref.options();
  o.dr_cos_alpha_star = false;
  const MagicFormula book(ref.file(), o);
  for (double a : {0.0, 0.05, -0.1, 0.2}) {
    const auto r1 = ref.eval_d(4000.0, 0.0, a, 0.0, 16.6);
    const auto r2 = book.eval_d(4000.0, 0.0, a, 0.0, 16.6);
    EXPECT_DOUBLE_EQ(r1.fx, r2.fx);
    EXPECT_DOUBLE_EQ(r1.fy, r2.fy);
    if (a == 0.0) {
      EXPECT_DOUBLE_EQ(r1.mz, r2.mz);
    } else {
      EXPECT_NE(r1.mz, r2.mz);
    }
    EXPECT_LT(std::abs(r1.mz - r2.mz), 0.02 * std::abs(r1.mz) + 0.05);
  }
}

}  // namespace
}  // namespace griplab
