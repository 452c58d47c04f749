// Tests of the force-slip extraction: transient samples are dropped,
// quasi-static ones kept; a synthetic slow ramp of a known tire gives its
// peak; a direction without excitation gives no fit.
#include "experiments/extract.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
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

// The rig's road friction: the series' median mu_W_true, else the
// --road-mu option (rig_road_mu), else 1, flagged as assumed (an offline
// estimate has no truth). The Magic Formula's peak is D, which the road scales
// (LMUX/LMUY = mu): the rig's peak on mu 0.5 is half that on 1.0.
TEST(Extract, RigRoadFrictionFromTheSeriesTheOptionOrAssumed) {
  const TirFile tir = load_tir_file(kTire);
  ExtractSeries s = synthetic(tir, 10.0, slow_ramp);
  const ExtractResult from_series = run_extract(s, tir, ExtractOptions{});
  EXPECT_DOUBLE_EQ(from_series.road_mu, 1.0);
  EXPECT_FALSE(from_series.road_mu_assumed);
  for (auto& w : s.wheel)
    for (auto& m : w.mu_true) m = std::nan("");
  const ExtractResult none = run_extract(s, tir, ExtractOptions{});
  EXPECT_DOUBLE_EQ(none.road_mu, 1.0);
  EXPECT_TRUE(none.road_mu_assumed);
  ExtractOptions half;
  half.rig_road_mu = 0.5;
  const ExtractResult given = run_extract(s, tir, half);
  EXPECT_DOUBLE_EQ(given.road_mu, 0.5);
  EXPECT_FALSE(given.road_mu_assumed);
  ASSERT_TRUE(given.axle[0].fitted);
  EXPECT_NEAR(given.axle[0].rig[1].mu_peak_true, 0.5 * none.axle[0].rig[1].mu_peak_true,
              1e-3 * none.axle[0].rig[1].mu_peak_true);
  // The fit is the same; only the comparison moves: +100 % against the half rig.
  EXPECT_DOUBLE_EQ(given.axle[0].peak.mu, none.axle[0].peak.mu);
  EXPECT_NEAR(given.axle[0].rig[1].mu_peak_error_percent, 100.0, 0.5);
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


// The closed forms behind the profile: PEX1 from pex1_for_braking_peak
// (PEY1 from pey1_for_lateral_peak) puts the braking-side (alpha > 0) peak of
// the pure-slip curve (MagicFormula::peak_fx / peak_fy's search) at the
// requested slip, for tires of several MF versions, loads and slips.
TEST(Extract, PeakSlipClosedFormPutsThePeakThere) {
  // Longitudinal: PEX1 from pex1_for_braking_peak; lateral: PEY1 from
  // pey1_for_lateral_peak, the peak of -Fy at alpha > 0.
  const auto checked = [](MfDirection dir, const char* key, double (*shape_e)(const TirFile&, double, double)) {
    int n = 0;
    for (const char* f : {"Chrono_Sedan_Pac02Tire.tir", "PacejkaBook_Defaults.tir", "reference_tire_tvd3.tir",
                          "TNO_car205_60R15.tir", "MFevaljl_MagicFormula52_Parameters.tir"}) {
      const TirFile base = load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/" + f);
      for (double fz : {1500.0, 3000.0, 4500.0, 6500.0})
        for (double slip : {0.06, 0.1, 0.15, 0.2, 0.3}) {
          const double e1 = shape_e(base, fz, slip);
          if (!std::isfinite(e1)) continue;
          TirFile t = base;
          t.set(key, e1);
          // E at this load must be below 1 for a peak (4.E14's clip); skip the curves that have none.
          const MfPeak pk = mf_pure_peak(t, dir, fz);
          if (pk.slip >= 0.999) continue;
          EXPECT_NEAR(pk.slip, slip, 1e-5) << key << " " << f << " fz " << fz;
          ++n;
        }
    }
    return n;
  };
  EXPECT_GE(checked(MfDirection::longitudinal, "PEX1", pex1_for_braking_peak), 60);
  EXPECT_GE(checked(MfDirection::lateral, "PEY1", pey1_for_lateral_peak), 60);
}

// A braking ramp of one wheel (fl) on a known tire: kappa from 0 to
// -kappa_end over 10 s at 100 Hz, 4 kN plus a little load transfer, Fx with
// white noise of sigma_N (the EKBF's Fx noise scale is 100-150 N).
ExtractSeries braking_ramp(const TirFile& tir, double kappa_end, double sigma_N, unsigned seed) {
  ExtractSeries s = synthetic(tir, 10.0, [](double) { return 0.0; });
  MagicFormula mf(tir);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma_N);
  auto& w = s.wheel[0];
  for (std::size_t i = 0; i < s.t.size(); ++i) {
    const double k = -kappa_end * s.t[i] / 10.0;
    w.kappa[i] = k;
    w.alpha[i] = 0.0;
    w.fz[i] = 4000.0 + 2000.0 * std::abs(k);
    w.fx_true[i] = mf.eval_d(w.fz[i], k, 0.0, 0.0, 20.0).fx;
    w.fx[i] = w.fx_true[i] + noise(rng);
  }
  return s;
}

