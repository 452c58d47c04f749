// ESC: the bicycle-model reference yaw rate against its closed form, the
// friction bound, and which wheel is braked for over- and understeer.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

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
  s.ay = 20.0 * r_ref;  // a steady turn at the limit: ay = vx r = mu g
  ControlInputs in = inputs(&s, 0.0, 1e-3, 0.0, 0.0, delta * v.steering_ratio);
  in.estimate = &est;
  in.belief = &bel;
  for (int k = 0; k < 500; ++k) {  // 0.5 s: the acceleration filter settles
    s.t = in.t = 1e-3 * k;
    stack.step(in);
    EXPECT_NEAR(stack.status().r_ref, r_ref, 1e-12);
    EXPECT_FALSE(stack.status().esc_active);  // on the reference, small sideslip
  }
  // A sideslip beyond atan(0.02 mu g) asks for a moment against it
  // (beta < 0 in a left turn: the rear slides out, a negative moment).
  est.vy = -20.0 * std::tan(esc.sideslip_limit(0.3) + 0.05);
  s.t = in.t = 0.5;
  const Actuation a = stack.step(in);
  EXPECT_LT(stack.status().esc_yaw_moment, 0.0);
  EXPECT_GT(a.pressure_cmd[kFR], 0.0);
  // The baseline assumes mu = 1: the same yaw rate is understeer to it.
  ControlStack base(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kBaseline);
  base.step(in);
  EXPECT_NEAR(base.status().r_ref, esc.reference_yaw_rate(delta, 20.0, 1.0), 1e-12);
  EXPECT_GT(base.status().esc_yaw_moment, 0.0);
}

// Guard (1): the friction floor from a synthetic acceleration history, in
// closed form: 1 s at |a| = 8 m/s^2 (the filter settles to 1e-8), then 0.
TEST(Esc, FrictionFloorIsTheHeldAccelerationLessItsMarginsThenDecays) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  Esc::State st;
  const double dt = 5e-3;
  const double ax = -4.8, ay = 6.4;  // |a| = 8
  const double held = (8.0 * (1.0 - p.esc_mu_floor_rel_margin) - p.esc_mu_floor_margin) / kGravity;
  double f = 0.0;
  for (int k = 0; k < 200; ++k) f = esc.update_friction_floor(true, ax, ay, dt, &st);
  EXPECT_NEAR(f, held, 1e-6);
  EXPECT_LT(f, 8.0 / kGravity);  // never above what the car used
  // Nothing measured or |a| = 0: held for esc_mu_floor_hold_s ...
  double t = 0.0;
  for (; t < p.esc_mu_floor_hold - 0.5 * dt; t += dt) {
    f = esc.update_friction_floor(t < 0.5, 0.0, 0.0, dt, &st);
    ASSERT_NEAR(f, held, 1e-6) << t;
  }
  // ... then decays linearly at esc_mu_floor_decay_per_s, down to 0.
  for (int k = 0; k < 200; ++k) f = esc.update_friction_floor(true, 0.0, 0.0, dt, &st);
  EXPECT_NEAR(f, held - p.esc_mu_floor_decay * 200 * dt, 1e-6);
  for (int k = 0; k < 2000; ++k) f = esc.update_friction_floor(true, 0.0, 0.0, dt, &st);
  EXPECT_EQ(f, 0.0);
  // A new, larger sample raises the floor at once (after the filter).
  p.esc_accel_filter = 0.0;
  const Esc raw(v, p);
  EXPECT_NEAR(raw.update_friction_floor(true, 0.0, 9.0, dt, &st), (9.0 * 0.9 - p.esc_mu_floor_margin) / kGravity, 1e-12);
  // Non-finite samples are ignored.
  EXPECT_TRUE(std::isfinite(raw.update_friction_floor(true, std::nan(""), 1.0, dt, &st)));
}

// The floor's margin is above the IMU's noise and bias (README defaults:
// noise 0.05, bias 0.02 m/s^2) plus a coasting car's drag: 10 s of that on a
// straight leave the floor at 0.
TEST(Esc, FrictionFloorStaysZeroOnSensorNoiseAndDrag) {
  const VehicleParams v = test::sedan();
  const ControllerParams p;
  const Esc esc(v, p);
  Esc::State st;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 0.05);
  double f = 0.0;
  for (int k = 0; k < 2000; ++k) f = std::max(f, esc.update_friction_floor(true, -0.15 + 0.02 + n(rng), 0.02 + n(rng), 5e-3, &st));
  EXPECT_EQ(f, 0.0);
}

