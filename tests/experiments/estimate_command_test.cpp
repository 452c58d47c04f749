// griplab estimate: offline filtering of a run's sensors.csv reproduces the
// online estimates of signals.csv; noise identification on a simulated log
// with known sensor noise; bad input leaves no file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <unistd.h>

#include "common/csv_io.hpp"
#include "common/json_io.hpp"
#include "experiments/cli.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

std::string temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("griplab_estimate_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

int run_cli(std::vector<std::string> args) {
  args.insert(args.begin(), "griplab");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return cli_main(static_cast<int>(argv.size()), argv.data());
}

const std::string kSrc = GRIPLAB_SOURCE_DIR;

std::string run_to_dir(const std::string& scenario, const std::vector<std::string>& sets, const std::string& dir) {
  std::vector<Override> ov;
  for (const auto& s : sets) ov.push_back(parse_override(s));
  const Scenario s = load_scenario(kSrc + "/experiments/scenarios/" + scenario, ov);
  const RunResult r = run_scenario(s);
  write_run_outputs(s, r, dir);
  return dir;
}

// Offline estimates at each signals.csv row must equal the online ones. The
// runner logs a row after the plant step, so the row at T holds the estimate
// of the last sensor frame strictly before T: the offline row to compare with.
void expect_reproduces(const std::string& scenario, const std::vector<std::string>& sets) {
  const std::string run = temp_dir("run_" + scenario) + "/run";
  run_to_dir(scenario, sets, run);
  const std::string out = temp_dir("est_" + scenario);
  ASSERT_EQ(run_cli({"estimate", run + "/sensors.csv", "--vehicle", kSrc + "/data/vehicles/sedan.json", "--out", out}), 0);
  const CsvTable sig = read_csv(run + "/signals.csv", {true});
  const CsvTable est = read_csv(out + "/estimates.csv", {true});
  const auto& ts = sig.col("t");
  const auto& te = est.col("t");
  ASSERT_GT(te.size(), 100u);
  int compared_cols = 0;
  long compared = 0;
  double worst = 0.0;
  std::string worst_col;
  for (std::size_t c = 1; c < est.header.size(); ++c) {
    const std::string& name = est.header[c];
    if (sig.find(name) < 0) continue;
    ++compared_cols;
    const auto& a = sig.col(name);
    const auto& b = est.columns[c];
    std::size_t j = 0;
    for (std::size_t i = 0; i < ts.size(); ++i) {
      while (j + 1 < te.size() && te[j + 1] < ts[i]) ++j;
      if (!(te[j] < ts[i])) continue;  // no frame before this row yet
      if (std::isnan(a[i]) && std::isnan(b[j])) continue;
      const double err = std::abs(a[i] - b[j]) / std::max({std::abs(a[i]), std::abs(b[j]), 1e-3});
      if (!(err <= worst)) worst = std::isnan(err) ? 1e300 : err, worst_col = name + " at t=" + std::to_string(ts[i]);
      ++compared;
    }
  }
  EXPECT_GE(compared_cols, 60);  // every estimate and belief column
  EXPECT_GT(compared, 10000);
  EXPECT_LE(worst, 1e-9) << "worst relative difference in " << worst_col;

  const Json summary = load_json_file(out + "/summary.json");
  EXPECT_EQ(summary["samples"].get<long>(), static_cast<long>(te.size()));
  EXPECT_TRUE(summary["nis_mean"].is_number());
}

TEST(EstimateCommand, ReproducesOnlineEstimatesOfBrakeDry) { expect_reproduces("brake_dry.json", {"duration_s=2.5"}); }

TEST(EstimateCommand, ReproducesOnlineEstimatesOfRampSteer) { expect_reproduces("ramp_steer.json", {"duration_s=3"}); }

// Delayed wheel speeds: sensors.csv carries the stale samples' time stamps
// (omega_W_t), and the offline estimator uses them as the online one did.
TEST(EstimateCommand, ReproducesOnlineEstimatesWithDelayedWheelSpeeds) {
  const std::string fault =
      R"(sensors.faults=[{"type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 10, "start_s": 1.0025, "end_s": 1.5025}])";
  expect_reproduces("brake_dry.json", {"duration_s=2.5", "controller.abs=peak_aware", fault});
  const std::string dir = temp_dir("stamps") + "/run";
  run_to_dir("brake_dry.json", {"duration_s=2.5", fault}, dir);
  const CsvTable sen = read_csv(dir + "/sensors.csv", {true});
  const auto& t = sen.col("t");
  const auto& om = sen.col("omega_fl");
  const auto& tau = sen.col("omega_fl_t");
  long stale = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (std::isnan(tau[i])) continue;
    // Only in the fault window, only with a reading, at least 10 sample
    // periods (50 ms) old (more where a slow wheel gave no sample in a frame).
    EXPECT_TRUE(t[i] >= 1.0025 && t[i] < 1.5025) << t[i];
    EXPECT_FALSE(std::isnan(om[i])) << t[i];
    EXPECT_GE(t[i] - tau[i], 0.05 - 1e-9) << t[i];
    ++stale;
  }
  EXPECT_GT(stale, 50);
  EXPECT_TRUE(std::isnan(sen.col("ax_t")[0]));
}

