// Tests of the force-slip extraction: transient samples are dropped,
// quasi-static ones kept; a synthetic slow ramp of a known tire gives its
// peak; a direction without excitation gives no fit.
#include "experiments/extract.hpp"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "tire/magic_formula.hpp"

namespace griplab {
namespace {

const std::string kTire = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/Chrono_Sedan_Pac02Tire.tir";

// A series at 100 Hz, 20 m/s: front slip angles follow alpha(t), the other
// wheels and directions are unexcited; forces from the tire itself.
ExtractSeries synthetic(const TirFile& tir, double duration, double (*alpha_of_t)(double)) {
  MagicFormula mf(tir);
  ExtractSeries s;
  const int n = static_cast<int>(duration * 100.0) + 1;
  for (auto& w : s.wheel) {
    w = {};
  }
  for (int i = 0; i < n; ++i) {
    const double t = 0.01 * i;
    s.t.push_back(t);
    s.vx.push_back(20.0);
    const double a = alpha_of_t(t);
    for (int w = 0; w < 4; ++w) {
      auto& wh = s.wheel[w];
      const double fz = w < 2 ? 4500.0 + (w == 0 ? -600.0 : 600.0) * a / 0.2 : 3500.0;
      const double al = w < 2 ? a : 0.2 * a;
      const bool mir = mf.needs_mirror(w % 2 == 0);
      const auto o = mf.eval_d(fz, 0.0, al, 0.0, 20.0, {}, mir);
      wh.kappa.push_back(0.0);
      wh.alpha.push_back(al);
      wh.fz.push_back(fz);
      wh.fx.push_back(o.fx);
      wh.fx_true.push_back(o.fx);
      wh.fy_true.push_back(o.fy);
      wh.mz_true.push_back(o.mz);
      wh.mz_est.push_back(std::nan(""));
      wh.mu_true.push_back(1.0);
    }
    for (int a2 = 0; a2 < 2; ++a2) {
      const double f = s.wheel[2 * a2].fy_true.back() + s.wheel[2 * a2 + 1].fy_true.back();
      s.fy_axle[a2].push_back(f);
      s.fy_axle_true[a2].push_back(f);
    }
  }
  s.has_truth = true;
  return s;
}

// Slow ramp 0 .. 0.2 rad over 10 s, with a fast step of 0.08 rad at 4 s
// (0.2 s long) and back: forces change at many Fz per second there.
double ramp_with_transient(double t) {
  double a = 0.02 * t;
  if (t >= 4.0 && t < 4.2) a += 0.08 * std::sin(M_PI * (t - 4.0) / 0.2);
  return a;
}
double slow_ramp(double t) { return 0.02 * t; }

TEST(Extract, DropsSamplesWhileForcesChangeFast) {
  const TirFile tir = load_tir_file(kTire);
  const ExtractSeries s = synthetic(tir, 10.0, ramp_with_transient);
  ExtractOptions opt;
  const std::array<bool, 4> mirror = {false, true, false, true};
  const auto v = select_samples(s, MfDirection::lateral, opt, mirror);
  int in_transient = 0, front_quasi_static = 0;
  for (const auto& e : v) {
    if (e.index != 0) continue;
    if (e.t > 4.0 && e.t < 4.2) ++in_transient;
    if (e.t > 1.0 && e.t < 3.9) ++front_quasi_static;
  }
  EXPECT_EQ(in_transient, 0);
  // 1.0 .. 3.9 s at 100 Hz: 289 samples, none of them near the transient.
  EXPECT_GE(front_quasi_static, 280);
}

TEST(Extract, SlowRampGivesTheTirePeakAndNoLongitudinalFit) {
  const TirFile tir = load_tir_file(kTire);
  const ExtractSeries s = synthetic(tir, 10.0, slow_ramp);
  ExtractOptions opt;
  const ExtractResult r = run_extract(s, tir, opt);
  ASSERT_TRUE(r.axle[0].fitted) << r.axle[0].why_not;
  const MfPeak want = mf_pure_peak(tir, MfDirection::lateral, r.axle[0].fz_ref_N);
  EXPECT_NEAR(r.axle[0].peak.mu, want.mu, 1e-4 * want.mu);
  EXPECT_NEAR(r.axle[0].peak.slip, want.slip, 1e-3 * want.slip);
  EXPECT_LT(r.axle[0].rig[1].rmse_percent_of_peak, 0.1);
  for (const auto& w : r.wheel) {
    EXPECT_FALSE(w.fitted) << w.name;
    EXPECT_EQ(w.excited, 0);
  }
  EXPECT_FALSE(r.mz[0].available);
}

// A ramp that stops in the linear range (0 .. 0.06 rad, the peak at about
// 0.17): the peak is not reached, and the reported lower bound is below the
// tire's peak (not a false number).
double short_ramp(double t) { return 0.006 * t; }

TEST(Extract, RampBelowThePeakReportsPeakNotReached) {
  const TirFile tir = load_tir_file(kTire);
  const ExtractSeries s = synthetic(tir, 10.0, short_ramp);
  const ExtractResult r = run_extract(s, tir, ExtractOptions{});
  ASSERT_TRUE(r.axle[0].fitted) << r.axle[0].why_not;
  EXPECT_FALSE(r.axle[0].peak_reached);
  const MfPeak want = mf_pure_peak(tir, MfDirection::lateral, r.axle[0].fz_ref_N);
  EXPECT_LT(r.axle[0].excited_slip_max, want.slip);
  EXPECT_LE(r.axle[0].mu_peak_lower_bound, want.mu);
  EXPECT_GT(r.axle[0].mu_peak_lower_bound, 0.0);
}

// A nominal that is not the plant's tire: the fit starts from it and keeps
// its untouched coefficients, while the rig is the plant's tire (the
// four-argument run_extract, griplab extract --nominal).
TEST(Extract, NominalOtherThanThePlantTireIsComparedWithThePlantTire) {
  const TirFile plant = load_tir_file(kTire);
  const TirFile nominal = load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/PacejkaBook_Defaults.tir");
  const ExtractSeries s = synthetic(plant, 10.0, slow_ramp);
  ExtractOptions opt;
  opt.max_samples = 300;  // the fit time (the test is about which tire is which)
  const ExtractResult r = run_extract(s, nominal, plant, opt);
  ASSERT_TRUE(r.axle[0].fitted) << r.axle[0].why_not;
  const ExtractEntry& e = r.axle[0];
  ASSERT_EQ(e.rig.size(), 3u);
  for (const RigComparison& c : e.rig) {
    const MfPeak want = mf_pure_peak(plant, MfDirection::lateral, c.fz_N);
    EXPECT_DOUBLE_EQ(c.mu_peak_true, want.mu);
    EXPECT_DOUBLE_EQ(c.slip_at_peak_true, want.slip);
    EXPECT_DOUBLE_EQ(c.mu_peak_fit, mf_pure_peak(e.fit.tir, MfDirection::lateral, c.fz_N).mu);
  }
  // The fit's coefficients outside the fitted subset are the nominal's, not the plant's.
  EXPECT_EQ(e.fit.tir.PEY3, nominal.PEY3);
  EXPECT_NE(e.fit.tir.PEY3, plant.PEY3);
  EXPECT_EQ(r.fitted.PKY4, nominal.PKY4);
  // The three-argument form is the plant's tire as its own nominal.
  const ExtractResult same = run_extract(s, plant, ExtractOptions{});
  EXPECT_DOUBLE_EQ(same.axle[0].rig[1].mu_peak_true, e.rig[1].mu_peak_true);
}

// Longitudinal: samples within lock_guard_s of a wheel with |kappa| >=
// lock_kappa are dropped (Fx of a locked wheel is not observable).
TEST(Extract, DropsSamplesNearWheelLock) {
  const TirFile tir = load_tir_file(kTire);
  ExtractSeries s = synthetic(tir, 10.0, slow_ramp);
  MagicFormula mf(tir);
  auto& w = s.wheel[0];
  for (std::size_t i = 0; i < s.t.size(); ++i) {
    const double t = s.t[i];
    const double k = t < 5.0 ? -0.02 * t : -1.0;  // slow braking ramp, then locked from 5 s
    w.kappa[i] = k;
    w.alpha[i] = 0.0;
    w.fx[i] = mf.eval_d(w.fz[i], k, 0.0, 0.0, 20.0).fx;
    w.fx_true[i] = w.fx[i];
  }
  ExtractOptions opt;
  opt.max_kappa_rate_per_s = 1e9;  // the step into lock would be dropped as a transient anyway: test the lock rule alone
  opt.max_force_rate_per_s = 1e9;
  const auto v = select_samples(s, MfDirection::longitudinal, opt, {false, true, false, true});
  int before = 0;
  for (const auto& e : v) {
    if (e.index != 0) continue;
    EXPECT_LT(e.t, 5.0 - opt.lock_guard_s + 1e-9);
    if (e.t < 4.8) ++before;
  }
  EXPECT_GE(before, 400);  // 0.5 .. 4.8 s at 100 Hz are kept
}

}  // namespace
}  // namespace griplab
