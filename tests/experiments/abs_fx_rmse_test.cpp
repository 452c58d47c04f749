// Issue 5: the EKBF's per-wheel longitudinal force in straight braking with
// ABS cycling on the ODE plant (default sedan, closed loop, no ground-speed
// sensor). Target: each wheel's Fx RMSE at most 5 % of the run's largest
// |Fx_true| of that wheel, over the estimator updates with vx > 1 m/s (the
// `estimation.fx_rmse_rel_max` metric, experiments/metrics.cpp), on dry and
// snow with the baseline, peak-aware and oracle ABS.
//
// Where the error came from (2026-12-17, h-absfx): the end of the stop. Below
// a few m/s the ABS hands the wheels back to the driver's pressure and they
// lock; a locked wheel's speed reading stops (no tooth edge) and then reads 0,
// its wheel equation no longer contains its force, and the force random walks
// ran off in the directions that ax and the gyro do not see (ice: 1.4 kN RMSE
// on a 0.38 kN force). The missing-reading bound and the locked-wheel hold
// (EstimatorParams::missing_reading_bound, locked_hold; off by default for
// their cost in the sensor-fault runs, README) are what this file checks,
// switched on, beside the target.
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"
#include "tests/experiments/scenario_runs.hpp"

namespace griplab {
namespace {

using test::kScenarios;

Json estimation(const std::string& scenario, const std::string& abs, bool fixes, bool lever = false, bool pitch_dynamics = false,
                const std::string& vehicle = "") {
  std::vector<Override> ov = {parse_override("controller.abs=\"" + abs + "\"")};
  const std::string on = fixes ? "true" : "false";
  ov.push_back(parse_override("estimator.locked_hold=" + on));
  ov.push_back(parse_override("estimator.missing_reading_bound=" + on));
  if (lever) ov.push_back(parse_override("estimator.loaded_radius_lever=true"));
  if (pitch_dynamics) ov.push_back(parse_override("estimator.pitch_dynamics=true"));
  if (!vehicle.empty()) ov.push_back(parse_override("vehicle=\"" + std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/" + vehicle + ".json\""));
  return run_scenario(load_scenario(kScenarios + scenario + ".json", ov), RunOptions{}).metrics["estimation"];
}

double number(const Json& v) { return v.is_number() ? v.get<double>() : std::nan(""); }

TEST(AbsFxRmse, PerWheelFxRmseInAbsBrakingOnDryAndSnow) {
  for (const char* sc : {"brake_dry", "brake_snow"}) {
    for (const char* abs : {"baseline", "peak_aware", "oracle"}) {
      const Json e = estimation(sc, abs, true);
      const double rel = number(e["fx_rmse_rel_max"]);
      std::printf("%s %s: Fx RMSE fl %.0f fr %.0f rl %.0f rr %.0f N, worst wheel %.1f %% of its largest |Fx|; vx RMSE %.3f m/s\n", sc, abs,
                  number(e["fx_fl_rmse_N"]), number(e["fx_fr_rmse_N"]), number(e["fx_rl_rmse_N"]), number(e["fx_rr_rmse_N"]), 100.0 * rel,
                  number(e["vx_rmse_mps"]));
      ASSERT_TRUE(std::isfinite(rel)) << sc << " " << abs;
      EXPECT_GT(rel, 0.0) << sc << " " << abs;  // an estimate, not the truth
      // Not a divergence: before the two fixes snow with the peak-aware ABS
      // was 162 %, ice 530-580 %.
      EXPECT_LT(rel, 1.0) << sc << " " << abs;
      EXPECT_LE(number(e["vx_rmse_mps"]), 0.5) << sc << " " << abs;
      GRIPLAB_TARGET(rel <= 0.05, sc << " " << abs << ": worst-wheel Fx RMSE " << 100.0 * rel << " % of its largest |Fx| (target 5 %)");
    }
  }
  GRIPLAB_TARGETS_DONE();
}

// The oracle ABS does not use the estimates, so the runs with and without the
// fixes see the same plant and the same sensor samples: the difference is the
// estimator's alone. Snow is where the locked end of the stop lasts longest
// after ice (0.3 s below 3 m/s).
TEST(AbsFxRmse, MissingReadingBoundAndLockedHoldReduceTheLockedWheelError) {
  const double with = number(estimation("brake_snow", "oracle", true)["fx_rmse_rel_max"]);
  const double without = number(estimation("brake_snow", "oracle", false)["fx_rmse_rel_max"]);
  std::printf("brake_snow oracle: worst-wheel Fx RMSE %.1f %% with the fixes, %.1f %% without\n", 100.0 * with, 100.0 * without);
  ASSERT_TRUE(std::isfinite(with) && std::isfinite(without));
  EXPECT_LT(with, 0.75 * without);
}

// The tire force's lever at the loaded radius (EstimatorParams::
// loaded_radius_lever, off by default: README, absfx2). With the kinematic
// radius as the lever the loaded fronts' |Fx| read low and the rears' high
// (the steady +60 N front / -90 N rear bias while the wheels roll); the
// oracle ABS does not use the estimate, so both runs see the same plant and
// samples. Measured 2026-12-18: dry oracle 10.0 -> 6.5 % (seed 1).
TEST(AbsFxRmse, LoadedRadiusLeverReducesTheDryOracleError) {
  const Json off = estimation("brake_dry", "oracle", true);
  const Json on = estimation("brake_dry", "oracle", true, true);
  const double a = number(off["fx_rmse_rel_max"]), b = number(on["fx_rmse_rel_max"]);
  std::printf("brake_dry oracle: worst-wheel Fx RMSE %.1f %% with the kinematic radius as the lever, %.1f %% with the loaded radius\n", 100.0 * a,
              100.0 * b);
  for (const char* w : {"fl", "fr", "rl", "rr"})
    std::printf("  %s: %.0f -> %.0f N\n", w, number(off[std::string("fx_") + w + "_rmse_N"]), number(on[std::string("fx_") + w + "_rmse_N"]));
  ASSERT_TRUE(std::isfinite(a) && std::isfinite(b));
  EXPECT_LT(b, 0.8 * a);
  EXPECT_LE(number(on["vx_rmse_mps"]), 0.5);
}

// Why the lever costs vx with the default quasi-static pitch, and not with
// the pitch dynamics (README, unblock, 2026-12-18; dry oracle, seed 1). With R
// as the lever the loaded fronts' |Fx| read 4 % low, and the wheel
// equations' innovations push vx up through the update: +0.076 m/s over the
// 1.75 s from 1.0 s (quasi-static pitch), +0.051 m/s (pitch dynamics); the
// loaded radius removes that push (+0.025, +0.005 m/s). What it uncovers is
// the ax channel's pitch error: in 1.2 g braking the plant's body pitches
// 0.048-0.052 rad, the quasi-static pitch_gain a_x gives 0.044 rad, so ax
// reads about 0.07 m/s^2 more deceleration than the tire forces make and
// sum Fx_est is 80 N below the truth with either lever: vx drifts down, and
// the push had cancelled part of it (vx RMSE 0.046 -> 0.076 m/s with the
// lever). With pitch_dynamics sum Fx_est is 50 N above the truth, vx drifts
// up, and the push added to it; there the lever lowers both errors.
// Measured (keys of the fifth session off), vx RMSE and worst wheel, lever
// off -> on: sedan 0.044 -> 0.030 m/s, 10.9 -> 4.9 %; volvo_v40 0.130 ->
// 0.054 m/s, 17.7 -> 6.5 %; uahl_vehicle 0.050 -> 0.030 m/s, 16.1 -> 11.7 %
// (with the quasi-static pitch: 0.046 -> 0.076, 0.029 -> 0.155, 0.052 ->
// 0.082 m/s).
TEST(AbsFxRmse, LoadedRadiusLeverWithThePitchDynamicsLowersTheVxAndFxErrors) {
  for (const char* veh : {"sedan", "volvo_v40", "uahl_vehicle"}) {
    const Json off = estimation("brake_dry", "oracle", false, false, true, veh);
    const Json on = estimation("brake_dry", "oracle", false, true, true, veh);
    const double fa = number(off["fx_rmse_rel_max"]), fb = number(on["fx_rmse_rel_max"]);
    const double va = number(off["vx_rmse_mps"]), vb = number(on["vx_rmse_mps"]);
    std::printf("%s brake_dry oracle, pitch_dynamics: worst-wheel Fx RMSE %.1f -> %.1f %%, vx RMSE %.3f -> %.3f m/s (kinematic -> loaded radius)\n",
                veh, 100.0 * fa, 100.0 * fb, va, vb);
    ASSERT_TRUE(std::isfinite(fa) && std::isfinite(fb) && std::isfinite(va) && std::isfinite(vb)) << veh;
    EXPECT_LT(fb, 0.8 * fa) << veh;
    EXPECT_LT(vb, 0.85 * va) << veh;
  }
}

}  // namespace
}  // namespace griplab
