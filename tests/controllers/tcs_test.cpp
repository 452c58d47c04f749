// TCS: torque reduction when the driven wheels spin, brake on the spinning
// wheel on split friction, the estimator-aware closed form.
#include <gtest/gtest.h>

#include "common/units.hpp"
#include "controller_fixtures.hpp"
#include "controllers/controller.hpp"
#include "controllers/tcs.hpp"

namespace griplab {
namespace {

using test::frame;
using test::inputs;

TEST(Tcs, NoSpinLeavesTheDriversTorque) {
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kBaseline, TcsMode::kBaseline, EscMode::kOff);
  for (int k = 0; k < 500; ++k) {
    SensorFrame s = frame(v, 1e-3 * k, {10.0, 10.0, 10.3, 10.3}, 2.0);
    const Actuation a = stack.step(inputs(&s, 1e-3 * k, 1e-3, 0.0, 0.8));
    ASSERT_EQ(a.drive_torque_cmd, 0.8 * v.max_drive_torque);
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(a.pressure_cmd[w], 0.0);
  }
}

TEST(Tcs, ReducesTorqueWhenTheDrivenWheelsSpin) {
  const VehicleParams v = test::sedan();
  ASSERT_EQ(v.driven, DrivenAxle::kRear);
  ControlStack stack(v, ControllerParams{}, AbsMode::kOff, TcsMode::kBaseline, EscMode::kOff);
  double prev = v.max_drive_torque;
  for (int k = 0; k < 300; ++k) {
    SensorFrame s = frame(v, 1e-3 * k, {10.0, 10.0, 13.0, 13.0}, 1.0);
    const Actuation a = stack.step(inputs(&s, 1e-3 * k, 1e-3, 0.0, 1.0));
    EXPECT_LE(a.drive_torque_cmd, prev);  // monotone while the spin persists
    EXPECT_LT(a.drive_torque_cmd, v.max_drive_torque);
    prev = a.drive_torque_cmd;
    EXPECT_TRUE(stack.status().tcs_active);
    // Symmetric spin: no brake intervention.
    for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(a.pressure_cmd[w], 0.0);
  }
  EXPECT_LT(prev, 0.5 * v.max_drive_torque);
}

TEST(Tcs, BrakesTheSpinningWheelOnSplitFriction) {
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kOff, TcsMode::kBaseline, EscMode::kOff);
  Actuation a;
  for (int k = 0; k < 100; ++k) {
    SensorFrame s = frame(v, 1e-3 * k, {10.0, 10.0, 14.0, 10.4}, 1.0);
    a = stack.step(inputs(&s, 1e-3 * k, 1e-3, 0.0, 1.0));
  }
  EXPECT_GT(a.pressure_cmd[kRL], 0.0);
  EXPECT_EQ(a.pressure_cmd[kRR], 0.0);
  EXPECT_EQ(a.pressure_cmd[kFL], 0.0);
  EXPECT_EQ(a.pressure_cmd[kFR], 0.0);
}

TEST(Tcs, EstimatorAwareSplitFrictionClosedForm) {
  // At the target slip on both rear wheels, a_x = 0: the high wheel's peak
  // sets the axle torque 2 R F_high and the low wheel is braked by
  // R (F_high - F_low) (open differential, equal torque).
  const VehicleParams v = test::sedan();
  ControllerParams p;
  ControlStack stack(v, p, AbsMode::kOff, TcsMode::kEstimatorAware, EscMode::kOff);
  TireForceEstimate est;
  est.valid = est.healthy = true;
  est.vx = 10.0;
  FrictionBelief bel;
  const double f_low = 300.0, f_high = 2800.0, kp = 0.08;
  for (int w = 0; w < kNumWheels; ++w) {
    bel.wheel[w].confident = true;
    bel.wheel[w].kappa_peak = kp;
    bel.wheel[w].fx_peak = w == kRL ? f_low : f_high;
  }
  const double rear_speed = 10.0 * (1.0 + p.tcs_target_slip_fraction * kp);
  SensorFrame s = frame(v, 0.0, {10.0, 10.0, rear_speed, rear_speed}, 0.0);
  const double t_axle = 2.0 * v.wheel_radius * f_high;
  ASSERT_LT(t_axle, v.max_drive_torque);
  s.valid |= kHasDriveTorque;
  s.drive_torque = {0.0, 0.0, 0.5 * t_axle, 0.5 * t_axle};
  ControlInputs in = inputs(&s, 0.0, 1e-3, 0.0, 1.0);
  in.estimate = &est;
  in.belief = &bel;
  const Actuation a = stack.step(in);
  EXPECT_NEAR(a.drive_torque_cmd, t_axle, 1e-6);
  EXPECT_NEAR(a.pressure_cmd[kRL], v.wheel_radius * (f_high - f_low) / v.brake_gain[kRear], 1e-3);
  EXPECT_NEAR(a.pressure_cmd[kRR], 0.0, 1e-3);
  // Without a confident belief it is the baseline.
  for (int w = 0; w < kNumWheels; ++w) bel.wheel[w].confident = false;
  ControlStack fallback(v, p, AbsMode::kOff, TcsMode::kEstimatorAware, EscMode::kOff);
  ControlStack base(v, p, AbsMode::kOff, TcsMode::kBaseline, EscMode::kOff);
  const Actuation f = fallback.step(in), b = base.step(in);
  EXPECT_EQ(f.drive_torque_cmd, b.drive_torque_cmd);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(f.pressure_cmd[w], b.pressure_cmd[w]);
}

