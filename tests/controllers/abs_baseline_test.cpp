// Baseline ABS pieces on synthetic inputs: a dump pulse releases at most
// abs_dump_fraction of its level; the yaw-moment build-up delay leaves two
// front wheels that are limited at similar levels (a uniform road) alone;
// a wheel that loses its speed signal (invalid samples or an implausible 0)
// is left out of the reference, follows its axle partner's command and
// rejoins when its samples return; without a lost wheel nothing changes.
#include <gtest/gtest.h>

#include <cmath>

#include "controller_fixtures.hpp"

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "controllers/abs_baseline.hpp"
#include "controllers/controller.hpp"

namespace griplab {
namespace {

TEST(BaselineAbsLaw, OneDumpPulseReleasesAtMostTheDumpFraction) {
  ControllerParams p;
  const BaselineAbs law(p);
  BaselineAbs::State st;
  BaselineAbs::Input in;
  in.dt = 0.005;
  in.v_ref = 25.0;
  const double demand = bar_to_pa(120.0);
  for (int w = 0; w < kNumWheels; ++w) {
    in.demand[w] = demand;
    in.p_actual[w] = demand;
    in.v_wheel[w] = 25.0;
  }
  // The left front wheel collapses and keeps decelerating hard.
  in.v_wheel[kFL] = 15.0;
  in.accel[kFL] = -100.0;
  law.step(in, &st);
  ASSERT_EQ(st.wheel[kFL].phase, kAbsDump);
  const double start = demand;
  int steps = 0;
  while (st.wheel[kFL].phase == kAbsDump && steps < 100) {
    law.step(in, &st);
    ++steps;
  }
  // The pulse ended although the wheel still decelerates: on the fraction.
  EXPECT_EQ(st.wheel[kFL].phase, kAbsHoldAfterDump);
  EXPECT_LE(start - st.wheel[kFL].p_cmd, (p.abs_dump_fraction + p.abs_dump_rate * in.dt / start) * start + 1.0);
  EXPECT_GE(start - st.wheel[kFL].p_cmd, p.abs_dump_fraction * start - 1.0);
  // After the hold, a wheel that still decelerates gets the next pulse.
  for (int k = 0; k * in.dt < p.abs_hold_time + in.dt; ++k) law.step(in, &st);
  EXPECT_EQ(st.wheel[kFL].phase, kAbsDump);
  // The other wheels were not touched.
  EXPECT_EQ(st.wheel[kFR].phase, kAbsInactive);
}

TEST(AxleLogic, LeavesTwoFrontsLimitedAtSimilarLevelsAlone) {
  ControllerParams p;
  const AxleLogic axle(p);
  AxleLogic::State st;
  PerWheel<bool> limited{true, true, false, false};
  PerWheel<double> limit{bar_to_pa(90.0), bar_to_pa(60.0), 0.0, 0.0};
  PerWheel<double> pressure = limit;
  axle.apply(limited, limit, 0.005, &pressure, &st);
  EXPECT_EQ(pressure[kFL], bar_to_pa(90.0));  // 60 > split_ratio * 90: a uniform road
  EXPECT_FALSE(st.front_split);
  // Split: the right front is held far below the left's pressure.
  limit[kFR] = bar_to_pa(10.0);
  pressure = {bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
  limited = {false, true, false, false};
  axle.apply(limited, limit, 0.005, &pressure, &st);
  EXPECT_TRUE(st.front_split);
  EXPECT_DOUBLE_EQ(pressure[kFL], bar_to_pa(10.0) + p.yaw_moment_delay_initial);
}


// The yaw-rate gate of the build-up delay: on a detected split (left front on
// high friction) the allowance grows at yaw_moment_delay_rate while the car
// does not yaw towards the high side faster than the gate, shrinks at the
// same rate (down to the initial difference) while it does, and does not
// act on a yaw rate towards the low side, an unknown yaw rate or a gate of 0.
TEST(AxleLogic, TheYawRateGateStopsTheBuildUpWhileTheCarYawsTowardsTheHighSide) {
  ControllerParams p;
  EXPECT_EQ(p.yaw_moment_yaw_rate_gate, 0.0);  // off by default
  p.yaw_moment_yaw_rate_gate = 0.035;
  const AxleLogic axle(p);
  const double dt = 0.005;
  const PerWheel<bool> limited{false, true, false, false};
  const PerWheel<double> limit{0.0, bar_to_pa(10.0), 0.0, 0.0};
  auto step = [&](AxleLogic::State* st, double r) {
    PerWheel<double> pressure{bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
    axle.apply(limited, limit, dt, &pressure, st, r);
    return pressure[kFL] - limit[kFR];  // the difference the logic allowed
  };
  const double gate = p.yaw_moment_yaw_rate_gate;
  AxleLogic::State st;
  EXPECT_DOUBLE_EQ(step(&st, 0.0), p.yaw_moment_delay_initial);
  for (int k = 0; k < 100; ++k) step(&st, 0.5 * gate);  // below the gate: grows
  const double grown = p.yaw_moment_delay_initial + 100 * p.yaw_moment_delay_rate * dt;
  EXPECT_NEAR(step(&st, 0.0) - p.yaw_moment_delay_rate * dt, grown, 1.0);
  // Yawing left (towards the high-friction left front) above the gate: shrinks.
  const double before = st.allowance;
  step(&st, 2.0 * gate);
  EXPECT_NEAR(st.allowance, before - p.yaw_moment_delay_rate * dt, 1e-6);
  for (int k = 0; k < 1000; ++k) step(&st, 2.0 * gate);
  EXPECT_DOUBLE_EQ(st.allowance, p.yaw_moment_delay_initial);  // not below the initial difference
  // Towards the low side, unknown, or the gate off: it grows.
  for (const double r : {-2.0 * gate, std::nan("")}) {
    const double a0 = st.allowance;
    step(&st, r);
    EXPECT_NEAR(st.allowance, a0 + p.yaw_moment_delay_rate * dt, 1e-6) << r;
  }
  ControllerParams off = p;
  off.yaw_moment_yaw_rate_gate = 0.0;
  const AxleLogic axle_off(off);
  AxleLogic::State st_off;
  PerWheel<double> pressure{bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
  axle_off.apply(limited, limit, dt, &pressure, &st_off, 1.0);
  pressure = {bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
  axle_off.apply(limited, limit, dt, &pressure, &st_off, 1.0);
  EXPECT_NEAR(st_off.allowance, off.yaw_moment_delay_initial + off.yaw_moment_delay_rate * dt, 1e-6);
  // Mirror: the right front on high friction, the car yawing right.
  AxleLogic::State st_r;
  const PerWheel<bool> limited_r{true, false, false, false};
  const PerWheel<double> limit_r{bar_to_pa(10.0), 0.0, 0.0, 0.0};
  for (int k = 0; k < 50; ++k) {
    PerWheel<double> pr{bar_to_pa(10.0), bar_to_pa(150.0), 0.0, 0.0};
    axle.apply(limited_r, limit_r, dt, &pr, &st_r, 0.0);
  }
  const double a_r = st_r.allowance;
  PerWheel<double> pr{bar_to_pa(10.0), bar_to_pa(150.0), 0.0, 0.0};
  axle.apply(limited_r, limit_r, dt, &pr, &st_r, -2.0 * gate);
  EXPECT_NEAR(st_r.allowance, a_r - p.yaw_moment_delay_rate * dt, 1e-6);
}

// The controller keys of a JSON text parsed into p (throws InputError).
void parse_keys(const char* text, ControllerParams* p) {
  const Json j = parse_json_text(text, "s.json");
  JsonObject o(j, "s.json", "controller");
  parse_controller_keys(o, p);
}

TEST(AxleLogic, YawRateGateKeyParsesAndRejectsNegative) {
  ControllerParams p;
  parse_keys(R"({"yaw_moment_yaw_rate_gate_radps": 0.07})", &p);
  EXPECT_DOUBLE_EQ(p.yaw_moment_yaw_rate_gate, 0.07);
  EXPECT_THROW(parse_keys(R"({"yaw_moment_yaw_rate_gate_radps": -1})", &p), InputError);
}

// The build-up delay as a yaw moment: with the vehicle's yaw moment per Pa
// the allowance starts at moment_initial / (N m/Pa) and grows at
// moment_rate / (N m/Pa) * min(1, v_0 / v)^2 (NaN: unscaled).
TEST(AxleLogic, TheMomentFormScalesTheBuildUpWithTheVehicleAndTheSpeed) {
  const VehicleParams v = test::sedan();
  const double mpp = front_yaw_moment_per_pa(v);
  // Closed form: brake gain over radius times half the front track.
  EXPECT_DOUBLE_EQ(mpp, v.brake_gain[kFront] / v.wheel_radius * 0.5 * v.track[kFront]);
  VehicleParams bad = v;
  bad.wheel_radius = 0.0;
  EXPECT_EQ(front_yaw_moment_per_pa(bad), 0.0);
  ControllerParams p;
  const AxleLogic axle(p, mpp);
  EXPECT_DOUBLE_EQ(axle.initial_allowance(), p.yaw_moment_delay_moment_initial / mpp);
  const double v0 = p.yaw_moment_delay_reference_speed;
  const double r0 = p.yaw_moment_delay_moment_rate / mpp;
  EXPECT_DOUBLE_EQ(axle.build_up_rate(v0), r0);
  EXPECT_DOUBLE_EQ(axle.build_up_rate(0.5 * v0), r0);  // not raised below v_0
  EXPECT_DOUBLE_EQ(axle.build_up_rate(0.2), r0);
  EXPECT_NEAR(axle.build_up_rate(1.2 * v0), r0 / 1.44, 1e-9 * r0);
  EXPECT_NEAR(axle.build_up_rate(2.0 * v0), r0 / 4.0, 1e-9 * r0);
  EXPECT_DOUBLE_EQ(axle.build_up_rate(std::nan("")), r0);
  // On the default sedan the defaults are the former 40 bar/s and 10 bar, exactly.
  EXPECT_EQ(r0, bar_to_pa(40.0));
  EXPECT_EQ(axle.initial_allowance(), bar_to_pa(10.0));
  // A car with twice the yaw moment per bar gets half the pressure rate.
  const AxleLogic twice(p, 2.0 * mpp);
  EXPECT_NEAR(twice.build_up_rate(v0), 0.5 * r0, 1e-9 * r0);
  // In apply: the allowance after n steps at speed v.
  const double dt = 0.005, speed = 40.0;
  const PerWheel<bool> limited{false, true, false, false};
  const PerWheel<double> limit{0.0, bar_to_pa(10.0), 0.0, 0.0};
  AxleLogic::State st;
  PerWheel<double> pressure{};
  for (int k = 0; k <= 50; ++k) {
    pressure = {bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
    axle.apply(limited, limit, dt, &pressure, &st, std::nan(""), speed);
  }
  const double expect = axle.initial_allowance() + 50 * dt * r0 * (v0 / speed) * (v0 / speed);
  EXPECT_NEAR(pressure[kFL] - limit[kFR], expect, 1e-6 * expect);
  // Without a vehicle (or with the moment rate 0) the pressure keys are used.
  const AxleLogic plain(p);
  EXPECT_DOUBLE_EQ(plain.initial_allowance(), p.yaw_moment_delay_initial);
  ControllerParams q = p;
  q.yaw_moment_delay_moment_rate = 0.0;
  q.yaw_moment_delay_reference_speed = 0.0;
  const AxleLogic off(q, mpp);
  EXPECT_DOUBLE_EQ(off.build_up_rate(5.0), q.yaw_moment_delay_rate);
}

TEST(AxleLogic, PressureKeysTurnTheMomentFormOffAndMomentKeysParse) {
  {
    ControllerParams p;
    parse_keys(R"({"yaw_moment_delay_rate_bar_per_s": 20})", &p);
    EXPECT_EQ(p.yaw_moment_delay_moment_rate, 0.0);
    EXPECT_DOUBLE_EQ(p.yaw_moment_delay_rate, bar_to_pa(20.0));
  }
  {
    ControllerParams p;
    parse_keys(R"({"yaw_moment_delay_moment_rate_Nm_per_s": 1000, "yaw_moment_delay_moment_initial_Nm": 200,
                  "yaw_moment_delay_reference_speed_kph": 72})",
               &p);
    EXPECT_DOUBLE_EQ(p.yaw_moment_delay_moment_rate, 1000.0);
    EXPECT_DOUBLE_EQ(p.yaw_moment_delay_moment_initial, 200.0);
    EXPECT_DOUBLE_EQ(p.yaw_moment_delay_reference_speed, 20.0);
  }
  ControllerParams p;
  EXPECT_THROW(parse_keys(R"({"yaw_moment_delay_moment_rate_Nm_per_s": -1})", &p), InputError);
}

// ---------------------------------------------------------------- signal loss

// Straight braking at 8 m/s^2 from 18.3 m/s, wheel samples at 200 Hz, control
// at 1 kHz (frames between samples carry no wheel speed). From t_fault the
// left front wheel's samples are invalid (or read 0) until t_back.
struct DropoutRun {
  VehicleParams v = test::sedan();
  ControllerParams p;
  double dt = 0.001, t = 0.0, decel = 8.0, v0 = 18.3;
  double t_fault = 0.2, t_back = 1e9;
  bool zero = false;        // the dropout reads 0 (valid) instead of invalid
  bool held = false;        // a missing sample repeats the last value, valid bit set (the runner's held frame)
  double fr_slip = 0.0;     // fraction by which the right front runs below the car
  Actuation last;
  SensorFrame s;
  int k = 0;

  double speed() const { return std::max(0.0, v0 - decel * t); }
  Actuation step(ControlStack& stack, double demand) {
    const double vc = speed();
    PerWheel<double> vw = test::all(vc);
    vw[kFR] = vc * (1.0 - fr_slip);
    const PerWheel<double> prev = s.omega;
    s = test::frame(v, t, vw, -decel);
    if (k % 5 != 0) {
      if (held) {
        s.omega = prev;
      } else {
        for (int w = 0; w < kNumWheels; ++w) s.valid &= ~omega_bit(w);
      }
    } else if (t >= t_fault && t < t_back) {
      if (zero) {
        s.omega[kFL] = 0.0;
      } else if (held) {
        s.omega[kFL] = prev[kFL];
      } else {
        s.valid &= ~omega_bit(kFL);
      }
    }
    s.valid |= kHasPressure;
    s.pbrake = last.pressure_cmd;
    ControlInputs in = test::inputs(&s, t, dt, demand);
    last = stack.step(in);
    t += dt;
    ++k;
    return last;
  }
};

TEST(WheelSignalLoss, TheReferenceDoesNotFollowAFrozenWheel) {
  for (const int mode : {0, 1, 2}) {
    const bool zero = mode == 2;
    SCOPED_TRACE(mode == 0 ? "output: invalid" : mode == 1 ? "output: invalid, held frame" : "output: zero");
    DropoutRun run;
    run.zero = zero;
    run.held = mode == 1;
    ControlStack stack(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
    // Without the signal-loss logic (timeout 0) the reference follows the
    // frozen reading: the failure this guards against.
    ControllerParams off = run.p;
    off.wheel_signal_timeout = 0.0;
    ControlStack old(run.v, off, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
    DropoutRun run_old = run;
    DropoutRun run_ok = run;
    run_ok.t_fault = 1e9;
    ControlStack fault_free(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
    double worst = 0.0, worst_old = 0.0, worst_ok = 0.0;
    while (run.t < 0.6) {
      const double t = run.t;
      run.step(stack, bar_to_pa(100.0));
      run_old.step(old, bar_to_pa(100.0));
      run_ok.step(fault_free, bar_to_pa(100.0));
      if (t >= run.t_fault + run.p.wheel_signal_timeout + 0.05) {
        worst = std::max(worst, std::abs(stack.status().v_ref - run.speed()));
        worst_old = std::max(worst_old, std::abs(old.status().v_ref - run_old.speed()));
        worst_ok = std::max(worst_ok, std::abs(fault_free.status().v_ref - run_ok.speed()));
      }
    }
    // As close as without the fault (the reference's own lag between
    // samples), within 8 m/s^2 x 5 ms.
    EXPECT_LE(worst, worst_ok + 0.04);
    if (!zero) {
      EXPECT_GT(worst_old, 1.0);  // 8 m/s^2 x 0.4 s of a frozen wheel
    }
  }
}

TEST(WheelSignalLoss, ExcludedOnlyAfterTheTimeoutAndRejoinsWithItsSamples) {
  ControllerParams p;
  const VehicleParams v = test::sedan();
  const WheelKinematics kin(v.wheel_radius, p);
  WheelKinematics::State st;
  const double h = 0.005;
  double t = 0.0, vc = 18.0;
  auto sample = [&](bool fl_valid, double v_fl) {
    vc -= 0.04;  // 8 m/s^2: every sample differs from the last
    SensorFrame s = test::frame(v, t, test::all(vc));
    s.omega[kFL] = v_fl / v.wheel_radius;
    if (!fl_valid) s.valid &= ~omega_bit(kFL);
    kin.step(s, &st);
    t += h;
  };
  for (int i = 0; i < 10; ++i) sample(true, vc);
  // Missing samples up to the timeout: the last value is held.
  const int within = static_cast<int>(std::floor(p.wheel_signal_timeout / h + 1e-9));
  for (int i = 0; i < within; ++i) sample(false, 0.0);
  EXPECT_FALSE(WheelKinematics::lost(st, kFL));
  sample(false, 0.0);
  ASSERT_TRUE(WheelKinematics::lost(st, kFL));
  EXPECT_EQ(st.follow[kFL], kFR);  // the axle partner
  EXPECT_DOUBLE_EQ(st.omega[kFL], st.omega[kFR]);
  // Back: its own reading at once, no derivative over the gap.
  const double v_back = vc + 1.0;
  sample(true, v_back);
  EXPECT_FALSE(WheelKinematics::lost(st, kFL));
  EXPECT_DOUBLE_EQ(kin.speed(st, kFL), v_back);
  // Its acceleration is the partner's of the step before (-8 m/s^2), not
  // the 1 m/s jump over the gap.
  EXPECT_NEAR(st.accel[kFL], st.accel[kFR], 0.01);
  // Both fronts lost: the slowest wheel with a signal (select-low).
  PerWheel<double> rear_slow = test::all(vc);
  rear_slow[kRR] = vc - 2.0;
  for (int i = 0; i < 10; ++i) {
    for (double& x : rear_slow) x -= 0.04;
    SensorFrame s = test::frame(v, t, rear_slow);
    if (i > 0) s.valid &= ~(omega_bit(kFL) | omega_bit(kFR));
    kin.step(s, &st);
    t += h;
  }
  EXPECT_EQ(st.follow[kFL], kRR);
  EXPECT_EQ(st.follow[kFR], kRR);
  // Every wheel's samples missing together (a lost message): no wheel is
  // lost, every value is held.
  WheelKinematics::State all_st;
  t = 0.0;
  for (int i = 0; i < 30; ++i) {
    vc -= 0.04;
    SensorFrame s = test::frame(v, t, test::all(vc));
    if (i > 2) s.valid &= ~(omega_bit(0) | omega_bit(1) | omega_bit(2) | omega_bit(3));
    kin.step(s, &all_st);
    t += h;
  }
  for (int w = 0; w < kNumWheels; ++w) EXPECT_FALSE(WheelKinematics::lost(all_st, w));
}

TEST(WheelSignalLoss, AWheelThatSlowsThroughSlipMayReadZeroAndFallSilent) {
  // A locking wheel passes through slipping readings, then its tooth wheel
  // gives no edge and later reads 0: neither is a signal loss.
  ControllerParams p;
  const VehicleParams v = test::sedan();
  const WheelKinematics kin(v.wheel_radius, p);
  WheelKinematics::State st;
  const double h = 0.005, vc = 18.0;
  double t = 0.0, v_fl = vc;
  for (int i = 0; i < 60; ++i) {
    SensorFrame s = test::frame(v, t, test::all(vc - 0.04 * i));
    v_fl = i < 5 ? vc : std::max(0.0, v_fl - 3.0);  // 600 m/s^2
    s.omega[kFL] = v_fl / v.wheel_radius;
    if (v_fl < 3.0 && v_fl > 0.0) s.valid &= ~omega_bit(kFL);  // silent below 3 m/s
    kin.step(s, &st);
    EXPECT_FALSE(WheelKinematics::lost(st, kFL)) << "t = " << t;
    t += h;
  }
  EXPECT_EQ(kin.speed(st, kFL), 0.0);  // the 0 was accepted
}

TEST(WheelSignalLoss, TheLostWheelsPressureFollowsItsAxlePartner) {
  // The right front slips 20 % (ABS cycles it); the left front drops out
  // while rolling. Without the logic its frozen reading shows no slip and it
  // keeps the full demand; with it, its command is the right front's.
  for (const int mode : {0, 1, 2}) {
    const bool zero = mode == 2;
    SCOPED_TRACE(mode == 0 ? "output: invalid" : mode == 1 ? "output: invalid, held frame" : "output: zero");
    DropoutRun run;
    run.zero = zero;
    run.held = mode == 1;
    run.fr_slip = 0.2;
    run.t_fault = 0.05;
    run.t_back = 0.5;
    ControlStack stack(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
    const double demand = bar_to_pa(100.0);
    int compared = 0;
    double fl_after = 0.0, fl_prev = 0.0, fr_after = 0.0;
    bool rising = true;
    while (run.t < 0.7) {
      const double t = run.t;
      const Actuation a = run.step(stack, demand);
      if (t >= run.t_fault + run.p.wheel_signal_timeout + 0.002 && t < run.t_back) {
        EXPECT_DOUBLE_EQ(a.pressure_cmd[kFL], a.pressure_cmd[kFR]) << "t = " << t;
        ++compared;
      }
      if (t > run.t_back + 0.01) {
        rising = rising && a.pressure_cmd[kFL] >= fl_prev;
        fl_after = a.pressure_cmd[kFL];
        fr_after = a.pressure_cmd[kFR];
      }
      fl_prev = a.pressure_cmd[kFL];
    }
    EXPECT_GT(compared, 300);
    EXPECT_TRUE(stack.status().abs_active[kFR]);  // the partner still slips
    // Rejoined, rolling with the car: its own law builds back towards the
    // demand while the slipping partner stays released.
    EXPECT_TRUE(rising);
    EXPECT_GT(fl_after, fr_after + bar_to_pa(5.0));
  }
}

TEST(WheelSignalLoss, WithoutALostWheelTheStackIsBitwiseUnchanged) {
  // Fault-free braking with a slipping wheel and the tooth wheel's own gaps
  // (one wheel at a time, shorter than the timeout): identical outputs with
  // and without the logic.
  DropoutRun run;
  run.t_fault = 1e9;
  run.fr_slip = 0.2;
  ControllerParams off = run.p;
  off.wheel_signal_timeout = 0.0;
  ControlStack with(run.v, run.p, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  ControlStack without(run.v, off, AbsMode::kBaseline, TcsMode::kOff, EscMode::kOff);
  DropoutRun run_off = run;
  while (run.t < 1.0) {
    const Actuation a = run.step(with, bar_to_pa(100.0));
    const Actuation b = run_off.step(without, bar_to_pa(100.0));
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(a.pressure_cmd[w], b.pressure_cmd[w]) << "t = " << run.t;
    ASSERT_EQ(with.status().v_ref, without.status().v_ref);
  }
}

}  // namespace
}  // namespace griplab
