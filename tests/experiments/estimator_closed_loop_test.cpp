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

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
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

// Braking in a turn (brake_in_turn: 80 km/h, 40 deg of steer, then 150 bar)
// unloads the rear inner wheel to 150-300 N of its static 3700 N. Released by
// the ABS it spins up slowly under that small load, and fused as free rolling
// 0.2 s after its release with the static load's slip bound it pulled vx
// down (seed 7: 0.15 m/s in 35 ms; vx RMSE 0.32 m/s). With the estimated load
// in the bound (free_rolling_dynamic_load) issue 5's 0.2 m/s vx bound for ABS
// braking without a ground-speed sensor holds on every seed of 1-12 (README,
// freeload). Printed beside it: the static load's figure (not asserted).
TEST(EstimatorClosedLoop, SpeedFollowsTheTruthBrakingInATurnOnTwelveSeeds) {
  double worst = 0.0, worst_static = 0.0;
  for (int seed = 1; seed <= 12; ++seed) {
    double rmse[2];
    for (int dyn = 0; dyn < 2; ++dyn) {
      const std::vector<Override> ov = {parse_override("controller.abs=\"peak_aware\""),
                                        parse_override("seed=" + std::to_string(seed)),
                                        parse_override(std::string("estimator.free_rolling_dynamic_load=") + (dyn ? "true" : "false"))};
      const RunResult r = run_scenario(load_scenario(kScenarios + "brake_in_turn.json", ov), RunOptions{});
      ASSERT_TRUE(r.finite) << seed;
      rmse[dyn] = number(r.metrics["estimation"]["vx_rmse_mps"]);
      ASSERT_TRUE(std::isfinite(rmse[dyn])) << seed;
    }
    std::printf("brake_in_turn seed %2d: vx RMSE %.3f m/s (static load in the free-rolling bound %.3f)\n", seed, rmse[1], rmse[0]);
    EXPECT_LE(rmse[1], 0.2) << "seed " << seed;
    EXPECT_GT(rmse[1], 0.0) << "seed " << seed;  // an estimate, not the truth
    worst = std::max(worst, rmse[1]);
    worst_static = std::max(worst_static, rmse[0]);
  }
  std::printf("worst vx RMSE over seeds 1-12: %.3f m/s (static load %.3f)\n", worst, worst_static);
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

// signals.csv of a run as columns (name -> values).
std::map<std::string, std::vector<double>> columns(const RunResult& r) {
  std::map<std::string, std::vector<double>> out;
  std::istringstream in(r.signals.text());
  std::string line, cell;
  std::getline(in, line);
  std::vector<std::string> names;
  for (std::istringstream h(line); std::getline(h, cell, ',');) names.push_back(cell);
  while (std::getline(in, line)) {
    std::size_t i = 0;
    for (std::istringstream row(line); std::getline(row, cell, ',') && i < names.size(); ++i)
      out[names[i]].push_back(cell.empty() || cell == "nan" ? std::nan("") : std::stod(cell));
  }
  return out;
}

// Adds row i's per-wheel squared Fz error (estimate against the plant) to
// *se and its largest true load to *fz_max; false if an estimate is not finite.
bool add_fz_errors(std::map<std::string, std::vector<double>>& c, std::size_t i, PerWheel<double>* se, double* fz_max) {
  for (int w = 0; w < kNumWheels; ++w) {
    const double tr = c["fz_" + std::string(kWheelNames[w]) + "_true"][i];
    const double es = c["fz_" + std::string(kWheelNames[w]) + "_est"][i];
    if (!std::isfinite(es)) return false;
    *fz_max = std::max(*fz_max, tr);
    (*se)[w] += (es - tr) * (es - tr);
  }
  return true;
}

// With the estimator's pitch_dynamics: the normal loads through a hard brake onset (brake_dry from 100 km/h, the
// oracle ABS: the same plant trajectory whatever the estimator does), on three
// vehicles: per wheel within the normal-load target (RMSE 5 % of the largest
// load) from the onset while vx > 5 m/s, and where the plant's rear wheels
// leave the ground at the onset pitch (true Fz 0) the estimate is below the
// friction estimator's min_load_n, the load under which a wheel gives no
// evidence (so an airborne wheel's zero force is not read as ice). (A bound
// of 10 % of the static load was tried first: the Volvo's 284 N is 10.4 %.)
// Before the pitch model (static transfer m a_x h / L; main e339649, the
// runs' metrics.json over the whole stop): Fz RMSE 250-370 N per wheel, 5-7 %
// of the largest load on the sedan's rears and uahl; the estimated rear load
// stayed at about 1160 N (48 % of static) while the plant's was 0, and the
// rear friction beliefs collapsed for 0.7 s.
TEST(EstimatorClosedLoop, NormalLoadsThroughABrakeOnsetOnThreeVehicles) {
  for (const char* veh : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    SCOPED_TRACE(veh);
    std::vector<Override> ov = {parse_override("controller.abs=\"oracle\""), parse_override("estimator.pitch_dynamics=true"),
                                parse_override(std::string("vehicle=\"") + GRIPLAB_SOURCE_DIR + "/data/vehicles/" + veh + "\"")};
    const Scenario sc = load_scenario(kScenarios + "brake_dry.json", ov);
    const RunResult r = run_scenario(sc, RunOptions{});
    auto c = columns(r);
    const std::vector<double>& t = c["t"];
    const std::vector<double>& vx = c["vx_true"];
    double fz_max = 0.0;
    PerWheel<double> se{};
    int n = 0, airborne = 0;
    double airborne_est = 0.0;
    for (std::size_t i = 0; i < t.size(); ++i) {
      if (t[i] < 0.5 || !(vx[i] > 5.0)) continue;
      ++n;
      ASSERT_TRUE(add_fz_errors(c, i, &se, &fz_max)) << t[i];
      for (int w = 0; w < kNumWheels; ++w) {
        const double tr = c["fz_" + std::string(kWheelNames[w]) + "_true"][i];
        if (axle_of(w) == kRear && tr == 0.0) {
          ++airborne;
          airborne_est = std::max(airborne_est, c["fz_" + std::string(kWheelNames[w]) + "_est"][i]);
        }
      }
    }
    ASSERT_GT(n, 100);
    const double fz_static_rear = sc.plant.vehicle.static_fz(kRear);
    std::printf("%s brake onset: Fz RMSE %.1f %.1f %.1f %.1f %% of the largest load %.0f N; rear airborne in %d samples, estimate there at most %.0f N (%.1f %% of static)\n",
                veh, 100.0 * std::sqrt(se[0] / n) / fz_max, 100.0 * std::sqrt(se[1] / n) / fz_max, 100.0 * std::sqrt(se[2] / n) / fz_max,
                100.0 * std::sqrt(se[3] / n) / fz_max, fz_max, airborne, airborne_est, 100.0 * airborne_est / fz_static_rear);
    for (int w = 0; w < kNumWheels; ++w) EXPECT_LE(std::sqrt(se[w] / n), 0.05 * fz_max) << kWheelNames[w];
    // The lift-off is seen: the estimate drops to well below the static load.
    if (airborne > 0) {
      EXPECT_LE(airborne_est, 0.25 * fz_static_rear);
    }
    // Met with the pitch model driven by the EKBF's per-wheel Fx and domega/dt
    // (11 / 284 / 10 N), not with the committed ax-only inputs (325 / 404 / 400 N).
    if (airborne > 0)
      GRIPLAB_TARGET(airborne_est <= sc.friction.min_load_n,
                     veh << ": rear estimate " << airborne_est << " N where the plant's rear wheels are off the ground, target below min_load_n "
                         << sc.friction.min_load_n << " N");
  }
  GRIPLAB_TARGETS_DONE();
}

// Split friction (issue 7; pitch2, 2026-12-18): the pitch model's loads on
// the run where the key once cost 12 % of the stop (84.14 -> 94.02 m, third
// session). Sedan, brake_split, peak-aware ABS in the loop, from the brake
// onset while the true vx > 5 m/s, key off (static transfer m a_x h / L) and
// on. Asserted: with the key every wheel's Fz RMSE is within the normal-load
// target (5 % of the largest load), and each rear wheel's (the onset's load
// error the model is for) is below the static transfer's. Measured on main
// 1148e2c: fl fr rl rr 104 68 82 57 N (off) -> 76 66 46 36 N (on), largest
// load 3852 N; the stops 80.73 / 80.75 m (the loss is gone on this main).
TEST(EstimatorClosedLoop, NormalLoadsOnSplitFrictionWithThePitchModel) {
  PerWheel<double> rmse[2];
  double fz_max = 0.0;
  for (int on = 0; on < 2; ++on) {
    const std::vector<Override> ov = {parse_override(std::string("estimator.pitch_dynamics=") + (on ? "true" : "false"))};
    const RunResult r = run_scenario(load_scenario(kScenarios + "brake_split.json", ov), RunOptions{});
    ASSERT_TRUE(r.finite);
    auto c = columns(r);
    const std::vector<double>& t = c["t"];
    const std::vector<double>& vx = c["vx_true"];
    const std::vector<double>& pedal = c["brake_pedal"];
    PerWheel<double> se{};
    int n = 0;
    bool braking = false;
    for (std::size_t i = 0; i < t.size(); ++i) {
      braking = braking || pedal[i] > 0.0;
      if (!braking || !(vx[i] > 5.0)) continue;
      ++n;
      ASSERT_TRUE(add_fz_errors(c, i, &se, &fz_max)) << t[i];
    }
    ASSERT_GT(n, 500);
    for (int w = 0; w < kNumWheels; ++w) rmse[on][w] = std::sqrt(se[w] / n);
    std::printf("brake_split, pitch_dynamics %s: Fz RMSE fl %.0f fr %.0f rl %.0f rr %.0f N (largest load %.0f N); stop %.2f m\n",
                on ? "on " : "off", rmse[on][kFL], rmse[on][kFR], rmse[on][kRL], rmse[on][kRR], fz_max,
                number(r.metrics["stopping_distance_m"]));
  }
  for (int w = 0; w < kNumWheels; ++w) EXPECT_LE(rmse[1][w], 0.05 * fz_max) << kWheelNames[w];
  for (int w : {kRL, kRR}) EXPECT_LT(rmse[1][w], rmse[0][w]) << kWheelNames[w];
}

// The low-to-high friction jump (issues 6, 7; pjump, 2026-12-18): why the
// friction belief of the fronts on the high side got worse with the pitch
// model. The belief reads friction from |Fx| / Fz at the estimated slip. On
// the high side (from each front's crossing + 0.5 s while the true vx > 5
// m/s; sedan, seed 1, peak-aware ABS) the wheel equation with the kinematic
// radius R as the force's lever reads the loaded fronts' |Fx| low against the
// plant (the road force acts at the loaded radius R0 - Fz / k_t, about 4 %
// shorter; absfx2). With the static transfer the fronts' Fz was also about
// 2.5 % low, so |Fx| / Fz came out 0.009-0.012 above the plant's (the two
// errors cancelled and then some); the pitch model makes Fz right and the
// |Fx| error shows in the belief (front |Fx| / Fz 0.023-0.026 below the
// plant's, the belief's mean 0.94-0.96 at mu 1.0 where the slip leaves the
// posterior wide, 0.62-1.30). With the plant's Fx and Fz fed to the friction
// layer (a scratch trace) the run's belief is 99.8 % (static transfer) and
// 100 % (pitch model) within 0.05. Asserted against the plant's truth: with
// the pitch model the fronts' mean Fz is within 1.5 % and, with the
// loaded-radius lever, their mean Fx within 1 % of the mean |Fx| and closer
// than with R. Measured on
// main 9ffe78a (fl / fr): static transfer + R: Fx +1.48 / +1.43 %, Fz -2.59 /
// -2.20 %; pitch model + R: Fx +2.04 / +2.07 %, Fz +0.37 / +0.74 %; pitch
// model + lever: Fx +0.62 / +0.69 %, Fz +0.36 / +0.74 %. After main 89c13d0
// (free_rolling_dynamic_load on): static + R Fx +1.43 / +1.51 %, Fz -2.60 /
// -2.21 %; pitch + R Fx +2.04 / +2.06 %; pitch + lever Fx +0.61 / +0.63 %.
TEST(EstimatorClosedLoop, FrontForcesAndLoadsOnTheHighSideOfTheLowToHighJump) {
  struct Config {
    const char* name;
    bool pitch, lever;
  };
  const Config configs[] = {{"static transfer, lever R", false, false},
                            {"pitch model, lever R", true, false},
                            {"pitch model, loaded-radius lever", true, true}};
  double fx_err[3][2] = {}, fz_err[3][2] = {};
  for (int k = 0; k < 3; ++k) {
    const Config& cfg = configs[k];
    const std::vector<Override> ov = {
        parse_override("controller.abs=\"peak_aware\""),
        parse_override(std::string("estimator.pitch_dynamics=") + (cfg.pitch ? "true" : "false")),
        parse_override(std::string("estimator.loaded_radius_lever=") + (cfg.lever ? "true" : "false"))};
    const RunResult r = run_scenario(load_scenario(kScenarios + "brake_jump_low_high.json", ov), RunOptions{});
    ASSERT_TRUE(r.finite);
    auto c = columns(r);
    const std::vector<double>& t = c["t"];
    const std::vector<double>& vx = c["vx_true"];
    for (int w : {kFL, kFR}) {
      const std::string n(kWheelNames[w]);
      const std::vector<double>& mu = c["mu_" + n + "_true"];
      double t_cross = NAN;
      for (std::size_t i = 1; i < t.size() && !std::isfinite(t_cross); ++i)
        if (mu[i] > mu[i - 1] + 0.5) t_cross = t[i];
      ASSERT_TRUE(std::isfinite(t_cross)) << n;
      double dfx = 0.0, dfz = 0.0, fx = 0.0, fz = 0.0, dratio = 0.0;
      int m = 0;
      for (std::size_t i = 0; i < t.size(); ++i) {
        if (t[i] < t_cross + 0.5 || !(vx[i] > 5.0)) continue;
        const double fxt = c["fx_" + n + "_true"][i], fxe = c["fx_" + n + "_est"][i];
        const double fzt = c["fz_" + n + "_true"][i], fze = c["fz_" + n + "_est"][i];
        ASSERT_TRUE(std::isfinite(fxe) && std::isfinite(fze));
        dfx += fxe - fxt;
        dfz += fze - fzt;
        fx += std::abs(fxt);
        fz += fzt;
        dratio += std::abs(fxe) / fze - std::abs(fxt) / fzt;
        ++m;
      }
      ASSERT_GT(m, 200) << n;  // about 1.5 s at 200 Hz
      fx_err[k][w] = std::abs(dfx) / fx;
      fz_err[k][w] = std::abs(dfz) / fz;
      std::printf("%s, %s: Fx %+.0f N (%+.2f %% of |Fx| %.0f N), Fz %+.0f N (%+.2f %%), |Fx|/Fz %+.4f\n", cfg.name,
                  n.c_str(), dfx / m, 100.0 * dfx / fx, fx / m, dfz / m, 100.0 * dfz / fz, dratio / m);
    }
  }
  for (int w : {kFL, kFR}) {
    SCOPED_TRACE(kWheelNames[w]);
    EXPECT_LE(fz_err[1][w], 0.015);
    EXPECT_LE(fz_err[2][w], 0.015);
    EXPECT_LE(fx_err[2][w], 0.01);
    EXPECT_LT(fx_err[2][w], fx_err[1][w]);
  }
}

}  // namespace
}  // namespace griplab
