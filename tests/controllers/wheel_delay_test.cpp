// The wheel-speed predictor for delayed wheel-speed messages
// (controllers/wheel_delay.hpp): closed forms on a synthetic wheel with a
// known tire torque and a varying brake torque, the stale flag from the
// messages' stamps, and the cases it must not predict.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "controller_fixtures.hpp"
#include "controllers/wheel_delay.hpp"

namespace griplab {
namespace {

constexpr double kDt = 5e-3;

// A wheel spinning down under J domega/dt = D - T_b(t), with T_b linear
// between the steps (so the wheel speed at the steps is exact) and the tire
// torque D constant.
struct Wheel {
  double inertia = 1.7, d = 1300.0;
  std::vector<double> t, tb, omega;
  double brake(int k) const { return 1100.0 + 300.0 * std::sin(0.21 * k) + (k > 150 ? 400.0 : 0.0); }
  explicit Wheel(int n) {
    double om = 50.0;
    for (int k = 0; k < n; ++k) {
      t.push_back(kDt * k);
      tb.push_back(brake(k));
      omega.push_back(om);
      const double tb_next = brake(k + 1);
      om += (d * kDt - 0.5 * kDt * (brake(k) + tb_next)) / inertia;
    }
  }
};

// Frame k of the wheel stream with every wheel delayed by `delay` steps
// (0: fresh); wheel 0 carries the synthetic wheel, the others copy it.
SensorFrame frame_at(const Wheel& wh, int k, int delay) {
  SensorFrame s;
  s.t = wh.t[k];
  const int j = k - delay;
  for (int w = 0; w < kNumWheels; ++w) {
    s.omega[w] = wh.omega[j];
    s.sample_t[4 + w] = wh.t[j];
    s.valid |= omega_bit(w);
  }
  return s;
}

PerWheel<double> torques(const Wheel& wh, int k) { return {wh.tb[k], wh.tb[k], wh.tb[k], wh.tb[k]}; }

TEST(WheelDelayPredictor, TorqueIntegralIsExactOnPiecewiseLinearTorque) {
  VehicleParams v = test::sedan();
  WheelDelayPredictor pred(v, 0.01);
  WheelDelayPredictor::State st;
  SensorFrame none;
  // Torque 100 + 20 t' per step k (t' = k dt): linear, so every integral is closed form.
  for (int k = 0; k < 20; ++k) pred.step(kDt * k, {100.0 + 20.0 * k, 0, 0, 0}, none, &st);
  auto q = [](double t) { return 100.0 + 20.0 * t / kDt; };
  auto exact = [&](double a, double b) { return (b - a) * 0.5 * (q(a) + q(b)); };
  EXPECT_NEAR(WheelDelayPredictor::torque_integral(0, 0.0123, 0.0456, st), exact(0.0123, 0.0456), 1e-10);
  EXPECT_NEAR(WheelDelayPredictor::torque_integral(0, 0.02, 0.025, st), exact(0.02, 0.025), 1e-10);
  // After the newest step the torque is held: 19 dt .. 19 dt + 0.01.
  const double t19 = kDt * 19;
  EXPECT_NEAR(WheelDelayPredictor::torque_integral(0, t19, t19 + 0.01, st), q(t19) * 0.01, 1e-10);
  // Before the oldest step: not covered.
  EXPECT_TRUE(std::isnan(WheelDelayPredictor::torque_integral(0, -0.001, 0.01, st)));
  // The ring keeps kHistory steps: after more, the first ones are gone.
  for (int k = 20; k < WheelDelayPredictor::kHistory + 10; ++k) pred.step(kDt * k, {100.0 + 20.0 * k, 0, 0, 0}, none, &st);
  EXPECT_TRUE(std::isnan(WheelDelayPredictor::torque_integral(0, kDt * 5, kDt * 20, st)));
  EXPECT_NEAR(WheelDelayPredictor::torque_integral(0, kDt * 20, kDt * 30, st), exact(kDt * 20, kDt * 30), 1e-9);
}

// With the tire torque constant and the brake torque known, a wheel stream
// delayed by 10 steps (50 ms) is predicted to the wheel's speed now, to
// rounding, while the brake torque changes within the delay; a fresh stream
// is never predicted (NaN: the reading is used as it is).
TEST(WheelDelayPredictor, PredictsTheSpeedNowFromADelayedStream) {
  VehicleParams v = test::sedan();
  v.wheel_inertia = 1.7;
  const int n = 300, delay = 10, onset = 100;
  const Wheel wh(n);
  WheelDelayPredictor pred(v, 0.01);
  WheelDelayPredictor::State st;
  int predicted = 0;
  double worst = 0.0, stale_raw_worst = 0.0;
  for (int k = 0; k < n; ++k) {
    const int d = k < onset ? 0 : delay;
    pred.step(wh.t[k], torques(wh, k), frame_at(wh, k, d), &st);
    const double om = pred.predict(0, wh.t[k], st);
    if (d == 0) {
      ASSERT_FALSE(st.stale[0]) << k;
      ASSERT_TRUE(std::isnan(om)) << k;
      continue;
    }
    ASSERT_TRUE(st.stale[0]) << k;
    ASSERT_TRUE(std::isfinite(om)) << k;
    ++predicted;
    worst = std::max(worst, std::abs(om - wh.omega[k]));
    stale_raw_worst = std::max(stale_raw_worst, std::abs(wh.omega[k - delay] - wh.omega[k]));
  }
  EXPECT_EQ(predicted, n - onset);
  EXPECT_LT(worst, 1e-9);
  // The delayed reading itself is far off (the wheel moves by several rad/s in 50 ms).
  EXPECT_GT(stale_raw_worst, 2.0);
}

// At the delay's onset the messages repeat samples already received (their
// stamps go back): they bring nothing new, so the prediction runs from the
// newest sample received, not from the older one delivered.
TEST(WheelDelayPredictor, AtTheOnsetThePredictionRunsFromTheNewestSample) {
  VehicleParams v = test::sedan();
  v.wheel_inertia = 1.7;
  const Wheel wh(200);
  WheelDelayPredictor pred(v, 0.01);
  WheelDelayPredictor::State st;
  for (int k = 0; k < 100; ++k) pred.step(wh.t[k], torques(wh, k), frame_at(wh, k, 0), &st);
  for (int k = 100; k < 110; ++k) {
    pred.step(wh.t[k], torques(wh, k), frame_at(wh, k, 10), &st);
    EXPECT_EQ(st.newest_t[0], wh.t[99]) << k;
    EXPECT_NEAR(pred.predict(0, wh.t[k], st), wh.omega[k], 1e-9) << k;
  }
}

// The stale flag comes from the message, not from the frame: a message
// stamped at its frame's time is fresh (also after a delay), an unstamped
// one (NaN) is fresh, and a frame without a new message keeps the flag. A
// sample older than the brake-torque history is not predicted.
TEST(WheelDelayPredictor, StaleOnlyFromTheStampsAndNotBeyondTheHistory) {
  VehicleParams v = test::sedan();
  WheelDelayPredictor pred(v, 0.01);
  WheelDelayPredictor::State st;
  const Wheel wh(400);
  for (int k = 0; k < 20; ++k) pred.step(wh.t[k], torques(wh, k), frame_at(wh, k, 0), &st);
  SensorFrame s = frame_at(wh, 20, 3);
  pred.step(wh.t[20], torques(wh, 20), s, &st);
  EXPECT_TRUE(st.stale[1]);
  // The same message again (held frame, later step): still stale.
  s.t = wh.t[21];
  pred.step(wh.t[21], torques(wh, 21), s, &st);
  EXPECT_TRUE(st.stale[1]);
  // Unstamped: fresh.
  SensorFrame u = frame_at(wh, 22, 0);
  for (int w = 0; w < kNumWheels; ++w) u.sample_t[4 + w] = std::nan("");
  pred.step(wh.t[22], torques(wh, 22), u, &st);
  EXPECT_FALSE(st.stale[1]);
  EXPECT_TRUE(std::isnan(pred.predict(1, wh.t[22], st)));
  // Fresh messages up to 300, then one 0.8 s old (beyond the 128-step history).
  for (int k = 23; k < 300; ++k) pred.step(wh.t[k], torques(wh, k), frame_at(wh, k, 0), &st);
  WheelDelayPredictor::State old = st;
  old.newest_t[2] = wh.t[300 - 160];
  old.stale[2] = true;
  EXPECT_TRUE(std::isnan(pred.predict(2, wh.t[299], old)));
}

}  // namespace
}  // namespace griplab