// The sedan's tire has a flat top (Fx within 1 % of its peak over kappa
// 0.11 .. 0.15). A ramp that stops at 0.8 x the slip of the peak (as
// characterise_braking does) must not report a peak; its profile interval
// must cover the true slip of the peak at about the nominal rate. A ramp
// through the peak (a slip-controlled rig) reports it reached, with a
// closed interval that covers it.
TEST(Extract, FlatTopSlipOfPeakWithinItsProfileInterval) {
  const TirFile tir = load_tir_file(kTire);
  const double fz_mid = 4000.0 + 2000.0 * 0.06;
  const double kp = mf_pure_peak(tir, MfDirection::longitudinal, fz_mid).slip;
  ASSERT_GT(kp, 0.13);
  const int seeds = 12;
  int covered_short = 0, covered_long = 0, old_rule_reached = 0, delta_short = 0, open_short = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    {
      const ExtractSeries s = braking_ramp(tir, 0.8 * kp, 130.0, static_cast<unsigned>(seed));
      const ExtractResult r = run_extract(s, tir, ExtractOptions{});
      const ExtractEntry& e = r.wheel[0];
      ASSERT_TRUE(e.fitted) << e.why_not;
      ASSERT_TRUE(e.slip_profile.computed) << e.slip_profile.why_not;
      const double want = mf_pure_peak(tir, MfDirection::longitudinal, e.fz_ref_N).slip;
      EXPECT_FALSE(e.peak_reached) << "seed " << seed << ": profile [" << e.slip_profile.lo << ", " << e.slip_profile.hi
                                   << "], data to " << e.excited_slip_max;
      if (e.excited_slip_max >= e.peak.slip) ++old_rule_reached;
      if (e.slip_profile.lo <= want && (e.slip_profile.hi_open || want <= e.slip_profile.hi)) ++covered_short;
      if (e.peak.slip_lo <= want && want <= e.peak.slip_hi) ++delta_short;
      if (e.slip_profile.hi_open) ++open_short;
      EXPECT_LE(e.slip_profile.lo, e.slip_profile.hi);
    }
    {
      const ExtractSeries s = braking_ramp(tir, 2.0 * kp, 130.0, static_cast<unsigned>(100 + seed));
      const ExtractResult r = run_extract(s, tir, ExtractOptions{});
      const ExtractEntry& e = r.wheel[0];
      ASSERT_TRUE(e.fitted) << e.why_not;
      ASSERT_TRUE(e.slip_profile.computed) << e.slip_profile.why_not;
      const double want = mf_pure_peak(tir, MfDirection::longitudinal, e.fz_ref_N).slip;
      EXPECT_TRUE(e.peak_reached) << "seed " << seed;
      EXPECT_FALSE(e.slip_profile.lo_open || e.slip_profile.hi_open);
      EXPECT_LT(e.slip_profile.hi - e.slip_profile.lo, 0.3 * want);
      if (e.slip_profile.lo <= want && want <= e.slip_profile.hi) ++covered_long;
    }
  }
  // 90 % intervals: at least 9 of 12 (a binomial(12, 0.9) gives fewer in 2.6 % of cases).
  EXPECT_GE(covered_short, 9);
  EXPECT_GE(covered_long, 9);
  RecordProperty("covered_short", covered_short);
  RecordProperty("covered_long", covered_long);
  RecordProperty("old_rule_reached", old_rule_reached);
  std::printf("flat top: profile covers the slip of the peak in %d / %d (ramp to 0.8 kp) and %d / %d (to 2 kp); "
              "the old rule called the short ramp's peak reached in %d / %d; the delta method's interval covers it in "
              "%d / %d; the profile's upper side is open in %d / %d\n",
              covered_short, seeds, covered_long, seeds, old_rule_reached, seeds, delta_short, seeds, open_short, seeds);
}

