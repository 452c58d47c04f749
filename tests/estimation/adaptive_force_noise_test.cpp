// The innovation-matched force process noise of the tire-force estimator
// (EstimatorParams::adaptive_force_noise) on synthetic frames of a car
// coasting at 20 m/s:
// - while every wheel reading is inside its gate the scale stays exactly 1 and
//   the estimate is bitwise that of the estimator without the rule;
// - when one wheel's readings leave the gate, every wheel's scale follows the
//   rule exactly (the others' move too: that wheel's reading moves vx): times min(nu^2 / G, 10)^g per
//   reading over the gate G = chi2(1, gate_probability), times exp(-g) per
//   reading inside it, clamped to [1, force_noise_max_scale], unchanged while
//   the sensor checks hold a fault of the wheel; it returns to exactly 1
//   once the readings agree again;
// - its speed bound (health9b): s_w <= max(1, (v_max,w / |vx|)^6) with
//   v_max,w = 10 Fz_static,w R^2 / (Iw omega_f), omega_f = (q_dfx (R/Iw)^2 /
//   (sigma_omega^2 T))^(1/6) from the estimator's own parameters; at 20 m/s,
//   above the sedan's v_max, the same transient leaves the scale at exactly 1
//   (bitwise the estimator without the rule);
// - the keys and their bad values.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "tests/estimation/estimator_key_errors.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";
EstimatorParams nominal() { return estimator_params_from_vehicle(load_vehicle_file(kSedan)); }

constexpr double kDt = 0.005;
constexpr double kSpeed = 20.0;  // m/s

// Frame k of a car coasting at kSpeed: IMU and wheel speeds with noise of the
// estimator's own sigmas, no steer, no brake; fl reads `fl_offset` more.
SensorFrame coasting(const EstimatorParams& p, int k, std::mt19937* rng, double fl_offset) {
  std::normal_distribution<double> n(0.0, 1.0);
  SensorFrame s;
  s.t = 0.1 + k * kDt;
  s.ax = p.sigma_ax * n(*rng);
  s.ay = p.sigma_ay * n(*rng);
  s.r = p.sigma_r * n(*rng);
  s.p = p.sigma_p * n(*rng);
  for (int w = 0; w < kNumWheels; ++w) s.omega[w] = kSpeed / p.wheel_radius + p.sigma_omega * n(*rng);
  s.omega[kFL] += fl_offset;
  s.steer_sw = 0.0;
  s.pbrake = {0.0, 0.0, 0.0, 0.0};
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | kHasPressure;
  for (int w = 0; w < kNumWheels; ++w) s.valid |= omega_bit(w);
  return s;
}

bool same_estimate(const TireForceEstimate& a, const TireForceEstimate& b) {
  return a.vx == b.vx && a.vy == b.vy && a.r == b.r && a.fx == b.fx && a.omega == b.omega && a.P == b.P && a.healthy == b.healthy;
}

