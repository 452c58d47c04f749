// ESC and TCS on the ODE plant with the EKBF and the friction belief in the
// loop (default sedan, the scenario library's sine_with_dwell,
// double_lane_change, accel_ice and accel_split): issue 7's acceptance, stated
// as plain assertions where met and as GRIPLAB_TARGET where not.
//
// - Sine with dwell (FMVSS 126, 80 km/h, coast): yaw-rate ratio <= 35 % at
//   1.0 s and <= 20 % at 1.75 s after completion of steer, lateral displacement
//   >= 1.83 m at 1.07 s after the beginning of steer (for amplitudes of 5
//   delta_0.3g and more). The full series (1.5 delta_0.3g in steps of 0.5 up
//   to 270 deg, both directions) is measured with the griplab binary (README);
//   to keep this file short it runs two amplitudes: 5 x delta_0.3g (the
//   smallest at which the displacement bound applies) and 270 deg (the final
//   run: 6.5 x delta_0.3g is 146 deg on the sedan, below 270).
// - Double lane change on friction 0.3: the estimator-aware ESC's largest
//   |sideslip| below the baseline ESC's, and no spin (|sideslip| < 15 deg).
// - Full-throttle launch on ice and on split friction (and, to check the law
//   is not tuned to one road, on snow and wet): the estimator-aware TCS
//   reaches at least 90 % of the oracle TCS's mean acceleration.
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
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

RunResult run(const std::string& name, const std::vector<std::string>& sets, bool signals = false) {
  std::vector<Override> ov;
  for (const std::string& s : sets) ov.push_back(parse_override(s));
  RunOptions opt;
  opt.log_signals = signals;
  return run_scenario(load_scenario(kScenarios + name + ".json", ov), opt);
}

struct Swd {
  double ratio_1s, ratio_1_75s, lateral_m, amplitude_deg;
};

Swd sine_with_dwell(const std::string& esc, const std::vector<std::string>& amplitude) {
  std::vector<std::string> sets = amplitude;
  sets.push_back("controller.esc=\"" + esc + "\"");
  const RunResult r = run("sine_with_dwell", sets);
  EXPECT_TRUE(r.finite);
  return {metric(r, "yaw_rate_ratio_1s"), metric(r, "yaw_rate_ratio_1_75s"), metric(r, "lateral_displacement_m"),
          metric(r, "steer_amplitude_deg")};
}

const std::vector<std::string> kFiveDelta = {"maneuver.amplitude_factor=5.0"};
const std::vector<std::string> k270 = {"maneuver.amplitude_factor=0", "maneuver.amplitude_deg=270"};

TEST(EscTcsClosedLoop, SineWithDwellWithEscMeetsFmvss126) {
  for (const char* esc : {"estimator_aware", "baseline"}) {
    for (const auto* amp : {&kFiveDelta, &k270}) {
      const Swd s = sine_with_dwell(esc, *amp);
      std::printf("sine with dwell, ESC %s, %.1f deg: yaw-rate ratio %.3f at 1 s, %.3f at 1.75 s, lateral %.2f m\n",
                  esc, s.amplitude_deg, s.ratio_1s, s.ratio_1_75s, s.lateral_m);
      ASSERT_TRUE(std::isfinite(s.ratio_1s) && std::isfinite(s.ratio_1_75s) && std::isfinite(s.lateral_m)) << esc;
      EXPECT_LE(s.ratio_1s, 0.35) << esc << " " << s.amplitude_deg;
      EXPECT_LE(s.ratio_1_75s, 0.20) << esc << " " << s.amplitude_deg;
      EXPECT_GE(s.lateral_m, 1.83) << esc << " " << s.amplitude_deg;
    }
  }
  // Without ESC the sedan fails at 270 deg (the bounds above are not trivial).
  const Swd off = sine_with_dwell("off", k270);
  std::printf("sine with dwell, ESC off, 270 deg: yaw-rate ratio %.3f at 1 s, %.3f at 1.75 s, lateral %.2f m\n",
              off.ratio_1s, off.ratio_1_75s, off.lateral_m);
  EXPECT_GT(off.ratio_1s, 0.35);
}

TEST(EscTcsClosedLoop, DoubleLaneChangeOnLowFrictionEstimatorAwareEscKeepsTheSideslipSmall) {
  const double off = metric(run("double_lane_change", {"controller.esc=\"off\""}), "max_abs_sideslip_deg");
  const double base = metric(run("double_lane_change", {"controller.esc=\"baseline\""}), "max_abs_sideslip_deg");
  const double aware = metric(run("double_lane_change", {"controller.esc=\"estimator_aware\""}), "max_abs_sideslip_deg");
  std::printf("double lane change, mu 0.3: largest |sideslip| ESC off %.2f, baseline %.2f, estimator-aware %.2f deg\n",
              off, base, aware);
  ASSERT_TRUE(std::isfinite(aware) && std::isfinite(base));
  EXPECT_LT(aware, base);
  EXPECT_LT(aware, 15.0);  // no spin
  // An ESC should not do worse than no ESC (the baseline, with its friction
  // assumption of 1, brakes the inner rear wheel on 0.3 and spins the car).
  GRIPLAB_TARGET(base < 15.0 && base <= off + 1.0,
                 "double lane change mu 0.3: baseline ESC largest sideslip " << base << " deg, without ESC " << off << " deg");
  GRIPLAB_TARGETS_DONE();
}

