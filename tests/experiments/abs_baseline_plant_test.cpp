// The baseline ABS (wheel speeds and pressures only) in the closed loop on
// the ODE plant, default sedan, 100 km/h, full pedal (150 bar), the
// scenario library's runs with the estimator off (the baseline does not use
// it, so the runs are fast and independent of the estimator's state):
// - stopping distance against the ideal v0^2 / (2 mu_peak g) on dry, wet and
//   snow: no better than the ideal (physics; drag is small at these mu), and
//   shorter than with the wheels locked (ABS off; what an ABS is for);
//   targets: ECE R13-H's adhesion utilisation epsilon >= 0.75 (distance at
//   most 1/0.75 = 1.33 x ideal) and the production-grade 1.25 x ideal;
// - no wheel locked longer than 0.1 s above 5 m/s (the bound);
// - split friction (0.9 left / 0.2 right) with the path follower holding the
//   lane: yaw rate below 10 deg/s, lateral deviation at most 0.5 m (target).
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <cmath>
#include <string>
#include <vector>

#include "common/csv_io.hpp"
#include "experiments/runner.hpp"
#include "tests/experiments/scenario_runs.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"

namespace griplab {
namespace {

using test::kScenarios;
using test::metric;

RunResult run(const std::string& name, const std::string& abs, bool signals = false) {
  std::vector<Override> ov = {parse_override("controller.abs=\"" + abs + "\""),
                              parse_override("estimator.enabled=false")};
  RunOptions opt;
  opt.log_signals = signals;
  return run_scenario(load_scenario(kScenarios + name + ".json", ov), opt);
}

TEST(BaselineAbsPlant, StopsShorterThanLockedWheelsAndWithinTheIdealOnThreeSurfaces) {
  for (const char* surface : {"brake_dry", "brake_wet", "brake_snow"}) {
    const RunResult abs = run(surface, "baseline");
    const RunResult locked = run(surface, "off");
    const double ratio = metric(abs, "stopping_distance_ratio");
    const double locked_ratio = metric(locked, "stopping_distance_ratio");
    ASSERT_TRUE(std::isfinite(ratio)) << surface << ": the car did not stop";
    // Physics: no controller beats v0^2 / (2 mu_peak g) by more than drag and
    // rolling resistance give (a few per cent at mu >= 0.3).
    EXPECT_GE(ratio, 0.95) << surface;
    // An ABS that stops longer than locked wheels is worse than none.
    EXPECT_LT(ratio, locked_ratio) << surface;
    EXPECT_GT(metric(locked, "wheel_lock_longest_s"), 1.0) << surface;  // the comparison did lock
    // No wheel locked longer than 0.1 s above 5 m/s.
    EXPECT_LE(metric(abs, "wheel_lock_longest_s"), 0.1) << surface;
    GRIPLAB_TARGET(ratio <= 1.0 / 0.75, surface << " stopping distance " << ratio
                                                << " x ideal, ECE R13-H adhesion utilisation needs <= 1.33");
    GRIPLAB_TARGET(ratio <= 1.25, surface << " stopping distance " << ratio << " x ideal, production-grade target 1.25");
  }
  GRIPLAB_TARGETS_DONE();
}

TEST(BaselineAbsPlant, NoLockOnIceAndAfterAFrictionJump) {
  // Ice at 100 km/h is a 25 s run: from 60 km/h here (the same law; the
  // lock bound does not depend on the initial speed).
  std::vector<Override> ov = {parse_override("controller.abs=\"baseline\""), parse_override("estimator.enabled=false"),
                              parse_override("initial.speed_kph=60")};
  RunOptions opt;
  opt.log_signals = false;
  for (const char* name : {"brake_ice", "brake_jump_high_low"}) {
    const RunResult r = run_scenario(load_scenario(kScenarios + name + ".json", ov), opt);
    ASSERT_TRUE(std::isfinite(metric(r, "stopping_distance_m"))) << name;
    EXPECT_LE(metric(r, "wheel_lock_longest_s"), 0.1) << name;
  }
}

TEST(BaselineAbsPlant, SplitFrictionKeepsTheLane) {
  const RunResult r = run("brake_split", "baseline", true);
  ASSERT_TRUE(std::isfinite(metric(r, "stopping_distance_m")));
  EXPECT_LE(metric(r, "wheel_lock_longest_s"), 0.1);
  const CsvTable t = parse_csv(r.signals.text(), "signals.csv");
  const auto& yaw = t.col("r_true");
  const auto& vx = t.col("vx_true");
  double r_max = 0.0;
  for (std::size_t i = 0; i < t.rows(); ++i)
    if (vx[i] > 1.0) r_max = std::max(r_max, std::abs(yaw[i]));
  const double r_max_dps = r_max * 180.0 / M_PI;
  // Issue 7, met since the split scenario's driver has a yaw-rate loop and
  // a human delay and the build-up delay has its yaw-rate gate.
  EXPECT_LT(r_max_dps, 10.0) << "split friction: largest yaw rate";
  const double lat = metric(r, "lateral_deviation_m");
  EXPECT_LE(lat, 0.5) << "split friction: lateral deviation";
  // Without ABS the car leaves the lane (the bound above is not trivial).
  const RunResult off = run("brake_split", "off");
  EXPECT_GT(metric(off, "lateral_deviation_m"), 2.0 * lat);
}

}  // namespace
}  // namespace griplab
