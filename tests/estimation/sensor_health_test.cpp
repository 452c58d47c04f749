// The sensor-level fault checks (estimation/sensor_health.hpp) on synthetic
// frames with known answers: a stuck noisy channel is excluded after the run
// length its learnt repeat rate makes improbable, a noise-free one never; a
// gyro at its range (excluded and a fault); a 0 wheel reading sooner than the tooth-wheel sensor can
// give one; the wheel rate bound from the torques; the CUSUM's detection and
// clearing delays in closed form; the scenario keys.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "tests/estimation/estimator_key_errors.hpp"
#include "estimation/sensor_health.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";
EstimatorParams nominal() { return estimator_params_from_vehicle(load_vehicle_file(kSedan)); }

constexpr double kDt = 0.005;
const PerWheel<double> kNoTorque{0.0, 0.0, 0.0, 0.0};

// A frame at sample k: IMU and wheel speeds valid, wheels at omega (+ noise).
SensorFrame frame(int k, double omega, std::mt19937* rng, double noise = 0.07) {
  std::normal_distribution<double> n(0.0, 1.0);
  SensorFrame s;
  s.t = k * kDt;
  s.ax = -8.0 + 0.05 * n(*rng);
  s.ay = 0.05 * n(*rng);
  s.r = 0.01 + 0.002 * n(*rng);
  s.p = 0.002 * n(*rng);
  for (int w = 0; w < kNumWheels; ++w) s.omega[w] = omega + noise * n(*rng);
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasOmegaFL | omega_bit(1) | omega_bit(2) | omega_bit(3);
  return s;
}

constexpr std::uint32_t bit(int ch) { return 1u << ch; }

TEST(SensorHealth, AStuckNoisyWheelIsExcludedAfterThreeRepeatsAndRejoins) {
  SensorHealth h(nominal());
  std::mt19937 rng(1);
  for (int k = 0; k < 300; ++k) ASSERT_EQ(h.screen(frame(k, 60.0, &rng), kNoTorque, kNoTorque), 0u) << k;
  EXPECT_FALSE(h.fault(300 * kDt));
  // fr stuck at its last reading: the 1st and 2nd repeats pass, the 3rd is
  // the verdict (the learnt repeat rate is ~0, floored at 1e-3: 1e-3^3 < 1e-6).
  {
    SensorFrame s = frame(300, 60.0, &rng);
    s.omega[kFR] = 61.234;  // its last reading before the fault
    EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  }
  for (int k = 301; k < 320; ++k) {
    SensorFrame s = frame(k, 60.0, &rng);
    s.omega[kFR] = 61.234;
    const std::uint32_t out = h.screen(s, kNoTorque, kNoTorque);
    if (k < 303) EXPECT_EQ(out, 0u) << k;
    else EXPECT_EQ(out, bit(kZOmegaFL + kFR)) << k;
    if (k >= 303) {
      EXPECT_TRUE(h.fault(s.t));
      EXPECT_TRUE(h.wheel_fault(kFR, s.t));
      EXPECT_FALSE(h.wheel_fault(kFL, s.t));
    }
  }
  // It changes again: accepted at once, the fault is held for fault_hold only.
  SensorFrame s = frame(320, 60.0, &rng);
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  EXPECT_TRUE(h.fault(s.t));
  EXPECT_FALSE(h.fault(s.t + nominal().fault_hold + 1e-9));
}

TEST(SensorHealth, ANoiseFreeConstantChannelIsNeverStuck) {
  SensorHealth h(nominal());
  std::mt19937 rng(2);
  for (int k = 0; k < 2000; ++k) {
    SensorFrame s = frame(k, 60.0, &rng, 0.0);  // wheels exactly 60 rad/s
    s.ay = 0.0;                                  // and ay exactly 0
    ASSERT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u) << k;
  }
  EXPECT_FALSE(h.fault(2000 * kDt));
}