TEST(EstimateCommand, BadLogLeavesNoFile) {
  const std::string dir = temp_dir("bad");
  const std::string log = dir + "/log.csv";
  {
    std::ofstream f(log);
    f << "t,ax,ay,r,p,omega_fl,omega_fr,omega_rl,omega_rr,steer_sw,pbrake_fl,pbrake_fr,pbrake_rl,pbrake_rr\n";
    f << "0,0,0,0,0,1,1,1,1,0,0,0,0,0\n";
    f << "0.01,0,0,0,0,1,1,1,1,0,0,0,0,0\n";
    f << "0.01,0,0,0,0,1,1,1,1,0,0,0,0,0\n";
  }
  const std::string out = dir + "/out";
  EXPECT_EQ(run_cli({"estimate", log, "--vehicle", kSrc + "/data/vehicles/sedan.json", "--out", out}), 2);
  EXPECT_FALSE(fs::exists(out + "/estimates.csv"));
  EXPECT_FALSE(fs::exists(out + "/summary.json"));
  // An unknown estimator key is an input error too, before any output.
  std::ofstream(dir + "/ok.csv") << "t,ax,ay,r,p,omega_fl,omega_fr,omega_rl,omega_rr,steer_sw,pbrake_fl,pbrake_fr,pbrake_rl,pbrake_rr\n"
                                 << "0,0,0,0,0,1,1,1,1,0,0,0,0,0\n0.01,0,0,0,0,1,1,1,1,0,0,0,0,0\n";
  EXPECT_EQ(run_cli({"estimate", dir + "/ok.csv", "--vehicle", kSrc + "/data/vehicles/sedan.json", "--out", out, "--set",
                     "estimator.sigma_ax=0.1"}),
            2);
  EXPECT_FALSE(fs::exists(out + "/estimates.csv"));
}

// Identified sensor sigmas against the plant's SensorConfig noise on a
// cruise (a steady segment exists). Two noise levels, so that a constant
// answer cannot pass. Tolerance 20 %: the MAD estimator of 200 second
// differences has about 8 % standard error; quantisation (5 mm/s^2, 0.1
// mrad/s) and the bias walk add a few per cent.
void expect_identifies(double ax_sd, double r_sd) {
  const std::string run = temp_dir("noise_run") + "/run";
  run_to_dir("cruise.json",
             {"duration_s=4", "sensors.imu.ax.noise_sd_mps2=" + std::to_string(ax_sd),
              "sensors.imu.ay.noise_sd_mps2=" + std::to_string(ax_sd), "sensors.imu.r.noise_sd_rad_per_s=" + std::to_string(r_sd),
              "sensors.imu.p.noise_sd_rad_per_s=" + std::to_string(r_sd)},
             run);
  const std::string out = temp_dir("noise_out");
  ASSERT_EQ(run_cli({"estimate", run + "/sensors.csv", "--vehicle", kSrc + "/data/vehicles/sedan.json", "--out", out,
                     "--identify-noise"}),
            0);
  const Json n = load_json_file(out + "/noise.json");
  EXPECT_NEAR(n["sigma_ax_mps2"].get<double>(), ax_sd, 0.2 * ax_sd);
  EXPECT_NEAR(n["sigma_ay_mps2"].get<double>(), ax_sd, 0.2 * ax_sd);
  EXPECT_NEAR(n["sigma_r_radps"].get<double>(), r_sd, 0.2 * r_sd);
  EXPECT_NEAR(n["sigma_p_radps"].get<double>(), r_sd, 0.2 * r_sd);
  EXPECT_TRUE(n.contains("q_dfx_N2_per_s3"));
  // The file is accepted back by --noise.
  EXPECT_EQ(run_cli({"estimate", run + "/sensors.csv", "--vehicle", kSrc + "/data/vehicles/sedan.json", "--out", out + "/again",
                     "--noise", out + "/noise.json"}),
            0);
}

TEST(EstimateCommand, IdentifiesSensorNoiseOfDefaultSuite) { expect_identifies(0.05, 0.002); }
TEST(EstimateCommand, IdentifiesSensorNoiseOfNoisierSuite) { expect_identifies(0.2, 0.01); }

TEST(ObservabilityCommand, RunsAndPrintsJson) {
  EXPECT_EQ(run_cli({"observability", "--sensors", "ax,ay,r,p,omega", "--json"}), 0);
  EXPECT_EQ(run_cli({"observability", "--sensors", "ax,bogus"}), 2);
}

}  // namespace
}  // namespace griplab
