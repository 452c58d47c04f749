// Baseline, peak-aware and oracle ABS on synthetic wheel-speed sequences:
// reference-speed slew limits, dump within one step, select-low, the demand
// bound, the peak-aware feed-forward closed form and the fallback.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "controller_fixtures.hpp"
#include "controllers/abs_baseline.hpp"
#include "controllers/abs_peak_aware.hpp"
#include "controllers/controller.hpp"

namespace griplab {
namespace {

using test::all;
using test::frame;
using test::inputs;
using test::PeakCase;

TEST(ReferenceSpeed, RisesNoFasterThanAllowedWhileBraking) {
  ControllerParams p;
  ReferenceSpeed ref(p);
  ReferenceSpeed::State st;
  const double dt = 0.002;
  ref.step(all(20.0), true, false, 1e9, dt, &st);
  EXPECT_DOUBLE_EQ(st.v_ref, 20.0);
  for (int k = 1; k <= 100; ++k) {
    const double before = st.v_ref;
    ref.step(all(25.0), true, false, 1e9, dt, &st);
    EXPECT_LE(st.v_ref - before, p.ref_accel_max * dt * (1 + 1e-12));
    EXPECT_NEAR(st.v_ref, std::min(25.0, 20.0 + k * p.ref_accel_max * dt), 1e-9);
  }
}

TEST(ReferenceSpeed, DecaysAtTheBrakeTorqueBoundWhenAllWheelsLock) {
  // With every wheel locked the reference falls at exactly the deceleration
  // the brakes can cause (decel_cap), or at ref_decel_max if that is lower,
  // and never below 0.
  ControllerParams p;
  ReferenceSpeed ref(p);
  for (double cap : {3.0, 8.0, 40.0}) {
    ReferenceSpeed::State st;
    const double dt = 0.001;
    double v = 30.0;
    for (int k = 0; k < 500; ++k, v -= 8.0 * dt) ref.step(all(v), true, false, cap, dt, &st);
    const double a_ext = ref.extrapolation_decel(st);
    EXPECT_DOUBLE_EQ(a_ext, std::min(p.ref_decel_max, cap));
    double before = st.v_ref;
    for (int k = 0; k < 200; ++k) {
      ref.step(all(0.0), true, false, cap, dt, &st);
      EXPECT_TRUE(st.extrapolating);
      EXPECT_NEAR(before - st.v_ref, a_ext * dt, 1e-12);
      before = st.v_ref;
    }
    for (int k = 0; k < 20000; ++k) ref.step(all(0.0), true, false, cap, dt, &st);
    EXPECT_EQ(st.v_ref, 0.0);  // never negative
  }
}

TEST(ReferenceSpeed, StartsAtTheFirstWheelSpeedNotAtZero) {
  // Before the first wheel-speed sample the speeds read 0; the reference
  // must not start there and climb at the rise limit (it did: at 100 km/h it
  // read 5 m/s half a second into the run).
  ControllerParams p;
  ReferenceSpeed ref(p);
  ReferenceSpeed::State st;
  const double dt = 0.005;
  for (int k = 0; k < 3; ++k) ref.step(all(0.0), false, false, 1e9, dt, &st);
  EXPECT_FALSE(st.initialized);
  ref.step(all(27.8), false, false, 1e9, dt, &st);
  EXPECT_DOUBLE_EQ(st.v_ref, 27.8);
}

TEST(ReferenceSpeed, ControlStackReferenceMatchesTheWheelsFromTheFirstSample) {
  // Through the stack: a first control step without any wheel-speed sample,
  // then samples at 27.8 m/s: v_ref is 27.8 at once.
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  SensorFrame empty;
  ControlInputs in = inputs(&empty, 0.0, 0.005, 0.0);
  stack.step(in);
  SensorFrame s = frame(v, 0.005, all(27.8));
  in = inputs(&s, 0.005, 0.005, 0.0);
  stack.step(in);
  EXPECT_NEAR(stack.status().v_ref, 27.8, 1e-9);
}

// Straight braking at `decel` with every wheel rolling at the vehicle speed,
// the pressure sensor reading the command.
struct BrakingRun {
  VehicleParams v = test::sedan();
  ControllerParams p;
  double dt = 0.001, t = 0.0, speed = 25.0, decel = 8.0;
  double demand = bar_to_pa(100.0);
  Actuation last;
  SensorFrame s;

