// Per-wheel fallback of the peak-aware ABS under sensor faults
// (abs_per_wheel_fallback, controller.hpp): a wheel the estimator flags
// (wheel_consistent false while the estimate is unhealthy) leaves the
// peak-aware law, takes its axle partner's command and is left out of the
// reference speed; the other wheels keep the peak-aware law while the fault
// is local. A fault that is not local (no wheel flagged, or both wheels of
// an axle) sends every wheel to the baseline law, as before. Synthetic frames,
// no plant.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "controller_fixtures.hpp"
#include "controllers/controller.hpp"

namespace griplab {
namespace {

using test::all;
using test::frame;
using test::inputs;

// Every wheel at 20 m/s with a confident belief (test::PeakCase).
using Case = test::PeakCase;

// Straight braking at 150 bar with the car at est.vx decelerating at 9 m/s^2
// and every wheel near the target slip, each with its own small offset so
// that the laws of the four wheels differ. `fault(k, &frame, &est)` may
// corrupt step k. Calls `check(k, stack, actuation)` after each step.
template <class Fault, class Check>
void run(Case& c, ControlStack& stack, Fault fault, Check check, int steps = 400) {
  const double dt = 5e-3;
  const PerWheel<double> offset{0.05, -0.08, 0.03, -0.02};
  for (int k = 0; k < steps; ++k) {
    const double t = dt * k;
    const double vx = 20.0 - 9.0 * t;
    PerWheel<double> vw{};
    for (int w = 0; w < kNumWheels; ++w) vw[w] = vx * (1.0 - 0.1) + offset[w] + 0.02 * std::sin(7.0 * k + w);
    SensorFrame s = frame(c.v, t, vw, -9.0);
    TireForceEstimate e = c.est;
    e.vx = vx;
    fault(k, &s, &e);
    ControlInputs in = inputs(&s, t, dt, bar_to_pa(150.0));
    in.estimate = &e;
    in.belief = &c.bel;
    const Actuation a = stack.step(in);
    check(k, stack, a, s);
  }
}

constexpr int kFaultStart = 100, kFaultEnd = 200;
constexpr std::uint32_t kFaultWheelStaleBits = omega_bit(0) | omega_bit(1) | omega_bit(2) | omega_bit(3);

// FR reads far above the car, a different value each sample (spikes, not a
// frozen reading, which WheelKinematics would take for a lost signal); the
// estimator excludes it and reports unhealthy.
void fr_reads_high(int k, SensorFrame* s, TireForceEstimate* e) {
  if (k < kFaultStart || k >= kFaultEnd) return;
  s->omega[kFR] = 100.0 + 0.5 * std::sin(0.9 * k);
  e->healthy = false;
  e->wheel_consistent[kFR] = false;
}

// The reference speed of a fault-free run of the same case, per step.
std::vector<double> fault_free_reference(const ControllerParams& p) {
  Case c;
  c.p = p;
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  std::vector<double> ref;
  run(
      c, stack, [](int, SensorFrame*, TireForceEstimate*) {},
      [&](int, const ControlStack& st, const Actuation&, const SensorFrame&) { ref.push_back(st.status().v_ref); });
  return ref;
}

TEST(AbsPerWheelFallback, AFlaggedWheelFollowsItsPartnerAndTheOthersKeepThePeakLaw) {
  Case c;
  c.p.abs_follower_lower_bound = false;  // the partner's command alone (the cap: its own test below)
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  const std::vector<double> clean_ref = fault_free_reference(c.p);
  int peak_steps = 0, follow_steps = 0;
  run(
      c, stack, fr_reads_high,
      [&](int k, const ControlStack& st, const Actuation& a, const SensorFrame&) {
        const ControlStatus& cs = st.status();
        const bool in_fault = k >= kFaultStart && k < kFaultEnd;
        for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(cs.abs_wheel_faulty[w], in_fault && w == kFR) << k;
        if (!in_fault) {
          for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(cs.abs_follows[w], -1) << k;
          return;
        }
        // FR takes FL's command; FL, RL, RR keep the peak-aware law.
        ASSERT_EQ(cs.abs_follows[kFR], kFL) << k;
        ASSERT_FALSE(cs.abs_peak_law[kFR]) << k;
        ASSERT_EQ(a.pressure_cmd[kFR], a.pressure_cmd[kFL]) << k;
        for (int w : {kFL, kRL, kRR}) {
          ASSERT_TRUE(cs.abs_peak_law[w]) << k << " wheel " << w;
          ++peak_steps;
        }
        ++follow_steps;
        // The reference ignores FR's 30 m/s: the other three wheels give it
        // within 0.1 m/s of the fault-free run's (FR's own reading, 0.1 m/s
        // below FL's, is the only difference).
        ASSERT_NEAR(cs.v_ref, clean_ref[k], 0.1) << k;
      });
  EXPECT_EQ(follow_steps, kFaultEnd - kFaultStart);
  EXPECT_EQ(peak_steps, 3 * (kFaultEnd - kFaultStart));
}

TEST(AbsPerWheelFallback, WithTheFallbackOffAnUnhealthyEstimateSendsEveryWheelToTheBaseline) {
  Case c;
  c.p.abs_per_wheel_fallback = false;
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  const std::vector<double> clean_ref = fault_free_reference(c.p);
  run(
      c, stack, fr_reads_high,
      [&](int k, const ControlStack& st, const Actuation&, const SensorFrame&) {
        if (k < kFaultStart || k >= kFaultEnd) return;
        for (int w = 0; w < kNumWheels; ++w) {
          ASSERT_FALSE(st.status().abs_peak_law[w]) << k;
          ASSERT_FALSE(st.status().abs_wheel_faulty[w]) << k;
          ASSERT_EQ(st.status().abs_follows[w], -1) << k;
        }
        // FR's high reading lifts the reference (the former behaviour): it
        // rises at ref_accel_max while the car decelerates at 9 m/s^2.
        if (k == kFaultEnd - 1) {
          EXPECT_GT(st.status().v_ref, clean_ref[k] + 1.0);
        }
      });
}

TEST(AbsPerWheelFallback, AFaultThatIsNotLocalSendsEveryWheelToTheBaseline) {
  // Unhealthy with no wheel flagged (an IMU fault), with all four flagged
  // (the common-mode CUSUM) and with both fronts flagged: no peak-aware law
  // on any wheel. Both fronts flagged: they have no partner to follow.
  const PerWheel<bool> none{true, true, true, true}, four{false, false, false, false},
      fronts{false, false, true, true};
  for (const PerWheel<bool>& consistent : {none, four, fronts}) {
    Case c;
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    int in_fault = 0;
    run(
        c, stack,
        [&](int k, SensorFrame*, TireForceEstimate* e) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          e->healthy = false;
          e->wheel_consistent = consistent;
        },
        [&](int k, const ControlStack& st, const Actuation&, const SensorFrame&) {
          const bool fault = k >= kFaultStart && k < kFaultEnd;
          for (int w = 0; w < kNumWheels; ++w) {
            if (fault) {
              ASSERT_FALSE(st.status().abs_peak_law[w]) << k;
              ASSERT_EQ(st.status().abs_wheel_faulty[w], !consistent[w]) << k;
              ASSERT_EQ(st.status().abs_follows[w], -1) << k;
            } else if (k > 20) {
              ASSERT_TRUE(st.status().abs_peak_law[w]) << k;  // before and after: the peak-aware law
            }
          }
          in_fault += fault;
        });
    EXPECT_EQ(in_fault, kFaultEnd - kFaultStart);
  }
}

TEST(AbsPerWheelFallback, AFlaggedRearWheelFollowsTheOtherRear) {
  Case c;
  c.p.abs_follower_lower_bound = false;  // the fixture's beliefs have mu_lo = 0 (the cap: its own test below)
  ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  run(
      c, stack,
      [](int k, SensorFrame* s, TireForceEstimate* e) {
        if (k < kFaultStart || k >= kFaultEnd) return;
        s->omega[kRL] = 0.0;  // reads a standing wheel
        e->healthy = false;
        e->wheel_consistent[kRL] = false;
      },
      [&](int k, const ControlStack& st, const Actuation& a, const SensorFrame&) {
        if (k < kFaultStart || k >= kFaultEnd) return;
        ASSERT_EQ(st.status().abs_follows[kRL], kRR) << k;
        ASSERT_EQ(a.pressure_cmd[kRL], a.pressure_cmd[kRR]) << k;
        // Its 0 reading would have dumped it: it keeps braking.
        ASSERT_GT(a.pressure_cmd[kRL], bar_to_pa(5.0)) << k;
        for (int w : {kFL, kFR, kRR}) ASSERT_TRUE(st.status().abs_peak_law[w]) << k;
      });
}

TEST(AbsPerWheelFallback, WithoutAFaultTheStackIsBitwiseTheFormerOne) {
  // Healthy estimate; a wheel_consistent flag that drops on its own (a gate
  // rejection) is not a fault while the estimate is healthy.
  Case c;
  ControllerParams off = c.p;
  off.abs_per_wheel_fallback = false;
  ControlStack on_stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  ControlStack off_stack(c.v, off, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
  std::vector<Actuation> on_out, off_out;
  std::vector<double> on_ref, off_ref;
  auto flag = [](int k, SensorFrame*, TireForceEstimate* e) {
    if (k % 37 < 5) e->wheel_consistent[k % 4] = false;
  };
  run(c, on_stack, flag, [&](int, const ControlStack& st, const Actuation& a, const SensorFrame&) {
    on_out.push_back(a);
    on_ref.push_back(st.status().v_ref);
  });
  run(c, off_stack, flag, [&](int, const ControlStack& st, const Actuation& a, const SensorFrame&) {
    off_out.push_back(a);
    off_ref.push_back(st.status().v_ref);
  });
  ASSERT_EQ(on_out.size(), off_out.size());
  for (std::size_t k = 0; k < on_out.size(); ++k) {
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(on_out[k].pressure_cmd[w], off_out[k].pressure_cmd[w]) << k;
    ASSERT_EQ(on_ref[k], off_ref[k]) << k;
  }
}

// A wheel whose speed messages come stale (the estimate's `stale`, from their
// time stamps) runs the peak-aware law without speed feedback: its command
// does not depend on its (old) reading. With fresh messages it does.
TEST(AbsPerWheelFallback, AStaleWheelRunsThePeakLawWithoutSpeedFeedback) {
  auto rr_pressure = [](bool stale, double rr_offset) {
    Case c;
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    std::vector<double> p;
    run(
        c, stack,
        [&](int k, SensorFrame* s, TireForceEstimate* e) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          s->omega[kRR] += rr_offset / c.v.wheel_radius;
          if (stale) e->stale = kFaultWheelStaleBits;
        },
        [&](int k, const ControlStack& st, const Actuation& a, const SensorFrame&) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          for (int w = 0; w < kNumWheels; ++w) ASSERT_TRUE(st.status().abs_peak_law[w]) << k << " wheel " << w;
          p.push_back(a.pressure_cmd[kRR]);
        });
    return p;
  };
  const auto s_lo = rr_pressure(true, -0.01), s_hi = rr_pressure(true, 0.01);
  const auto f_lo = rr_pressure(false, -0.01), f_hi = rr_pressure(false, 0.01);
  ASSERT_EQ(s_lo.size(), static_cast<std::size_t>(kFaultEnd - kFaultStart));
  ASSERT_EQ(f_lo.size(), s_lo.size());
  double fresh_diff = 0.0;
  for (std::size_t i = 0; i < s_lo.size(); ++i) {
    EXPECT_EQ(s_lo[i], s_hi[i]) << i;
    fresh_diff = std::max(fresh_diff, std::abs(f_lo[i] - f_hi[i]));
  }
  EXPECT_GT(fresh_diff, bar_to_pa(0.1));  // fresh: the feedback acts on 0.02 m/s
}

