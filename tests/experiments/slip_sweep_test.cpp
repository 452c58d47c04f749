// Tests of the slip_sweep maneuver (characterise_slip_sweep.json): the
// slip the plant's front wheels take follows the maneuver's ramp (the loop
// measures it from the wheel-speed and ground-speed sensors, the test reads
// the plant's truth), the extraction on the run's truth columns reaches the
// fronts' peak with a closed interval around the rig's slip of the peak, the
// run is deterministic, and the maneuver's keys are validated.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "common/error.hpp"
#include "experiments/extract.hpp"
#include "experiments/maneuver.hpp"
#include "experiments/scenario.hpp"
#include "plant/vehicle_plant.hpp"
#include "scenario_runs.hpp"

namespace griplab {
namespace {

using test::kScenarios;

const std::string kSweep = kScenarios + "characterise_slip_sweep.json";
const std::string kUpDown = kScenarios + "characterise_slip_sweep_updown.json";

std::string temp_dir(const std::string& tag) {
  const auto p = std::filesystem::temp_directory_path() / ("griplab_slip_sweep_" + tag + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(p);
  return p.string();
}

// One run of the scenario written to a fresh directory; returns the directory.
std::string run_to_dir(const std::string& tag, const std::vector<Override>& ov = {}, const std::string& file = kSweep) {
  const Scenario s = load_scenario(file, ov);
  const RunResult r = run_scenario(s);
  EXPECT_TRUE(r.finite);
  const std::string dir = temp_dir(tag);
  write_run_outputs(s, r, dir);
  return dir;
}

TEST(SlipSweepManeuver, PlantSlipFollowsTheRampOnTheSweptAxle) {
  const Scenario s = load_scenario(kSweep);
  const Maneuver& m = s.maneuver;
  ASSERT_EQ(m.type, ManeuverType::kSlipSweep);
  const std::string dir = run_to_dir("ramp");
  const ExtractSeries d = read_extract_series(dir, true);
  // Bound: the PI loop's ramp-following lag is rate x a / w_n^2 with
  // a = R^2 C_s / (v I_w) (maneuver.cpp); on the sedan at 0.075 1/s it is
  // largest below the peak, where the tire's slope C_s is steep (0.023 at
  // |kappa| 0.07), and vanishes near the peak (C_s -> 0). Stated bounds:
  // 0.03 over the whole sweep, 0.025 from |kappa| 0.1 on (through and past
  // the peak), and the sweep must cover the peak's neighbourhood.
  double worst_low = 0.0, worst_high = 0.0, top = 0.0;
  int n_high = 0;
  for (std::size_t i = 0; i < d.t.size(); ++i) {
    const double ref = std::min(m.slip_to, m.slip_from + m.rate * (d.t[i] - m.start));
    if (ref < 0.02 || d.vx[i] < m.release_speed + 0.5) continue;
    for (int w = 0; w < 2; ++w) {
      const double e = std::abs(-d.wheel[w].kappa[i] - ref);
      top = std::max(top, -d.wheel[w].kappa[i]);
      if (ref < 0.1) {
        worst_low = std::max(worst_low, e);
      } else {
        worst_high = std::max(worst_high, e);
        ++n_high;
      }
    }
  }
  EXPECT_LT(worst_low, 0.03);
  EXPECT_LT(worst_high, 0.025);
  EXPECT_GT(n_high, 200);
  EXPECT_GT(top, 0.25);  // well past the sedan's peak at about 0.15
  std::filesystem::remove_all(dir);
}

// griplab extract on the series with the plant's own tire as nominal and rig.
ExtractResult extract_with_the_plant_tire(const Scenario& s, const ExtractSeries& d) {
  const TirFile tire = load_tir_file(VehiclePlant(s.plant).vehicle().tire_file);
  return run_extract(d, tire, tire, ExtractOptions{});
}

TEST(SlipSweepManeuver, ExtractionOnTruthReachesTheFrontPeak) {
  const Scenario s = load_scenario(kSweep);
  const std::string dir = run_to_dir("truth");
  const ExtractSeries d = read_extract_series(dir, true);
  const ExtractResult r = extract_with_the_plant_tire(s, d);
  for (int w = 0; w < 2; ++w) {
    const ExtractEntry& e = r.wheel[w];
    ASSERT_TRUE(e.fitted) << e.name << ": " << e.why_not;
    EXPECT_TRUE(e.peak_reached) << e.name;
    ASSERT_TRUE(e.slip_profile.computed) << e.name;
    EXPECT_FALSE(e.slip_profile.lo_open) << e.name;
    EXPECT_FALSE(e.slip_profile.hi_open) << e.name;
    ASSERT_FALSE(e.rig.empty());
    const RigComparison& rig = e.rig.size() > 1 ? e.rig[1] : e.rig[0];
    // The interval closes inside the data and holds the rig's slip of the peak.
    EXPECT_LE(e.slip_profile.hi, e.excited_slip_max) << e.name;
    EXPECT_LE(e.slip_profile.lo, rig.slip_at_peak_true * 1.01) << e.name;
    EXPECT_GE(e.slip_profile.hi, rig.slip_at_peak_true * 0.99) << e.name;
    EXPECT_LT(std::abs(rig.slip_at_peak_error_percent), 1.0) << e.name;
    EXPECT_LT(std::abs(rig.mu_peak_error_percent), 0.5) << e.name;
    // The samples cover the top: past the rig's slip of the peak by 30 %.
    EXPECT_GT(e.excited_slip_max, 1.3 * rig.slip_at_peak_true) << e.name;
  }
  std::filesystem::remove_all(dir);
}

TEST(SlipSweepManeuver, RunsAreDeterministic) {
  const RunResult a = run_scenario(load_scenario(kSweep));
  const RunResult b = run_scenario(load_scenario(kSweep));
  EXPECT_EQ(a.signals.text(), b.signals.text());
  EXPECT_EQ(a.sensors.text(), b.sensors.text());
}

TEST(SlipSweepManeuver, PressureLawIsThePlacedPiAndNeedsTheGroundSpeed) {
  const Scenario s = load_scenario(kSweep);
  const VehiclePlant plant(s.plant);
  const VehicleParams& v = plant.vehicle();  // with the defaults filled, as the runner hands it to the driver
  const Maneuver& m = s.maneuver;
  const double dt = 1e-3, vx = 30.0;
  SensorFrame f;
  f.valid = kHasVx | kHasR;
  f.vx = vx;
  for (int w = 0; w < 4; ++w) {
    f.omega[w] = vx / v.wheel_radius;  // free rolling: slip 0
    f.valid |= omega_bit(w);
  }
  const double t = m.start + 1.0;
  const double ref = m.slip_from + m.rate * 1.0;
  TruthFrame tr;
  {
    DriverModel d(m, v, vx);
    const DriverCommand c = d.command(t, dt, tr, &f);
    // First step from zero integral: p = (K_p + K_i dt) e with
    // K_p = 2 w_n / b, K_i = w_n^2 / b, b = R k_b / (v I_w), w_n = 1 / (5 brake_lag).
    const double wn = 1.0 / (5.0 * v.brake_lag);
    const double b = v.wheel_radius * v.brake_gain[0] / (vx * v.wheel_inertia);
    EXPECT_NEAR(c.brake_pressure, (2.0 * wn / b + wn * wn / b * dt) * ref, 1e-6 * c.brake_pressure);
    EXPECT_NEAR(d.sweep_reference(), ref, 1e-12);
    EXPECT_NEAR(d.sweep_measured(), 0.0, 1e-12);
    EXPECT_EQ(c.throttle, 0.0);
    // Below the release speed the pedal is released, and stays released.
    SensorFrame slow = f;
    slow.vx = 0.9 * m.release_speed;
    EXPECT_EQ(d.command(t + dt, dt, tr, &slow).brake_pressure, 0.0);
    EXPECT_EQ(d.command(t + 2 * dt, dt, tr, &f).brake_pressure, 0.0);
    EXPECT_TRUE(std::isnan(d.sweep_reference()));
  }
  {
    // Without a ground-speed reading (or without sensors) no slip is measured: no brake.
    DriverModel d(m, v, vx);
    SensorFrame no_vx = f;
    no_vx.valid &= ~kHasVx;
    EXPECT_EQ(d.command(t, dt, tr, &no_vx).brake_pressure, 0.0);
    EXPECT_EQ(d.command(t, dt, tr, nullptr).brake_pressure, 0.0);
  }
  {
    // A front wheel already slipping more than the reference: less pressure (the front axle is swept,
    // a rear wheel's slip is not looked at).
    DriverModel d0(m, v, vx), d1(m, v, vx), d2(m, v, vx);
    SensorFrame front = f, rear = f;
    front.omega[0] = (1.0 - 2.0 * ref) * vx / v.wheel_radius;
    rear.omega[2] = (1.0 - 2.0 * ref) * vx / v.wheel_radius;
    const double p0 = d0.command(t, dt, tr, &f).brake_pressure;
    EXPECT_EQ(d1.command(t, dt, tr, &front).brake_pressure, 0.0);
    EXPECT_EQ(d2.command(t, dt, tr, &rear).brake_pressure, p0);
  }
}

// sweep_back: the reference climbs to slip_to at rate_per_s and comes back
// at the same rate, symmetric in time about the apex, then holds slip_from;
// without it the reference holds slip_to. The driver follows the same law.
TEST(SlipSweepManeuver, SweepBackIsATriangleSymmetricAboutItsApex) {
  const Scenario s = load_scenario(kUpDown);
  const Maneuver& m = s.maneuver;
  ASSERT_EQ(m.type, ManeuverType::kSlipSweep);
  ASSERT_TRUE(m.sweep_back);
  const double T = (m.slip_to - m.slip_from) / m.rate;
  EXPECT_NEAR(sweep_reference_at(m, 0.0), m.slip_from, 1e-12);
  EXPECT_NEAR(sweep_reference_at(m, T), m.slip_to, 1e-12);
  for (int k = 0; k <= 40; ++k) {
    const double tau = T * k / 40.0;
    EXPECT_NEAR(sweep_reference_at(m, T - tau), sweep_reference_at(m, T + tau), 1e-12) << tau;
  }
  EXPECT_NEAR((sweep_reference_at(m, T + 0.1) - sweep_reference_at(m, T + 0.3)) / 0.2, m.rate, 1e-9);
  EXPECT_NEAR(sweep_reference_at(m, 2.0 * T + 1.0), m.slip_from, 1e-12);
  // The one-way default holds slip_to past the apex.
  const Scenario one = load_scenario(kSweep);
  EXPECT_FALSE(one.maneuver.sweep_back);
  const double T1 = (one.maneuver.slip_to - one.maneuver.slip_from) / one.maneuver.rate;
  EXPECT_NEAR(sweep_reference_at(one.maneuver, T1 + 1.0), one.maneuver.slip_to, 1e-12);
  // The driver's loop follows it on the way down.
  const VehiclePlant plant(s.plant);
  const VehicleParams& v = plant.vehicle();
  const double vx = 30.0, dt = 1e-3;
  SensorFrame f;
  f.valid = kHasVx | kHasR;
  f.vx = vx;
  for (int w = 0; w < 4; ++w) {
    f.omega[w] = vx / v.wheel_radius;
    f.valid |= omega_bit(w);
  }
  DriverModel d(m, v, vx);
  TruthFrame tr;
  const DriverCommand c = d.command(m.start + 1.5 * T, dt, tr, &f);
  EXPECT_NEAR(d.sweep_reference(), 0.5 * (m.slip_from + m.slip_to), 1e-12);
  EXPECT_GT(c.brake_pressure, 0.0);  // the wheel rolls freely, below the reference: brake
  // A bad value is named.
  try {
    load_scenario(kUpDown, {Override{"maneuver.sweep_back", "\"yes\""}});
    ADD_FAILURE() << "sweep_back \"yes\" accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("sweep_back"), std::string::npos) << e.what();
  }
}

// The up-and-down scenario on the sedan: the fronts' plant slip follows both
// legs of the triangle, the down leg goes back through the peak before the
// release speed, and the truth extraction reaches the fronts' peak on the
// rig's slip of the peak.
TEST(SlipSweepManeuver, UpDownPlantSlipFollowsBothPassesAndTruthReachesThePeak) {
  const Scenario s = load_scenario(kUpDown);
  const Maneuver& m = s.maneuver;
  const double T = (m.slip_to - m.slip_from) / m.rate;
  const std::string dir = run_to_dir("updown", {}, kUpDown);
  const ExtractSeries d = read_extract_series(dir, true);
  // Bounds (measured 2026-12-18: 0.039 / 0.055 over the whole legs, 0.017 on
  // the down leg from 0.12 on): the PI loop's ramp lag r a / w_n^2 doubles
  // with the rate (0.15 1/s against 0.075) where the tire is steep, and
  // vanishes near the peak.
  double worst_all = 0.0, worst_top_down = 0.0, top = 0.0;
  int n_down_top = 0;
  for (std::size_t i = 0; i < d.t.size(); ++i) {
    const double tb = d.t[i] - m.start;
    if (tb < 0.0) continue;
    const double ref = sweep_reference_at(m, tb);
    if (ref < 0.02 || d.vx[i] < m.release_speed + 0.5) continue;
    for (int w = 0; w < 2; ++w) {
      const double k = -d.wheel[w].kappa[i];
      const double e = std::abs(k - ref);
      top = std::max(top, k);
      worst_all = std::max(worst_all, e);
      if (tb > T && ref >= 0.12) {
        worst_top_down = std::max(worst_top_down, e);
        ++n_down_top;
      }
    }
  }
  EXPECT_LT(worst_all, 0.07);
  EXPECT_LT(worst_top_down, 0.03);
  EXPECT_GT(n_down_top, 200);  // the down leg from 0.3 to 0.12 (1.2 s) before the release speed
  EXPECT_GT(top, 0.28);
  const ExtractResult r = extract_with_the_plant_tire(s, d);
  for (int w = 0; w < 2; ++w) {
    const ExtractEntry& e = r.wheel[w];
    ASSERT_TRUE(e.fitted) << e.name << ": " << e.why_not;
    EXPECT_TRUE(e.peak_reached) << e.name;
    ASSERT_FALSE(e.rig.empty());
    const RigComparison& rig = e.rig.size() > 1 ? e.rig[1] : e.rig[0];
    EXPECT_LT(std::abs(rig.slip_at_peak_error_percent), 1.0) << e.name;
    EXPECT_LT(std::abs(rig.mu_peak_error_percent), 0.5) << e.name;
    EXPECT_FALSE(e.slip_profile.lo_open || e.slip_profile.hi_open) << e.name;
  }
  std::filesystem::remove_all(dir);
}

// Issue 8's rig targets on the estimates (not the truth) of the default
// sedan's up-and-down sweep, each axle swept in its own run: every swept
// wheel reaches its peak, the peak friction within 5 %, the slip of the peak
// within 10 % and the curve's RMSE at most 5 % of the peak over the excited
// range, against the plant tire's rig at the fit's load.
TEST(SlipSweepManeuver, UpDownEstimatesMeetTheRigTargetsOnBothAxles) {
  for (const char* axle : {"front", "rear"}) {
    const std::vector<Override> ov{Override{"maneuver.axle", std::string("\"") + axle + "\""}};
    const Scenario s = load_scenario(kUpDown, ov);
    const std::string dir = run_to_dir(std::string("updown_est_") + axle, ov, kUpDown);
    const ExtractResult r = extract_with_the_plant_tire(s, read_extract_series(dir, false));
    std::filesystem::remove_all(dir);
    const int w0 = std::string(axle) == "front" ? 0 : 2;
    for (int w = w0; w < w0 + 2; ++w) {
      const ExtractEntry& e = r.wheel[w];
      ASSERT_TRUE(e.fitted) << e.name << ": " << e.why_not;
      EXPECT_TRUE(e.peak_reached) << e.name;
      ASSERT_GE(e.rig.size(), 2u);
      const RigComparison& rig = e.rig[1];
      std::printf("[ %s ] peak %+.2f %%, slip of peak %+.2f %%, RMSE %.2f %% of peak\n", e.name.c_str(),
                  rig.mu_peak_error_percent, rig.slip_at_peak_error_percent, rig.rmse_percent_of_peak);
      EXPECT_LE(std::abs(rig.mu_peak_error_percent), 5.0) << e.name;
      EXPECT_LE(std::abs(rig.slip_at_peak_error_percent), 10.0) << e.name;
      EXPECT_LE(rig.rmse_percent_of_peak, 5.0) << e.name;
    }
  }
}

TEST(SlipSweepManeuver, KeysAreValidatedByName) {
  const std::vector<std::pair<Override, std::string>> bad = {
      {Override{"maneuver.axle", "\"middle\""}, "axle"},
      {Override{"maneuver.slip_to", "1.2"}, "slip_to"},
      {Override{"maneuver.slip_from", "0.4"}, "slip_from"},
      {Override{"maneuver.rate_per_s", "-1"}, "rate_per_s"},
      {Override{"maneuver.release_speed_kph", "0"}, "release_speed_kph"},
      {Override{"maneuver.loop_bandwidth_radps", "0"}, "loop_bandwidth_radps"},
      {Override{"maneuver.slip_rate", "0.1"}, "slip_rate"},
  };
  for (const auto& [ov, key] : bad) {
    try {
      load_scenario(kSweep, {ov});
      ADD_FAILURE() << ov.key << " accepted";
    } catch (const std::exception& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(key), std::string::npos) << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
  }
}

}  // namespace
}  // namespace griplab