  Actuation step(ControlStack& stack, PerWheel<double> v_wheel) {
    s = frame(v, t, v_wheel, -decel);
    s.valid |= kHasPressure;
    s.pbrake = last.pressure_cmd;
    ControlInputs in = inputs(&s, t, dt, demand);
    last = stack.step(in);
    t += dt;
    speed -= decel * dt;
    return last;
  }
  void settle(ControlStack& stack, double seconds) {
    for (double t0 = t; t < t0 + seconds;) step(stack, all(speed));
  }
};

TEST(BaselineAbs, WheelSpeedCollapseTriggersDumpWithinOneStep) {
  BrakingRun run;
  ControlStack stack(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  run.settle(stack, 0.3);
  for (int w = 0; w < kNumWheels; ++w) {
    EXPECT_EQ(run.last.pressure_cmd[w], run.demand);  // no intervention while the wheels roll
    EXPECT_EQ(stack.status().abs_phase[w], kAbsInactive);
  }
  PerWheel<double> vw = all(run.speed);
  vw[kFL] = 0.5 * run.speed;
  const Actuation a = run.step(stack, vw);
  EXPECT_EQ(stack.status().abs_phase[kFL], kAbsDump);
  EXPECT_NEAR(a.pressure_cmd[kFL], run.demand - run.p.abs_dump_rate * run.dt, 1.0);
  EXPECT_EQ(a.pressure_cmd[kFR], run.demand);  // within the yaw-moment allowance
  EXPECT_EQ(a.pressure_cmd[kRL], run.demand);
  EXPECT_EQ(a.pressure_cmd[kRR], run.demand);
}

TEST(BaselineAbs, RearAxleIsSelectLow) {
  BrakingRun run;
  ControlStack stack(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  run.settle(stack, 0.3);
  for (int k = 0; k < 30; ++k) {
    PerWheel<double> vw = all(run.speed);
    vw[kRL] = 0.6 * run.speed;  // the left rear wheel is on ice
    const Actuation a = run.step(stack, vw);
    EXPECT_EQ(a.pressure_cmd[kRR], a.pressure_cmd[kRL]);
    EXPECT_LT(a.pressure_cmd[kRL], run.demand);
  }
  EXPECT_TRUE(stack.status().abs_active[kRR]);
  EXPECT_FALSE(stack.status().abs_active[kFL]);
  EXPECT_FALSE(stack.status().abs_active[kFR]);
}

TEST(BaselineAbs, YawMomentBuildUpDelayLimitsTheHighFrontWheel) {
  BrakingRun run;
  run.demand = bar_to_pa(150.0);
  ControlStack stack(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  run.settle(stack, 0.2);
  int k_split = -1;  // first step at which the left front's limit is below split_ratio of the right's demand
  for (int k = 0; k < 200; ++k) {
    PerWheel<double> vw = all(run.speed);
    vw[kFL] = 0.5 * run.speed;  // split friction: the left front wheel locks
    const Actuation a = run.step(stack, vw);
    if (k_split < 0 && a.pressure_cmd[kFL] < run.p.yaw_moment_split_ratio * run.demand) k_split = k;
    if (k_split < 0) {
      EXPECT_EQ(a.pressure_cmd[kFR], run.demand) << k;  // not a split yet: each wheel its own law
    } else {
      // The stack's build-up delay is the yaw moment's, scaled with the
      // reference speed (no faster than the rate at the car's speed, which
      // only falls, plus 1 %: v_ref lags it by a few steps).
      const AxleLogic axle(run.p, front_yaw_moment_per_pa(run.v));
      const double allowed =
          axle.initial_allowance() + (k - k_split) * 1.01 * axle.build_up_rate(run.speed) * run.dt;
      EXPECT_LE(a.pressure_cmd[kFR], a.pressure_cmd[kFL] + allowed + 1e-6) << k;
    }
  }
  EXPECT_GE(k_split, 0);
  // The pressure of the left front wheel is dumped to 0; the right one was held
  // to the allowance and then grows with it.
  EXPECT_EQ(run.last.pressure_cmd[kFL], 0.0);
  EXPECT_LT(run.last.pressure_cmd[kFR], run.demand);
  EXPECT_GT(run.last.pressure_cmd[kFR], AxleLogic(run.p, front_yaw_moment_per_pa(run.v)).initial_allowance());
}

TEST(Abs, NeverAboveTheDriversDemandAndAlwaysFinite) {
  const VehicleParams v = test::sedan();
  ControllerParams p;
  for (AbsMode mode : {AbsMode::kBaseline, AbsMode::kPeakAware, AbsMode::kOracle}) {
    ControlStack stack(v, p, mode, TcsMode::kOff, EscMode::kOff);
    std::mt19937 rng(42);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    TireForceEstimate est;
    FrictionBelief bel;
    double speed = 30.0, demand = 0.0;
    PerWheel<double> vw = all(speed);
    for (int k = 0; k < 20000; ++k) {
      const double t = 1e-3 * k;
      speed = std::max(0.0, speed - 8e-3);
      for (int w = 0; w < kNumWheels; ++w) {
        vw[w] = std::clamp(vw[w] + (u(rng) - 0.52) * 1.5, 0.0, speed * 1.05);
        if (u(rng) < 0.001) vw[w] = std::nan("");
      }
      if (u(rng) < 0.01) demand = bar_to_pa(200.0 * u(rng));
      SensorFrame s = frame(v, t, vw, -8.0 * u(rng));
      est.valid = u(rng) < 0.95;
      est.healthy = u(rng) < 0.95;
      est.vx = speed + (u(rng) - 0.5);
      for (int w = 0; w < kNumWheels; ++w) {
        bel.wheel[w].confident = u(rng) < 0.9;
        bel.wheel[w].fx_peak = 5000.0 * u(rng);
        bel.wheel[w].kappa_peak = 0.3 * u(rng);
      }
      ControlInputs in = inputs(&s, t, 1e-3, demand);
      in.estimate = &est;
      in.belief = &bel;
      in.oracle_estimate = &est;
      in.oracle_belief = &bel;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) {
        ASSERT_TRUE(std::isfinite(a.pressure_cmd[w]));
        ASSERT_GE(a.pressure_cmd[w], 0.0);
        ASSERT_LE(a.pressure_cmd[w], demand) << to_string(mode) << " step " << k;
      }
      ASSERT_TRUE(std::isfinite(a.drive_torque_cmd));
    }
  }
}

TEST(Abs, NanDriverInputGivesAFiniteBoundedOutput) {
  const VehicleParams v = test::sedan();
  ControlStack stack(v, ControllerParams{}, AbsMode::kPeakAware, TcsMode::kBaseline, EscMode::kBaseline);
  SensorFrame s = frame(v, 0.0, all(std::nan("")), std::nan(""), std::nan(""), std::nan(""));
  ControlInputs in = inputs(&s, 0.0, 1e-3, std::nan(""), std::nan(""), std::nan(""));
  for (int k = 0; k < 10; ++k) {
    const Actuation a = stack.step(in);
    for (int w = 0; w < kNumWheels; ++w) {
      EXPECT_TRUE(std::isfinite(a.pressure_cmd[w]));
      EXPECT_GE(a.pressure_cmd[w], 0.0);
      EXPECT_LE(a.pressure_cmd[w], v.max_pressure);
    }
    EXPECT_TRUE(std::isfinite(a.drive_torque_cmd));
    EXPECT_TRUE(std::isfinite(a.steer_sw));
  }
}

TEST(PeakAwareAbs, AtTheTargetSlipCommandsTheFeedForwardPressure) {
  PeakCase c;
  for (double ax : {0.0, -6.0}) {
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    SensorFrame s = frame(c.v, 0.0, all(c.target_speed()), ax);
    ControlInputs in = inputs(&s, 0.0, 1e-3, bar_to_pa(180.0));
    in.estimate = &c.est;
    in.belief = &c.bel;
    const Actuation a = stack.step(in);
    const double s_star = c.p.abs_target_slip_fraction * 0.11;
    for (int w = 0; w < kNumWheels; ++w) {
      const double torque = c.v.wheel_radius * c.bel.wheel[w].fx_peak +
                            c.v.wheel_inertia * (1.0 - s_star) * (-ax) / c.v.wheel_radius;
      const double expected = torque / c.v.brake_gain[axle_of(w)];
      EXPECT_NEAR(a.pressure_cmd[w], expected, 1e-9 * expected) << w << " ax " << ax;
      EXPECT_TRUE(stack.status().abs_peak_law[w]);
    }
  }
}

TEST(PeakAwareAbs, CalibratesTheRollingRadiusWhileRollingFreely) {
  // The wheels roll with an effective radius 2 % below the loaded radius of
  // the vehicle file: after free rolling, the target speed uses the
  // calibrated radius, so a wheel exactly at the target slip (with that
  // radius) gets exactly the feed-forward pressure.
  PeakCase c;
  const double re = 0.98 * c.v.wheel_radius;
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  double t = 0.0;
  const double dt = 1e-3;
  for (int k = 0; k < 4000; ++k, t += dt) {
    const double omega = c.est.vx / re;
    SensorFrame s = frame(c.v, t, all(omega * c.v.wheel_radius));
    ControlInputs in = inputs(&s, t, dt, 0.0);
    in.estimate = &c.est;
    in.belief = &c.bel;
    stack.step(in);
  }
  const double omega_target = c.est.vx * (1.0 - c.p.abs_target_slip_fraction * 0.11) / re;
  SensorFrame s = frame(c.v, t, all(omega_target * c.v.wheel_radius));
  ControlInputs in = inputs(&s, t, dt, bar_to_pa(180.0));
  in.estimate = &c.est;
  in.belief = &c.bel;
  const Actuation a = stack.step(in);
  for (int w = 0; w < kNumWheels; ++w) {
    const double ff = c.v.wheel_radius * c.bel.wheel[w].fx_peak / c.v.brake_gain[axle_of(w)];
    // The wheel decelerated from free rolling to the target within one step:
    // the filtered acceleration is not used by the law, the slip is exact.
    EXPECT_NEAR(a.pressure_cmd[w], ff, 1e-4 * ff) << w;
  }
}

TEST(PeakAwareAbs, FasterWheelGetsMoreBrakeSlowerWheelLess) {
  PeakCase c;
  const PeakAwareAbs law(c.v, c.p);
  PeakAwareAbs::WheelInput in;
  in.v_wx = 20.0;
  in.fx_peak = 4000.0;
  in.kappa_peak = 0.1;
  in.demand = 1e9;
  in.dt = 1e-3;
  in.omega = law.target_omega(in);
  PeakAwareAbs::WheelState ws;
  const double at = law.step(kFL, in, &ws);
  ws = {};
  in.omega += 1.0;
  const double fast = law.step(kFL, in, &ws);
  ws = {};
  in.omega -= 2.0;
  const double slow = law.step(kFL, in, &ws);
  // Proportional part: I K per rad/s, over the gain.
  EXPECT_NEAR(fast - at, c.v.wheel_inertia * c.p.abs_speed_gain / c.v.brake_gain[kFront] +
                             c.v.wheel_inertia * c.p.abs_integral_gain * 1e-3 / c.v.brake_gain[kFront],
              1e-6 * at);
  EXPECT_LT(slow, at);
}

TEST(PeakAwareAbs, FallsBackToTheBaselineWhileTheBeliefIsNotConfident) {
  PeakCase c;
  for (int w = 0; w < kNumWheels; ++w) c.bel.wheel[w].confident = false;
  // With the wheel-speed reference the fallback is the baseline, bitwise
  // (the estimate's cap on the reference is the next test's).
  c.p.abs_reference_estimate_cap = false;
  ControlStack peak(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  ControlStack base(c.v, c.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double speed = 27.0;
  PerWheel<double> vw = all(speed);
  int active_steps = 0;
  for (int k = 0; k < 3000; ++k) {
    const double t = 1e-3 * k;
    speed -= 9e-3;
    for (int w = 0; w < kNumWheels; ++w) vw[w] = std::clamp(vw[w] + (u(rng) - 0.55) * 0.8, 0.0, speed);
    SensorFrame s = frame(c.v, t, vw, -9.0);
    ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(150.0));
    in.estimate = &c.est;
    in.belief = &c.bel;
    const Actuation a = peak.step(in);
    const Actuation b = base.step(in);
    for (int w = 0; w < kNumWheels; ++w) {
      ASSERT_EQ(a.pressure_cmd[w], b.pressure_cmd[w]) << k;  // bitwise
      ASSERT_FALSE(peak.status().abs_peak_law[w]);
      if (peak.status().abs_active[w]) ++active_steps;
    }
  }
  EXPECT_GT(active_steps, 100);  // the sequence did make the baseline act
  // An invalid estimate also falls back, with a confident belief.
  for (int w = 0; w < kNumWheels; ++w) c.bel.wheel[w].confident = true;
  c.est.healthy = false;
  ControlStack peak2(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  SensorFrame s = frame(c.v, 0.0, all(c.target_speed()));
  ControlInputs in = inputs(&s, 0.0, 1e-3, bar_to_pa(150.0));
  in.estimate = &c.est;
  in.belief = &c.bel;
  peak2.step(in);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_FALSE(peak2.status().abs_peak_law[w]);
}

TEST(OracleAbs, ReadsTheOracleFramesNotTheEstimator) {
  PeakCase c;
  FrictionBelief unsure = c.bel;
  for (int w = 0; w < kNumWheels; ++w) unsure.wheel[w].confident = false;
  OracleTruth truth;
  truth.vx = c.est.vx;
  for (int w = 0; w < kNumWheels; ++w) {
    truth.mu[w] = 1.0;
    truth.fx_peak[w] = c.bel.wheel[w].fx_peak;
    truth.kappa_peak[w] = 0.11;
  }
  TireForceEstimate oe;
  FrictionBelief ob;
  make_oracle_inputs(truth, &oe, &ob);
  EXPECT_TRUE(oe.valid && oe.healthy);
  for (int w = 0; w < kNumWheels; ++w) {
    EXPECT_TRUE(ob.wheel[w].confident);
    EXPECT_EQ(ob.wheel[w].mu_lo, ob.wheel[w].mu_hi);
  }
  ControlStack stack(c.v, c.p, AbsMode::kOracle, TcsMode::kOff, EscMode::kOff);
  SensorFrame s = frame(c.v, 0.0, all(c.target_speed()));
  ControlInputs in = inputs(&s, 0.0, 1e-3, bar_to_pa(180.0));
  in.estimate = &c.est;
  in.belief = &unsure;
  in.oracle_estimate = &oe;
  in.oracle_belief = &ob;
  const Actuation a = stack.step(in);
  for (int w = 0; w < kNumWheels; ++w) {
    EXPECT_TRUE(stack.status().abs_peak_law[w]);
    const double expected = c.v.wheel_radius * truth.fx_peak[w] / c.v.brake_gain[axle_of(w)];
    EXPECT_NEAR(a.pressure_cmd[w], expected, 1e-9 * expected);
  }
}

TEST(ControlStack, IsDeterministic) {
  const VehicleParams v = test::sedan();
  ControlStack a(v, ControllerParams{}, AbsMode::kBaseline, TcsMode::kBaseline, EscMode::kBaseline);
  ControlStack b(v, ControllerParams{}, AbsMode::kBaseline, TcsMode::kBaseline, EscMode::kBaseline);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  PerWheel<double> vw = all(25.0);
  for (int k = 0; k < 5000; ++k) {
    for (int w = 0; w < kNumWheels; ++w) vw[w] = std::clamp(vw[w] + (u(rng) - 0.52), 0.0, 30.0);
    SensorFrame s = frame(v, 1e-3 * k, vw, -5.0, 0.3 * (u(rng) - 0.5), 0.5 * (u(rng) - 0.5));
    ControlInputs in = inputs(&s, 1e-3 * k, 1e-3, k % 1000 < 600 ? bar_to_pa(120.0) : 0.0, k % 1000 < 600 ? 0.0 : 1.0);
    const Actuation x = a.step(in), y = b.step(in);
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(x.pressure_cmd[w], y.pressure_cmd[w]);
    ASSERT_EQ(x.drive_torque_cmd, y.drive_torque_cmd);
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// abs_reference_estimate_cap: the baseline law inside the peak-aware ABS
// takes its slip against min(v_ref, the estimate's fastest heading speed).
// Three wheels read 21.5 -> 21.2 m/s (overshooting a car the estimate puts at
// 20 m/s) and fl falls 3.5 m/s below them at 30 m/s^2: against the
// wheel-speed reference (21.2) its slip, 3.5 m/s, is past lambda_1 v_ref +
// dv0 (3.04) and the baseline dumps; against the capped one (20) it is
// 2.3 m/s (threshold 2.9), a hold. The oracle and an implausible estimate
// keep the wheel-speed reference; the capped one stops at abs_peak_min_speed.
TEST(PeakAwareAbs, TheFallbackReferenceIsCappedAtTheEstimatesSpeed) {
  PeakCase c;
  for (int w = 0; w < kNumWheels; ++w) c.bel.wheel[w].confident = false;
  struct Run {
    double p_min_fl = 1e12;    // smallest fl pressure command after the fl deceleration, Pa
    double v_ref = 0.0, v_ref_law = 0.0;  // at the end
    std::vector<double> p;     // every command (for the bitwise checks)
  };
  auto run = [&](AbsMode mode, bool cap, double est_vx) {
    ControllerParams p = c.p;
    p.abs_reference_estimate_cap = cap;
    TireForceEstimate est = c.est;
    est.vx = est_vx;
    ControlStack stack(c.v, p, mode, TcsMode::kOff, EscMode::kOff);
    Run r;
    double drop = 0.0;
    for (int k = 0; k < 300; ++k) {
      const double t = 1e-3 * k;
      if (k >= 100) drop = std::min(3.5, drop + 30.0 * 1e-3);
      // Every reading changes (a constant one is a silent sensor to the
      // wheel kinematics): all wheels slow at 1 m/s^2.
      PerWheel<double> vw = all(21.5 - 1.0 * t);
      vw[kFL] -= drop;
      SensorFrame s = frame(c.v, t, vw, -9.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(150.0));
      in.estimate = &est;
      in.oracle_estimate = &est;
      in.belief = &c.bel;
      in.oracle_belief = &c.bel;
      const Actuation a = stack.step(in);
      if (k >= 100) r.p_min_fl = std::min(r.p_min_fl, a.pressure_cmd[kFL]);
      for (int w = 0; w < kNumWheels; ++w) r.p.push_back(a.pressure_cmd[w]);
      r.v_ref = stack.status().v_ref;
      r.v_ref_law = stack.status().abs_v_ref_law;
    }
    return r;
  };
  const Run off = run(AbsMode::kPeakAware, false, 20.0);
  const Run on = run(AbsMode::kPeakAware, true, 20.0);
  EXPECT_NEAR(off.v_ref, 21.5 - 0.299, 1e-9);
  EXPECT_NEAR(off.v_ref_law, off.v_ref, 1e-12);
  EXPECT_NEAR(on.v_ref, 21.5 - 0.299, 1e-9);
  EXPECT_NEAR(on.v_ref_law, 20.0, 1e-9);  // straight, r = vy = 0: the heading speed is vx
  std::printf("fl smallest command: %.1f bar with the wheel-speed reference, %.1f bar capped\n", off.p_min_fl / 1e5, on.p_min_fl / 1e5);
  // The wheel-speed reference dumps fl well below the demand; the cap holds it.
  EXPECT_LT(off.p_min_fl, bar_to_pa(100.0));
  EXPECT_GT(on.p_min_fl, off.p_min_fl + bar_to_pa(30.0));
  // An estimate far from the wheels (|10 - 21.5| > 3 + 0.15 x 21.5) is not
  // used: the reference is the wheels', the commands those without the cap.
  const Run far_off = run(AbsMode::kPeakAware, false, 10.0);
  const Run far_on = run(AbsMode::kPeakAware, true, 10.0);
  EXPECT_NEAR(far_on.v_ref_law, far_on.v_ref, 1e-12);
  EXPECT_EQ(far_on.p, far_off.p);
  // The oracle keeps the wheel-speed reference (its figures are the yardstick).
  const Run oracle_off = run(AbsMode::kOracle, false, 20.0);
  const Run oracle_on = run(AbsMode::kOracle, true, 20.0);
  EXPECT_EQ(oracle_on.p, oracle_off.p);
  EXPECT_NEAR(oracle_on.v_ref_law, oracle_on.v_ref, 1e-12);
  // Not below abs_peak_min_speed while v_ref is above it (the hand-back is
  // decided on v_ref; a capped reference under abs_min_speed would switch the
  // baseline off first): wheels at 3.5 m/s, the estimate at 2 m/s.
  {
    ControllerParams p = c.p;
    p.abs_reference_estimate_cap = true;
    TireForceEstimate est = c.est;
    est.vx = 2.0;
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    for (int k = 0; k < 50; ++k) {
      const double t = 1e-3 * k;
      SensorFrame s = frame(c.v, t, all(3.5 - 1.0 * t), -1.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(150.0));
      in.estimate = &est;
      in.belief = &c.bel;
      stack.step(in);
    }
    EXPECT_GT(stack.status().v_ref, 3.4);
    EXPECT_DOUBLE_EQ(stack.status().abs_v_ref_law, p.abs_peak_min_speed);
  }
  // The key: off by default, a boolean.
  ControllerParams q;
  EXPECT_FALSE(q.abs_reference_estimate_cap);
  EXPECT_EQ(test::parse_controller(R"({"abs_reference_estimate_cap": true})", &q), "");
  EXPECT_TRUE(q.abs_reference_estimate_cap);
  EXPECT_NE(test::parse_controller(R"({"abs_reference_estimate_cap": 1})", &q).find("abs_reference_estimate_cap"),
            std::string::npos);
}

// A diverged estimator speed (far from what the wheels say) must not drive
// the peak-aware law: it falls back to the baseline; a plausible one does not.
TEST(PeakAwareAbs, FallsBackWhenTheEstimatedSpeedContradictsTheWheels) {
  for (double offset : {0.0, 1.0, 12.0, -12.0}) {
    PeakCase c;
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    SensorFrame s = frame(c.v, 0.0, all(c.est.vx));  // wheels rolling at the true speed: v_ref = est.vx
    c.est.vx += offset;
    ControlInputs in = inputs(&s, 0.0, 1e-3, bar_to_pa(150.0));
    in.estimate = &c.est;
    in.belief = &c.bel;
    stack.step(in);
    const bool plausible = std::abs(offset) <= c.p.abs_plausibility_offset + c.p.abs_plausibility_fraction * stack.status().v_ref;
    for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(stack.status().abs_peak_law[w], plausible) << "offset " << offset;
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// A belief whose peaks cannot explain the measured acceleration is not used
// (every wheel runs the baseline law), and stays unused while the held
// acceleration decays at abs_accel_hold_decay: with sum_w fx_peak = S, the
// belief is usable again once (1 - margin) m a_hold <= S.
TEST(PeakAwareAbs, ABeliefThatCannotExplainTheMeasuredDecelerationIsNotUsed) {
  PeakCase c;
  double sum = 0.0;
  for (int w = 0; w < kNumWheels; ++w) {
    c.bel.wheel[w].fx_peak *= 0.3;  // collapsed: 0.3 of the peaks of the case (about mu 1)
    sum += c.bel.wheel[w].fx_peak;
  }
  const double a_ok = sum / ((1.0 - c.p.abs_belief_margin) * c.v.mass);  // largest acceleration it explains
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  const double dt = 1e-3, a0 = 9.0;
  ASSERT_GT(a0, a_ok + 0.5);
  int first_used = -1;
  for (int k = 0; k < 2000; ++k) {
    const double t = k * dt;
    // A 9 m/s^2 deceleration for 0.1 s, then none.
    SensorFrame s = frame(c.v, t, all(c.target_speed()), k < 100 ? -a0 : 0.0);
    ControlInputs in = inputs(&s, t, dt, bar_to_pa(180.0));
    in.estimate = &c.est;
    in.belief = &c.bel;
    stack.step(in);
    const bool used = stack.status().abs_peak_law[kFL];
    EXPECT_EQ(stack.status().abs_belief_contradicted, !used) << k;
    if (used && first_used < 0) first_used = k;
  }
  // Held at a0 until step 99, then decaying: usable from the step where
  // a0 - decay (k - 99) dt <= a_ok.
  const double expected = 99 + (a0 - a_ok) / (c.p.abs_accel_hold_decay * dt);
  EXPECT_NEAR(first_used, expected, 1.5);
  // A belief at the true friction explains a hard stop.
  PeakCase good;
  ControlStack stack2(good.v, good.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  SensorFrame s = frame(good.v, 0.0, all(good.target_speed()), -9.5);
  ControlInputs in = inputs(&s, 0.0, dt, bar_to_pa(180.0));
  in.estimate = &good.est;
  in.belief = &good.bel;
  stack2.step(in);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_TRUE(stack2.status().abs_peak_law[w]);
}

// Below abs_peak_min_speed (wheel-speed reference) the peak-aware ABS passes
// the driver's demand unchanged; above it, the law limits the pressure. The
// oracle keeps its law down to abs_min_speed.
TEST(PeakAwareAbs, HandsBackToTheDriverBelowItsMinimumSpeed) {
  for (double speed : {0.8 * ControllerParams{}.abs_peak_min_speed, 1.5 * ControllerParams{}.abs_peak_min_speed}) {
    PeakCase c;
    c.est.vx = speed;
    const double demand = bar_to_pa(180.0);
    for (AbsMode mode : {AbsMode::kPeakAware, AbsMode::kOracle}) {
      ControlStack stack(c.v, c.p, mode, TcsMode::kOff, EscMode::kOff);
      OracleTruth truth;
      truth.vx = speed;
      for (int w = 0; w < kNumWheels; ++w) {
        truth.mu[w] = 1.0;
        truth.fx_peak[w] = c.bel.wheel[w].fx_peak;
        truth.kappa_peak[w] = 0.11;
      }
      TireForceEstimate oe;
      FrictionBelief ob;
      make_oracle_inputs(truth, &oe, &ob);
      SensorFrame s = frame(c.v, 0.0, all(c.target_speed()));
      ControlInputs in = inputs(&s, 0.0, 1e-3, demand);
      in.estimate = &c.est;
      in.belief = &c.bel;
      in.oracle_estimate = &oe;
      in.oracle_belief = &ob;
      const Actuation a = stack.step(in);
      const bool below = stack.status().v_ref < c.p.abs_peak_min_speed;
      EXPECT_EQ(below, speed < c.p.abs_peak_min_speed);
      for (int w = 0; w < kNumWheels; ++w) {
        if (below && mode == AbsMode::kPeakAware) {
          EXPECT_EQ(a.pressure_cmd[w], demand) << w;
        } else {
          EXPECT_TRUE(stack.status().abs_peak_law[w]) << w << " " << to_string(mode);
          EXPECT_LT(a.pressure_cmd[w], demand) << w << " " << to_string(mode);
        }
      }
    }
  }
}

// From above: while the peak-aware law holds wheels below their demand (at
// their believed peaks), the car must decelerate with at least the sum of
// those peaks (the other wheels only add force). Closed form: contradicted
// exactly when m |a| < (1 - abs_belief_upper_margin) sum fx_peak; then every
// wheel runs the baseline law at once, and stays there while the same wheels'
// beliefs promise too much, although they no longer regulate; a belief that
// has come down to the measured deceleration is used again. Off with 0, and
// not applied while the driver's demand is below the law (no wheel limited).
TEST(PeakAwareAbs, ABeliefAboveWhatTheCarAchievesIsNotUsed) {
  PeakCase c;
  c.p.abs_belief_upper_margin = 0.3;  // off by default
  double sum = 0.0;
  for (int w = 0; w < kNumWheels; ++w) sum += c.bel.wheel[w].fx_peak;
  const double a_star = (1.0 - c.p.abs_belief_upper_margin) * sum / c.v.mass;  // smallest |a| the belief allows
  const double dt = 1e-3;
  for (double margin : {c.p.abs_belief_upper_margin, 0.0}) {
    SCOPED_TRACE(margin);
    ControllerParams p = c.p;
    p.abs_belief_upper_margin = margin;
    FrictionBelief bel = c.bel;
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    auto step = [&](int k, double a, double demand_bar) {
      SensorFrame s = frame(c.v, k * dt, all(c.target_speed()), -a);
      ControlInputs in = inputs(&s, k * dt, dt, bar_to_pa(demand_bar));
      in.estimate = &c.est;
      in.belief = &bel;
      stack.step(in);
      bool any = false;
      for (int w = 0; w < kNumWheels; ++w) any = any || stack.status().abs_peak_law[w];
      return any;
    };
    int k = 0;
    // Just above the bound: the law regulates every wheel.
    for (; k < 50; ++k) ASSERT_TRUE(step(k, a_star + 0.05, 180.0)) << k;
    for (int w = 0; w < kNumWheels; ++w) EXPECT_TRUE(stack.status().abs_peak_law[w]) << w;
    // Just below it (a friction drop): in that step, every wheel to the baseline.
    const bool used = step(k++, a_star - 0.05, 180.0);
    EXPECT_EQ(stack.status().abs_belief_contradicted, margin > 0.0);
    EXPECT_EQ(used, margin == 0.0);
    // It stays so while the belief is unchanged, though no wheel regulates now.
    for (int n = 0; n < 100; ++n, ++k) EXPECT_EQ(step(k, a_star - 0.05, 180.0), margin == 0.0) << k;
    // The belief comes down to what the car achieves: used again.
    const double scale = c.v.mass * (a_star - 0.05) / sum;
    for (int w = 0; w < kNumWheels; ++w) bel.wheel[w].fx_peak *= scale;
    EXPECT_TRUE(step(k++, a_star - 0.05, 180.0));
    EXPECT_FALSE(stack.status().abs_belief_contradicted);
  }
  // A gentle stop (demand below the law's pressure: no wheel limited) with
  // little deceleration is no contradiction.
  ControlStack gentle(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  for (int k = 0; k < 100; ++k) {
    SensorFrame s = frame(c.v, k * dt, all(c.target_speed()), -1.0);
    ControlInputs in = inputs(&s, k * dt, dt, bar_to_pa(5.0));
    in.estimate = &c.est;
    in.belief = &c.bel;
    const Actuation a = gentle.step(in);
    EXPECT_FALSE(gentle.status().abs_belief_contradicted) << k;
    EXPECT_EQ(a.pressure_cmd[kFL], bar_to_pa(5.0)) << k;
  }
}

TEST(PeakAwareAbs, BeliefUpperMarginKeyParsesAndIsRejectedOutsideZeroToOne) {
  const auto parse = test::parse_controller;
  ControllerParams p;
  EXPECT_EQ(p.abs_belief_upper_margin, 0.0);  // off by default
  EXPECT_EQ(parse(R"({"abs_belief_upper_margin": 0.5})", &p), "");
  EXPECT_EQ(p.abs_belief_upper_margin, 0.5);
  EXPECT_EQ(parse(R"({"abs_belief_upper_margin": 0})", &p), "");
  EXPECT_EQ(p.abs_belief_upper_margin, 0.0);
  for (const char* bad : {R"({"abs_belief_upper_margin": 1.0})", R"({"abs_belief_upper_margin": -0.1})"}) {
    ControllerParams q;
    EXPECT_NE(parse(bad, &q).find("abs_belief_upper_margin"), std::string::npos) << bad;
  }
}


// Lower-bound take-over (abs_lower_bound_ratio): an unconfident belief whose
// 90 % lower bound is established runs the law on mu_lo's peaks, i.e. the
// belief's peaks (those of mu_mean) scaled by mu_lo / mu_mean, in place of
// the baseline's re-build: not at the onset (the baseline has not dumped the
// wheel yet), then, after a dump, once the baseline re-builds. While it
// runs, the command stays within mu_lo's law: at the target slip of mu_lo's
// curve at most (1 + abs_integral_limit) R F_peak(mu_lo) / gain.
TEST(PeakAwareAbs, AnUnconfidentBeliefWithAnEstablishedLowerBoundTakesOverTheRebuild) {
  PeakCase c;
  c.p.abs_lower_bound_ratio = 0.5;  // off by default
  c.p.abs_lower_bound_probe = false;  // the law on mu_lo alone (with the probe: TheTakeOverLiftsTheRebuildAndKeepsItGoing)
  const double ratio = 0.7;
  for (int w = 0; w < kNumWheels; ++w) {
    c.bel.wheel[w].confident = false;
    c.bel.wheel[w].mu_mean = 1.0;
    c.bel.wheel[w].mu_lo = ratio;
    c.bel.wheel[w].fy_peak = c.bel.wheel[w].fx_peak;  // no lateral force (fy = 0, variance 0): the whole ellipse is longitudinal
  }
  const double s_lo = c.p.abs_target_slip_fraction * ratio * 0.11;
  int last_lo = -1;
  auto run = [&](const ControllerParams& p, const FrictionBelief& bel, int* first_lo, double* worst_excess) {
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    *first_lo = -1;
    last_lo = -1;
    *worst_excess = -1e9;
    for (int k = 0; k < 900; ++k) {
      const double t = 1e-3 * k;
      // 0-50 ms at mu_lo's target slip; 50-80 ms a deep slip (the baseline
      // dumps); then back at the target slip; 600-630 ms a deep slip again
      // under the law (the baseline dumps the wheel the law held: no second
      // take-over in this stop).
      const double slip = (k >= 50 && k < 80) || (k >= 600 && k < 630) ? 0.4 : s_lo;
      SensorFrame s = frame(c.v, t, all(c.est.vx * (1.0 - slip)), -8.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(180.0));
      in.estimate = &c.est;
      in.belief = &bel;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) {
        if (!stack.status().abs_lower_bound_law[w]) continue;
        EXPECT_TRUE(stack.status().abs_peak_law[w]);
        if (*first_lo < 0) *first_lo = k;
        last_lo = k;
        if (k >= 100 && k < 600) {  // at the target slip again, the law settled
          const double bound = (1.0 + p.abs_integral_limit) *
                                   (c.v.wheel_radius * ratio * bel.wheel[w].fx_peak +
                                    c.v.wheel_inertia * (1.0 - s_lo) * 8.0 / c.v.wheel_radius) /
                               c.v.brake_gain[axle_of(w)];
          *worst_excess = std::max(*worst_excess, a.pressure_cmd[w] - bound);
        }
      }
    }
  };
  int first = -1;
  double excess = 0.0;
  run(c.p, c.bel, &first, &excess);
  EXPECT_GE(first, 50);  // not at the onset: the baseline has not dumped yet
  EXPECT_GE(first, 0) << "the lower-bound law never took over";
  EXPECT_LE(excess, 1e-6);
  EXPECT_LT(last_lo, 630);  // struck after the second deep slip
  EXPECT_GE(last_lo, 590);  // ... and ran until it
  // Below the ratio, with the take-over off, or with a lower bound that is
  // above the mean, not finite or zero, it never runs.
  for (double min_ratio : {0.75, 0.0}) {
    ControllerParams p = c.p;
    p.abs_lower_bound_ratio = min_ratio;
    run(p, c.bel, &first, &excess);
    EXPECT_EQ(first, -1) << min_ratio;
  }
  for (double lo : {1.2, std::nan(""), 0.0}) {
    FrictionBelief b = c.bel;
    for (int w = 0; w < kNumWheels; ++w) b.wheel[w].mu_lo = lo;
    run(c.p, b, &first, &excess);
    EXPECT_EQ(first, -1) << lo;
  }
}

// Safety of the take-over, on the law the stack runs: at any wheel speed the
// law on mu_lo's peaks (both scaled by mu_lo / mu_mean) commands no more
// than the law on the peaks it bounds from below (less feed-forward force
// and a smaller target slip, i.e. a higher target wheel speed), and below
// the feed-forward F_peak(mu_lo), which the road has shown it carries, once
// the wheel slips beyond mu_lo's target: the wheel re-accelerates.
TEST(PeakAwareAbs, TheLawOnTheLowerBoundNeverCommandsMoreThanOnTheMean) {
  PeakCase c;
  PeakAwareAbs law(c.v, c.p);
  for (double ratio : {0.5, 0.7, 0.9, 1.0}) {
    for (double slip : {0.0, 0.02, 0.05, 0.08, 0.1, 0.15, 0.3}) {
      for (int w : {kFL, kRL}) {
        PeakAwareAbs::WheelInput mean;
        mean.v_wx = 20.0;
        mean.omega = 20.0 * (1.0 - slip) / c.v.wheel_radius;
        mean.fx_peak = c.bel.wheel[w].fx_peak;
        mean.kappa_peak = 0.11;
        mean.a_dec = 8.0;
        mean.demand = bar_to_pa(180.0);
        mean.dt = 1e-3;
        PeakAwareAbs::WheelInput lo = mean;
        lo.fx_peak *= ratio;
        lo.kappa_peak *= ratio;
        PeakAwareAbs::WheelState a, b;
        const double p_lo = law.step(w, lo, &a);
        const double p_mean = law.step(w, mean, &b);
        EXPECT_LE(p_lo, p_mean + 1e-9) << ratio << " slip " << slip << " wheel " << w;
        if (slip > c.p.abs_target_slip_fraction * lo.kappa_peak + 0.01) {
          EXPECT_LT(p_lo, c.v.wheel_radius * lo.fx_peak / c.v.brake_gain[axle_of(w)]) << ratio << " slip " << slip;
        }
      }
    }
  }
}

// Combined slip (abs_lower_bound_lateral_max): a tire that carries lateral
// force Fy (EKBF, standard deviation sigma) has only sqrt(1 - u^2) of mu_lo's
// longitudinal peak left, u = (|Fy| + 1.645 sigma) / (ratio fy_peak) (the
// friction ellipse of mu_lo's curve). Asserted in closed form: while the
// take-over runs with the wheel at the ellipse's target slip (the pure one
// scaled by sqrt(1 - u^2)), the command stays within (1 +
// abs_integral_limit) times the ellipse's feed-forward. On the pure peak (no
// ellipse) the same wheel speed is faster than the target and the law would
// command more than that: 0.3 of the peak's feed-forward more per 0.01 of
// slip. With u above abs_lower_bound_lateral_max, with Fy, its variance or
// fy_peak not finite, or a variance that puts u over the limit, the wheel
// stays with the baseline law.
TEST(PeakAwareAbs, TheTakeOverRunsOnTheFrictionEllipseOfTheLowerBound) {
  PeakCase c;
  c.p.abs_lower_bound_ratio = 0.5;
  c.p.abs_lower_bound_probe = false;  // the law on the ellipse alone (the probe would lift it: TheTakeOverLiftsTheRebuildAndKeepsItGoing)
  const double ratio = 0.8;
  const double fy_peak = 4500.0;          // the belief's lateral peak (of mu_mean), every wheel
  const double fy = 1800.0, sd = 300.0;   // the tire's lateral force and its standard deviation
  const double u = (fy + 1.6448536269514722 * sd) / (ratio * fy_peak);
  const double along = std::sqrt(1.0 - u * u);
  ASSERT_LT(u, c.p.abs_lower_bound_lateral_max);
  for (int w = 0; w < kNumWheels; ++w) {
    c.bel.wheel[w].confident = false;
    c.bel.wheel[w].mu_mean = 1.0;
    c.bel.wheel[w].mu_lo = ratio;
    c.bel.wheel[w].fy_peak = fy_peak;
    c.est.fy[w] = w % 2 == 0 ? fy : -fy;  // the sign does not matter
    c.est.fy_var[w] = sd * sd;
  }
  const double s_c = c.p.abs_target_slip_fraction * along * ratio * 0.11;
  // Onset at the target slip, a deep slip (the baseline dumps), back at the
  // target slip: the take-over runs from then on.
  auto run = [&](const ControllerParams& p, const TireForceEstimate& est, const FrictionBelief& bel, int* n_lo,
                 double* worst_excess) {
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    *n_lo = 0;
    *worst_excess = -1e9;
    for (int k = 0; k < 600; ++k) {
      const double t = 1e-3 * k;
      const double slip = k >= 50 && k < 80 ? 0.4 : s_c;
      SensorFrame s = frame(c.v, t, all(est.vx * (1.0 - slip)), -8.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(180.0));
      in.estimate = &est;
      in.belief = &bel;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) {
        if (!stack.status().abs_lower_bound_law[w]) continue;
        ++*n_lo;
        if (k < 150) continue;  // the law settled
        const double ff = c.v.wheel_radius * along * ratio * bel.wheel[w].fx_peak +
                          c.v.wheel_inertia * (1.0 - s_c) * 8.0 / c.v.wheel_radius;
        *worst_excess = std::max(*worst_excess, a.pressure_cmd[w] - (1.0 + p.abs_integral_limit) * ff / c.v.brake_gain[axle_of(w)]);
      }
    }
  };
  int n = 0;
  double excess = 0.0;
  run(c.p, c.est, c.bel, &n, &excess);
  EXPECT_GT(n, 4 * 400) << "the take-over did not run on the ellipse";
  EXPECT_LE(excess, 1e-6);
  // On the pure peak (lateral force ignored) the command at this wheel
  // speed is above the ellipse's bound: the bound above is not loose.
  {
    TireForceEstimate e0 = c.est;
    for (int w = 0; w < kNumWheels; ++w) e0.fy[w] = 0.0, e0.fy_var[w] = 0.0;
    run(c.p, e0, c.bel, &n, &excess);
    EXPECT_GT(n, 4 * 400);
    EXPECT_GT(excess, 0.0);
  }
  // High or uncertain lateral demand, or an input that is not finite: never.
  {
    ControllerParams p = c.p;
    p.abs_lower_bound_lateral_max = 0.9 * u;
    run(p, c.est, c.bel, &n, &excess);
    EXPECT_EQ(n, 0) << "u above the limit";
  }
  for (double var : {std::nan(""), std::pow(ratio * fy_peak / 1.6448536269514722, 2)}) {
    TireForceEstimate e = c.est;
    for (int w = 0; w < kNumWheels; ++w) e.fy_var[w] = var;
    run(c.p, e, c.bel, &n, &excess);
    EXPECT_EQ(n, 0) << "variance " << var;
  }
  {
    TireForceEstimate e = c.est;
    for (int w = 0; w < kNumWheels; ++w) e.fy[w] = std::nan("");
    run(c.p, e, c.bel, &n, &excess);
    EXPECT_EQ(n, 0) << "fy NaN";
  }
  for (double peak : {0.0, std::nan("")}) {
    FrictionBelief b = c.bel;
    for (int w = 0; w < kNumWheels; ++w) b.wheel[w].fy_peak = peak;
    run(c.p, c.est, b, &n, &excess);
    EXPECT_EQ(n, 0) << "fy_peak " << peak;
  }
}

// The take-over under the baseline's re-build (abs_lower_bound_probe, on by
// default): the command is the larger of the law on mu_lo and the
// baseline's slow build, tracked from the applied pressure (a wheel held at
// mu_lo's target slip gives the belief no evidence of its peak: it would
// stay unconfident and its bound decay). Asserted: the stack is bitwise the
// baseline's until the take-over starts, and in that step it commands at
// least what the baseline does; while it runs the command never falls and
// rises at least at the baseline's slow-build rate (2/s of the tracked
// level, at least 20 bar/s) up to the demand, so the wheel goes on towards
// its peak; it passes the bound of the law on mu_lo alone, which the same
// run without the probe keeps (the test fails without the probe).
TEST(PeakAwareAbs, TheTakeOverLiftsTheRebuildAndKeepsItGoing) {
  PeakCase c;
  c.p.abs_lower_bound_ratio = 0.5;
  ASSERT_TRUE(c.p.abs_lower_bound_probe);  // the default
  const double ratio = 0.7;
  for (int w = 0; w < kNumWheels; ++w) {
    c.bel.wheel[w].confident = false;
    c.bel.wheel[w].mu_mean = 1.0;
    c.bel.wheel[w].mu_lo = ratio;
    c.bel.wheel[w].fy_peak = c.bel.wheel[w].fx_peak;
  }
  const double s_lo = c.p.abs_target_slip_fraction * ratio * 0.11;
  const double demand = bar_to_pa(180.0), dt = 1e-3;
  struct Trace {
    std::vector<PerWheel<double>> cmd;
    std::vector<PerWheel<bool>> lo;
  };
  auto run = [&](const ControllerParams& p) {
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    Trace tr;
    for (int k = 0; k < 900; ++k) {
      const double t = dt * k;
      const double slip = k >= 50 && k < 80 ? 0.4 : s_lo;  // a deep slip: the baseline dumps, then re-builds
      SensorFrame s = frame(c.v, t, all(c.est.vx * (1.0 - slip)), -8.0);
      ControlInputs in = inputs(&s, t, dt, demand);
      in.estimate = &c.est;
      in.belief = &c.bel;
      tr.cmd.push_back(stack.step(in).pressure_cmd);
      tr.lo.push_back(stack.status().abs_lower_bound_law);
    }
    return tr;
  };
  ControllerParams off = c.p, alone = c.p;
  off.abs_lower_bound_ratio = 0.0;
  alone.abs_lower_bound_probe = false;
  const Trace probe = run(c.p), base = run(off), law = run(alone);
  int first = -1;
  for (std::size_t k = 0; k < probe.lo.size() && first < 0; ++k)
    for (int w = 0; w < kNumWheels; ++w)
      if (probe.lo[k][w]) first = static_cast<int>(k);
  ASSERT_GE(first, 50) << "the take-over never ran, or ran at the onset";
  for (int k = 0; k < first; ++k)
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(probe.cmd[k][w], base.cmd[k][w]) << k << " " << w;
  for (int w = 0; w < kNumWheels; ++w) {
    if (probe.lo[first][w]) {
      EXPECT_GE(probe.cmd[first][w], base.cmd[first][w]) << w;
    }
  }
  int n_pairs = 0;
  PerWheel<double> highest{};
  for (std::size_t k = 1; k < probe.lo.size(); ++k) {
    for (int w = 0; w < kNumWheels; ++w) {
      if (!probe.lo[k][w]) continue;
      highest[w] = std::max(highest[w], probe.cmd[k][w]);
      if (!probe.lo[k - 1][w]) continue;
      ++n_pairs;
      const double prev = probe.cmd[k - 1][w];
      const double rate = std::max(c.p.abs_slow_build_rate * prev, c.p.abs_slow_build_min_rate);
      EXPECT_GE(probe.cmd[k][w], std::min(demand, prev + 0.999 * rate * dt)) << k << " " << w;
    }
  }
  EXPECT_GT(n_pairs, 4 * 50);
  // Above the law on mu_lo alone (feed-forward at mu_lo's target slip, the
  // integral at its limit), which the run without the probe keeps.
  for (int w = 0; w < kNumWheels; ++w) {
    const double bound = (1.0 + c.p.abs_integral_limit) *
                         (c.v.wheel_radius * ratio * c.bel.wheel[w].fx_peak +
                          c.v.wheel_inertia * (1.0 - s_lo) * 8.0 / c.v.wheel_radius) /
                         c.v.brake_gain[axle_of(w)];
    EXPECT_GT(highest[w], bound) << w;
    for (std::size_t k = 150; k < law.lo.size(); ++k) {
      if (law.lo[k][w]) {
        EXPECT_LE(law.cmd[k][w], bound + 1e-6) << k << " " << w;
      }
    }
  }
}

// The take-over needs the wheel's own channel healthy
// (abs_lower_bound_healthy_wheel): a wheel whose speed the estimator has
// just rejected (wheel_consistent false, the estimate still healthy, so the
// wheel is not "faulty" for a confident belief) stays with the baseline law
// while the other wheels take over; with the key off it takes over too.
TEST(PeakAwareAbs, TheTakeOverNeedsTheWheelsOwnChannelHealthy) {
  PeakCase c;
  c.p.abs_lower_bound_ratio = 0.5;
  for (int w = 0; w < kNumWheels; ++w) {
    c.bel.wheel[w].confident = false;
    c.bel.wheel[w].mu_mean = 1.0;
    c.bel.wheel[w].mu_lo = 0.8;
    c.bel.wheel[w].fy_peak = 4500.0;
  }
  c.est.wheel_consistent[kFR] = false;
  const double s_lo = c.p.abs_target_slip_fraction * 0.8 * 0.11;
  for (bool required : {true, false}) {
    ControllerParams p = c.p;
    p.abs_lower_bound_healthy_wheel = required;
    ControlStack stack(c.v, p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    PerWheel<int> n{};
    for (int k = 0; k < 400; ++k) {
      const double t = 1e-3 * k;
      const double slip = k >= 50 && k < 80 ? 0.4 : s_lo;
      SensorFrame s = frame(c.v, t, all(c.est.vx * (1.0 - slip)), -8.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(180.0));
      in.estimate = &c.est;
      in.belief = &c.bel;
      stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) n[w] += stack.status().abs_lower_bound_law[w] ? 1 : 0;
    }
    EXPECT_GT(n[kFL], 200) << required;
    if (required)
      EXPECT_EQ(n[kFR], 0);
    else
      EXPECT_GT(n[kFR], 200);
  }
  // Without an estimate (nor a belief) the take-over is never eligible and
  // the stack runs the baseline law (the check must not read the estimate).
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  for (int k = 0; k < 200; ++k) {
    const double t = 1e-3 * k;
    SensorFrame s = frame(c.v, t, all(c.est.vx * (1.0 - (k >= 50 && k < 80 ? 0.4 : s_lo))), -8.0);
    const Actuation a = stack.step(inputs(&s, t, 1e-3, bar_to_pa(180.0)));
    for (int w = 0; w < kNumWheels; ++w) {
      ASSERT_FALSE(stack.status().abs_peak_law[w]);
      ASSERT_TRUE(std::isfinite(a.pressure_cmd[w]));
    }
  }
}

// Probing after a suspected rise (abs_rise_probe_sigma): the law regulates
// on a confident belief, then the belief loses its confidence. When the
// wheels then deliver more than the believed peak (|Fx| - z sigma > fx_peak)
// the baseline re-builds from the law's pressure at its fast rate (the
// law's level is no lock level); when they do not, or with the key off, at
// the slow rate scaled by that level.
TEST(PeakAwareAbs, AHandBackAboveTheBelievedPeakRebuildsAtTheFastRate) {
  struct Out {
    double rate = 0.0;    // mean pressure rate of the front-left wheel over the 10 steps after the hand-back, Pa/s
    int probes = 0;       // steps with abs_rise_probe on any wheel
  };
  auto run = [](double fx_over_peak, double sigma) {
    PeakCase c;
    c.p.abs_rise_probe_sigma = sigma;
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    FrictionBelief bel = c.bel;
    TireForceEstimate est = c.est;
    Out o;
    double p_hand = NAN;
    for (int k = 0; k < 320; ++k) {
      const double t = 1e-3 * k;
      const bool after = k >= 300;
      for (int w = 0; w < kNumWheels; ++w) {
        bel.wheel[w].confident = !after;
        est.fx[w] = -(after ? fx_over_peak : 1.0) * bel.wheel[w].fx_peak;
        est.fx_var[w] = 100.0 * 100.0;
      }
      SensorFrame s = frame(c.v, t, all(c.target_speed()), -3.0);
      ControlInputs in = inputs(&s, t, 1e-3, bar_to_pa(180.0));
      in.estimate = &est;
      in.belief = &bel;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) o.probes += stack.status().abs_rise_probe[w];
      if (k == 299) {
        EXPECT_TRUE(stack.status().abs_peak_law[kFL]);
      }
      // The hand-back step itself still builds at the rate the baseline
      // chose before it (its step runs before the law's): from the next.
      if (k == 300) p_hand = a.pressure_cmd[kFL];
      if (k == 310) o.rate = (a.pressure_cmd[kFL] - p_hand) / 10e-3;
    }
    EXPECT_LT(p_hand, bar_to_pa(150.0));  // the law held the wheel below the demand (180 bar), with room for 10 ms at the fast rate
    return o;
  };
  const ControllerParams d;
  EXPECT_EQ(d.abs_rise_probe_sigma, 0.0);  // off by default
  // sigma = 100 N; fronts' peak 4200 N, rears' 2900 N.
  const Out probe = run(1.5, 2.0), below = run(1.0, 2.0), off = run(1.5, 0.0);
  const Out within = run(1.0 + 1.9 * 100.0 / 4200.0, 2.0), beyond = run(1.0 + 2.1 * 100.0 / 2900.0, 2.0);
  EXPECT_EQ(probe.probes, 4);  // once per wheel, at the hand-back
  EXPECT_EQ(below.probes, 0);
  EXPECT_EQ(off.probes, 0);
  EXPECT_EQ(within.probes, 0);  // 1.9 sigma (fronts) and 1.3 sigma (rears) above the peak
  EXPECT_EQ(beyond.probes, 4);  // 2.1 sigma (rears) and 3.0 sigma (fronts) above
  EXPECT_NEAR(probe.rate, d.abs_fast_build_rate, 1e-6 * d.abs_fast_build_rate);
  EXPECT_LT(below.rate, 0.2 * d.abs_fast_build_rate);
  EXPECT_EQ(off.rate, below.rate);
  EXPECT_GT(below.rate, 0.0);
}

TEST(PeakAwareAbs, RiseProbeKeyParsesAndIsRejectedWhenNegative) {
  const auto parse = test::parse_controller;
  ControllerParams p;
  EXPECT_EQ(parse(R"({"abs_rise_probe_sigma": 0})", &p), "");
  EXPECT_EQ(p.abs_rise_probe_sigma, 0.0);
  EXPECT_EQ(parse(R"({"abs_rise_probe_sigma": 3.5})", &p), "");
  EXPECT_EQ(p.abs_rise_probe_sigma, 3.5);
  ControllerParams q;
  EXPECT_NE(parse(R"({"abs_rise_probe_sigma": -1})", &q).find("abs_rise_probe_sigma"), std::string::npos);
}

TEST(PeakAwareAbs, LowerBoundRatioKeyParsesAndIsRejectedOutsideZeroToOne) {
  const auto parse = test::parse_controller;
  ControllerParams p;
  EXPECT_EQ(p.abs_lower_bound_ratio, 0.0);  // off by default
  EXPECT_EQ(parse(R"({"abs_lower_bound_ratio": 0})", &p), "");
  EXPECT_EQ(p.abs_lower_bound_ratio, 0.0);
  EXPECT_EQ(parse(R"({"abs_lower_bound_ratio": 0.8})", &p), "");
  EXPECT_EQ(p.abs_lower_bound_ratio, 0.8);
  for (const char* bad : {R"({"abs_lower_bound_ratio": 1.5})", R"({"abs_lower_bound_ratio": -0.1})"}) {
    ControllerParams q;
    EXPECT_NE(parse(bad, &q).find("abs_lower_bound_ratio"), std::string::npos) << bad;
  }
  EXPECT_EQ(p.abs_lower_bound_lateral_max, 0.7);
  EXPECT_TRUE(p.abs_lower_bound_healthy_wheel);
  EXPECT_TRUE(p.abs_lower_bound_probe);
  {
    ControllerParams q;
    EXPECT_EQ(parse(R"({"abs_lower_bound_probe": false})", &q), "");
    EXPECT_FALSE(q.abs_lower_bound_probe);
    ControllerParams r;
    EXPECT_NE(parse(R"({"abs_lower_bound_probe": 1})", &r).find("abs_lower_bound_probe"), std::string::npos);
  }
  EXPECT_EQ(parse(R"({"abs_lower_bound_lateral_max": 1, "abs_lower_bound_healthy_wheel": false})", &p), "");
  EXPECT_EQ(p.abs_lower_bound_lateral_max, 1.0);
  EXPECT_FALSE(p.abs_lower_bound_healthy_wheel);
  for (const char* bad : {R"({"abs_lower_bound_lateral_max": 1.01})", R"({"abs_lower_bound_lateral_max": -0.1})"}) {
    ControllerParams q;
    EXPECT_NE(parse(bad, &q).find("abs_lower_bound_lateral_max"), std::string::npos) << bad;
  }
}

}  // namespace
}  // namespace griplab
