// The peak-aware ABS in the closed loop (ODE plant, default sensors, EKBF,
// Bayesian friction): it must never be worse than the production-style
// baseline, never lock a wheel for long, and always stop the car, also when
// braking in a turn after a gyro saturation (where the friction belief used to
// collapse at low speed and the law released the brakes: issue 7).
// Asserted: the car stops; the stopping distance is at least the ideal
// v0^2 / (2 mu_peak g) (physics) and at most the baseline's on the same run
// (straight braking) or 15 % above the baseline's fault-free run (in a turn:
// the sensor-fault criterion); no wheel locked longer than 0.1 s above 5 m/s.
// The issue's closeness to the oracle is stated as GRIPLAB_TARGETs.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "experiments/runner.hpp"
#include "tests/experiments/scenario_runs.hpp"
#include "experiments/scenario.hpp"
#include "tests/target.hpp"

namespace griplab {
namespace {

using test::kScenarios;

struct Stop {
  double distance = NAN;  // NaN: did not stop
  double ideal = NAN;
  double lock_longest = NAN;
};

double number_or_nan(const Json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : NAN;
}

Stop run(const std::string& file, const std::string& abs, std::vector<Override> ov = {}) {
  ov.push_back({"controller.abs", "\"" + abs + "\""});
  const RunResult r = run_scenario(load_scenario(kScenarios + file, ov));
  EXPECT_TRUE(r.finite) << file << " " << abs;
  Stop s;
  s.distance = number_or_nan(r.metrics, "stopping_distance_m");
  s.ideal = number_or_nan(r.metrics, "ideal_stopping_distance_m");
  s.lock_longest = number_or_nan(r.metrics, "wheel_lock_longest_s");
  return s;
}

// Straight braking from 100 km/h on every surface of the default suite.
TEST(PeakAwareAbsClosedLoop, NeverWorseThanTheBaselineAndNoWheelLocks) {
  struct Case {
    const char* file;
    double oracle_tol;  // issue 7: within this fraction of the oracle
    double ideal_max;   // ... and at most this ratio to the ideal (0: none)
  };
  for (const Case& c : {Case{"brake_dry.json", 0.03, 1.08}, Case{"brake_wet.json", 0.03, 1.08},
                        Case{"brake_snow.json", 0.06, 0.0}, Case{"brake_ice.json", 0.06, 0.0},
                        Case{"brake_split.json", 0.0, 0.0}, Case{"brake_jump_high_low.json", 0.0, 0.0}}) {
    SCOPED_TRACE(c.file);
    const Stop base = run(c.file, "baseline");
    const Stop peak = run(c.file, "peak_aware");
    const Stop oracle = run(c.file, "oracle");
    std::printf("%-26s baseline %7.2f  peak-aware %7.2f (%.3f x ideal, %+.1f %% vs oracle)  oracle %7.2f  lock %.3f s\n",
                c.file, base.distance, peak.distance, peak.distance / peak.ideal,
                100.0 * (peak.distance / oracle.distance - 1.0), oracle.distance, peak.lock_longest);
    ASSERT_TRUE(std::isfinite(peak.distance)) << "did not stop";
    // Drag and rolling resistance are left out of the ideal: on ice they are
    // worth about 10 %, so the bound is 0.85 x ideal.
    EXPECT_GE(peak.distance, 0.85 * peak.ideal);
    EXPECT_LE(peak.distance, base.distance);
    EXPECT_LE(peak.lock_longest, 0.1);
    if (c.oracle_tol > 0.0)
      GRIPLAB_TARGET(peak.distance <= (1.0 + c.oracle_tol) * oracle.distance,
                     c.file << ": peak-aware " << peak.distance << " m, oracle " << oracle.distance << " m, target within "
                            << 100.0 * c.oracle_tol << " %");
    if (c.ideal_max > 0.0)
      GRIPLAB_TARGET(peak.distance <= c.ideal_max * peak.ideal,
                     c.file << ": peak-aware " << peak.distance / peak.ideal << " x ideal, target " << c.ideal_max);
  }
  GRIPLAB_TARGETS_DONE();
}

// Braking in a turn (80 km/h, 40 deg steering-wheel angle, 150 bar from 2 s),
// without and with the gyro clipped at 0.1 rad/s for 0.5 s (the yaw rate is
// about 0.4 rad/s there): the car stops, within 15 % of the baseline ABS's
// fault-free distance, and no wheel locks.
TEST(PeakAwareAbsClosedLoop, StopsWhenBrakingInATurnWithAndWithoutAGyroSaturation) {
  const std::vector<Override> gyro{
      {"sensors.faults",
       R"([{"type": "gyro_saturation", "axis": "r", "limit_rad_per_s": 0.1, "start_s": 2.5025, "end_s": 3.0025}])"}};
  const Stop base = run("brake_in_turn.json", "baseline");
  ASSERT_TRUE(std::isfinite(base.distance));
  for (bool fault : {false, true}) {
    SCOPED_TRACE(fault ? "gyro saturation" : "fault-free");
    const Stop peak = run("brake_in_turn.json", "peak_aware", fault ? gyro : std::vector<Override>{});
    std::printf("brake_in_turn %-16s baseline %7.2f m, peak-aware %7.2f m, lock %.3f s\n", fault ? "gyro saturation" : "fault-free",
                base.distance, peak.distance, peak.lock_longest);
    ASSERT_TRUE(std::isfinite(peak.distance)) << "the car did not stop";
    EXPECT_GE(peak.distance, peak.ideal);
    EXPECT_LE(peak.distance, 1.15 * base.distance);
    EXPECT_LE(peak.lock_longest, 0.1);
  }
}

}  // namespace
}  // namespace griplab