// Noise-free samples of the model itself: the profile collapses onto the
// fitted (true) slip of the peak.
TEST(Extract, NoiseFreeProfileIsTheTrueSlipOfThePeak) {
  const TirFile tir = load_tir_file(kTire);
  const ExtractSeries s = braking_ramp(tir, 0.3, 0.0, 1);
  const ExtractResult r = run_extract(s, tir, ExtractOptions{});
  const ExtractEntry& e = r.wheel[0];
  ASSERT_TRUE(e.slip_profile.computed) << e.slip_profile.why_not;
  const double want = mf_pure_peak(tir, MfDirection::longitudinal, e.fz_ref_N).slip;
  EXPECT_TRUE(e.peak_reached);
  EXPECT_NEAR(e.slip_profile.lo, want, 1e-3 * want);
  EXPECT_NEAR(e.slip_profile.hi, want, 1e-3 * want);
  EXPECT_FALSE(e.slip_profile.fit_outside);
  EXPECT_FALSE(e.slip_profile.lo_open || e.slip_profile.hi_open);
  // Off: no profile, the old rule (fitted slip of the peak within the data).
  ExtractOptions off;
  off.profile_slip_at_peak = false;
  const ExtractResult ro = run_extract(s, tir, off);
  const ExtractEntry& o = ro.wheel[0];
  EXPECT_FALSE(o.slip_profile.computed);
  EXPECT_EQ(o.peak_reached, o.excited_slip_max >= o.peak.slip);
}