// abs_follower_lower_bound: the follower runs open loop, so its pressure is
// at most the peak-aware law's feed-forward on its own belief's lower bound,
// T = R F_lo + I (1 - s*) a_dec / R with F_lo = (mu_lo / mu_mean) fx_peak and
// s* = abs_target_slip_fraction (mu_lo / mu_mean) kappa_peak, in closed form;
// the partner's command as before with the key off or an unconfident belief.
TEST(AbsPerWheelFallback, AFollowerIsHeldAtTheTorqueOfItsBeliefsLowerBound) {
  for (const int variant : {0, 1, 2}) {  // 0: the cap, 1: key off, 2: FR's belief not confident
    Case c;
    for (int w = 0; w < kNumWheels; ++w) {
      c.bel.wheel[w].mu_lo = 0.8;
      c.bel.wheel[w].mu_mean = 1.0;
    }
    c.p.abs_follower_lower_bound = variant != 1;
    if (variant == 2) c.bel.wheel[kFR].confident = false;
    const double ratio = 0.8, a_dec = 9.0;  // the frames' ax = -9 m/s^2
    const double s_star = c.p.abs_target_slip_fraction * ratio * c.bel.wheel[kFR].kappa_peak;
    const double cap = (c.v.wheel_radius * ratio * c.bel.wheel[kFR].fx_peak +
                        c.v.wheel_inertia * (1.0 - s_star) * a_dec / c.v.wheel_radius) /
                       c.v.brake_gain[kFront];
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    int capped = 0, followed = 0;
    run(
        c, stack, fr_reads_high,
        [&](int k, const ControlStack& st, const Actuation& a, const SensorFrame&) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          ASSERT_EQ(st.status().abs_follows[kFR], kFL) << k;
          if (variant == 0 && a.pressure_cmd[kFL] > cap) {
            ASSERT_NEAR(a.pressure_cmd[kFR], cap, 1e-9 * cap) << k;
            ++capped;
          } else {
            ASSERT_EQ(a.pressure_cmd[kFR], a.pressure_cmd[kFL]) << k << " variant " << variant;
            ++followed;
          }
        });
    if (variant == 0) {
      // FL regulates at its peak, above the lower bound's torque: FR is held
      // below it on every step of the fault.
      EXPECT_EQ(capped, kFaultEnd - kFaultStart);
    } else {
      EXPECT_EQ(followed, kFaultEnd - kFaultStart) << variant;
    }
  }
}