TEST(Tcs, EstimatorAwareSlipIntegralRaisesTheTorqueAtTheClosedFormRate) {
  // A belief whose peak force is too low holds the wheels below the target
  // slip; the slip-error integral raises the torque at
  // dJ/dt = K_i (R F_peak / s*) (s* - s) per wheel until the target slip or the
  // driver's torque is reached. Here both rear wheels roll at zero slip.
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  Tcs::Input in;
  in.aware = true;
  in.dt = 5e-3;
  in.torque_driver = v.max_drive_torque;
  const double vx = 2.0, f_peak = 150.0, kp = 0.04;
  for (int w = 0; w < kNumWheels; ++w) {
    in.v_wx[w] = vx;
    in.omega[w] = vx / v.wheel_radius;
    in.v_wheel[w] = vx;
    in.fx_peak[w] = f_peak;
    in.kappa_peak[w] = kp;
  }
  const double s_target = p.tcs_target_slip_fraction * kp;
  const double rf = v.wheel_radius * f_peak;
  const double first = tcs.step(in, &st).torque_limit;
  // Proportional part only, plus one integral step of K_i rf dt per wheel.
  const double p_part = rf + v.wheel_inertia * p.tcs_engine_speed_gain * s_target * vx / v.wheel_radius;
  EXPECT_NEAR(first, (p_part + p.tcs_slip_integral_gain * rf * in.dt) / 0.5, 1e-9);
  const int n = 100;
  double limit = first;
  for (int k = 1; k < n; ++k) {
    const double next = tcs.step(in, &st).torque_limit;
    EXPECT_GT(next, limit);
    limit = next;
  }
  EXPECT_NEAR(limit, (p_part + n * p.tcs_slip_integral_gain * rf * in.dt) / 0.5, 1e-6);
  // Bounded by the driver's torque however long it runs; no brake on equal wheels.
  Tcs::Output o;
  for (int k = 0; k < 20000; ++k) o = tcs.step(in, &st);
  EXPECT_LE(o.torque_limit, v.max_drive_torque);
  EXPECT_EQ(o.pressure[kRL], 0.0);
  EXPECT_EQ(o.pressure[kRR], 0.0);
  // A wheel above the target slip winds it down to zero, not below.
  for (int w = 0; w < kNumWheels; ++w) in.omega[w] = 3.0 * vx / v.wheel_radius;
  for (int k = 0; k < 20000; ++k) o = tcs.step(in, &st);
  EXPECT_EQ(st.slip_integral[kRL], 0.0);
  EXPECT_EQ(st.slip_integral[kRR], 0.0);
  EXPECT_LT(o.torque_limit, first);
}

TEST(Tcs, InactiveWhileTheDriverBrakes) {
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kOff, TcsMode::kBaseline, EscMode::kOff);
  SensorFrame s = frame(v, 0.0, {10.0, 10.0, 14.0, 10.0}, 0.0);
  const Actuation a = stack.step(inputs(&s, 0.0, 1e-3, bar_to_pa(10.0), 0.0));
  for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(a.pressure_cmd[w], bar_to_pa(10.0));
  EXPECT_EQ(a.drive_torque_cmd, 0.0);
}

}  // namespace
}  // namespace griplab
