// Properties of the Magic Formula that hold for every .tir in data/tires:
// continuity, slope at the origin (AutoDiff = central differences = Kxk, Kya),
// the peak in closed form (D - SV), friction scaling, combined-slip
// reduction, zero load, mirroring, pressure dependence, Mx/My sanity.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "tire/magic_formula.hpp"

namespace griplab {
namespace {

using AD = Eigen::AutoDiffScalar<Eigen::Vector4d>;  // d/d(kappa, alpha, gamma, fz)

std::vector<std::string> tire_files() {
  std::vector<std::string> v;
  for (const auto& e : std::filesystem::directory_iterator(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires"))
    if (e.path().extension() == ".tir") v.push_back(e.path().filename().string());
  std::sort(v.begin(), v.end());
  return v;
}

class EveryTire : public ::testing::TestWithParam<std::string> {
 protected:
  EveryTire() : mf_(load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/" + GetParam())) {}
  const TirFile& p() const { return mf_.file(); }
  MagicFormula mf_;
};

TireOutput<AD> eval_ad(const MagicFormula& mf, double fz, double kappa, double alpha, double gamma, const RoadScale& road = {}) {
  TireInput<AD> in;
  in.kappa = AD(kappa, 4, 0);
  in.alpha = AD(alpha, 4, 1);
  in.gamma = AD(gamma, 4, 2);
  in.fz = AD(fz, 4, 3);
  in.vx = AD(mf.longvl());
  return mf.eval(in, road);
}

TEST(StiffnessForMu, SquareRootFamily) {
  EXPECT_DOUBLE_EQ(stiffness_for_mu(1.0), 1.0);
  EXPECT_DOUBLE_EQ(stiffness_for_mu(0.25), 0.5);
  EXPECT_DOUBLE_EQ(stiffness_for_mu(0.0), 0.0);
  EXPECT_DOUBLE_EQ(stiffness_for_mu(-1.0), 0.0);
  EXPECT_DOUBLE_EQ(road_for_mu(0.09).stiffness, 0.3);
  EXPECT_DOUBLE_EQ(road_for_mu(0.09).mu, 0.09);
}

// Neighbouring points of a fine sweep differ by no more than the local slope
// allows, |F(x+h) - F(x)| <= 1.1 h max|F'| at the two ends (+ 1e-9 Fz):
// no jumps (the sign switches in E, and the clamps, are continuous). F' is
// the AutoDiff derivative, so this also checks it along the whole range.
TEST_P(EveryTire, ContinuousOverTheSlipRange) {
  const double fz = mf_.fz_nominal();
  const double h = 2e-4, slack = 1e-9 * fz;
  auto bound = [&](double d0, double d1) { return 1.1 * h * std::max(std::abs(d0), std::abs(d1)) + slack; };
  for (double alpha : {0.0, 0.05, -0.1}) {
    auto prev = eval_ad(mf_, fz, -1.0, alpha, 0.02);
    for (double k = -1.0 + h; k <= 1.0; k += h) {
      const auto r = eval_ad(mf_, fz, k, alpha, 0.02);
      ASSERT_TRUE(std::isfinite(r.fx.value()) && std::isfinite(r.fy.value()));
      ASSERT_LE(std::abs(r.fx.value() - prev.fx.value()), bound(r.fx.derivatives()(0), prev.fx.derivatives()(0)))
          << "kappa " << k << " alpha " << alpha;
      ASSERT_LE(std::abs(r.fy.value() - prev.fy.value()), bound(r.fy.derivatives()(0), prev.fy.derivatives()(0)))
          << "kappa " << k << " alpha " << alpha;
      prev = r;
    }
  }
  for (double kappa : {0.0, -0.05, 0.1}) {
    auto prev = eval_ad(mf_, fz, kappa, -0.6, 0.02);
    for (double a = -0.6 + h; a <= 0.6; a += h) {
      const auto r = eval_ad(mf_, fz, kappa, a, 0.02);
      ASSERT_TRUE(std::isfinite(r.fy.value()) && std::isfinite(r.mz.value()));
      ASSERT_LE(std::abs(r.fy.value() - prev.fy.value()), bound(r.fy.derivatives()(1), prev.fy.derivatives()(1)))
          << "alpha " << a << " kappa " << kappa;
      // Mz at pure side slip; under combined slip it has the book's sign
      // switch of alpha_eq where the trail's slip angle crosses zero.
      if (kappa == 0.0) {
        ASSERT_LE(std::abs(r.mz.value() - prev.mz.value()), bound(r.mz.derivatives()(1), prev.mz.derivatives()(1)))
            << "alpha " << a;
      }
      prev = r;
    }
  }
}

// At zero slip: AutoDiff derivative = central finite difference (not bitwise),
// and both close to the BCD products Kxk, Kya (the shifts SHx, SHy move the
// origin slightly off the inflection point of the curve).
TEST_P(EveryTire, SlopeAtOriginAutoDiffFiniteDifferenceAndKxk) {
  for (double fz : {0.5 * mf_.fz_nominal(), mf_.fz_nominal(), 1.5 * mf_.fz_nominal()}) {
    const auto ad = eval_ad(mf_, fz, 0.0, 0.0, 0.0);
    const double step = 1e-6, tol = 1e-6;
    const double fd_k = (mf_.eval_d(fz, step, 0, 0, mf_.longvl()).fx - mf_.eval_d(fz, -step, 0, 0, mf_.longvl()).fx) / (2 * step);
    const double fd_a = (mf_.eval_d(fz, 0, step, 0, mf_.longvl()).fy - mf_.eval_d(fz, 0, -step, 0, mf_.longvl()).fy) / (2 * step);
    const double dfx_dk = ad.fx.derivatives()(0), dfy_da = ad.fy.derivatives()(1);
    EXPECT_NEAR(dfx_dk, fd_k, tol * std::abs(dfx_dk));
    EXPECT_NEAR(dfy_da, fd_a, tol * std::abs(dfy_da));
    EXPECT_NE(dfx_dk, fd_k);
    EXPECT_NE(dfy_da, fd_a);
    EXPECT_NEAR(dfx_dk / mf_.kxk(fz), 1.0, 0.02) << "fz " << fz;
    EXPECT_NEAR(dfy_da / mf_.kya(fz), 1.0, 0.02) << "fz " << fz;
    EXPECT_GT(mf_.kxk(fz), 0.0);
    EXPECT_LT(mf_.kya(fz), 0.0);  // ISO-W: Fy < 0 for alpha > 0
    EXPECT_DOUBLE_EQ(ad.fx.value(), mf_.eval_d(fz, 0, 0, 0, mf_.longvl()).fx);
  }
}

// Every derivative (kappa, alpha, gamma, Fz) of Fx, Fy at combined-slip points.
TEST_P(EveryTire, AutoDiffMatchesCentralDifferencesAtCombinedSlip) {
  const double fz0 = mf_.fz_nominal();
  const double pts[][4] = {{-0.05, 0.03, 0.01, 1.0}, {0.08, -0.12, -0.03, 0.7}, {-0.3, 0.2, 0.05, 1.3}, {0.02, 0.01, -0.02, 0.4}};  // gamma != 0: |gamma| has a kink at 0
  for (const auto& q : pts) {
    const double x[4] = {q[0], q[1], q[2], q[3] * fz0};
    const auto ad = eval_ad(mf_, x[3], x[0], x[1], x[2]);
    for (int j = 0; j < 4; ++j) {
      const double step = j == 3 ? 1e-3 : 1e-6;
      double xp[4] = {x[0], x[1], x[2], x[3]}, xm[4] = {x[0], x[1], x[2], x[3]};
      xp[j] += step;
      xm[j] -= step;
      const auto rp = mf_.eval_d(xp[3], xp[0], xp[1], xp[2], mf_.longvl());
      const auto rm = mf_.eval_d(xm[3], xm[0], xm[1], xm[2], mf_.longvl());
      const double fd_x = (rp.fx - rm.fx) / (2 * step), fd_y = (rp.fy - rm.fy) / (2 * step);
      const double scale_x = j == 3 ? 1.0 : fz0, tol = 1e-5;  // N per unit slip / rad, or per N
      EXPECT_NEAR(ad.fx.derivatives()(j), fd_x, tol * scale_x) << "dFx/dx" << j << " at " << q[0] << "," << q[1];
      EXPECT_NEAR(ad.fy.derivatives()(j), fd_y, tol * scale_x) << "dFy/dx" << j << " at " << q[0] << "," << q[1];
    }
  }
}

// The pure-slip peak is D - SV in closed form when the shape factor C >= 1:
// the sine reaches -1 on the braking side (kappa < 0) and for alpha > 0.
TEST_P(EveryTire, PeakIsFrictionTimesLoadMinusShift) {
  for (double mu : {1.0, 0.6, 0.3}) {
    const RoadScale road = road_for_mu(mu);
    const double fz = mf_.fz_nominal();  // dfz = 0
    const auto ch = mf_.characteristics(fz, 0.0, 0.0, road);
    const double svx = fz * p().PVX1 * p().LVX * p().LMUX * mu;
    const double svy = fz * p().PVY1 * p().LVY * p().LMUY * mu;
    const auto px = mf_.peak_fx(fz, road), py = mf_.peak_fy(fz, road);
    ASSERT_GE(p().PCX1 * p().LCX, 1.0);
    ASSERT_GE(p().PCY1 * p().LCY, 1.0);
    EXPECT_NEAR(px.force, ch.mux * fz - svx, 1e-6 * fz) << "mu " << mu;
    EXPECT_NEAR(py.force, ch.muy * fz - svy, 1e-6 * fz) << "mu " << mu;
    EXPECT_NEAR(ch.mux, mu * p().PDX1 * p().LMUX, 1e-12);
    EXPECT_GT(px.slip, 0.02);
    EXPECT_LT(px.slip, 0.5);
    EXPECT_GT(py.slip, 0.01);
    EXPECT_LT(py.slip, 0.5);
  }
}

// Halving the road friction halves the peak (D and SV scale with mu), and
// with the sqrt(mu) stiffness family the slip of the peak falls.
TEST_P(EveryTire, HalvingRoadFrictionHalvesThePeak) {
  for (double fz : {0.6 * mf_.fz_nominal(), mf_.fz_nominal(), 1.4 * mf_.fz_nominal()}) {
    for (double mu : {1.0, 0.4}) {
      const auto x1 = mf_.peak_fx(fz, road_for_mu(mu)), x2 = mf_.peak_fx(fz, road_for_mu(mu / 2));
      const auto y1 = mf_.peak_fy(fz, road_for_mu(mu)), y2 = mf_.peak_fy(fz, road_for_mu(mu / 2));
      EXPECT_NEAR(x2.force, 0.5 * x1.force, 1e-6 * x1.force) << "fz " << fz << " mu " << mu;
      EXPECT_NEAR(y2.force, 0.5 * y1.force, 1e-6 * y1.force) << "fz " << fz << " mu " << mu;
      EXPECT_LT(x2.slip, x1.slip);
      EXPECT_LT(y2.slip, y1.slip);
      // Friction alone (stiffness unchanged) also halves the peak.
      const auto x3 = mf_.peak_fx(fz, RoadScale{mu / 2, 1.0});
      EXPECT_NEAR(x3.force, 0.5 * x1.force, 1e-6 * x1.force);
    }
  }
}

TEST_P(EveryTire, CombinedSlipReducesForces) {
  const double fz = mf_.fz_nominal(), vx = mf_.longvl();
  if (p().RBX1 != 0.0) {
    for (double kappa : {-0.1, -0.03, 0.05}) {
      double prev = std::abs(mf_.eval_d(fz, kappa, 0.0, 0.0, vx).fx);
      for (double a : {0.03, 0.06, 0.1, 0.2, 0.4}) {
        for (double s : {1.0, -1.0}) {
          const double f = std::abs(mf_.eval_d(fz, kappa, s * a, 0.0, vx).fx);
          EXPECT_LT(f, prev) << "kappa " << kappa << " alpha " << s * a;
          if (s < 0) prev = std::min(prev, f);
        }
      }
    }
  }
  if (p().RBY1 != 0.0) {
    // |Fy| falls with |kappa| once past small slip (SVyk adds a small side force).
    const double a = 0.08;
    const double fy0 = std::abs(mf_.eval_d(fz, 0.0, a, 0.0, vx).fy);
    EXPECT_LT(std::abs(mf_.eval_d(fz, -0.2, a, 0.0, vx).fy), 0.8 * fy0);
    EXPECT_LT(std::abs(mf_.eval_d(fz, 0.2, a, 0.0, vx).fy), 0.8 * fy0);
    EXPECT_LT(std::abs(mf_.eval_d(fz, -0.5, a, 0.0, vx).fy), std::abs(mf_.eval_d(fz, -0.2, a, 0.0, vx).fy));
  }
  if (p().RBX1 == 0.0 && p().RBY1 == 0.0) {  // no combined coefficients: forces independent
    EXPECT_EQ(mf_.eval_d(fz, -0.1, 0.1, 0.0, vx).fx, mf_.eval_d(fz, -0.1, 0.0, 0.0, vx).fx);
  }
}

TEST_P(EveryTire, ZeroLoadGivesZeroForce) {
  for (double fz : {0.0, -100.0}) {
    const auto r = mf_.eval_d(fz, -0.2, 0.1, 0.03, mf_.longvl());
    EXPECT_EQ(r.fx, 0.0);
    EXPECT_EQ(r.fy, 0.0);
    EXPECT_EQ(r.mz, 0.0);
    EXPECT_EQ(r.mx, 0.0);
    EXPECT_EQ(r.my, 0.0);
    EXPECT_EQ(mf_.kxk(fz), 0.0);
    EXPECT_EQ(mf_.peak_fx(fz).force, 0.0);
  }
  // And the force vanishes continuously as the load does.
  const auto small = mf_.eval_d(1e-3, -0.2, 0.1, 0.03, mf_.longvl());
  EXPECT_LT(std::abs(small.fx), 1e-2);
  EXPECT_LT(std::abs(small.fy), 1e-2);
}

// A tire mounted on the side opposite to TYRESIDE is the mirror image: at
// alpha = gamma = 0 its conicity/ply-steer side force and aligning moment are
// opposite, so a straight-running axle has no net side force from them.
TEST_P(EveryTire, MirroredTireIsTheMirrorImage) {
  const double fz = mf_.fz_nominal(), vx = mf_.longvl();
  const auto l = mf_.eval_d(fz, 0.0, 0.0, 0.0, vx, {}, false);
  const auto r = mf_.eval_d(fz, 0.0, 0.0, 0.0, vx, {}, true);
  if (p().PHY1 != 0.0 || p().PVY1 != 0.0) {
    EXPECT_NE(l.fy, 0.0);  // conicity / ply-steer offset
  }
  EXPECT_EQ(r.fy, -l.fy);
  EXPECT_EQ(r.mz, -l.mz);
  EXPECT_EQ(r.mx, -l.mx);
  EXPECT_EQ(r.fx, l.fx);
  for (double a : {0.05, -0.2})
    for (double g : {0.0, 0.03}) {
      const auto lm = mf_.eval_d(fz, -0.05, a, g, vx, {}, false);
      const auto rm = mf_.eval_d(fz, -0.05, -a, -g, vx, {}, true);
      EXPECT_EQ(rm.fy, -lm.fy);
      EXPECT_EQ(rm.mz, -lm.mz);
      EXPECT_EQ(rm.fx, lm.fx);
      EXPECT_EQ(rm.my, lm.my);
    }
  EXPECT_EQ(mf_.needs_mirror(true), !p().tyreside_left);
  EXPECT_EQ(mf_.needs_mirror(false), p().tyreside_left);
}

// Pressure enters MF 6.1/6.2 through the PP* coefficients in closed form.
TEST_P(EveryTire, PressureDependence) {
  const double fz = mf_.fz_nominal();
  const auto base = mf_.characteristics(fz);
  if (p().NOMPRES > 0.0) {
    const auto same = mf_.characteristics(fz, 0.0, p().INFLPRES > 0 ? p().INFLPRES : p().NOMPRES);
    EXPECT_EQ(same.kxk, base.kxk);  // pressure <= 0 means the file's
  }
  if (p().is_mf52() || p().NOMPRES <= 0.0) return;
  const double dpi = 0.1;  // +10 %, inside every shipped file's pressure range
  const double pr = (1.0 + dpi) * p().NOMPRES;
  ASSERT_TRUE(p().PRESMAX <= p().PRESMIN || pr <= p().PRESMAX);
  const auto hi = mf_.characteristics(fz, 0.0, pr);
  const auto nom = mf_.characteristics(fz, 0.0, p().NOMPRES);
  EXPECT_NEAR(hi.kxk / nom.kxk, 1.0 + p().PPX1 * dpi + p().PPX2 * dpi * dpi, 1e-12);
  EXPECT_NEAR(hi.mux / nom.mux, 1.0 + p().PPX3 * dpi + p().PPX4 * dpi * dpi, 1e-12);
  EXPECT_NEAR(hi.muy / nom.muy, 1.0 + p().PPY3 * dpi + p().PPY4 * dpi * dpi, 1e-12);
  // With limit checks, a pressure past the file's range acts as its bound.
  if (p().PRESMAX > p().PRESMIN) {
    EXPECT_EQ(mf_.characteristics(fz, 0.0, 2.0 * p().PRESMAX).kxk, mf_.characteristics(fz, 0.0, p().PRESMAX).kxk);
  }
  if (p().PPX1 != 0.0) {
    EXPECT_NE(hi.kxk, nom.kxk);
  }
  TireInput<double> in;
  in.fz = fz;
  in.kappa = -0.05;
  in.alpha = 0.05;
  in.vx = mf_.longvl();
  in.pressure = pr;
  const auto r_hi = mf_.eval(in, {});
  in.pressure = p().NOMPRES;
  const auto r_nom = mf_.eval(in, {});
  if (p().PPX1 != 0.0 || p().PPX3 != 0.0) {
    EXPECT_NE(r_hi.fx, r_nom.fx);
  }
  if (p().PPY1 != 0.0 || p().PPY3 != 0.0) {
    EXPECT_NE(r_hi.fy, r_nom.fy);
  }
}

// Rolling resistance opposes the rolling direction, is a plausible fraction
// of Fz R0 and vanishes at standstill; Mx only where QSX* are given.
TEST_P(EveryTire, RollingResistanceAndOverturningMoment) {
  const double fz = mf_.fz_nominal(), R0 = p().UNLOADED_RADIUS;
  const auto fwd = mf_.eval_d(fz, 0.0, 0.0, 0.0, 20.0);
  const auto back = mf_.eval_d(fz, 0.0, 0.0, 0.0, -20.0);
  const auto still = mf_.eval_d(fz, 0.0, 0.0, 0.0, 0.0);
  if (p().QSY1 != 0.0) {
    EXPECT_LT(fwd.my, 0.0);
    EXPECT_GT(back.my, 0.0);
    EXPECT_GT(-fwd.my, 0.003 * fz * R0);  // rolling resistance coefficient 0.3 % .. 3 %
    EXPECT_LT(-fwd.my, 0.03 * fz * R0);
  } else {
    EXPECT_EQ(fwd.my, 0.0);
  }
  EXPECT_EQ(still.my, 0.0);
  const auto slow = mf_.eval_d(fz, 0.0, 0.0, 0.0, 1e-3);
  EXPECT_LT(std::abs(slow.my), 0.001 * fz * R0);
  const auto side = mf_.eval_d(fz, 0.0, 0.1, 0.05, 20.0);
  if (p().QSX1 == 0.0 && p().QSX2 == 0.0 && p().QSX3 == 0.0) {
    EXPECT_EQ(side.mx, 0.0);
  } else {
    EXPECT_TRUE(std::isfinite(side.mx));
    EXPECT_LT(std::abs(side.mx), 0.2 * fz * R0);
  }
}

TEST_P(EveryTire, RadiusAndRelaxationLengthsArePhysical) {
  const double fz0 = mf_.fz_nominal(), R0 = p().UNLOADED_RADIUS;
  const double om = mf_.longvl() / R0;
  double prev = mf_.effective_rolling_radius(0.0, om);
  EXPECT_NEAR(prev, R0 * p().Q_RE0 + p().Q_V1 * 0.0 * R0, 1e-3 * R0 + std::abs(p().Q_V1) * R0);
  for (double f = 0.25; f <= 2.0; f += 0.25) {
    const double re = mf_.effective_rolling_radius(f * fz0, om);
    EXPECT_LT(re, prev);           // more load, smaller radius
    EXPECT_GT(re, 0.9 * R0);       // by a few percent at most
    prev = re;
  }
  for (double f : {0.5, 1.0, 1.5}) {
    EXPECT_GT(mf_.relaxation_length_x(f * fz0), 0.02);
    EXPECT_LT(mf_.relaxation_length_x(f * fz0), 1.5);
    EXPECT_GT(mf_.relaxation_length_y(f * fz0), 0.05);
    EXPECT_LT(mf_.relaxation_length_y(f * fz0), 1.5);
  }
  EXPECT_EQ(mf_.relaxation_length_x(0.0), 0.0);
}

// Same evaluation, same bits; AutoDiff with dynamic derivatives agrees too.
TEST_P(EveryTire, DeterministicAndDynamicAutoDiff) {
  const double fz = 0.9 * mf_.fz_nominal();
  const auto a = mf_.eval_d(fz, -0.07, 0.04, 0.01, 25.0);
  const auto b = mf_.eval_d(fz, -0.07, 0.04, 0.01, 25.0);
  EXPECT_EQ(a.fx, b.fx);
  EXPECT_EQ(a.mz, b.mz);
  using ADX = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  TireInput<ADX> in;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(2);
  in.fz = ADX(fz, zero);
  in.kappa = ADX(-0.07, 2, 0);
  in.alpha = ADX(0.04, 2, 1);
  in.gamma = ADX(0.01, zero);
  in.vx = ADX(25.0, zero);
  in.pressure = ADX(0.0, zero);
  const auto d = mf_.eval(in, {});
  const auto f = eval_ad(mf_, fz, -0.07, 0.04, 0.01);
  EXPECT_NEAR(d.fx.value(), a.fx, 1e-9 * std::abs(a.fx));
  EXPECT_NEAR(d.fy.value(), a.fy, 1e-9 * std::abs(a.fy));
  EXPECT_NEAR(d.mz.value(), a.mz, 1e-9 * std::abs(a.mz) + 1e-12);
  EXPECT_NEAR(d.fx.derivatives()(0), f.fx.derivatives()(0), 1e-9 * std::abs(f.fx.derivatives()(0)));
  EXPECT_NEAR(d.fy.derivatives()(1), f.fy.derivatives()(1), 1e-9 * std::abs(f.fy.derivatives()(1)));
}

// Skipping Mx, My changes nothing else, bit for bit.
TEST_P(EveryTire, MomentsXyOptionOnlyDropsMxMy) {
  MfOptions o = mf_.options();
  o.moments_xy = false;
  const MagicFormula lean(p(), o);
  const auto a = mf_.eval_d(mf_.fz_nominal(), -0.08, 0.06, 0.02, 22.0);
  const auto b = lean.eval_d(mf_.fz_nominal(), -0.08, 0.06, 0.02, 22.0);
  EXPECT_EQ(a.fx, b.fx);
  EXPECT_EQ(a.fy, b.fy);
  EXPECT_EQ(a.mz, b.mz);
  EXPECT_EQ(b.mx, 0.0);
  EXPECT_EQ(b.my, 0.0);
}

INSTANTIATE_TEST_SUITE_P(DataTires, EveryTire, ::testing::ValuesIn(tire_files()),
                         [](const ::testing::TestParamInfo<std::string>& i) {
                           std::string n = i.param.substr(0, i.param.size() - 4);
                           for (char& c : n)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

}  // namespace
}  // namespace griplab