TEST(AdaptiveForceNoise, ScaleIsOneWhileConsistentAndFollowsItsRuleWhenAWheelLeavesTheGate) {
  EstimatorParams p = nominal();
  EXPECT_TRUE(p.adaptive_force_noise);  // on by default since keys4
  // The rule alone (the ax keys, on by default, never act here: no common-mode alarm).
  p.common_mode_excludes_ax = p.ax_rejoin_on_agreement = false;
  p.adaptive_force_noise = true;
  p.force_noise_speed_bound = true;
  p.force_noise_max_speed = 1000.0;  // v_max far above 20 m/s: the bound is force_noise_max_scale
  EstimatorParams off = p;
  off.adaptive_force_noise = false;
  TireForceEstimator est(p), ref(off);
  const double gate = chi_square_quantile(1, p.gate_probability);
  const double g = p.force_noise_gain;
  std::mt19937 rng_a(3), rng_b(3);
  // Consistent frames: nothing is added, bitwise the estimator without the rule.
  int k = 0;
  for (; k < 200; ++k) {
    const TireForceEstimate& a = est.update(coasting(p, k, &rng_a, 0.0));
    const TireForceEstimate& b = ref.update(coasting(off, k, &rng_b, 0.0));
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(est.force_noise_scale()[w], 1.0) << "k " << k << " wheel " << w;
    ASSERT_TRUE(same_estimate(a, b)) << k;
  }
  // fl reads a transient that the coasting model cannot follow: 2 rad/s more
  // per sample for 20 samples (400 rad/s^2: inside the sensor checks' rate
  // bound, far outside the filter's gate) and back down the same way, then
  // agrees with the car again.
  PerWheel<double> peak{1.0, 1.0, 1.0, 1.0};
  int over = 0;
  for (int j = 0; j < 400; ++j, ++k) {
    PerWheel<double> others;
    for (int w = 0; w < kNumWheels; ++w) others[w] = est.force_noise_scale()[w];
    est.update(coasting(p, k, &rng_a, 2.0 * std::max(0, 20 - std::abs(j - 20))));
    const auto& info = est.filter().last_update();
    const double t = 0.1 + k * kDt;
    const double v = std::max(std::abs(est.filter().x()(EstimationModel::kVx)), 0.5);
    for (int w = 0; w < kNumWheels; ++w) {
      const int ch = kZOmegaFL + w;
      ASSERT_EQ(est.force_noise_max_speed()[w], 1000.0);
      const double bound = std::clamp(std::pow(1000.0 / v, 6.0), 1.0, p.force_noise_max_scale);
      double expect = std::min(others[w], bound);
      if ((info.used & (1u << ch)) && !est.sensor_health().wheel_fault(w, t)) {
        const double e = info.innovation(ch) * info.innovation(ch) / info.innovation_var(ch);
        expect = others[w] * (e > gate ? std::pow(std::min(e / gate, 10.0), g) : std::exp(-g));
        expect = std::clamp(expect, 1.0, bound);
        if (w == kFL && e > gate) ++over;
      }
      ASSERT_NEAR(est.force_noise_scale()[w], expect, 1e-12 * expect) << "j " << j << " wheel " << w;
      peak[w] = std::max(peak[w], est.force_noise_scale()[w]);
    }
  }
  std::printf("fl readings over the gate: %d; largest scale fl %.1f, fr %.2f, rl %.2f, rr %.2f\n", over, peak[kFL], peak[kFR],
              peak[kRL], peak[kRR]);
  EXPECT_GE(over, 2);        // the ramp did leave the gate
  EXPECT_GT(peak[kFL], 3.0);  // and fl's force noise was raised (the others' too: fl's reading moves vx, which they measure)
  for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(est.force_noise_scale()[w], 1.0) << w;  // back inside the gate: exactly 1
  EXPECT_TRUE(est.estimate().healthy);
}

