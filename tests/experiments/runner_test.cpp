// The closed-loop runner and `griplab run`: every SPEC file and column is
// written, metrics recomputed independently from signals.csv agree, --set
// changes only what it names, a seeded run is byte-identical, bad scenario
// files give SPEC's one-line error with exit code 2 and no output.
#include <algorithm>
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "common/json_io.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

const std::string kSrc = GRIPLAB_SOURCE_DIR;
const std::string kBin = std::string(GRIPLAB_BINARY_DIR) + "/experiments/griplab";
const std::string kBrakeDry = kSrc + "/experiments/scenarios/brake_dry.json";

fs::path temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("griplab_runner_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct Cmd {
  int code;
  std::string err;
};
Cmd run_cli(const std::string& args) {
  const fs::path errf = temp_dir("stderr");
  const std::string cmd = kBin + " " + args + " >/dev/null 2>" + errf.string();
  const int st = std::system(cmd.c_str());
  Cmd c{WIFEXITED(st) ? WEXITSTATUS(st) : -1, slurp(errf)};
  fs::remove(errf);
  return c;
}

// A short braking run, logged at the plant rate so that metrics can be
// recomputed from signals.csv exactly.
std::vector<Override> short_brake() {
  return {{"initial.speed_kph", "60"}, {"duration_s", "3.5"}, {"log_rate_hz", "1000"}, {"controller.abs", "\"off\""}};
}

TEST(Runner, WritesEverySpecFileAndColumn) {
  Scenario s = load_scenario(kBrakeDry, short_brake());
  RunResult r = run_scenario(s);
  const fs::path dir = temp_dir("files");
  write_run_outputs(s, r, dir.string());
  for (const char* f : {"scenario.json", "signals.csv", "sensors.csv", "metrics.json"}) EXPECT_TRUE(fs::exists(dir / f)) << f;

  CsvTable sig = read_csv((dir / "signals.csv").string());
  std::vector<std::string> want{"t", "x", "y", "psi", "vx_true", "vy_true", "r_true", "p_true", "phi_true", "vx_est", "vy_est", "r_est", "p_est",
                                "phi_est", "fy_f_est", "fy_r_est"};
  for (const char* w : {"fl", "fr", "rl", "rr"}) {
    for (const char* pre : {"omega_", "fx_", "fy_", "fz_", "mz_", "kappa_", "alpha_", "mu_"}) want.push_back(std::string(pre) + w + "_true");
    for (const char* pre : {"omega_", "fx_", "fy_", "fz_", "kappa_", "alpha_", "mu_"}) want.push_back(std::string(pre) + w + "_est");
    for (const char* pre : {"mu_"}) {
      want.push_back(std::string(pre) + w + "_lo");
      want.push_back(std::string(pre) + w + "_hi");
    }
    for (const char* pre : {"pressure_", "steer_", "drive_torque_"}) want.push_back(std::string(pre) + w);
  }
  for (const auto& c : want) EXPECT_GE(sig.find(c), 0) << "signals.csv lacks " << c;
  EXPECT_EQ(sig.header[0], "t");

  CsvTable sen = read_csv((dir / "sensors.csv").string(), CsvReadOptions{true});
  for (const char* c : {"t", "ax", "ay", "r", "p", "omega_fl", "omega_fr", "omega_rl", "omega_rr", "steer_sw", "pbrake_fl", "pbrake_fr", "pbrake_rl",
                        "pbrake_rr"})
    EXPECT_GE(sen.find(c), 0) << "sensors.csv lacks " << c;
  EXPECT_GT(sen.rows(), 100u);

  Json m = load_json_file((dir / "metrics.json").string());
  for (const char* k : {"stopping_distance_m", "stop_time_s", "mean_decel_mps2", "ideal_stopping_distance_m", "lateral_deviation_m",
                        "max_abs_sideslip_deg", "max_abs_yaw_rate_error_dps", "wheel_lock_time_s", "yaw_rate_ratio_1s", "yaw_rate_ratio_1_75s",
                        "lateral_displacement_m"})
    EXPECT_TRUE(m.contains(k)) << k;
  for (const char* w : {"fl", "fr", "rl", "rr"}) {
    EXPECT_TRUE(m["estimation"].contains(std::string("fx_") + w + "_rmse_N"));
    EXPECT_TRUE(m["estimation"].contains(std::string("fy_") + w + "_rmse_N"));
    EXPECT_TRUE(m["estimation"].contains(std::string("fz_") + w + "_rmse_N"));
  }
  for (const char* k : {"fy_f_rmse_N", "fy_r_rmse_N", "vx_rmse_mps", "nees_mean", "nis_mean"}) EXPECT_TRUE(m["estimation"].contains(k)) << k;
  for (const char* k : {"mu_est_final", "mu_true_final", "convergence_time_s"}) EXPECT_TRUE(m["friction"].contains(k)) << k;
  for (const char* k : {"wall_s", "sim_s", "real_time_factor"}) EXPECT_TRUE(m["runtime"].contains(k)) << k;
  // Not a sine with dwell: those metrics do not apply.
  EXPECT_TRUE(m["yaw_rate_ratio_1s"].is_null());
  EXPECT_TRUE(m["lateral_displacement_m"].is_null());

  Json sc = load_json_file((dir / "scenario.json").string());
  EXPECT_TRUE(sc["vehicle"].is_object());
  EXPECT_TRUE(fs::path(sc["vehicle"]["tire"].get<std::string>()).is_absolute());
  fs::remove_all(dir);
}