// Guard (1) in the stack: after a 0.8 g corner a belief confident at 0.05
// does not bound the reference at 0.05 g / vx.
TEST(Esc, EstimatorAwareUsesTheFloorAboveAWrongBelief) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  ControlStack stack(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kEstimatorAware);
  TireForceEstimate est;
  est.valid = est.healthy = true;
  est.vx = 22.0;
  FrictionBelief bel;
  for (int w = 0; w < kNumWheels; ++w) {
    bel.wheel[w].confident = true;
    bel.wheel[w].mu_mean = 0.05;
  }
  const double delta = 0.05;
  const double ay = 0.8 * kGravity;
  const double floor = (ay * (1.0 - p.esc_mu_floor_rel_margin) - p.esc_mu_floor_margin) / kGravity;
  const double r_ref = esc.reference_yaw_rate(delta, 22.0, floor);
  SensorFrame s = frame(v, 0.0, all(22.0), 0.0, r_ref, delta * v.steering_ratio);
  s.ay = ay;
  ControlInputs in = inputs(&s, 0.0, 5e-3, 0.0, 0.0, delta * v.steering_ratio);
  in.estimate = &est;
  in.belief = &bel;
  for (int k = 0; k < 200; ++k) {
    s.t = in.t = 5e-3 * k;
    stack.step(in);
  }
  EXPECT_NEAR(stack.status().r_ref, r_ref, 1e-6);
  EXPECT_GT(stack.status().r_ref, 10.0 * esc.reference_yaw_rate(delta, 22.0, 0.05));
  // The baseline keeps esc_mu_nominal (no floor).
  ControlStack base(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kBaseline);
  base.step(in);
  EXPECT_NEAR(base.status().r_ref, esc.reference_yaw_rate(delta, 22.0, p.esc_mu_nominal), 1e-12);
}

// Guard (2): the defect of issue 7 in closed form. On a straight (delta 0,
// r 0: no yaw-rate error), coasting (ax -0.3, ay 0 m/s^2), an estimate
// vy = 1.7 m/s at 22 m/s (4.4 deg) and a belief confident at mu 0.05 (limit
// atan(0.02 x 0.05 g) = 0.56 deg) command no brake pressure; without the
// gate (fraction 0 and margin 0: always open) the same inputs do brake a wheel.
TEST(Esc, StraightWithADriftingSideslipEstimateDoesNotBrake) {
  const VehicleParams v = test::sedan();
  for (double gate : {0.7, 0.0}) {
    ControllerParams p;
    p.esc_sideslip_gate_fraction = gate;
    if (gate == 0.0) p.esc_mu_floor_margin = 0.0;
    ControlStack stack(v, p, AbsMode::kOff, TcsMode::kOff, EscMode::kEstimatorAware);
    TireForceEstimate est;
    est.valid = est.healthy = true;
    est.vx = 22.0;
    est.vy = 1.7;
    FrictionBelief bel;
    for (int w = 0; w < kNumWheels; ++w) {
      bel.wheel[w].confident = true;
      bel.wheel[w].mu_mean = 0.05;
    }
    SensorFrame s = frame(v, 0.0, all(22.0), -0.3, 0.0, 0.0);
    ControlInputs in = inputs(&s, 0.0, 5e-3, 0.0, 0.0, 0.0);
    in.estimate = &est;
    in.belief = &bel;
    double pmax = 0.0;
    for (int k = 0; k < 400; ++k) {
      s.t = in.t = 5e-3 * k;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) pmax = std::max(pmax, a.pressure_cmd[w]);
    }
    if (gate > 0.0) {
      EXPECT_EQ(pmax, 0.0);
    } else {
      EXPECT_GT(pmax, 10e5);  // the ungated term brakes (the defect)
    }
  }
}

// Guard (2): a yaw-rate error beyond the dead band opens the gate also far
// from the friction limit (the car does not follow the reference).
TEST(Esc, TheSideslipTermActsWhenTheYawRateErrorSaysTheCarSlides) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Esc esc(v, p);
  Esc::State st;
  Esc::Input in;
  in.vx = 22.0;
  in.mu = 0.3;
  in.guards = true;
  in.has_accel = true;
  in.has_beta = true;
  in.dt = 5e-3;
  in.beta = esc.sideslip_limit(0.3) + 0.05;
  in.r = 0.0;
  Esc::Output o = esc.step(in, &st);
  EXPECT_FALSE(o.beta_gate);
  EXPECT_EQ(o.moment, 0.0);
  in.r = p.esc_yaw_deadband + 0.05;  // yaw error beyond the dead band
  st = Esc::State{};
  o = esc.step(in, &st);
  EXPECT_TRUE(o.beta_gate);
  EXPECT_NEAR(o.moment, -p.esc_yaw_gain * 0.05 + p.esc_sideslip_gain * 0.05, 1e-9);
}

}  // namespace
}  // namespace griplab
