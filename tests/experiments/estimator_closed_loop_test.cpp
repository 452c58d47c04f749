// The EKBF in the closed loop on the ODE plant (default sedan, no ground-speed
// sensor, the scenario library's braking runs with the peak-aware ABS): the
// speed estimate follows the truth through ABS cycling, and what that buys
// the peak-aware ABS against the baseline and the oracle (issue 7's
// acceptance, stated as targets where not met).
// vx bound: 0.5 m/s RMSE is a slip error of 2.5 % at 20 m/s, about the width
// of the dry curve's plateau around its peak; beyond it the slip of peak force
// cannot be regulated. Before the wheel-reading model, flag-only gating and the
// free-rolling pseudo-measurement the estimate diverged (tens of m/s).
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <cmath>
#include <string>
#include <vector>

#include "experiments/runner.hpp"
#include "tests/experiments/scenario_runs.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"

namespace griplab {
namespace {

using test::kScenarios;

RunResult run(const std::string& name, const std::string& abs) {
  std::vector<Override> ov = {parse_override("controller.abs=\"" + abs + "\"")};
  return run_scenario(load_scenario(kScenarios + name + ".json", ov), RunOptions{});
}

double number(const Json& v) { return v.is_number() ? v.get<double>() : std::nan(""); }

TEST(EstimatorClosedLoop, SpeedFollowsTheTruthThroughAbsCyclingWithoutAGroundSpeedSensor) {
  for (const char* sc : {"brake_dry", "brake_wet", "brake_snow", "brake_split", "brake_jump_high_low"}) {
    const RunResult r = run(sc, "peak_aware");
    const double vx_rmse = number(r.metrics["estimation"]["vx_rmse_mps"]);
    std::printf("%s: vx RMSE %.3f m/s\n", sc, vx_rmse);
    ASSERT_TRUE(std::isfinite(vx_rmse)) << sc;
    EXPECT_LE(vx_rmse, 0.5) << sc;
    EXPECT_GT(vx_rmse, 0.0) << sc;  // an estimate, not the truth
  }
}

TEST(EstimatorClosedLoop, PeakAwareAbsAgainstBaselineAndOracle) {
  struct Case {
    const char* scenario;
    double oracle_margin;  // issue 7: within 3 % of the oracle on dry and wet, 6 % on snow and ice
  };
  for (const Case& c : {Case{"brake_dry", 0.03}, Case{"brake_wet", 0.03}, Case{"brake_snow", 0.06}, Case{"brake_ice", 0.06}}) {
    const double base = number(run(c.scenario, "baseline").metrics["stopping_distance_m"]);
    const double peak = number(run(c.scenario, "peak_aware").metrics["stopping_distance_m"]);
    const double oracle = number(run(c.scenario, "oracle").metrics["stopping_distance_m"]);
    std::printf("%s: stop baseline %.2f, peak-aware %.2f, oracle %.2f m\n", c.scenario, base, peak, oracle);
    ASSERT_TRUE(std::isfinite(oracle)) << c.scenario;
    // Physics: nothing stops shorter than the oracle by more than noise.
    if (std::isfinite(peak)) {
      EXPECT_GE(peak, 0.97 * oracle) << c.scenario;
    }
    GRIPLAB_TARGET(std::isfinite(peak) && peak <= base,
                   c.scenario << ": peak-aware " << peak << " m against baseline " << base << " m");
    GRIPLAB_TARGET(std::isfinite(peak) && peak <= (1.0 + c.oracle_margin) * oracle,
                   c.scenario << ": peak-aware " << peak << " m, oracle " << oracle << " m, margin " << c.oracle_margin);
  }
  GRIPLAB_TARGETS_DONE();
}

}  // namespace
}  // namespace griplab