TEST(SensorHealth, RepeatThresholdFollowsTheLearntRate) {
  // A quantised accelerometer repeats often (here every 4th sample on average
  // by construction): threshold ceil(log 1e-6 / log rate) = 10 for rate 0.25.
  SensorHealth h(nominal());
  std::mt19937 rng(3);
  double ax = 0.0;
  for (int k = 0; k < 2000; ++k) {
    SensorFrame s = frame(k, 60.0, &rng);
    if (k % 4 != 0) ax += 0.01;  // changes in 3 of 4 samples
    s.ax = ax;
    h.screen(s, kNoTorque, kNoTorque);
    ASSERT_EQ(h.clipped() & bit(kZAx), 0u) << k;
  }
  int first = -1;
  for (int k = 2000; k < 2020; ++k) {
    SensorFrame s = frame(k, 60.0, &rng);
    s.ax = ax;
    h.screen(s, kNoTorque, kNoTorque);
    if ((h.clipped() & bit(kZAx)) && first < 0) first = k - 2000 + 1;  // repeats so far
  }
  const int expected = static_cast<int>(std::ceil(std::log(1e-6) / std::log(0.25)));
  EXPECT_NEAR(first, expected, 1);
}

// A gyro at its range is clipped: excluded and a health fault (the estimator
// feeds the yaw-rate channel the kinematic yaw rate instead); the fault is
// held for fault_hold after the last clipped reading. A non-finite IMU
// reading is excluded and a fault too.
TEST(SensorHealth, AGyroAtItsRangeIsExcludedAndAFault) {
  EstimatorParams p = nominal();
  p.gyro_range = 0.1;
  SensorHealth h(p);
  std::mt19937 rng(4);
  for (int k = 0; k < 100; ++k) ASSERT_EQ(h.screen(frame(k, 60.0, &rng), kNoTorque, kNoTorque), 0u);
  EXPECT_FALSE(h.fault(100 * kDt));
  SensorFrame s = frame(100, 60.0, &rng);
  s.r = 0.1;
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), bit(kZR));
  EXPECT_EQ(h.clipped(), bit(kZR));
  EXPECT_TRUE(h.fault(s.t));
  s = frame(101, 60.0, &rng);
  s.r = -0.1;
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), bit(kZR));
  EXPECT_EQ(h.clipped(), bit(kZR));
  s = frame(102, 60.0, &rng);
  s.r = 0.0999;
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  EXPECT_EQ(h.clipped(), 0u);
  EXPECT_TRUE(h.fault(101 * kDt + 0.999 * p.fault_hold));
  EXPECT_FALSE(h.fault(101 * kDt + p.fault_hold));
  // Without a known range the same reading passes (no repeats).
  SensorHealth h0(nominal());
  std::mt19937 r0(4);
  for (int k = 0; k < 100; ++k) h0.screen(frame(k, 60.0, &r0), kNoTorque, kNoTorque);
  s = frame(100, 60.0, &r0);
  s.r = 0.1;
  h0.screen(s, kNoTorque, kNoTorque);
  EXPECT_EQ(h0.clipped(), 0u);
  EXPECT_FALSE(h0.fault(s.t));
  // A non-finite reading is excluded.
  s = frame(101, 60.0, &r0);
  s.ax = NAN;
  EXPECT_EQ(h0.screen(s, kNoTorque, kNoTorque), bit(kZAx));
  EXPECT_TRUE(h0.fault(s.t));
}

TEST(SensorHealth, AZeroSoonerThanTheSensorCanGiveOneIsExcludedUntilANonZeroReading) {
  const EstimatorParams p = nominal();
  const double t_zero = 2.0 * M_PI / (p.wheel_teeth * p.wheel_speed_min);  // 65 ms by default
  SensorHealth h(p);
  std::mt19937 rng(5);
  for (int k = 0; k < 100; ++k) h.screen(frame(k, 60.0, &rng), kNoTorque, kNoTorque);
  for (int k = 100; k < 130; ++k) {  // fl reads 0 for 150 ms (an open circuit)
    SensorFrame s = frame(k, 60.0, &rng);
    s.omega[kFL] = 0.0;
    EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), bit(kZOmegaFL)) << k;  // latched beyond t_zero too
    EXPECT_TRUE(h.wheel_fault(kFL, s.t));
  }
  SensorFrame s = frame(130, 60.0, &rng);
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  // A wheel that falls silent (no sample) for t_zero and then reads 0: a real stop.
  SensorHealth h2(p);
  for (int k = 0; k < 100; ++k) h2.screen(frame(k, 10.0, &rng), kNoTorque, kNoTorque);
  const int silent = static_cast<int>(std::ceil(t_zero / kDt));
  for (int k = 100; k < 100 + silent; ++k) {
    SensorFrame q = frame(k, 10.0, &rng);
    q.valid &= ~kHasOmegaFL;
    h2.screen(q, kNoTorque, kNoTorque);
  }
  SensorFrame q = frame(100 + silent, 10.0, &rng);
  q.omega[kFL] = 0.0;
  EXPECT_EQ(h2.screen(q, kNoTorque, kNoTorque), 0u);
  EXPECT_FALSE(h2.wheel_fault(kFL, q.t));
}

