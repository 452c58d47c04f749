// TCS: torque reduction when the driven wheels spin, brake on the spinning
// wheel on split friction, the estimator-aware closed form.
#include <gtest/gtest.h>

#include <algorithm>

#include "common/error.hpp"
#include "common/json_io.hpp"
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
  // Without a confident belief and without spin beyond the baseline's dead
  // band (0.72 m/s here) it is the baseline, bit for bit.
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

// An estimator-aware input with both rear wheels at speed v_wheel over a car
// at vx, belief peak f_peak, kappa_peak kp (confident or at mu_lo / mu_mean =
// lo_ratio).
Tcs::Input aware_input(const VehicleParams& v, double vx, double v_rl, double v_rr, double f_peak, double kp,
                       bool confident, double lo_ratio) {
  Tcs::Input in;
  in.aware = true;
  in.dt = 5e-3;
  in.torque_driver = v.max_drive_torque;
  in.torque_actual = v.max_drive_torque;
  const PerWheel<double> vw = {vx, vx, v_rl, v_rr};
  for (int w = 0; w < kNumWheels; ++w) {
    in.v_wx[w] = vx;
    in.v_wheel[w] = vw[w];
    in.omega[w] = vw[w] / v.wheel_radius;
    in.fx_peak[w] = f_peak;
    in.kappa_peak[w] = kp;
    in.confident[w] = confident;
    in.mu_lo_ratio[w] = confident ? 1.0 : lo_ratio;
  }
  return in;
}

TEST(Tcs, UnconfidentBeliefIsTheBaselineUntilItSpins) {
  // No spin beyond the baseline's dead band: bit for bit the baseline, even
  // above the belief's target slip (at walking pace a gripping wheel's slip
  // swings beyond it while the tire's force builds up).
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State sa, sb;
  Tcs::Input in = aware_input(v, 2.0, 2.5, 2.5, 1000.0, 0.1, false, 0.2);
  ASSERT_LT(0.5, p.tcs_slip_threshold * 2.0 + p.tcs_slip_offset);
  Tcs::Input base = in;
  base.aware = false;
  for (int k = 0; k < 50; ++k) {
    const Tcs::Output a = tcs.step(in, &sa), b = tcs.step(base, &sb);
    ASSERT_EQ(a.torque_limit, b.torque_limit);
    ASSERT_EQ(a.torque_limit, v.max_drive_torque);
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(a.pressure[w], b.pressure[w]);
  }
  EXPECT_FALSE(sa.cautious_engaged);
}

TEST(Tcs, UnconfidentBeliefEngagesOnSpinAtTheCautiousPeak) {
  // Both rear wheels spin (4 m/s over 2 m/s): the law engages with J = 0, the
  // torque drops to the peak of mu_lo, (mu_lo / mu_mean) F_peak, less the
  // engine's speed feedback; the brake acts on the spin only, I K_b (omega -
  // omega*), and never beyond the wheel's drive torque.
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  const double vx = 2.0, vw = 4.0, f = 1000.0, kp = 0.1, lo = 0.2;
  Tcs::Input in = aware_input(v, vx, vw, vw, f, kp, false, lo);
  const Tcs::Output o = tcs.step(in, &st);
  EXPECT_TRUE(st.cautious_engaged);
  const double s_t = p.tcs_target_slip_fraction * kp;
  const double err = (vw - vx * (1.0 + s_t)) / v.wheel_radius;
  const double net = v.wheel_radius * lo * f - v.wheel_inertia * p.tcs_engine_speed_gain * err;
  EXPECT_NEAR(o.torque_limit, std::max(0.0, net / 0.5), 1e-9);
  const double tb = std::min(v.wheel_inertia * p.tcs_brake_speed_gain * err, 0.5 * in.torque_actual);
  EXPECT_NEAR(o.pressure[kRL], tb / v.brake_gain[kRear], 1e-6);
  EXPECT_NEAR(o.pressure[kRR], tb / v.brake_gain[kRear], 1e-6);
  // A huge spin: the brake stops at the drive torque (it removes drive, it
  // does not brake the wheel below the road speed).
  in.omega[kRL] = in.omega[kRR] = 40.0 / v.wheel_radius;
  in.torque_actual = 200.0;
  const Tcs::Output h = tcs.step(in, &st);
  EXPECT_NEAR(h.pressure[kRL] * v.brake_gain[kRear], 0.5 * in.torque_actual, 1e-9);
}

TEST(Tcs, UnconfidentBeliefOnSplitFrictionKeepsTheGrippingWheelsTorque) {
  // Only the right rear wheel spins when the law engages: the left keeps the
  // driver's torque (its J starts at its maximum), the right is braked.
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  Tcs::Input in = aware_input(v, 2.0, 2.05, 4.0, 1000.0, 0.1, false, 0.2);
  const Tcs::Output o = tcs.step(in, &st);
  EXPECT_TRUE(st.cautious_engaged);
  EXPECT_EQ(o.torque_limit, v.max_drive_torque);
  EXPECT_GT(o.pressure[kRR], 0.0);
  EXPECT_EQ(o.pressure[kRL], 0.0);
  EXPECT_EQ(st.slip_integral[kRR], 0.0);
}

