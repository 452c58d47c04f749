// ESC: the bicycle-model reference yaw rate against its closed form, the
// friction bound, and which wheel is braked for over- and understeer.
#include <gtest/gtest.h>

#include <cmath>

#include "common/units.hpp"
#include "controller_fixtures.hpp"
#include "controllers/controller.hpp"
#include "controllers/esc.hpp"

namespace griplab {
namespace {

using test::all;
using test::frame;
using test::inputs;

TEST(Esc, ReferenceYawRateIsTheBicycleModelSteadyState) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  // Understeer gradient by hand: K = m/L (b/Cf' - a/Cr'), C' = C / (1 - C c).
  const double cf = p.esc_cornering_stiffness_front / (1.0 - p.esc_cornering_stiffness_front * v.compliance_steer[kFront]);
  const double cr = p.esc_cornering_stiffness_rear / (1.0 - p.esc_cornering_stiffness_rear * v.compliance_steer[kRear]);
  const double L = v.a + v.b;
  const double K = v.mass / L * (v.b / cf - v.a / cr);
  EXPECT_NEAR(esc.understeer_gradient(), K, 1e-12);
  EXPECT_GT(K, 0.0);  // the sedan understeers
  for (double vx : {8.0, 15.0, 25.0, 35.0}) {
    for (double delta : {-0.01, 0.004, 0.01}) {
      const double closed = vx * delta / (L + K * vx * vx);
      ASSERT_LT(std::abs(closed), kGravity / vx);  // small enough to be unbounded
      EXPECT_NEAR(esc.reference_yaw_rate(delta, vx, 1.0), closed, 1e-12);
    }
  }
  // Linear in delta, odd.
  EXPECT_NEAR(esc.reference_yaw_rate(-0.004, 20.0, 1.0), -esc.reference_yaw_rate(0.004, 20.0, 1.0), 1e-15);
}

TEST(Esc, ReferenceYawRateIsBoundedByMuGOverVx) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  for (double mu : {1.0, 0.3, 0.1}) {
    for (double vx : {10.0, 20.0, 30.0}) {
      for (double delta : {-0.3, -0.05, 0.05, 0.3}) {
        const double r = esc.reference_yaw_rate(delta, vx, mu);
        EXPECT_LE(std::abs(r), mu * kGravity / vx * (1 + 1e-12));
      }
      // A large steer angle saturates at the bound exactly.
      EXPECT_NEAR(esc.reference_yaw_rate(0.3, vx, mu), p.esc_yaw_bound_factor * mu * kGravity / vx, 1e-12);
    }
  }
  EXPECT_EQ(esc.reference_yaw_rate(0.1, 0.0, 1.0), 0.0);
}

// One ESC step at 25 m/s with the given road-wheel angle and measured yaw rate.
Actuation esc_step(EscMode mode, double delta, double r, ControlStatus* status) {
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kOff, TcsMode::kOff, mode);
  const double steer_sw = delta * v.steering_ratio;
  SensorFrame s = frame(v, 0.0, all(25.0), 0.0, r, steer_sw);
  ControlInputs in = inputs(&s, 0.0, 1e-3, 0.0, 0.3, steer_sw);
  const Actuation a = stack.step(in);
  *status = stack.status();
  return a;
}

TEST(Esc, BrakesTheOuterFrontWheelForOversteerAndTheInnerRearForUndersteer) {
  const VehicleParams v = test::sedan();
  const Esc esc(v, ControllerParams{});
  struct Case {
    double delta, dr;
    int wheel;
  };
  // delta > 0 turns left: the outer wheels are the right ones.
  const Case cases[] = {{0.02, +0.2, kFR}, {0.02, -0.08, kRL}, {-0.02, -0.2, kFL}, {-0.02, +0.08, kRR}};
  for (const Case& c : cases) {
    const double r_ref = esc.reference_yaw_rate(c.delta, 25.0, 1.0);
    ControlStatus st;
    const Actuation a = esc_step(EscMode::kBaseline, c.delta, r_ref + c.dr, &st);
    EXPECT_TRUE(st.esc_active);
    EXPECT_NEAR(st.r_ref, r_ref, 1e-12);
    for (int w = 0; w < kNumWheels; ++w) {
      if (w == c.wheel) {
        EXPECT_GT(a.pressure_cmd[w], 0.0) << "delta " << c.delta << " dr " << c.dr << " wheel " << w;
      } else {
        EXPECT_EQ(a.pressure_cmd[w], 0.0) << "delta " << c.delta << " dr " << c.dr << " wheel " << w;
      }
    }
    // The pressure yields the requested moment over half the track.
    const int axle = axle_of(c.wheel);
    const double force = std::abs(st.esc_yaw_moment) / (0.5 * v.track[axle]);
    EXPECT_NEAR(a.pressure_cmd[c.wheel], v.wheel_radius * force / v.brake_gain[axle], 1e-6);
    EXPECT_LT(a.drive_torque_cmd, 0.3 * v.max_drive_torque);  // torque reduced while ESC brakes
  }
  // Inside the dead band nothing happens.
  ControlStatus st;
  const Actuation a = esc_step(EscMode::kBaseline, 0.02, esc.reference_yaw_rate(0.02, 25.0, 1.0) + 0.01, &st);
  EXPECT_FALSE(st.esc_active);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(a.pressure_cmd[w], 0.0);
}

TEST(Esc, EstimatorAwareUsesTheBeliefsFrictionAndTheSideslip) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  ControlStack stack(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kEstimatorAware);
  TireForceEstimate est;
  est.valid = est.healthy = true;
  est.vx = 20.0;
  est.vy = 0.0;
  FrictionBelief bel;
  for (int w = 0; w < kNumWheels; ++w) {
    bel.wheel[w].confident = true;
    bel.wheel[w].mu_mean = 0.3;
  }
  const double delta = 0.05;
  const double r_ref = esc.reference_yaw_rate(delta, 20.0, 0.3);
  EXPECT_NEAR(r_ref, 0.3 * kGravity / 20.0, 1e-12);  // bounded at mu = 0.3
  SensorFrame s = frame(v, 0.0, all(20.0), 0.0, r_ref, delta * v.steering_ratio);
  ControlInputs in = inputs(&s, 0.0, 1e-3, 0.0, 0.0, delta * v.steering_ratio);
  in.estimate = &est;
  in.belief = &bel;
  stack.step(in);
  EXPECT_NEAR(stack.status().r_ref, r_ref, 1e-12);
  EXPECT_FALSE(stack.status().esc_active);  // on the reference, small sideslip
  // A sideslip beyond atan(0.02 mu g) asks for a moment against it
  // (beta < 0 in a left turn: the rear slides out, a negative moment).
  est.vy = -20.0 * std::tan(esc.sideslip_limit(0.3) + 0.05);
  s.t = in.t = 1e-3;
  const Actuation a = stack.step(in);
  EXPECT_LT(stack.status().esc_yaw_moment, 0.0);
  EXPECT_GT(a.pressure_cmd[kFR], 0.0);
  // The baseline assumes mu = 1: the same yaw rate is understeer to it.
  ControlStack base(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kBaseline);
  base.step(in);
  EXPECT_NEAR(base.status().r_ref, esc.reference_yaw_rate(delta, 20.0, 1.0), 1e-12);
  EXPECT_GT(base.status().esc_yaw_moment, 0.0);
}

}  // namespace
}  // namespace griplab
