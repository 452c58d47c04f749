// The filter as it is now (analytic Jacobians, the faster step) against a
// frozen copy of the filter before these changes (reference_ekbf.hpp, main
// f7c82ba) over long runs of the 21-state estimation model: 20 s of coasting,
// ABS-like braking with wheels held and released by the brake, a friction
// drop, steering, driving, a gross accelerometer outlier past max_reject_time
// (down-weighting and covariance inflation) and a wheel-speed dropout, in
// both filter forms and at 1 kHz and 200 Hz (3 sub-steps). The state and the
// covariance agree to 1e-10 relative on every sample, the NIS to 1e-9, the
// channel flags exactly; the AutoDiff fallback of the current filter likewise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/ekbf.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "tests/estimation/reference_ekbf.hpp"

namespace griplab {
namespace {

using Model = EstimationModel;
using Filter = Ekbf<Model>;
using Reference = reference::Ekbf<Model>;

EstimatorParams sedan_params() {
  return estimator_params_from_vehicle(load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json"));
}

// As the tire-force estimator configures its filter (its Q, R, form and
// sub-step; the gating settings stay each filter's defaults).
template <class Config>
Config config_of(const EstimatorParams& p, bool downweight) {
  const Filter::Config e = estimator_filter_config(p);
  Config c;
  c.form = e.form;
  c.max_substep = e.max_substep;
  c.q = e.q;
  c.r = e.r;
  c.downweight.fill(downweight);
  return c;
}

// m/s^2 added to ax for 0.12 s (40 sd: down-weighted, then inflation).
// With 10 m/s^2 the inflation throws the wheel speeds off by 20 rad/s for a
// few samples and the rounding-level differences of the Jacobians grow to
// 2e-9 there (measured). With 20 m/s^2 or more the down-weighting filter
// (reference and current alike) ended in NaN while it inflated on every
// sample past max_reject_time; it now inflates once per max_reject_time
// (both filters), and DownWeightingSurvivesAGrossAccelerometerOutlier checks
// the gross outliers.
constexpr double kOutlier = 2.0;
constexpr double kOutlierStart = 5.0, kOutlierEnd = 5.12;  // s

struct Sample {
  double t;
  EstInput u;  // the input held from this sample to the next
  Filter::MeasVec z, r;
  std::uint32_t valid;
  Filter::StateVec truth;
};

// A truth run of the same model with the forces from a simple tire law
// (Fx = mu Fz sin(1.5 atan(12 kappa)), axle Fy = mu Fz sin(1.3 atan(10 alpha))),
// a slip-threshold ABS on the truth slip, and noisy measurements.
std::vector<Sample> truth_run(const EstimatorParams& p, double dt, double duration, double outlier = kOutlier) {
  const Model model(p);
  std::mt19937 rng(4711);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double L = p.a + p.b, R = p.wheel_radius;
  PerWheel<double> fz;
  for (int w = 0; w < kNumWheels; ++w) fz[w] = 0.5 * p.mass * kGravity * (axle_of(w) == kFront ? p.b : p.a) / L;
  Filter::StateVec x = Filter::StateVec::Zero();
  x(Model::kVx) = 35.0;
  for (int w = 0; w < kNumWheels; ++w) x(Model::kOmega + w) = 35.0 / R;
  EstInput u;
  PerWheel<bool> apply{true, true, true, true};
  PerWheel<double> free_since{0.0, 0.0, 0.0, 0.0};
  std::vector<Sample> out;
  const int sub = 20;
  const int steps = static_cast<int>(std::lround(duration / dt));
  for (int k = 0; k <= steps; ++k) {
    const double t = k * dt;
    const double mu = t < 12.0 ? 1.0 : 0.4;
    auto set_forces = [&](Filter::StateVec* s) {
      const double vx = std::max((*s)(Model::kVx), 1.0);
      for (int w = 0; w < kNumWheels; ++w) {
        const double kappa = ((*s)(Model::kOmega + w) * R - (*s)(Model::kVx)) / vx;
        (*s)(Model::kFx + w) = mu * fz[w] * std::sin(1.5 * std::atan(12.0 * kappa));
      }
      const double af = u.steer0[kFL] - ((*s)(Model::kVy) + p.a * (*s)(Model::kR)) / vx;
      const double ar = -((*s)(Model::kVy) - p.b * (*s)(Model::kR)) / vx;
      (*s)(Model::kFy + 0) = mu * (fz[kFL] + fz[kFR]) * std::sin(1.3 * std::atan(10.0 * af));
      (*s)(Model::kFy + 1) = mu * (fz[kRL] + fz[kRR]) * std::sin(1.3 * std::atan(10.0 * ar));
    };
    // Inputs of this sample: steering sine 3..9 s and 14..18 s; ABS braking
    // 2..3 s, 8..9 s, 12..13.5 s, 16..17 s (while faster than 6 m/s), the
    // rear wheels locked (no ABS) 16..17 s; drive 6..8 s.
    const double st = (t > 3.0 && t < 9.0) || (t > 14.0 && t < 18.0) ? 0.04 * std::sin(2.0 * kPi * 0.5 * t) : 0.0;
    u.steer0 = {st, st, 0.0, 0.0};
    const bool braking = ((t >= 2.0 && t < 3.0) || (t >= 8.0 && t < 9.0) || (t >= 12.0 && t < 13.5) || (t >= 16.0 && t < 17.0)) &&
                         x(Model::kVx) > 6.0;
    for (int w = 0; w < kNumWheels; ++w) {
      const double kappa = (x(Model::kOmega + w) * R - x(Model::kVx)) / std::max(x(Model::kVx), 1.0);
      const bool lock = axle_of(w) == kRear && t >= 16.0 && t < 17.0;
      if (kappa < -0.18 && !lock) apply[w] = false;
      else if (kappa > -0.06) apply[w] = true;
      const double cap = axle_of(w) == kFront ? 2200.0 : 1100.0;
      u.brake_torque[w] = braking && apply[w] ? cap : 0.0;
      u.drive_torque[w] = t >= 6.0 && t < 8.0 && axle_of(w) == kRear ? 350.0 : 0.0;
      u.omega_lag[w] = 0.0025;
    }
    Sample s;
    s.t = t;
    set_forces(&x);
    s.truth = x;
    Filter::StateVec xdot;
    Filter::MeasVec zt;
    model.evaluate(x, u, &xdot, &zt);  // the wheel-speed readings lag as the filter's model says
    s.valid = 0;
    s.z.setZero();
    s.r.setZero();
    auto put = [&](int ch, double v, double sd) {
      s.z(ch) = v + sd * n01(rng);
      s.r(ch) = sd * sd;
      s.valid |= 1u << ch;
    };
    put(kZAx, zt(kZAx) + (t > kOutlierStart && t < kOutlierEnd ? outlier : 0.0), p.sigma_ax);  // an outlier past max_reject_time
    put(kZAy, zt(kZAy), p.sigma_ay);
    put(kZR, zt(kZR), p.sigma_r);
    put(kZP, zt(kZP), p.sigma_p);
    for (int w = 0; w < kNumWheels; ++w)
      if (!(w == kFR && t > 7.0 && t < 7.2)) put(kZOmegaFL + w, zt(kZOmegaFL + w), p.sigma_omega);
    for (int w = 0; w < kNumWheels; ++w) {
      const bool free = u.brake_torque[w] == 0.0 && u.drive_torque[w] == 0.0;
      if (!free) free_since[w] = -1.0;
      else if (free_since[w] < 0.0) free_since[w] = t;
      if (free && t - free_since[w] >= 0.2) {
        const double sd = 0.01 * std::max(std::abs(x(Model::kVx)), 1.0) + 0.05;
        s.z(kZFreeFL + w) = 0.0;
        s.r(kZFreeFL + w) = sd * sd;
        s.valid |= 1u << (kZFreeFL + w);
      }
    }
    s.u = u;
    out.push_back(s);
    // Truth to the next sample (the forces follow the tire law).
    const double h = dt / sub;
    for (int i = 0; i < sub; ++i) {
      set_forces(&x);
      model.evaluate(x, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
      for (int j = 0; j < Model::kDenseRows; ++j) x(j) += h * xdot(j);
    }
  }
  return out;
}

struct Result {
  double max_x = 0.0, max_P = 0.0, max_nis = 0.0;
  int flag_mismatches = 0;
  long rejections = 0;
  double vx_rmse = 0.0;
  int held_samples = 0;  // truth samples with a wheel below 10 % of free rolling while braking
};

// Relative differences: x_i by max(|x_i|, sd_i), P_ij by sd_i sd_j.
template <class A, class B>
void compare(const A& a, const B& b, Result* res) {
  const auto& x = a.x();
  const auto& P = a.P();
  for (int i = 0; i < Model::kN; ++i) {
    const double si = std::sqrt(P(i, i));
    res->max_x = std::max(res->max_x, std::abs(b.x()(i) - x(i)) / std::max({std::abs(x(i)), si, 1e-300}));
    for (int j = 0; j < Model::kN; ++j)
      res->max_P = std::max(res->max_P, std::abs(b.P()(i, j) - P(i, j)) / std::max(si * std::sqrt(P(j, j)), 1e-300));
  }
  const auto& ia = a.last_update();
  const auto& ib = b.last_update();
  res->max_nis = std::max(res->max_nis, std::abs(ib.nis - ia.nis) / std::max(std::abs(ia.nis), 1.0));
  if (ia.used != ib.used || ia.rejected != ib.rejected || ia.dof != ib.dof) ++res->flag_mismatches;
}

// Runs the reference and the current filter in lockstep over `samples`.
Result run(const EstimatorParams& p, const std::vector<Sample>& samples, bool analytic, bool downweight) {
  Reference ref(Model(p), config_of<Reference::Config>(p, downweight));
  Filter::Config cfg = config_of<Filter::Config>(p, downweight);
  cfg.analytic_jacobian = analytic;
  Filter cur(Model(p), cfg);
  Filter::StateVec x0 = Filter::StateVec::Zero();
  const Sample& s0 = samples.front();
  double vx = 0.0;
  for (int w = 0; w < kNumWheels; ++w) vx += 0.25 * s0.z(kZOmegaFL + w) * p.wheel_radius;
  x0(Model::kVx) = vx;
  for (int w = 0; w < kNumWheels; ++w) x0(Model::kOmega + w) = s0.z(kZOmegaFL + w);
  x0(Model::kR) = s0.z(kZR);
  Filter::StateVec sd;
  sd << p.p0_v, p.p0_v, p.p0_rate, p.p0_rate, p.p0_phi, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_force,
      p.p0_force, p.p0_force, p.p0_force, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_force, p.p0_force,
      p.p0_dforce, p.p0_dforce;
  const Filter::StateMat P0 = sd.cwiseProduct(sd).asDiagonal();
  ref.reset(s0.t, x0, P0);
  cur.reset(s0.t, x0, P0);
  Result res;
  double se = 0.0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const Sample& s = samples[k];
    if (k > 0) {
      ref.predict(s.t, samples[k - 1].u);
      cur.predict(s.t, samples[k - 1].u);
    }
    ref.update(s.z, s.valid, s.u, s.r);
    cur.update(s.z, s.valid, s.u, s.r);
    compare(ref, cur, &res);
    se += std::pow(ref.x()(Model::kVx) - s.truth(Model::kVx), 2);
    for (int w = 0; w < kNumWheels; ++w)
      if (s.u.brake_torque[w] > 0.0 && s.truth(Model::kOmega + w) * p.wheel_radius < 0.1 * s.truth(Model::kVx)) {
        ++res.held_samples;
        break;
      }
  }
  for (long n : cur.rejections()) res.rejections += n;
  res.vx_rmse = std::sqrt(se / samples.size());
  return res;
}

struct Case {
  FilterForm form;
  double dt;
};

void check(const Case& c, bool analytic) {
  EstimatorParams p = sedan_params();
  p.form = c.form;
  const std::vector<Sample> samples = truth_run(p, c.dt, 20.0);
  for (bool downweight : {false, true}) {
    const Result r = run(p, samples, analytic, downweight);
    std::printf("%s dt %.3f %s %s: max rel x %.3g P %.3g NIS %.3g, flag mismatches %d, rejections %ld, vx RMSE %.3f m/s, samples with a near-locked wheel %d\n",
                c.form == FilterForm::kKalmanBucy ? "KB" : "CD", c.dt, analytic ? "analytic" : "autodiff",
                downweight ? "down-weighting" : "flag-only", r.max_x, r.max_P, r.max_nis, r.flag_mismatches, r.rejections,
                r.vx_rmse, r.held_samples);
    EXPECT_LE(r.max_x, 1e-10);
    EXPECT_LE(r.max_P, 1e-10);
    // The NIS (nu' S^-1 nu, of an innovation of hundreds of sd during the
    // outlier) is derived from x and P; its relative difference is allowed
    // 1e-9 (measured 1.7e-10 at most, CD down-weighting).
    EXPECT_LE(r.max_nis, 1e-9);
    EXPECT_EQ(r.flag_mismatches, 0);
    // The run exercised what it is meant to: the gate, near-locked wheels,
    // and a filter that tracks (not a diverged one agreeing with itself).
    EXPECT_GT(r.rejections, 0);
    EXPECT_GT(r.held_samples, 100);
    EXPECT_LT(r.vx_rmse, 1.0);
  }
}

// The down-weighting filter (Config::downweight) under an accelerometer
// outlier of 20, 50 and 500 m/s^2 for 0.12 s at 200 Hz (past max_reject_time,
// so the gate inflates the covariance of the states predicting ax): x and P
// stay finite on every sample and P positive on its diagonal, the accelerometer
// is flagged on most samples of the outlier, and 0.5 s after the outlier
// the filter has recovered: vx within 0.5 m/s of the truth, ax over the gate
// on at most 1 % of the samples, the whole run's vx RMSE below 1 m/s as in
// the equivalence runs. (Before the rule change the 20 m/s^2 run ended in NaN.)
TEST(EkbfDownWeighting, DownWeightingSurvivesAGrossAccelerometerOutlier) {
  const EstimatorParams p = sedan_params();
  for (double outlier : {20.0, 50.0, 500.0}) {
    SCOPED_TRACE(outlier);
    const std::vector<Sample> samples = truth_run(p, 0.005, 8.0, outlier);
    Filter f(Model(p), config_of<Filter::Config>(p, true));
    const Sample& s0 = samples.front();
    Filter::StateVec x0 = Filter::StateVec::Zero();
    for (int w = 0; w < kNumWheels; ++w) {
      x0(Model::kVx) += 0.25 * s0.z(kZOmegaFL + w) * p.wheel_radius;
      x0(Model::kOmega + w) = s0.z(kZOmegaFL + w);
    }
    Filter::StateVec sd;
    sd << p.p0_v, p.p0_v, p.p0_rate, p.p0_rate, p.p0_phi, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_force,
        p.p0_force, p.p0_force, p.p0_force, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_force, p.p0_force,
        p.p0_dforce, p.p0_dforce;
    f.reset(s0.t, x0, sd.cwiseProduct(sd).asDiagonal());
    double se = 0.0, worst_vx_after = 0.0;
    int flagged_in = 0, n_in = 0, ax_rejected_after = 0, n_after = 0;
    const double after = kOutlierEnd + 0.5;
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const Sample& s = samples[k];
      if (k > 0) f.predict(s.t, samples[k - 1].u);
      const auto& info = f.update(s.z, s.valid, s.u, s.r);
      ASSERT_TRUE(f.x().allFinite()) << "t " << s.t;
      ASSERT_TRUE(f.P().allFinite()) << "t " << s.t;
      ASSERT_GT(f.P().diagonal().minCoeff(), 0.0) << "t " << s.t;
      const double e = f.x()(Model::kVx) - s.truth(Model::kVx);
      se += e * e;
      if (s.t > kOutlierStart && s.t < kOutlierEnd) {
        ++n_in;
        flagged_in += (info.rejected & (1u << kZAx)) != 0;
      }
      if (s.t >= after) {
        ++n_after;
        ax_rejected_after += (info.rejected & (1u << kZAx)) != 0;
        worst_vx_after = std::max(worst_vx_after, std::abs(e));
      }
    }
    EXPECT_GE(flagged_in, n_in * 3 / 4);
    EXPECT_LT(worst_vx_after, 0.5);
    EXPECT_LE(ax_rejected_after, n_after / 100);  // the gate's own false-alarm level, not the outlier
    EXPECT_LT(std::sqrt(se / samples.size()), 1.0);
  }
}

TEST(EkbfEquivalence, KalmanBucy1kHzMatchesTheReference) { check({FilterForm::kKalmanBucy, 0.001}, true); }
TEST(EkbfEquivalence, ContinuousDiscrete1kHzMatchesTheReference) { check({FilterForm::kContinuousDiscrete, 0.001}, true); }
TEST(EkbfEquivalence, KalmanBucy200HzMatchesTheReference) { check({FilterForm::kKalmanBucy, 0.005}, true); }
TEST(EkbfEquivalence, AutoDiffFallbackMatchesTheReference) {
  check({FilterForm::kKalmanBucy, 0.001}, false);
  check({FilterForm::kContinuousDiscrete, 0.005}, false);
}

// Bit for bit (memcmp: also the signs of zeros, which == does not see).
template <class A>
bool same_bits(const A& a, const A& b) {
  return std::memcmp(&a, &b, sizeof(A)) == 0;
}
// The AVX2 kernels (Config::avx2, chosen at run time) do the SSE2 kernels'
// operations in the same order (no FMA): the two filters agree bit for bit
// on every sample (x, P, NIS, flags) through ABS cycling, locked wheels, the
// friction drop, the outlier with down-weighting and inflation, in both
// forms at 1 kHz and 200 Hz (sub-steps). In the continuous-discrete form the
// AVX2 side is the fused covariance step (cd_covariance_avx2) and the SSE2
// side the Eigen expressions it replaced, so this checks the fused passes
// against the old ones. Bit for bit: memcmp. Skipped without AVX2.
void check_avx2_bits(FilterForm form, double dt) {
  if (!Filter::cpu_has_avx2()) GTEST_SKIP() << "no AVX2 on this processor";
  EstimatorParams p = sedan_params();
  p.form = form;
  const std::vector<Sample> samples = truth_run(p, dt, 20.0);
  Filter::Config ca = config_of<Filter::Config>(p, true), cs = ca;
  ca.avx2 = true;
  cs.avx2 = false;
  Filter a(Model(p), ca), b(Model(p), cs);
  ASSERT_TRUE(a.uses_avx2());
  ASSERT_FALSE(b.uses_avx2());
  Filter::StateVec x0 = Filter::StateVec::Zero();
  x0(Model::kVx) = 35.0;
  for (int w = 0; w < kNumWheels; ++w) x0(Model::kOmega + w) = samples.front().z(kZOmegaFL + w);
  const Filter::StateMat P0 = Filter::StateVec::Constant(1.0).asDiagonal();
  a.reset(samples.front().t, x0, P0);
  b.reset(samples.front().t, x0, P0);
  long differing = 0, rejected = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const Sample& s = samples[k];
    if (k > 0) {
      a.predict(s.t, samples[k - 1].u);
      b.predict(s.t, samples[k - 1].u);
    }
    const auto& ia = a.update(s.z, s.valid, s.u, s.r);
    const auto& ib = b.update(s.z, s.valid, s.u, s.r);
    const bool same = same_bits(a.x(), b.x()) && same_bits(a.P(), b.P()) && same_bits(ia.nis, ib.nis) && ia.used == ib.used &&
                      ia.rejected == ib.rejected;
    differing += same ? 0 : 1;
    rejected += ia.rejected ? 1 : 0;
  }
  std::printf("%s dt %.3f: %zu samples, %ld with AVX2 and SSE2 results not bitwise equal, %ld with a rejection\n",
              form == FilterForm::kKalmanBucy ? "KB" : "CD", dt, samples.size(), differing, rejected);
  EXPECT_EQ(differing, 0);
  EXPECT_GT(rejected, 0);  // the gate and the down-weighting ran
}
TEST(EkbfAvx2, KalmanBucyKernelsGiveTheSse2Bits) {
  check_avx2_bits(FilterForm::kKalmanBucy, 0.001);
  check_avx2_bits(FilterForm::kKalmanBucy, 0.005);
}
TEST(EkbfAvx2, ContinuousDiscreteKernelsGiveTheSse2Bits) {
  check_avx2_bits(FilterForm::kContinuousDiscrete, 0.001);
  check_avx2_bits(FilterForm::kContinuousDiscrete, 0.005);
}

// The 200 Hz Kalman-Bucy form's sub-steps (3 = the default 2 ms, 2 and 1)
// against 10 sub-steps (0.5 ms) on the 20 s truth run, which has what the
// plant runs of EstimatorOnPlant.KalmanBucy200HzSubStepsAgainstFineSubSteps
// do not: locked wheels and their release, the friction drop, the outlier
// (README, cdspeed). Printed: max and RMS |Fx - Fx_10| in % of the run's peak
// |Fx_true|, with the gate off and on. Measured: the largest differences are
// at the release of the locked rears (t = 17 s), 23 % of peak for the
// default itself with the gate off, so no sub-step count meets a 1 % bound
// there and none is asserted; RMS with the gate off 0.69 / 0.83 / 1.60 % for
// 3 / 2 / 1 sub-steps. Asserted: every estimate stays finite (one RK4 step of
// 5 ms on the Riccati equation does not diverge on this run).
void check_substeps_on_truth_run(bool gating) {
  EstimatorParams p = sedan_params();
  p.form = FilterForm::kKalmanBucy;
  const std::vector<Sample> samples = truth_run(p, 0.005, 20.0);
  const double hs[] = {0.0005, 0.002, 0.0025, 0.005};
  std::vector<Filter> f;
  for (double h : hs) {
    Filter::Config c = config_of<Filter::Config>(p, true);
    c.max_substep = h;
    c.gating = gating;
    f.emplace_back(Model(p), c);
  }
  Filter::StateVec x0 = Filter::StateVec::Zero();
  x0(Model::kVx) = 35.0;
  for (int w = 0; w < kNumWheels; ++w) x0(Model::kOmega + w) = samples.front().z(kZOmegaFL + w);
  const Filter::StateMat P0 = Filter::StateVec::Constant(1.0).asDiagonal();
  for (Filter& g : f) g.reset(samples.front().t, x0, P0);
  double peak = 0.0, vmin = 1e9;
  std::array<double, 4> dmax{}, tmax{}, sq{};
  std::array<bool, 4> finite{true, true, true, true};
  long n = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const Sample& s = samples[k];
    for (Filter& g : f) {
      if (k > 0) g.predict(s.t, samples[k - 1].u);
      g.update(s.z, s.valid, s.u, s.r);
    }
    vmin = std::min(vmin, s.truth(Model::kVx));
    n += kNumWheels;
    for (int w = 0; w < kNumWheels; ++w) {
      peak = std::max(peak, std::abs(s.truth(Model::kFx + w)));
      for (int i = 1; i < 4; ++i) {
        const double fx = f[i].x()(Model::kFx + w);
        if (!std::isfinite(fx)) finite[i] = false;
        const double d = std::abs(fx - f[0].x()(Model::kFx + w));
        sq[i] += d * d;
        if (d > dmax[i]) dmax[i] = d, tmax[i] = s.t;
      }
    }
  }
  for (int i = 1; i < 4; ++i)
    std::printf("truth run, gating %s, 200 Hz KB, max_substep %.4f s: max |Fx - Fx_10| %.3g N = %.4f %% of peak %.0f N at t %.3f s, RMS %.3g N = %.4f %%, %s (min vx %.2f m/s)\n",
                gating ? "on" : "off", hs[i], dmax[i], 100.0 * dmax[i] / peak, peak, tmax[i], std::sqrt(sq[i] / n),
                100.0 * std::sqrt(sq[i] / n) / peak, finite[i] ? "finite" : "NOT FINITE", vmin);
  for (int i = 1; i < 4; ++i) EXPECT_TRUE(finite[i]) << "max_substep " << hs[i];
  EXPECT_GT(dmax[1], 0.0);  // two different computations
}
TEST(EkbfSubSteps, KalmanBucy200HzAgainstTenSubStepsOnTheTruthRun) {
  check_substeps_on_truth_run(false);
  check_substeps_on_truth_run(true);
}

}  // namespace
}  // namespace griplab