TEST(Runner, MetricsRecomputedFromSignalsAgree) {
  Scenario s = load_scenario(kBrakeDry, short_brake());
  RunResult r = run_scenario(s);
  CsvTable sig = parse_csv(r.signals.text(), "signals.csv");
  const auto& t = sig.col("t");
  const auto& vx = sig.col("vx_true");
  const auto& vy = sig.col("vy_true");
  const double dt = s.plant.dt, onset = s.maneuver.start, R = s.plant.vehicle.wheel_radius;
  // Stopping distance: path length from brake onset until speed < 0.1 m/s.
  double d = 0.0, dist = std::nan("");
  std::size_t i = 0;
  while (i < t.size() && t[i] < onset) ++i;
  for (; i < t.size(); ++i) {
    const double sp = std::hypot(vx[i], vy[i]);
    if (sp < 0.1) {
      dist = d;
      break;
    }
    d += sp * dt;
  }
  ASSERT_TRUE(std::isfinite(dist)) << "the car did not stop";
  EXPECT_NEAR(r.metrics["stopping_distance_m"].get<double>(), dist, 1e-9);
  // Wheel lock time: omega R < 5 % of vx while vx > 5 m/s, largest over wheels.
  double lock = 0.0;
  for (const char* w : {"fl", "fr", "rl", "rr"}) {
    const auto& om = sig.col(std::string("omega_") + w + "_true");
    double tot = 0.0;
    for (std::size_t k = 0; k < t.size(); ++k)
      if (vx[k] > 5.0 && om[k] * R < 0.05 * vx[k]) tot += dt;
    lock = std::max(lock, tot);
  }
  EXPECT_NEAR(r.metrics["wheel_lock_time_s"].get<double>(), lock, 1e-9);
  // Physical bound: the mean deceleration cannot exceed the tire's peak friction times g.
  const double ideal = r.metrics["ideal_stopping_distance_m"].get<double>();
  EXPECT_GT(dist, 0.9 * ideal);
}

TEST(Runner, SetChangesOnlyWhatItNames) {
  Json a = load_scenario_json(kBrakeDry, {});
  Json b = load_scenario_json(kBrakeDry, {{"road.mu", "0.3"}});
  Json c = load_scenario_json(kBrakeDry, {{"vehicle.mass_kg", "1300"}});
  Json d = load_scenario_json(kBrakeDry, {{"controller.abs", "baseline"}});
  Json patch_b = Json::diff(a, b), patch_c = Json::diff(a, c), patch_d = Json::diff(a, d);
  ASSERT_EQ(patch_b.size(), 1u);
  EXPECT_EQ(patch_b[0]["path"], "/road/mu");
  ASSERT_EQ(patch_c.size(), 1u);
  EXPECT_EQ(patch_c[0]["path"], "/vehicle/mass_kg");
  EXPECT_EQ(patch_c[0]["value"], 1300);
  ASSERT_EQ(patch_d.size(), 1u);
  EXPECT_EQ(patch_d[0]["value"], "baseline");
  EXPECT_DOUBLE_EQ(load_scenario(kBrakeDry, {{"vehicle.mass_kg", "1300"}}).plant.vehicle.mass, 1300.0);
}

TEST(Runner, SeededRunIsByteIdenticalAndSeedChangesNoise) {
  auto ov = short_brake();
  ov.push_back({"duration_s", "1.5"});
  RunResult r1 = run_scenario(load_scenario(kBrakeDry, ov));
  RunResult r2 = run_scenario(load_scenario(kBrakeDry, ov));
  EXPECT_EQ(r1.signals.text(), r2.signals.text());
  EXPECT_EQ(r1.sensors.text(), r2.sensors.text());
  ov.push_back({"seed", "2"});
  RunResult r3 = run_scenario(load_scenario(kBrakeDry, ov));
  EXPECT_NE(r1.sensors.text(), r3.sensors.text());
}

struct BadCase {
  const char* name;
  const char* json;   // scenario text ({V} = the vehicle path)
  const char* expect; // substring of the message
};