// Stamped stale messages (SensorFrame::sample_t 50 ms before the frame):
// with abs_delay_compensation (default) the peak-aware law keeps its speed
// feedback, on the wheel's predicted speed, so RR's command follows a 0.02
// m/s change of its reading; with the key off a stale wheel has no feedback
// (bitwise the same command for both readings).
TEST(AbsPerWheelFallback, AStampedStaleWheelKeepsItsFeedbackOnThePredictedSpeed) {
  auto rr_pressure = [](bool compensate, double rr_offset) {
    Case c;
    c.p.abs_delay_compensation = compensate;
    ControlStack stack(c.v, c.p, AbsMode::kPeakAware, TcsMode::kOff, EscMode::kOff);
    std::vector<double> p;
    run(
        c, stack,
        [&](int k, SensorFrame* s, TireForceEstimate* e) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          s->omega[kRR] += rr_offset / c.v.wheel_radius;
          for (int w = 0; w < kNumWheels; ++w) s->sample_t[4 + w] = s->t - 0.05;
          e->stale = kFaultWheelStaleBits;
        },
        [&](int k, const ControlStack& st, const Actuation& a, const SensorFrame&) {
          if (k < kFaultStart || k >= kFaultEnd) return;
          for (int w = 0; w < kNumWheels; ++w) ASSERT_TRUE(st.status().abs_peak_law[w]) << k << " wheel " << w;
          p.push_back(a.pressure_cmd[kRR]);
        });
    return p;
  };
  const auto on_lo = rr_pressure(true, -0.01), on_hi = rr_pressure(true, 0.01);
  const auto off_lo = rr_pressure(false, -0.01), off_hi = rr_pressure(false, 0.01);
  ASSERT_EQ(on_lo.size(), static_cast<std::size_t>(kFaultEnd - kFaultStart));
  ASSERT_EQ(off_lo.size(), on_lo.size());
  double on_diff = 0.0;
  for (std::size_t i = 0; i < on_lo.size(); ++i) {
    EXPECT_EQ(off_lo[i], off_hi[i]) << i;
    on_diff = std::max(on_diff, std::abs(on_lo[i] - on_hi[i]));
  }
  EXPECT_GT(on_diff, bar_to_pa(0.1));
}