TEST(SensorHealth, WheelRateBoundFromTheTorques) {
  const EstimatorParams p = nominal();
  const double f_lim = 1.5 * 0.5 * p.mass * 9.80665;
  const double up = p.wheel_radius * f_lim / p.wheel_inertia;  // rad/s^2 without drive torque
  const double noise = 5.0 * std::sqrt(2.0) * p.sigma_omega;
  const double allowed_up = up * 2.0 * kDt + noise;  // one interval since the last reading, plus one
  SensorHealth h(p);
  std::mt19937 rng(6);
  for (int k = 0; k < 100; ++k) h.screen(frame(k, 60.0, &rng, 0.0), kNoTorque, kNoTorque);
  SensorFrame s = frame(100, 60.0, &rng, 0.0);
  s.omega[kRL] = 60.0 + 0.99 * allowed_up;  // just inside: accepted
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  s = frame(101, 60.0, &rng, 0.0);
  s.omega[kRL] = 60.0 + 0.99 * allowed_up + 1.01 * allowed_up;  // just outside: excluded, a single one is no fault
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), bit(kZOmegaFL + kRL));
  EXPECT_FALSE(h.fault(s.t));
  // A second implausible reading within intermittent_window: the wheel is faulty.
  for (int k = 102; k < 110; ++k) h.screen(frame(k, 60.0, &rng, 0.0), kNoTorque, kNoTorque);
  s = frame(110, 60.0, &rng, 0.0);
  s.omega[kRL] = 60.0 + 3.0 * allowed_up;
  EXPECT_EQ(h.screen(s, kNoTorque, kNoTorque), bit(kZOmegaFL + kRL));
  EXPECT_TRUE(h.fault(s.t));
  EXPECT_TRUE(h.wheel_fault(kRL, s.t));
  // Down: the brake torque widens the bound (1.5 x capacity: pad friction).
  SensorHealth hb(p);
  for (int k = 0; k < 100; ++k) hb.screen(frame(k, 60.0, &rng, 0.0), kNoTorque, kNoTorque);
  const double tb = 2000.0;
  const double down = (1.5 * tb + p.wheel_radius * f_lim) / p.wheel_inertia;
  const PerWheel<double> brake{tb, tb, tb, tb};
  s = frame(100, 60.0, &rng, 0.0);
  s.omega[kFL] = 60.0 - 0.99 * (down * 2.0 * kDt + noise);
  EXPECT_EQ(hb.screen(s, brake, kNoTorque), 0u);
  SensorHealth hc(p);
  for (int k = 0; k < 100; ++k) hc.screen(frame(k, 60.0, &rng, 0.0), kNoTorque, kNoTorque);
  s = frame(100, 60.0, &rng, 0.0);
  s.omega[kFL] = 60.0 - 0.99 * (down * 2.0 * kDt + noise);
  EXPECT_EQ(hc.screen(s, kNoTorque, kNoTorque), bit(kZOmegaFL));  // the same drop without brake torque
}