TEST(Runner, BadScenarioFilesAreOneLineErrorsWithExitCode2) {
  if (!fs::exists(kBin)) GTEST_SKIP() << "griplab binary not built";
  const std::string V = kSrc + "/data/vehicles/sedan.json";
  const BadCase cases[] = {
      {"unknown_key", R"({"vehicle": "{V}", "maneuver": {"type": "straight_brake"}, "duraton_s": 3})", "duraton_s: unknown key"},
      {"wrong_type", R"({"vehicle": "{V}", "maneuver": {"type": "straight_brake"}, "duration_s": "long"})", "duration_s: expected a number"},
      {"missing_vehicle", R"({"vehicle": "nope/missing.json", "maneuver": {"type": "straight_brake"}})", "missing.json: cannot open file"},
      {"negative_duration", R"({"vehicle": "{V}", "maneuver": {"type": "straight_brake"}, "duration_s": -1})", "duration_s: expected a positive number"},
      {"unknown_maneuver", R"({"vehicle": "{V}", "maneuver": {"type": "moonwalk"}})", "maneuver.type: unknown maneuver 'moonwalk'"},
      {"unknown_controller", R"({"vehicle": "{V}", "maneuver": {"type": "straight_brake"}, "controller": {"abs": "magic"}})", "controller.abs"},
      {"syntax", R"({"vehicle": "{V}", "maneuver": )", ".json:1:"},
  };
  for (const auto& c : cases) {
    std::string text = c.json;
    const auto pos = text.find("{V}");
    if (pos != std::string::npos) text.replace(pos, 3, V);
    const fs::path dir = temp_dir(c.name);
    fs::create_directories(dir);
    const fs::path file = dir / "scenario.json";
    std::ofstream(file) << text;
    const fs::path out = dir / "out";
    Cmd r = run_cli("run " + file.string() + " --out " + out.string());
    EXPECT_EQ(r.code, 2) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.name << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c.name << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.name << ": output directory left behind";
    fs::remove_all(dir);
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// Found by json_fuzz: --set on a scenario whose top level is not an object
// threw nlohmann's type_error (a crash) instead of an input error.
TEST(Runner, SetOnANonObjectScenarioIsAnInputError) {
  for (const char* text : {"\"text\"", "[1, 2]", "3.5"}) {
    Json s = Json::parse(text);
    EXPECT_THROW(apply_override(s, parse_override("road.surface=dry"), "s.json"), InputError) << text;
    EXPECT_THROW(apply_override(s, parse_override("seed=2"), "s.json"), InputError) << text;
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// README: "Every command has --help". It used to exit 0 with nothing
// printed (CLI11's CallForHelp was caught without printing the help).
TEST(Runner, EveryCommandsHelpPrintsItsUsageOnStdout) {
  if (!fs::exists(kBin)) GTEST_SKIP() << "griplab binary not built";
  const struct {
    const char* command;
    const char* option;  // an option of the command the help must name
  } cases[] = {{"run", "--set"},       {"compare", "--no-runs"}, {"campaign", "--shard"}, {"merge", "--out"},
               {"estimate", "--vehicle"}, {"extract", "--nominal"}, {"tire", "--sweep"},  {"observability", "--sensors"},
               {"plot", "DIR"},        {"replay", "--out"}};
  for (const auto& c : cases)
    for (const char* flag : {"--help", "-h"}) {
      const fs::path outf = temp_dir(std::string("help_") + c.command);
      const std::string cmd = kBin + " " + c.command + " " + flag + " >" + outf.string() + " 2>&1";
      const int st = std::system(cmd.c_str());
      const std::string text = slurp(outf);
      fs::remove(outf);
      EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << c.command << " " << flag << ": " << text;
      EXPECT_NE(text.find(std::string("griplab ") + c.command), std::string::npos) << c.command << " " << flag << ": " << text;
      EXPECT_NE(text.find(c.option), std::string::npos) << c.command << " " << flag << ": " << text;
    }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// griplab extract --road-mu: a value outside (0, 2] (0 included: it is not
// "unset" when given) is a one-line error naming the option, exit code 2,
// before anything is read or written.
TEST(Runner, ExtractRoadMuOutsideItsRangeIsAnInputError) {
  if (!fs::exists(kBin)) GTEST_SKIP() << "griplab binary not built";
  const fs::path dir = temp_dir("extract_road_mu");
  fs::create_directories(dir);
  for (const char* v : {"0", "-0.5", "2.5", "nan"}) {
    const fs::path outf = temp_dir("extract_road_mu_out");
    const fs::path out = dir / "out";
    const std::string cmd = kBin + " extract " + dir.string() + " --tire " + std::string(GRIPLAB_SOURCE_DIR) +
                            "/data/tires/Chrono_Sedan_Pac02Tire.tir --road-mu " + v + " --out " + out.string() + " >" +
                            outf.string() + " 2>&1";
    const int st = std::system(cmd.c_str());
    const std::string text = slurp(outf);
    fs::remove(outf);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 2) << v << ": " << text;
    EXPECT_NE(text.find("--road-mu"), std::string::npos) << v << ": " << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << v << ": " << text;
    EXPECT_FALSE(fs::exists(out)) << v;
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace griplab
