// TireForceEstimate::wheel_consistent for a wheel whose speed is not read
// (an invalid dropout: the samples are missing, not wrong). Synthetic frames
// of a car braking straight at a constant deceleration with consistent
// wheel speeds, brake pressures and IMU; the fl reading is left out for a
// while:
// - a gap of 0.5 s: fl is consistent until kWheelQuiet (0.1 s) after its last
//   reading and not from then until readings come again (its slip and force
//   run open loop, so the friction belief must not learn from them); the
//   other wheels stay consistent, and the estimate stays healthy (nothing is
//   wrong, the wheel's samples are only missing);
// - within 0.2 s of its first reading after the gap fl is consistent again;
// - a gap of 75 ms (the sensor's own longest gap, pitch / min_speed = 65 ms,
//   plus two samples) does not make it inconsistent while it lasts.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";
EstimatorParams nominal() { return estimator_params_from_vehicle(load_vehicle_file(kSedan)); }

constexpr double kDt = 0.005;
constexpr double kV0 = 20.0;    // m/s at t = 0
constexpr double kDecel = 6.0;  // m/s^2
constexpr double kSlip = 0.05;  // every wheel
constexpr int kFrames = 360;    // 1.8 s: ends at 9.2 m/s
constexpr double kQuiet = 0.1;  // s: kWheelQuiet of the estimator

double speed(double t) { return kV0 - kDecel * t; }

// Frame k (as in common_mode_ax_test.cpp): the car at speed(t), each wheel at
// slip kSlip, the brake pressure that balances it, readings with the
// estimator's own noise; fl unread while gap_start <= t < gap_end.
SensorFrame braking(const EstimatorParams& p, int k, double gap_start, double gap_end, std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const double t = k * kDt;
  SensorFrame s;
  s.t = t;
  s.ax = -kDecel + p.sigma_ax * n(*rng);
  s.ay = p.sigma_ay * n(*rng);
  s.r = p.sigma_r * n(*rng);
  s.p = p.sigma_p * n(*rng);
  const double omega = speed(t) * (1.0 - kSlip) / p.wheel_radius, omegadot = -kDecel * (1.0 - kSlip) / p.wheel_radius;
  const double fx = -p.mass * kDecel / 4.0;
  for (int w = 0; w < kNumWheels; ++w) {
    s.omega[w] = omega + p.sigma_omega * n(*rng);
    s.pbrake[w] = (-p.wheel_radius * fx - p.wheel_inertia * omegadot) / p.brake_gain[axle_of(w)];
  }
  s.steer_sw = 0.0;
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | kHasPressure;
  for (int w = 0; w < kNumWheels; ++w)
    if (!(w == kFL && t >= gap_start - 1e-9 && t < gap_end - 1e-9)) s.valid |= omega_bit(w);
  return s;
}

TEST(UnreadWheel, AWheelWithoutReadingsIsNotConsistentFromTheQuietTimeOnAndRejoinsWithItsReadings) {
  const EstimatorParams p = nominal();
  const double gap_start = 0.8, gap_end = 1.3;
  const double last_read = gap_start - kDt;  // the last frame with fl's reading
  TireForceEstimator est(p);
  std::mt19937 rng(5);
  int unread_inconsistent = 0, others_inconsistent = 0, unhealthy = 0;
  double back_consistent_t = NAN;
  for (int k = 0; k < kFrames; ++k) {
    const SensorFrame s = braking(p, k, gap_start, gap_end, &rng);
    const TireForceEstimate& e = est.update(s);
    ASSERT_TRUE(e.valid) << s.t;
    for (int w : {kFR, kRL, kRR}) others_inconsistent += e.wheel_consistent[w] ? 0 : 1;
    unhealthy += e.healthy ? 0 : 1;
    if (s.t < gap_start - 1e-9) {
      if (s.t > 0.3) {
        ASSERT_TRUE(e.wheel_consistent[kFL]) << s.t;
      }
    } else if (s.t < gap_end - 1e-9) {
      // Consistent for the quiet time after the last reading, then not (the
      // frame at exactly the quiet time is left out: a rounding apart).
      const double since = s.t - last_read;
      if (std::abs(since - kQuiet) < 1e-6) continue;
      ASSERT_EQ(e.wheel_consistent[kFL], since < kQuiet) << s.t;
      unread_inconsistent += since > kQuiet ? 1 : 0;
    } else if (std::isnan(back_consistent_t) && e.wheel_consistent[kFL]) {
      back_consistent_t = s.t;
    }
  }
  // 0.5 s gap: unread from 0.1 s after the last reading to the end of the
  // gap (t = 0.900 .. 1.295 s).
  EXPECT_EQ(unread_inconsistent, 80);
  EXPECT_EQ(others_inconsistent, 0);
  EXPECT_EQ(unhealthy, 0);  // missing samples are not a fault
  ASSERT_FALSE(std::isnan(back_consistent_t));
  EXPECT_LE(back_consistent_t - gap_end, 0.2 + 1e-9);
}

TEST(UnreadWheel, AGapShorterThanTheQuietTimeKeepsTheWheelConsistent) {
  const EstimatorParams p = nominal();
  TireForceEstimator est(p);
  std::mt19937 rng(5);
  for (int k = 0; k < kFrames; ++k) {
    const SensorFrame s = braking(p, k, 0.8, 0.875, &rng);  // 15 samples unread
    const TireForceEstimate& e = est.update(s);
    // Before and during the gap (its first reading after it may leave the
    // gate, the state having run open loop: the gate's own rule, not this one).
    if (s.t > 0.3 && s.t < 0.875 - 1e-9) {
      for (int w = 0; w < kNumWheels; ++w) ASSERT_TRUE(e.wheel_consistent[w]) << s.t << " wheel " << w;
    }
  }
}

}  // namespace
}  // namespace griplab