// The lateral profile (option profile_slip_at_peak_lateral; the axle sum of
// two wheels with their loads and sides): on the slow ramp of a known tire it
// is closed around the true slip angle of the peak; off, no profile.
TEST(Extract, LateralProfileOnASlowRampIsTheTrueSlipAngleOfThePeak) {
  const TirFile tir = load_tir_file(kTire);
  const ExtractSeries s = synthetic(tir, 10.0, slow_ramp);
  ExtractOptions opt;
  EXPECT_FALSE(run_extract(s, tir, opt).axle[0].slip_profile.computed);
  opt.profile_slip_at_peak_lateral = true;
  const ExtractResult r = run_extract(s, tir, opt);
  const ExtractEntry& e = r.axle[0];
  ASSERT_TRUE(e.slip_profile.computed) << e.slip_profile.why_not;
  const double want = mf_pure_peak(tir, MfDirection::lateral, e.fz_ref_N).slip;
  EXPECT_TRUE(e.peak_reached);
  EXPECT_FALSE(e.slip_profile.lo_open || e.slip_profile.hi_open);
  EXPECT_LE(e.slip_profile.lo, want + 1e-3 * want);
  EXPECT_GE(e.slip_profile.hi, want - 1e-3 * want);
  EXPECT_LT(e.slip_profile.hi - e.slip_profile.lo, 0.02 * want);
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// A slip sweep of one wheel (fl, 4 kN) on a known tire at 100 Hz while the
// car slows from 44 to 4 m/s over 4 s: |kappa| 0 -> 0.3 at 0.075 1/s (one
// way, what characterise_slip_sweep does) or 0 -> 0.3 -> 0 at 0.15 1/s (the
// triangle of sweep_back). The "estimated" Fx carries two errors of the kind
// the EKBF's have on the sedan (issue 8): a factor that drifts with the speed,
// 1 + drift (v - 24 m/s) (the pad friction the estimator does not model: its
// fronts' Fx is +3 % at 37 m/s and -3.5 % at 12 m/s, drift 0.0026 per m/s),
// and a time lag (the value at t - lag_s).
ExtractSeries sweep_with_errors(const TirFile& tir, bool back, double drift_per_mps, double lag_s) {
  ExtractSeries s = synthetic(tir, 4.0, [](double) { return 0.0; });
  MagicFormula mf(tir);
  auto slip = [back](double t) { return back ? (t <= 2.0 ? 0.15 * t : 0.6 - 0.15 * t) : 0.075 * t; };
  auto& w = s.wheel[0];
  for (std::size_t i = 0; i < s.t.size(); ++i) {
    const double t = s.t[i], v = 44.0 - 10.0 * t;
    s.vx[i] = v;
    w.kappa[i] = -slip(t);
    w.alpha[i] = 0.0;
    w.fz[i] = 4000.0;
    w.fx_true[i] = mf.eval_d(4000.0, -slip(t), 0.0, 0.0, v).fx;
    const double tl = std::max(0.0, t - lag_s);
    w.fx[i] = mf.eval_d(4000.0, -slip(tl), 0.0, 0.0, v).fx * (1.0 + drift_per_mps * (v - 24.0));
  }
  return s;
}

double sweep_slip_error_percent(const TirFile& tir, bool back, double drift, double lag) {
  const ExtractResult r = run_extract(sweep_with_errors(tir, back, drift, lag), tir, ExtractOptions{});
  const ExtractEntry& e = r.wheel[0];
  EXPECT_TRUE(e.fitted) << e.why_not;
  if (!e.fitted) return std::nan("");
  const double want = mf_pure_peak(tir, MfDirection::longitudinal, e.fz_ref_N).slip;
  return 100.0 * (e.peak.slip / want - 1.0);
}

// The mechanism of issue 8's -15..-19 % (sedan dry fronts) and its fix: on
// a one-way sweep the slip rises while the speed falls, so an error that
// drifts with speed (or lags) becomes an error that varies with the slip and
// moves the fitted peak. On the triangle the same slip is crossed once each
// way, at speeds and with lags whose effects are opposite: they cancel to
// first order. Without errors both give the tire's slip of the peak.
TEST(Extract, UpAndDownSweepCancelsAForceErrorThatDriftsWithSpeedOrLags) {
  const TirFile tir = load_tir_file(kTire);
  for (bool back : {false, true}) EXPECT_LT(std::abs(sweep_slip_error_percent(tir, back, 0.0, 0.0)), 0.5) << back;
  const double one_drift = sweep_slip_error_percent(tir, false, 0.0026, 0.0);
  const double tri_drift = sweep_slip_error_percent(tir, true, 0.0026, 0.0);
  const double one_lag = sweep_slip_error_percent(tir, false, 0.0, 0.1);
  const double tri_lag = sweep_slip_error_percent(tir, true, 0.0, 0.1);
  std::printf("slip of the peak, one way / triangle: drift 0.0026 per m/s %+.2f / %+.2f %%, lag 0.1 s %+.2f / %+.2f %%\n",
              one_drift, tri_drift, one_lag, tri_lag);
  // The target is 10 %: the one-way sweep misses it under the sedan's drift, the triangle meets it with margin.
  EXPECT_GT(std::abs(one_drift), 10.0);
  EXPECT_LT(std::abs(tri_drift), 2.0);
  // A lag of 0.1 s is r lag in slip per pass: 0.0075 on the one-way sweep, 0.015 (10 % of the peak's slip)
  // on each leg of the triangle, which runs twice as fast; the two legs' shifts cancel to below the one-way's.
  EXPECT_LT(std::abs(tri_lag), std::abs(one_lag));
}

}  // namespace
}  // namespace griplab