// CUSUM on the common-mode normalised wheel innovation e: with e constant,
// g grows by e - k per sample, so it passes h after floor(h / (e - k)) + 1
// samples, and from the cap 2 h it falls by k + e' per sample.
TEST(SensorHealth, CusumDetectsAPersistentCommonModeAndClearsInClosedForm) {
  const EstimatorParams p = nominal();  // k = 2, h = 10
  SensorHealth h(p);
  const PerWheel<double> om{60.0, 60.0, 60.0, 60.0};
  const std::uint32_t used = 0xF0u;
  double nu[kEstMeasurements] = {0};
  auto feed = [&](double e, double vx) {
    for (int w = 0; w < kNumWheels; ++w) nu[kZOmegaFL + w] = e;
    h.after_update(used, nu, om, vx);
  };
  // Zero-mean +-1.5 alternation (fault-free-like): never.
  for (int k = 0; k < 1000; ++k) {
    feed(k % 2 ? 1.5 : -1.5, 20.0);
    ASSERT_FALSE(h.cusum_alarm()) << k;
  }
  // A constant -1.5 (the fault-free residual lag is about -1): never.
  for (int k = 0; k < 1000; ++k) {
    feed(-1.5, 20.0);
    ASSERT_FALSE(h.cusum_alarm()) << k;
  }
  // +4 sigma: g = 2 n, alarm when 2 n > 10, i.e. at n = 6.
  int n = 0;
  while (!h.cusum_alarm() && n < 100) feed(4.0, 20.0), ++n;
  EXPECT_EQ(n, 6);
  // An outlier counts as 5 sigma (clipped): 3 n > 10 at n = 4.
  SensorHealth h2(p);
  n = 0;
  while (!h2.cusum_alarm() && n < 100) {
    for (int w = 0; w < kNumWheels; ++w) nu[kZOmegaFL + w] = 1e6;
    h2.after_update(used, nu, om, 20.0);
    ++n;
  }
  EXPECT_EQ(n, 4);
  // From the cap (2 h = 20) with e = 0: g = 20 - 2 m <= 10 at m = 5.
  for (int k = 0; k < 50; ++k) feed(4.0, 20.0);
  EXPECT_DOUBLE_EQ(h.cusum_plus(), 20.0);
  int m = 0;
  while (h.cusum_alarm() && m < 100) feed(0.0, 20.0), ++m;
  EXPECT_EQ(m, 5);
  // Below health_min_speed nothing is judged (reset).
  for (int k = 0; k < 50; ++k) feed(4.0, 20.0);
  feed(4.0, 0.5 * p.health_min_speed);
  EXPECT_FALSE(h.cusum_alarm());
  EXPECT_EQ(h.cusum_plus(), 0.0);
  // Zero readings and unused channels do not count.
  SensorHealth h3(p);
  const PerWheel<double> zero{0.0, 0.0, 0.0, 0.0};
  for (int k = 0; k < 50; ++k) {
    for (int w = 0; w < kNumWheels; ++w) nu[kZOmegaFL + w] = 4.0;
    h3.after_update(used, nu, zero, 20.0);
    h3.after_update(0u, nu, om, 20.0);
  }
  EXPECT_FALSE(h3.cusum_alarm());
}

TEST(SensorHealth, ChecksOffExcludeNothing) {
  EstimatorParams p = nominal();
  p.sensor_checks = false;
  SensorHealth h(p);
  std::mt19937 rng(8);
  for (int k = 0; k < 200; ++k) {
    SensorFrame s = frame(k, 60.0, &rng);
    s.omega[kFR] = 61.0;  // stuck
    if (k > 100) s.omega[kFL] = 0.0;
    ASSERT_EQ(h.screen(s, kNoTorque, kNoTorque), 0u);
  }
  EXPECT_FALSE(h.fault(1.0));
}

TEST(SensorHealth, ScenarioKeysApplyAndBadValuesAreErrors) {
  EstimatorParams p = nominal();
  Json j = {{"sensor_checks", false}, {"repeat_false_alarm", 1e-8}, {"gyro_range_radps", 1.5}, {"wheel_cusum_drift", 2.5},
            {"wheel_cusum_threshold", 12.0}, {"health_min_speed_mps", 4.0}, {"fault_hold_s", 0.1}, {"intermittent_window_s", 0.2}};
  JsonObject o(j, "s.json", "estimator");
  parse_estimator_keys(o, &p);
  EXPECT_FALSE(p.sensor_checks);
  EXPECT_EQ(p.repeat_false_alarm, 1e-8);
  EXPECT_EQ(p.gyro_range, 1.5);
  EXPECT_EQ(p.wheel_cusum_drift, 2.5);
  EXPECT_EQ(p.wheel_cusum_threshold, 12.0);
  EXPECT_EQ(p.health_min_speed, 4.0);
  EXPECT_EQ(p.fault_hold, 0.1);
  EXPECT_EQ(p.intermittent_window, 0.2);
  expect_estimator_key_errors(nominal(), {Json{{"repeat_false_alarm", 0.5}}, Json{{"gyro_range_radps", -1.0}}, Json{{"wheel_cusum_threshold", 0.0}},
                          Json{{"fault_hold_s", -0.1}}, Json{{"sensor_check", true}}});
}

}  // namespace
}  // namespace griplab
