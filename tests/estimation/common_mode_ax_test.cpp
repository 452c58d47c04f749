// EstimatorParams::common_mode_excludes_ax on synthetic frames of a car
// braking straight at a constant deceleration, with consistent wheel speeds,
// brake pressures and accelerometer, and then a +2 m/s^2 bias on ax for 0.5 s
// (the closed-loop imu_bias_step case of tests/experiments/sensor_fault_test.cpp):
// - ax is left out of an update exactly when the wheels' common-mode CUSUM
//   was in alarm before it (and never with the key off, nor before the bias);
// - the bias is what raises the alarm (none before it);
// - fused, the bias is integrated into vx (more than half of bias x duration,
//   1 m/s); left out while the alarm holds, at most 3/4 of that.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";
EstimatorParams nominal() { return estimator_params_from_vehicle(load_vehicle_file(kSedan)); }

constexpr double kDt = 0.005;
constexpr double kV0 = 20.0;      // m/s at t = 0
constexpr double kDecel = 6.0;    // m/s^2
constexpr double kSlip = 0.05;    // every wheel
constexpr double kBias = 2.0;     // m/s^2 on ax
constexpr double kBiasStart = 0.8, kBiasEnd = 1.3;  // s
constexpr int kFrames = 360;      // 1.8 s: ends at 9.2 m/s, above health_min_speed

double speed(double t) { return kV0 - kDecel * t; }

// Frame k: the car at speed(t), each wheel at slip kSlip, the brake pressure
// whose torque balances the wheel (Iw omegadot = -R Fx - T_b, Fx = -m a / 4),
// IMU and wheel readings with the estimator's own noise.
SensorFrame braking(const EstimatorParams& p, int k, std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const double t = k * kDt;
  SensorFrame s;
  s.t = t;
  s.ax = -kDecel + p.sigma_ax * n(*rng) + (t >= kBiasStart && t < kBiasEnd ? kBias : 0.0);
  s.ay = p.sigma_ay * n(*rng);
  s.r = p.sigma_r * n(*rng);
  s.p = p.sigma_p * n(*rng);
  const double omega = speed(t) * (1.0 - kSlip) / p.wheel_radius, omegadot = -kDecel * (1.0 - kSlip) / p.wheel_radius;
  const double fx = -p.mass * kDecel / 4.0;
  for (int w = 0; w < kNumWheels; ++w) {
    s.omega[w] = omega + p.sigma_omega * n(*rng);
    const double tb = -p.wheel_radius * fx - p.wheel_inertia * omegadot;
    s.pbrake[w] = tb / p.brake_gain[axle_of(w)];
  }
  s.steer_sw = 0.0;
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | kHasPressure;
  for (int w = 0; w < kNumWheels; ++w) s.valid |= omega_bit(w);
  return s;
}

// Runs the braking frames; returns vx_est - vx before and at the end of the
// bias and counts the frames with the alarm and with ax left out.
struct BrakeRun {
  double vx_error_before = NAN, vx_error_at_end = NAN;  // vx_est - vx on the last frame before the bias and of the bias
  double integrated() const { return vx_error_at_end - vx_error_before; }  // what the bias added to vx
  int alarms_before_bias = 0, alarms_in_bias = 0, excluded = 0, mismatches = 0;
};

BrakeRun run(const EstimatorParams& p, int* fused_at_end = nullptr) {
  TireForceEstimator est(p);
  std::mt19937 rng(11);
  BrakeRun r;
  for (int k = 0; k < kFrames; ++k) {
    const bool alarm = est.sensor_health().cusum_alarm();  // what the update of frame k sees
    const SensorFrame s = braking(p, k, &rng);
    const TireForceEstimate& e = est.update(s);
    if (alarm) (s.t < kBiasStart ? r.alarms_before_bias : r.alarms_in_bias) += 1;
    r.excluded += est.ax_excluded();
    if (est.ax_excluded() != (p.common_mode_excludes_ax && alarm)) ++r.mismatches;
    if (s.t < kBiasStart) r.vx_error_before = e.vx - speed(s.t);
    if (s.t < kBiasEnd) r.vx_error_at_end = e.vx - speed(s.t);
    if (fused_at_end && s.t >= kBiasEnd + 0.2) *fused_at_end += !est.ax_excluded();
  }
  return r;
}

