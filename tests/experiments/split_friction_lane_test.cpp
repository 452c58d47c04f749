// Issue 7's split-friction acceptance in the closed loop (ODE plant, default
// sedan, experiments/scenarios/brake_split.json: left 0.9 / right 0.2,
// 100 km/h, full pedal, the path follower holding y = 0), for the three ABS
// controllers:
// - every controller stops with no wheel locked longer than 0.1 s above
//   5 m/s, and the car is pulled towards the high-friction side (left,
//   y > 0: the brake-force difference yaws it that way; a sign error in the
//   plant, the axle logic or the path follower shows here);
// - the path follower counter-steers towards the low-friction side (right,
//   negative steering-wheel angle) and no more than its 540 deg limit;
// - the peak-aware ABS stops no longer than the baseline (acceptance);
// - issue 7's bounds, for every controller: lateral deviation at most 0.5 m
//   and yaw rate below 10 deg/s (met since the scenario's driver has a
//   yaw-rate loop with a human delay and lag, and the build-up delay a
//   yaw-rate gate; README "Split-friction braking and the lane");
// - the car stays on its half of the road: the right wheels never reach the
//   high-friction side (when they did, at y of about half the track, the
//   split vanished mid-stop and the peak-aware stop swung by several metres
//   with last-bit changes).
// The baseline runs with the estimator off (it does not use it), the
// peak-aware and oracle laws with it on, as `griplab compare` runs them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "common/csv_io.hpp"
#include "experiments/runner.hpp"
#include "tests/experiments/scenario_runs.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"
#include "tests/target.hpp"