// Issue 7: after the sine with dwell (270 deg, both directions) the
// estimator-aware ESC must not brake the car on the straight (before the
// guards it held 150 bar on one rear wheel from t = 3 s on: a drifting vy
// estimate and a belief confident at mu 0.05 on dry). Every wheel's pressure
// command below 2 bar from 1.5 s after completion of steer to the end (8 s).
TEST(EscTcsClosedLoop, EstimatorAwareEscDoesNotBrakeOnTheStraightAfterTheSineWithDwell) {
  for (const char* amp : {"maneuver.amplitude_deg=270", "maneuver.amplitude_deg=-270"}) {
    const RunResult r = run("sine_with_dwell", {"controller.esc=\"estimator_aware\"", "maneuver.amplitude_factor=0", amp,
                                                "duration_s=8"}, true);
    ASSERT_TRUE(r.finite) << amp;
    const CsvTable t = parse_csv(r.signals.text(), "signals.csv");
    const auto& time = t.col("t");
    // Completion of steer: start + (3/4 cycle + dwell + 1/4 cycle) at 0.7 Hz.
    const double t_end = 0.5 + 1.0 / 0.7 + 0.5;
    double pmax = 0.0;
    std::size_t n = 0;
    for (const char* w : {"fl", "fr", "rl", "rr"}) {
      const auto& p = t.col(std::string("pressure_cmd_") + w);
      for (std::size_t i = 0; i < t.rows(); ++i) {
        if (time[i] < t_end + 1.5) continue;
        pmax = std::max(pmax, p[i]);
        ++n;
      }
    }
    std::printf("sine with dwell, ESC estimator_aware, %s: largest pressure command from %.2f s on %.2f bar\n", amp,
                t_end + 1.5, pmax / 1e5);
    ASSERT_GT(n, 0u);
    EXPECT_LT(pmax, 2e5) << amp;
  }
}

// Mean acceleration from the maneuver start to the end of the run (truth).
double mean_acceleration(const RunResult& r, double start_s) {
  const CsvTable t = parse_csv(r.signals.text(), "signals.csv");
  const auto& time = t.col("t");
  const auto& vx = t.col("vx_true");
  std::size_t i0 = 0;
  while (i0 + 1 < t.rows() && time[i0] < start_s) ++i0;
  const std::size_t i1 = t.rows() - 1;
  return (vx[i1] - vx[i0]) / (time[i1] - time[i0]);
}

TEST(EscTcsClosedLoop, EstimatorAwareTcsReachesNinetyPercentOfTheOracle) {
  // Ice and split friction are the cases; snow and wet (accel_ice on
  // another surface) check that the law is not tuned to one road.
  struct Case {
    const char* name;
    const char* scenario;
    std::vector<std::string> sets;
  };
  const Case cases[] = {{"accel_ice", "accel_ice", {}},
                        {"accel_split", "accel_split", {}},
                        {"accel_snow", "accel_ice", {"road.surface=\"snow\""}},
                        {"accel_wet", "accel_ice", {"road.surface=\"wet_asphalt\""}}};
  for (const Case& c : cases) {
    double a[3];
    const char* modes[3] = {"baseline", "estimator_aware", "oracle"};
    for (int k = 0; k < 3; ++k) {
      std::vector<std::string> sets = c.sets;
      sets.push_back(std::string("controller.tcs=\"") + modes[k] + "\"");
      const RunResult r = run(c.scenario, sets, true);
      ASSERT_TRUE(r.finite) << c.name << " " << modes[k];
      a[k] = mean_acceleration(r, 0.5);
    }
    std::printf("%s: mean acceleration TCS baseline %.3f, estimator-aware %.3f, oracle %.3f m/s^2 (%.0f %% of the oracle)\n",
                c.name, a[0], a[1], a[2], 100.0 * a[1] / a[2]);
    ASSERT_GT(a[2], 0.0) << c.name;
    // Physics: no launch beats the road's friction (0.9 g on the high side).
    EXPECT_LT(a[2], 0.9 * 9.81) << c.name;
    EXPECT_LT(a[1], 0.9 * 9.81) << c.name;
    EXPECT_GE(a[1], 0.9 * a[2]) << c.name << ": estimator-aware TCS " << a[1] << " m/s^2, oracle " << a[2]
                                << " m/s^2, target >= 90 %";
  }
}

}  // namespace
}  // namespace griplab