TEST(Tcs, BeliefFlagChangeCarriesTheIntegralOverWithoutATorqueStep) {
  // At the target slip (no integration, no speed feedback) a wheel's belief
  // losing confidence lowers the feed-forward from F_peak to (mu_lo/mu_mean)
  // F_peak; J takes the difference, so the torque limit does not move; and
  // back again.
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  const double vx = 5.0, kp = 0.1, f = 800.0;
  const double vw = vx * (1.0 + p.tcs_target_slip_fraction * kp);
  Tcs::Input in = aware_input(v, vx, vw, vw, f, kp, true, 1.0);
  const double confident = tcs.step(in, &st).torque_limit;
  EXPECT_NEAR(confident, 2.0 * v.wheel_radius * f, 1e-6);
  for (int w = 0; w < kNumWheels; ++w) {
    in.confident[w] = false;
    in.mu_lo_ratio[w] = 0.4;
  }
  const double unconfident = tcs.step(in, &st).torque_limit;
  EXPECT_NEAR(unconfident, confident, 1e-6);
  EXPECT_NEAR(st.slip_integral[kRL], 0.6 * v.wheel_radius * f, 1e-6);
  for (int w = 0; w < kNumWheels; ++w) in.confident[w] = true;
  EXPECT_NEAR(tcs.step(in, &st).torque_limit, confident, 1e-6);
  EXPECT_NEAR(st.slip_integral[kRL], 0.0, 1e-9);
}

TEST(Tcs, MeasuredAccelerationFloorsTheBeliefsPeaks) {
  // A belief confident at 150 N per rear wheel while the car accelerates at
  // 2 m/s^2: the feed-forward forces are scaled together to (1 - margin) m a.
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  const double vx = 5.0, kp = 0.1, f = 150.0, a = 2.0;
  const double vw = vx * (1.0 + p.tcs_target_slip_fraction * kp);
  Tcs::Input in = aware_input(v, vx, vw, vw, f, kp, true, 1.0);
  in.a_x = a;
  const double proven = (1.0 - p.tcs_belief_margin) * v.mass * a;
  ASSERT_GT(proven, 2.0 * f);
  const double inertia_term = v.wheel_inertia * (1.0 + p.tcs_target_slip_fraction * kp) * a / v.wheel_radius;
  EXPECT_NEAR(tcs.step(in, &st).torque_limit, (v.wheel_radius * 0.5 * proven + inertia_term) / 0.5, 1e-6);
  // A belief above the floor is left as it is.
  Tcs::State st2;
  in.fx_peak[kRL] = in.fx_peak[kRR] = proven;
  EXPECT_NEAR(tcs.step(in, &st2).torque_limit, (v.wheel_radius * proven + inertia_term) / 0.5, 1e-6);
}

TEST(Tcs, FallBackToTheBaselineGoesOnFromTheAwareLawsTorque) {
  // The estimate becomes unusable while the aware law holds the torque low:
  // the baseline's reduction starts there, not at the driver's full torque
  // (which a fresh baseline gives without spin).
  const VehicleParams v = test::sedan();
  ControllerParams p;
  const Tcs tcs(v, p);
  Tcs::State st;
  const double vx = 5.0, kp = 0.1, f = 300.0;
  const double vw = vx * (1.0 + p.tcs_target_slip_fraction * kp);
  Tcs::Input in = aware_input(v, vx, vw, vw, f, kp, true, 1.0);
  const double aware_limit = tcs.step(in, &st).torque_limit;
  ASSERT_LT(aware_limit, 0.5 * v.max_drive_torque);
  in.aware = false;
  const double handed = tcs.step(in, &st).torque_limit;
  Tcs::State fresh;
  const double fresh_limit = tcs.step(in, &fresh).torque_limit;
  EXPECT_EQ(fresh_limit, v.max_drive_torque);
  // Closed form: the baseline's PI with its integral starting at the aware
  // law's reduction (T_driver - limit) / K_i.
  const double th = p.tcs_slip_threshold * vx + p.tcs_slip_offset;
  const double e = (vw - vx) - th;
  const double td = v.max_drive_torque;
  const double i0 = (td - aware_limit) / p.tcs_torque_integral_gain;
  const double integral = std::clamp(i0 + e * in.dt, 0.0, td / p.tcs_torque_integral_gain);
  const double reduction = std::clamp(p.tcs_torque_gain * e + p.tcs_torque_integral_gain * integral, 0.0, td);
  EXPECT_NEAR(handed, td - reduction, 1e-9);
  EXPECT_LT(handed, 0.5 * td);
}

TEST(Tcs, AccelerationFloorKeysParseAndAreChecked) {
  const Json j = parse_json_text(R"({"tcs_belief_margin": 0.2, "tcs_accel_hold_decay_mps3": 10})", "s.json");
  JsonObject o(j, "s.json", "controller");
  ControllerParams p;
  parse_controller_keys(o, &p);
  EXPECT_EQ(p.tcs_belief_margin, 0.2);
  EXPECT_EQ(p.tcs_accel_hold_decay, 10.0);
  const Json bad = parse_json_text(R"({"tcs_belief_margin": 1.5})", "s.json");
  JsonObject ob(bad, "s.json", "controller");
  EXPECT_THROW(parse_controller_keys(ob, &p), InputError);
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