namespace griplab {
namespace {

using test::metric;

const std::string kSplit = std::string(GRIPLAB_SOURCE_DIR) + "/experiments/scenarios/brake_split.json";

struct SplitRun {
  double stop = std::nan("");
  double lock = std::nan("");
  double lateral = std::nan("");
  double y_at_max = 0.0;     // signed y where |y| is largest, m
  double yaw_max_dps = 0.0;  // largest |r| while vx > 1 m/s
  double yaw_max3_dps = 0.0; // largest |r| while vx > 3 m/s
  double steer_min_deg = 0.0, steer_max_deg = 0.0;
  bool right_on_high = false;  // fr or rr ever on the left (high-friction) road
};

SplitRun run(const std::string& abs, const std::vector<std::string>& extra = {}) {
  std::vector<Override> ov = {parse_override("controller.abs=\"" + abs + "\"")};
  for (const std::string& e : extra) ov.push_back(parse_override(e));
  if (abs == "baseline") ov.push_back(parse_override("estimator.enabled=false"));
  RunOptions opt;
  opt.log_signals = true;
  const RunResult r = run_scenario(load_scenario(kSplit, ov), opt);
  SplitRun s;
  s.stop = metric(r, "stopping_distance_m");
  s.lock = metric(r, "wheel_lock_longest_s");
  s.lateral = metric(r, "lateral_deviation_m");
  const CsvTable t = parse_csv(r.signals.text(), "signals.csv");
  const auto& y = t.col("y");
  const auto& yaw = t.col("r_true");
  const auto& vx = t.col("vx_true");
  const auto& sw = t.col("steer_sw");
  const auto& mu_fr = t.col("mu_fr_true");
  const auto& mu_rr = t.col("mu_rr_true");
  double y_abs = -1.0;
  for (std::size_t i = 0; i < t.rows(); ++i) {
    if (std::abs(y[i]) > y_abs) {
      y_abs = std::abs(y[i]);
      s.y_at_max = y[i];
    }
    if (vx[i] > 1.0) s.yaw_max_dps = std::max(s.yaw_max_dps, std::abs(yaw[i]) * 180.0 / M_PI);
    if (vx[i] > 3.0) s.yaw_max3_dps = std::max(s.yaw_max3_dps, std::abs(yaw[i]) * 180.0 / M_PI);
    s.steer_min_deg = std::min(s.steer_min_deg, sw[i] * 180.0 / M_PI);
    s.steer_max_deg = std::max(s.steer_max_deg, sw[i] * 180.0 / M_PI);
    if (mu_fr[i] > 0.5 || mu_rr[i] > 0.5) s.right_on_high = true;
  }
  return s;
}

// No lock over 0.1 s; pulled towards the high-friction (left) side; the
// driver counter-steers right, within the follower's limit; the lane held
// (0.5 m) with no right wheel on the high-friction side.
void expect_lane_held(const SplitRun& s, const char* abs) {
  EXPECT_LE(s.lock, 0.1) << abs;
  EXPECT_GT(s.y_at_max, 0.0) << abs;
  EXPECT_LT(s.steer_min_deg, -5.0) << abs;
  EXPECT_GE(s.steer_min_deg, -540.0) << abs;
  EXPECT_LE(s.lateral, 0.5) << abs << ": split-friction lateral deviation";
  EXPECT_FALSE(s.right_on_high) << abs << ": a right wheel reached the high-friction side";
}

// Every ABS law on the split with `extra` keys: the car stops, the lane is
// held, the largest yaw rate above 1 m/s (and, with `yaw_above_3`, above
// 3 m/s) is below 10 deg/s, and the peak-aware ABS stops no longer than the
// baseline (issue 7's acceptance).
void expect_every_abs_holds_the_lane(const std::vector<std::string>& extra, bool yaw_above_3) {
  SplitRun base;
  SplitRun peak;
  for (const char* abs : {"baseline", "peak_aware", "oracle"}) {
    const SplitRun s = run(abs, extra);
    ASSERT_TRUE(std::isfinite(s.stop)) << abs << ": the car did not stop";
    expect_lane_held(s, abs);
    if (yaw_above_3) {
      EXPECT_LT(s.yaw_max3_dps, 10.0) << abs << ": split-friction largest yaw rate above 3 m/s";
    }
    EXPECT_LT(s.yaw_max_dps, 10.0) << abs << ": split-friction largest yaw rate above 1 m/s";
    if (std::string(abs) == "baseline") base = s;
    if (std::string(abs) == "peak_aware") peak = s;
  }
  EXPECT_LE(peak.stop, base.stop);
}

TEST(SplitFrictionLane, EveryAbsHoldsTheLaneWithThePathFollower) { expect_every_abs_holds_the_lane({}, false); }

// The same scenario on volvo_v40 (a heavier, front-heavy car on a softer
// tire: 49.5 N m of yaw moment per bar of front pressure difference against
// the sedan's 34.4, an understeer gradient of 0.00096 against 0.00022 rad
// s^2/m). The yaw-moment build-up delay is a yaw-moment rate and the driver
// knows his car's understeer gradient, so the lane is held on this car too
// (0.79-0.81 m, the split line, before). The yaw rate below 3 m/s came from
// the ABS's hand-back at the end of the stop (all four wheels got the pedal's
// 150 bar in one step and locked: peak-aware 15-24, oracle 10.3-10.8 deg/s);
// with the hand-back ramp (abs_hand_back_ramp) it is asserted.
TEST(SplitFrictionLane, VolvoHoldsTheLaneWithThePathFollower) {
  const std::vector<std::string> volvo = {"vehicle=\"" + std::string(GRIPLAB_SOURCE_DIR) +
                                          "/data/vehicles/volvo_v40.json\""};
  expect_every_abs_holds_the_lane(volvo, true);
}

// volvo_v40 at 120 km/h. The build-up delay's yaw moment ramps for about
// 2 s (its rate scaled by (100/120)^2) and the driver's proportional loop
// (pure pursuit plus the yaw-rate loop) lags a ramp with a constant course
// error, so the car drifted to 0.58-0.62 m. The driver's lane-offset integral
// (driver_lane_integral_preview_times 2: the Butterworth loop, see
// DriverModel; brake_split.json's driver has it since 2026-12-18) bounds that
// drift. Without it (the key 0) the oracle's run leaves the 0.5 m, so the
// check can fail.
TEST(SplitFrictionLane, VolvoAt120KphHoldsTheLaneWithTheLaneOffsetIntegral) {
  const std::vector<std::string> base_keys = {
      "vehicle=\"" + std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/volvo_v40.json\"", "initial.speed_kph=120"};
  std::vector<std::string> volvo = base_keys;
  volvo.push_back("maneuver.driver_lane_integral_preview_times=2");
  std::vector<std::string> without = base_keys;
  without.push_back("maneuver.driver_lane_integral_preview_times=0");
  expect_every_abs_holds_the_lane(volvo, false);
  EXPECT_GT(run("oracle", without).lateral, 0.5) << "without the integral the drift should exceed the bound";
}

// The hand-back ramp (abs_hand_back_ramp), closed form: once the ABS has
// ended under the brake on split friction (peak-aware: the reference speed
// below abs_peak_min_speed), no wheel's pressure command rises faster than
// q = yaw_moment_delay_moment_rate / (m_f + m_r), m_x = k_b,x / R * t_x / 2
// the yaw moment of one Pa of left-right difference on axle x (every wheel
// rising at q, the low side's saturated: the yaw moment grows at most at the
// build-up delay's rate), and every command stays at or below the pedal's.
// Without the key the commands jump to the pedal's 150 bar within a step
// (the check can fail). On a uniform road the ramp does not act: brake_dry's
// stop is the same to the last bit with the key on and off.
struct HandBackTrace {
  double q = 0.0;              // closed-form ramp rate, Pa/s
  double max_rise = 0.0;       // largest command rise per second after the hand-back, Pa/s
  double max_cmd = 0.0;        // largest command after the hand-back, Pa
  bool handed_back = false;
};

HandBackTrace hand_back_trace(bool ramp, const std::vector<std::string>& extra = {}) {
  std::vector<Override> ov = {
      parse_override("controller.abs=\"peak_aware\""),
      parse_override("vehicle=\"" + std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/volvo_v40.json\""),
      parse_override(std::string("controller.abs_hand_back_ramp=") + (ramp ? "true" : "false"))};
  for (const std::string& e : extra) ov.push_back(parse_override(e));
  const Scenario sc = load_scenario(kSplit, ov);
  RunOptions opt;
  opt.log_signals = true;
  const RunResult r = run_scenario(sc, opt);
  const VehicleParams& v = sc.plant.vehicle;
  auto moment = [&](int axle) { return v.brake_gain[axle] / v.wheel_radius * 0.5 * v.track[axle]; };
  HandBackTrace h;
  h.q = sc.controller.yaw_moment_delay_moment_rate / (moment(kFront) + moment(kRear));
  const CsvTable t = parse_csv(r.signals.text(), "signals.csv");
  const auto& time = t.col("t");
  const auto& v_ref = t.col("v_ref");
  const auto& pedal = t.col("brake_pedal");
  const char* cols[] = {"pressure_cmd_fl", "pressure_cmd_fr", "pressure_cmd_rl", "pressure_cmd_rr"};
  PerWheel<double> before{};  // each wheel's largest command before the hand-back
  std::size_t first = 0;      // the first step below the hand-back speed
  for (std::size_t i = 1; i < t.rows() && first == 0; ++i) {
    if (pedal[i] > 0.0 && v_ref[i] > 0.0 && v_ref[i] < sc.controller.abs_peak_min_speed) first = i;
    for (int w = 0; w < kNumWheels && first == 0; ++w) before[w] = std::max(before[w], t.col(cols[w])[i]);
  }
  h.handed_back = first > 0;
  if (!h.handed_back) return h;
  // The first step continues from at most the wheel's largest earlier
  // command (the peak hold) plus one step of the ramp: counted as a rise
  // above that level.
  const double dt0 = time[first] - time[first - 1];
  for (int w = 0; w < kNumWheels; ++w) {
    const double p0 = t.col(cols[w])[first];
    h.max_cmd = std::max(h.max_cmd, p0);
    h.max_rise = std::max(h.max_rise, std::min(p0 - before[w], p0 - t.col(cols[w])[first - 1]) / dt0);
  }
  for (std::size_t i = first + 1; i < t.rows(); ++i) {
    if (!(pedal[i] > 0.0)) break;
    const double dt = time[i] - time[i - 1];
    for (int w = 0; w < kNumWheels; ++w) {
      const auto& p = t.col(cols[w]);
      h.max_rise = std::max(h.max_rise, (p[i] - p[i - 1]) / dt);
      h.max_cmd = std::max(h.max_cmd, p[i]);
    }
  }
  return h;
}

TEST(SplitFrictionLane, TheHandBackRampsThePressureAtTheBuildUpRate) {
  const HandBackTrace on = hand_back_trace(true);
  ASSERT_TRUE(on.handed_back);
  EXPECT_GT(on.q, 0.0);
  EXPECT_LE(on.max_rise, on.q * (1.0 + 1e-9)) << "q " << on.q / 1e5 << " bar/s";
  EXPECT_LE(on.max_cmd, 150e5 * (1.0 + 1e-12));
  const HandBackTrace off = hand_back_trace(false);
  ASSERT_TRUE(off.handed_back);
  EXPECT_GT(off.max_rise, 10.0 * off.q) << "without the ramp the hand-back jumps to the demand";

  const std::string dry = std::string(GRIPLAB_SOURCE_DIR) + "/experiments/scenarios/brake_dry.json";
  for (const char* abs : {"baseline", "peak_aware"}) {
    double stop[2];
    for (int k = 0; k < 2; ++k) {
      std::vector<Override> ov = {parse_override("controller.abs=\"" + std::string(abs) + "\""),
                                  parse_override(std::string("controller.abs_hand_back_ramp=") + (k ? "true" : "false"))};
      if (std::string(abs) == "baseline") ov.push_back(parse_override("estimator.enabled=false"));
      stop[k] = metric(run_scenario(load_scenario(dry, ov), RunOptions{}), "stopping_distance_m");
    }
    EXPECT_EQ(stop[0], stop[1]) << abs << ": the ramp acted on a uniform road";
  }
}

// The same closed-form ramp when the reference speed comes back above the
// hand-back speed under the brake. With the lower-bound take-over on, the
// volvo_v40's reference at the end of the split stop reads 2.99, 3.00, 2.99
// m/s in three steps (a wheel spinning up after a dump). Before the
// hand-back was held until the brake is released, the law resumed for the
// step at 3.00 m/s and dumped the wheels, and the next step jumped them back
// to the hand-back's level: 8220 bar/s against q = 18.9 bar/s.
TEST(SplitFrictionLane, TheHandBackHoldsWhenTheReferenceComesBackAboveItsSpeed) {
  const HandBackTrace on = hand_back_trace(true, {"controller.abs_lower_bound_ratio=0.5"});
  ASSERT_TRUE(on.handed_back);
  EXPECT_GT(on.q, 0.0);
  EXPECT_LE(on.max_rise, on.q * (1.0 + 1e-9)) << "q " << on.q / 1e5 << " bar/s, max rise " << on.max_rise / 1e5 << " bar/s";
  EXPECT_LE(on.max_cmd, 150e5 * (1.0 + 1e-12));
}

}  // namespace
}  // namespace griplab