TEST(AdaptiveForceNoise, SpeedBoundIsWhereTheWheelTireModeOutrunsTheFilterAndHoldsTheScaleAtOneAboveIt) {
  EstimatorParams p = nominal();
  EXPECT_TRUE(p.force_noise_speed_bound);  // on by default since keys4 (README, health9b, falarm, keys4)
  EXPECT_EQ(p.force_noise_max_speed, 0.0);  // computed from the estimator's parameters
  p.common_mode_excludes_ax = p.ax_rejoin_on_agreement = false;
  p.adaptive_force_noise = true;
  p.force_noise_speed_bound = true;
  EstimatorParams off = p;
  off.adaptive_force_noise = false;
  TireForceEstimator est(p), ref(off);
  std::mt19937 rng_a(5), rng_b(5);
  // The closed form, with the reading interval of these frames.
  const double gain = p.wheel_radius / p.wheel_inertia;
  const double omega_f = std::pow(p.q_dfx * gain * gain / (p.sigma_omega * p.sigma_omega * kDt), 1.0 / 6.0);
  const double L = p.a + p.b;
  for (int k = 0; k < 600; ++k) {
    const double bump = k < 200 ? 0.0 : 2.0 * std::max(0, 20 - std::abs(k - 220));  // the same fl transient
    const TireForceEstimate& a = est.update(coasting(p, k, &rng_a, bump));
    const TireForceEstimate& b = ref.update(coasting(off, k, &rng_b, bump));
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(est.force_noise_scale()[w], 1.0) << "k " << k << " wheel " << w;
    ASSERT_TRUE(same_estimate(a, b)) << k;
  }
  PerWheel<double> vmax;
  for (int w = 0; w < kNumWheels; ++w) {
    const double fz = 0.5 * p.mass * kGravity * (axle_of(w) == kFront ? p.b : p.a) / L;
    vmax[w] = 10.0 * fz * p.wheel_radius * gain / omega_f;
    EXPECT_NEAR(est.force_noise_max_speed()[w], vmax[w], 1e-6 * vmax[w]) << w;
  }
  std::printf("omega_f %.1f rad/s; v_max front %.2f m/s, rear %.2f m/s\n", omega_f, vmax[kFL], vmax[kRL]);
  // Physical bounds for a car: the mode outruns the filter at walking speed
  // and not at motorway speed; the rear (lighter) axle's speed is lower.
  EXPECT_GT(vmax[kFL], 3.0);
  EXPECT_LT(vmax[kFL], kSpeed);  // why nothing moved above
  EXPECT_LT(vmax[kRL], vmax[kFL]);
}

TEST(AdaptiveForceNoise, KeysApplyAndBadValuesAreErrors) {
  EstimatorParams p = nominal();
  EXPECT_EQ(p.force_noise_gain, 0.5);
  EXPECT_EQ(p.force_noise_max_scale, 1000.0);
  // The four health keys are on by default (keys4); each can be switched off.
  EXPECT_TRUE(p.adaptive_force_noise);
  EXPECT_TRUE(p.force_noise_speed_bound);
  EXPECT_TRUE(p.common_mode_excludes_ax);
  EXPECT_TRUE(p.ax_rejoin_on_agreement);
  Json j = {{"adaptive_force_noise", false}, {"force_noise_gain", 0.25}, {"force_noise_max_scale", 50.0}, {"force_noise_speed_bound", false},
            {"force_noise_max_speed_mps", 8.0}, {"common_mode_excludes_ax", false}, {"ax_rejoin_on_agreement", false}};
  JsonObject o(j, "s.json", "estimator");
  parse_estimator_keys(o, &p);
  EXPECT_FALSE(p.adaptive_force_noise);
  EXPECT_EQ(p.force_noise_gain, 0.25);
  EXPECT_EQ(p.force_noise_max_scale, 50.0);
  EXPECT_FALSE(p.force_noise_speed_bound);
  EXPECT_EQ(p.force_noise_max_speed, 8.0);
  EXPECT_FALSE(p.common_mode_excludes_ax);
  EXPECT_FALSE(p.ax_rejoin_on_agreement);
  Json j_on = {{"adaptive_force_noise", true}, {"force_noise_speed_bound", true}, {"common_mode_excludes_ax", true}, {"ax_rejoin_on_agreement", true}};
  JsonObject o_on(j_on, "s.json", "estimator");
  parse_estimator_keys(o_on, &p);
  EXPECT_TRUE(p.adaptive_force_noise && p.force_noise_speed_bound && p.common_mode_excludes_ax && p.ax_rejoin_on_agreement);
  expect_estimator_key_errors(nominal(), {Json{{"force_noise_gain", 0.0}}, Json{{"force_noise_gain", 3.0}}, Json{{"force_noise_max_scale", 0.5}}, Json{{"force_noise_max_speed_mps", -1.0}},
                          Json{{"adaptive_force_noise", 1.0}}, Json{{"adaptive_force_noises", true}}, Json{{"common_mode_excludes_ax", 1.0}}, Json{{"ax_rejoin_on_agreement", 1.0}}});
}

}  // namespace
}  // namespace griplab