TEST(CommonModeExcludesAx, AnAxBiasIsLeftOutWhileTheCommonModeAlarmHoldsAndLessOfItIsIntegratedIntoVx) {
  EXPECT_TRUE(nominal().common_mode_excludes_ax);  // on by default since keys4 (with the rejoin rule)
  // The plain exclusion (falarm) against the filter without the health keys.
  EstimatorParams off = nominal();
  off.adaptive_force_noise = off.force_noise_speed_bound = off.common_mode_excludes_ax = off.ax_rejoin_on_agreement = false;
  EstimatorParams on = off;
  on.common_mode_excludes_ax = true;
  const BrakeRun a = run(on), b = run(off);
  std::printf("key on: alarm on %d of the bias's frames, ax left out of %d updates, the bias added %.3f m/s to vx\n", a.alarms_in_bias,
              a.excluded, a.integrated());
  std::printf("key off: alarm on %d of the bias's frames, the bias added %.3f m/s to vx (bias x duration %.2f m/s)\n", b.alarms_in_bias,
              b.integrated(), kBias * (kBiasEnd - kBiasStart));
  // Consistent frames raise no alarm; the bias does, with either setting.
  EXPECT_EQ(a.alarms_before_bias, 0);
  EXPECT_EQ(b.alarms_before_bias, 0);
  EXPECT_GT(a.alarms_in_bias, 0);
  EXPECT_GT(b.alarms_in_bias, 0);
  // ax is left out exactly while the alarm holds, and never with the key off.
  EXPECT_EQ(a.mismatches, 0);
  EXPECT_EQ(b.mismatches, 0);
  EXPECT_GT(a.excluded, 0);
  EXPECT_EQ(b.excluded, 0);
  // What the fused bias does to vx: the estimator that fuses it integrates
  // most of it (the slips are free, the wheels do not observe vx). Left out
  // while the alarm holds, the bias is integrated only while the alarm is
  // down: once ax is out the common mode goes, the CUSUM clears and ax is
  // fused again until the next alarm (README, falarm: what is left), so a
  // part remains, but clearly less.
  EXPECT_GT(b.integrated(), 0.5 * kBias * (kBiasEnd - kBiasStart));
  EXPECT_LT(a.integrated(), 0.75 * b.integrated());
  EXPECT_GT(a.integrated(), -0.1);  // and nothing is overcorrected
}

// ax_rejoin_on_agreement: the alarm is taken as ax's only when ax itself was
// over its gate from max_reject_time before the CUSUM left 0 (the bias's
// step), and ax then stays out until its innovation against the full S is
// inside the gate with the alarm down. The bias is still left out (no frame
// before it), less of it reaches vx than fused, and ax is fused again once
// the bias has gone.
TEST(CommonModeExcludesAx, WithRejoinOnAgreementAStepBiasIsLeftOutUntilAxAgreesAgain) {
  EXPECT_TRUE(nominal().ax_rejoin_on_agreement);  // on by default since keys4
  EstimatorParams off = nominal();
  off.adaptive_force_noise = off.force_noise_speed_bound = off.common_mode_excludes_ax = off.ax_rejoin_on_agreement = false;
  EstimatorParams on = off;
  on.common_mode_excludes_ax = on.ax_rejoin_on_agreement = true;
  int fused_after = 0;
  const BrakeRun a = run(on, &fused_after), b = run(off);
  std::printf("rejoin: ax left out of %d updates, the bias added %.3f m/s to vx (fused %.3f); ax fused on %d frames from 0.2 s after it\n",
              a.excluded, a.integrated(), b.integrated(), fused_after);
  EXPECT_EQ(a.alarms_before_bias, 0);
  EXPECT_GT(a.excluded, 0);
  EXPECT_LT(a.integrated(), 0.75 * b.integrated());
  EXPECT_GT(a.integrated(), -0.1);
  const int frames_after = kFrames - static_cast<int>(std::lround((kBiasEnd + 0.2) / kDt));
  EXPECT_EQ(fused_after, frames_after);  // the bias has gone: ax agrees and is fused on every frame
}

}  // namespace
}  // namespace griplab