TEST(AbsPerWheelFallback, KeysParseAndBadValuesAreRejected) {
  const auto parse = test::parse_controller;
  ControllerParams p;
  EXPECT_TRUE(p.abs_per_wheel_fallback);
  EXPECT_EQ(p.abs_fault_return, 0.0);
  EXPECT_TRUE(p.abs_follower_lower_bound);
  EXPECT_EQ(parse(R"({"abs_per_wheel_fallback": false, "abs_fault_return_s": 0.1, "abs_follower_lower_bound": false})", &p), "");
  EXPECT_FALSE(p.abs_per_wheel_fallback);
  EXPECT_EQ(p.abs_fault_return, 0.1);
  EXPECT_FALSE(p.abs_follower_lower_bound);
  ControllerParams q;
  EXPECT_NE(parse(R"({"abs_fault_return_s": -0.1})", &q).find("abs_fault_return_s"), std::string::npos);
  EXPECT_NE(parse(R"({"abs_follower_lower_bound": 0})", &q).find("abs_follower_lower_bound"), std::string::npos);
  EXPECT_NE(parse(R"({"abs_per_wheel_fallback": 1})", &q).find("abs_per_wheel_fallback"), std::string::npos);
  EXPECT_NE(parse(R"({"abs_per_wheel_fallbak": true})", &q).find("abs_per_wheel_fallbak"), std::string::npos);
  ControllerParams d;
  EXPECT_TRUE(d.abs_delay_compensation);
  EXPECT_EQ(d.abs_delay_torque_filter, 0.01);
  EXPECT_EQ(parse(R"({"abs_delay_compensation": false, "abs_delay_torque_filter_s": 0.02})", &d), "");
  EXPECT_FALSE(d.abs_delay_compensation);
  EXPECT_EQ(d.abs_delay_torque_filter, 0.02);
  EXPECT_NE(parse(R"({"abs_delay_compensation": 1})", &q).find("abs_delay_compensation"), std::string::npos);
  EXPECT_NE(parse(R"({"abs_delay_torque_filter_s": -1})", &q).find("abs_delay_torque_filter_s"), std::string::npos);
}

}  // namespace
}  // namespace griplab
