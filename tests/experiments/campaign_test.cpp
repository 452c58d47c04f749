// Campaigns: sample draws, shards, records, statistics, and the "nothing
// lost" contract (kill -9 and SIGINT, then --resume), merged shards equal to
// an unsharded run.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "common/error.hpp"
#include "experiments/campaign.hpp"
#include "experiments/cli.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

std::string src(const std::string& rel) { return std::string(GRIPLAB_SOURCE_DIR) + "/" + rel; }

std::string read(const std::string& p) {
  std::ifstream f(p);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

struct TempDir {
  fs::path path;
  TempDir() {
    char tmpl[] = "/tmp/griplab_campaign_test_XXXXXX";
    path = ::mkdtemp(tmpl);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string operator/(const std::string& s) const { return (path / s).string(); }
};

// A small campaign of short runs around the example base scenario.
Json small_campaign(int samples, double duration_s = 1.2) {
  return Json{{"name", "test"},
              {"scenario", src("experiments/campaigns/brake_straight.json")},
              {"samples", samples},
              {"seed", 11},
              {"vary", {{"road.mu", {{"uniform", {0.3, 1.0}}}}, {"initial.speed_kph", {{"normal", {60, 5}}}}}},
              {"controllers", Json::array({Json{{"abs", "baseline"}}, Json{{"abs", "peak_aware"}}})},
              {"set", {{"duration_s", duration_s}, {"maneuver.start_s", 0.2}}}};
}

std::string write_campaign(const TempDir& t, const Json& j, const std::string& name = "c.json") {
  const std::string p = t / name;
  std::ofstream(p) << j.dump(2);
  return p;
}

// runs.csv without the wall-clock columns (runtime.wall_s, runtime.real_time_factor).
std::vector<std::string> deterministic_rows(const std::string& csv_path) {
  const auto ls = lines(read(csv_path));
  std::vector<std::string> out;
  std::vector<bool> keep;
  for (std::size_t i = 0; i < ls.size(); ++i) {
    std::vector<std::string> cells;
    std::string cell;
    bool quoted = false;
    for (char ch : ls[i]) {
      if (ch == '"') quoted = !quoted;
      if (ch == ',' && !quoted) {
        cells.push_back(cell);
        cell.clear();
      } else {
        cell += ch;
      }
    }
    cells.push_back(cell);
    if (i == 0)
      for (const auto& c : cells) keep.push_back(c != "runtime.wall_s" && c != "runtime.real_time_factor");
    std::string row;
    for (std::size_t c = 0; c < cells.size() && c < keep.size(); ++c)
      if (keep[c]) row += cells[c] + ",";
    out.push_back(row);
  }
  return out;
}

int cli(std::vector<std::string> args) {
  args.insert(args.begin(), "griplab");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return cli_main(static_cast<int>(argv.size()), argv.data());
}

// ---------------------------------------------------------------- statistics
TEST(Campaign, StudentTQuantileMatchesClosedForms) {
  // dof 1 (Cauchy): tan(pi (p - 1/2)); dof 2: (2p - 1) / sqrt(2 p (1 - p)).
  for (double p : {0.6, 0.9, 0.975, 0.995}) {
    EXPECT_NEAR(t_quantile(p, 1.0), std::tan(M_PI * (p - 0.5)), 1e-9 * std::tan(M_PI * (p - 0.5)));
    EXPECT_NEAR(t_quantile(p, 2.0), (2 * p - 1) / std::sqrt(2 * p * (1 - p)), 1e-9);
  }
  EXPECT_NEAR(t_quantile(0.975, 1e7), 1.959963984540054, 1e-6);  // the normal quantile
  EXPECT_NEAR(t_quantile(0.025, 5.0), -t_quantile(0.975, 5.0), 1e-12);
  EXPECT_NEAR(t_quantile(0.975, 10.0), 2.228138851986, 1e-9);  // tables (Abramowitz & Stegun 26.10)
}

TEST(Campaign, SummaryMeanSdCiAndPairedDifferences) {
  const Campaign c = parse_campaign(small_campaign(3), "c.json");
  std::vector<RunRecord> rs;
  const double a[3] = {10.0, 12.0, 17.0}, b[3] = {9.0, 12.5, 15.0};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 2; ++k) {
      RunRecord r;
      r.sample = i;
      r.controller = k;
      r.values = {Json(0.5), Json(60.0)};
      r.metrics = {{"stopping_distance_m", Json(k == 0 ? a[i] : b[i])}, {"friction.mu_est_final", Json(nullptr)}};
      rs.push_back(r);
    }
  }
  rs.back().error = "boom";  // sample 2, peak_aware: excluded from its stats and from the pair
  const Json s = campaign_summary(c, rs, 6);
  EXPECT_EQ(s["failed"], 1);
  EXPECT_TRUE(s["complete"].get<bool>());
  const Json& m0 = s["controllers"][0]["metrics"]["stopping_distance_m"];
  EXPECT_EQ(m0["count"], 3);
  EXPECT_DOUBLE_EQ(m0["mean"].get<double>(), 13.0);
  const double sd0 = std::sqrt((9.0 + 1.0 + 16.0) / 2.0);
  EXPECT_NEAR(m0["sd"].get<double>(), sd0, 1e-12);
  const double half = t_quantile(0.975, 2.0) * sd0 / std::sqrt(3.0);
  EXPECT_NEAR(m0["ci95"][0].get<double>(), 13.0 - half, 1e-12);
  EXPECT_NEAR(m0["ci95"][1].get<double>(), 13.0 + half, 1e-12);
  EXPECT_EQ(s["controllers"][1]["metrics"]["stopping_distance_m"]["count"], 2);
  EXPECT_EQ(s["controllers"][0]["metrics"]["friction.mu_est_final"]["count"], 0);
  EXPECT_TRUE(s["controllers"][0]["metrics"]["friction.mu_est_final"]["mean"].is_null());
  // Pairs on samples 0 and 1: b - a = -1, 0.5.
  const Json& d = s["paired"][0]["metrics"]["stopping_distance_m"];
  EXPECT_EQ(d["count"], 2);
  EXPECT_DOUBLE_EQ(d["mean"].get<double>(), -0.25);
  EXPECT_NEAR(d["sd"].get<double>(), std::sqrt(2 * 0.75 * 0.75), 1e-12);
}

// ---------------------------------------------------------------- files and draws
TEST(Campaign, ParseShard) {
  EXPECT_EQ(parse_shard("2/4").k, 2);
  EXPECT_EQ(parse_shard("2/4").n, 4);
  for (const char* bad : {"4/4", "-1/4", "1", "1/", "/4", "a/4", "1/0", "1/4x"}) EXPECT_THROW(parse_shard(bad), InputError) << bad;
  Shard s{1, 3};
  EXPECT_TRUE(s.holds(4));
  EXPECT_FALSE(s.holds(5));
}

TEST(Campaign, DrawsDependOnSeedAndIndexOnlyAndFollowTheDistributions) {
  Json j = small_campaign(1);
  j["vary"]["vehicle.mass_kg"] = {{"choice", {1100, 1200, 1300}}};
  const Campaign c = parse_campaign(j, "c.json");
  ASSERT_EQ(c.vary.size(), 3u);  // sorted: initial.speed_kph, road.mu, vehicle.mass_kg
  EXPECT_EQ(c.vary[0].key, "initial.speed_kph");
  // Same index -> same bytes, whatever was drawn before.
  const Sample s7 = draw_sample(c, 7);
  for (int i = 0; i < 20; ++i) draw_sample(c, i);
  const Sample again = draw_sample(c, 7);
  EXPECT_EQ(s7.seed, again.seed);
  EXPECT_EQ(s7.values, again.values);
  EXPECT_LT(s7.seed, 1ULL << 53);
  // Another campaign seed -> other values.
  Json j2 = j;
  j2["seed"] = 12;
  EXPECT_NE(draw_sample(parse_campaign(j2, "c.json"), 7).values, s7.values);
  // Adding a vary key leaves the other keys' draws unchanged.
  Json j3 = small_campaign(1);
  EXPECT_EQ(draw_sample(parse_campaign(j3, "c.json"), 7).values[1], s7.values[1]);

  const int n = 20000;
  double su = 0, sn = 0, sn2 = 0;
  int counts[3] = {0, 0, 0};
  std::set<std::uint64_t> seeds;
  for (int i = 0; i < n; ++i) {
    const Sample s = draw_sample(c, i);
    const double u = s.values[1].get<double>(), x = s.values[0].get<double>();
    ASSERT_GE(u, 0.3);
    ASSERT_LT(u, 1.0);
    su += u;
    sn += x;
    sn2 += x * x;
    ++counts[(s.values[2].get<int>() - 1100) / 100];
    seeds.insert(s.seed);
  }
  EXPECT_EQ(seeds.size(), static_cast<std::size_t>(n));
  // Means within 4 standard errors; the normal's sd within 3 %.
  EXPECT_NEAR(su / n, 0.65, 4 * 0.7 / std::sqrt(12.0 * n));
  EXPECT_NEAR(sn / n, 60.0, 4 * 5.0 / std::sqrt(1.0 * n));
  EXPECT_NEAR(std::sqrt(sn2 / n - (sn / n) * (sn / n)), 5.0, 0.15);
  for (int k : counts) EXPECT_NEAR(k, n / 3.0, 4 * std::sqrt(n * (1 / 3.0) * (2 / 3.0)));
}

TEST(Campaign, BadCampaignFilesNameFileAndKey) {
  auto expect_error = [](Json j, const std::string& needle, bool validate = false) {
    try {
      const Campaign c = parse_campaign(j, "camp.json");
      if (validate) validate_campaign_scenario(c);
      ADD_FAILURE() << "no error for " << needle;
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("camp.json"), std::string::npos) << m;
      EXPECT_NE(m.find(needle), std::string::npos) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
  };
  Json j = small_campaign(2);
  j["vary"]["road.mu"] = {{"gaussian", {1, 2}}};
  expect_error(j, "vary.road.mu");
  j = small_campaign(2);
  j["vary"]["road.mu"] = {{"uniform", {1.0, 0.5}}};
  expect_error(j, "vary.road.mu.uniform");
  j = small_campaign(2);
  j["vary"]["road.mu"] = {{"normal", {1.0, -0.1}}};
  expect_error(j, "vary.road.mu.normal");
  j = small_campaign(2);
  j["vary"]["road.mu"] = {{"choice", Json::array()}};
  expect_error(j, "vary.road.mu.choice");
  j = small_campaign(2);
  j["vary"]["seed"] = {{"uniform", {1, 2}}};
  expect_error(j, "vary.seed");
  j = small_campaign(2);
  j["samples"] = 0;
  expect_error(j, "samples");
  j = small_campaign(2);
  j["samplez"] = 3;
  expect_error(j, "samplez");
  // Keys the scenario does not know: found before anything runs.
  j = small_campaign(2);
  j["vary"]["road.muu"] = {{"uniform", {0.2, 0.3}}};
  expect_error(j, "vary.road.muu", true);
  j = small_campaign(2);
  j["vary"]["vehicle.mass_kgg"] = {{"normal", {1200, 10}}};
  expect_error(j, "vary.vehicle.mass_kgg", true);
  j = small_campaign(2);
  j["controllers"].push_back(Json{{"abs", "peak_awar"}});
  expect_error(j, "controllers[2]", true);
  j = small_campaign(2);
  j["vary"]["road.mu"] = {{"uniform", {0.0, 1.0}}};  // mu 0 is out of range
  expect_error(j, "vary.road.mu", true);
}

TEST(Campaign, RecordLineRoundTripsAndATruncatedLineIsRejected) {
  const Campaign c = parse_campaign(small_campaign(4), "c.json");
  RunRecord r;
  r.sample = 3;
  r.controller = 1;
  r.seed = (1ULL << 53) - 1;
  r.values = {Json(0.1 + 0.2), Json(61.123456789012345)};
  r.metrics = {{"zeta", Json(1.0 / 3.0)}, {"alpha", Json(nullptr)}, {"estimation.vx_rmse_mps", Json(2e-17)}};
  r.error = "a \"quoted\", comma\nnewline";
  const std::string line = record_to_json_line(c, r);
  EXPECT_EQ(line.find('\n'), std::string::npos);
  RunRecord back;
  ASSERT_TRUE(record_from_json_line(c, line, back));
  EXPECT_EQ(back.sample, 3);
  EXPECT_EQ(back.controller, 1);
  EXPECT_EQ(back.seed, r.seed);
  EXPECT_EQ(back.values, r.values);  // bit-exact doubles
  EXPECT_EQ(back.metrics, r.metrics);  // order kept
  EXPECT_EQ(back.error, r.error);
  for (std::size_t cut = 1; cut < line.size(); cut += 7) EXPECT_FALSE(record_from_json_line(c, line.substr(0, cut), back)) << cut;
  // A label the campaign does not have, or a sample out of range, is foreign.
  Json j = Json::parse(line);
  j["controller"] = "abs=oracle";
  EXPECT_FALSE(record_from_json_line(c, j.dump(), back));
  j = Json::parse(line);
  j["sample"] = 4;
  EXPECT_FALSE(record_from_json_line(c, j.dump(), back));
  // CSV: quoted where needed, one header + one row.
  const std::string csv = campaign_csv(c, {r});
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "sample,controller,seed,initial.speed_kph,road.mu,zeta,alpha,estimation.vx_rmse_mps,error");
  EXPECT_NE(csv.find("\"a \"\"quoted\"\", comma\nnewline\""), std::string::npos);
}

TEST(Campaign, AFailingRunIsRecordedWithItsError) {
  Json j = small_campaign(1);
  j["vary"] = {{"vehicle.mass_kg", {{"normal", {1200, 100}}}}};
  const Campaign c = parse_campaign(j, "c.json");
  Sample s = draw_sample(c, 0);
  s.values[0] = -5.0;  // a draw no vehicle accepts
  const RunRecord r = run_campaign_sample(c, campaign_base_scenario(c), s, 0);
  EXPECT_NE(r.error.find("mass_kg"), std::string::npos) << r.error;
  EXPECT_TRUE(r.metrics.empty());
}

// ---------------------------------------------------------------- end to end
TEST(Campaign, MergedShardsEqualTheUnshardedRunAndJobsDoNotMatter) {
  TempDir t;
  const std::string cf = write_campaign(t, small_campaign(3));
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "all", "--jobs", "2"}), 0);
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "s0", "--jobs", "1", "--shard", "0/2"}), 0);
  // Merging an incomplete set of shards is refused, naming what is missing.
  EXPECT_EQ(cli({"merge", t / "s0", "--out", t / "m"}), 2);
  EXPECT_FALSE(fs::exists(t / "m/runs.csv"));
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "s1", "--jobs", "1", "--shard", "1/2"}), 0);
  EXPECT_EQ(lines(read(t / "s0/runs.jsonl")).size(), 4u);  // samples 0, 2 x 2 controllers
  EXPECT_EQ(lines(read(t / "s1/runs.jsonl")).size(), 2u);
  ASSERT_EQ(cli({"merge", t / "s1", t / "s0", "--out", t / "m"}), 0);

  const auto all = deterministic_rows(t / "all/runs.csv"), merged = deterministic_rows(t / "m/runs.csv");
  ASSERT_EQ(all.size(), 7u);  // header + 3 samples x 2 controllers
  EXPECT_EQ(all, merged);
  EXPECT_NE(all[0].find("stopping_distance_m"), std::string::npos);
  EXPECT_NE(all[0].find("estimation.vx_rmse_mps"), std::string::npos);
  for (std::size_t i = 1; i < all.size(); ++i) EXPECT_EQ(all[i].substr(0, 2), std::to_string((i - 1) / 2) + ",");
  // Summaries agree on every deterministic metric.
  const Json sa = load_json_file(t / "all/summary.json"), sm = load_json_file(t / "m/summary.json");
  EXPECT_TRUE(sa["complete"].get<bool>());
  for (const char* k : {"stopping_distance_m", "estimation.vx_rmse_mps", "friction.mu_est_final"})
    for (int c = 0; c < 2; ++c) EXPECT_EQ(sa["controllers"][c]["metrics"][k], sm["controllers"][c]["metrics"][k]) << k;
  EXPECT_EQ(sa["paired"][0]["metrics"]["stopping_distance_m"], sm["paired"][0]["metrics"]["stopping_distance_m"]);
  // Every run succeeded; the speed at brake onset is within 6 sd of the drawn
  // initial speeds' mean (60 km/h, sd 5) and never above it by more.
  const Json& m0 = sa["controllers"][0]["metrics"]["brake_speed_mps"];
  EXPECT_EQ(m0["count"], 3);
  EXPECT_GT(m0["mean"].get<double>(), 30.0 / 3.6);
  EXPECT_LT(m0["mean"].get<double>(), 90.0 / 3.6);

  // A DIR that holds a campaign is not overwritten without --resume.
  EXPECT_EQ(cli({"campaign", cf, "--out", t / "all"}), 2);
  // --resume of a complete campaign runs nothing and changes no row.
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "all", "--resume"}), 0);
  EXPECT_EQ(deterministic_rows(t / "all/runs.csv"), merged);
  // Another shard count in the same DIR is refused.
  EXPECT_EQ(cli({"campaign", cf, "--out", t / "all", "--resume", "--shard", "0/2"}), 2);
}

// Starts `griplab campaign` in a child process, waits until `min_lines` runs
// are recorded, sends `sig`, and returns the child's wait status.
int run_and_signal(const std::string& cf, const std::string& out, std::size_t min_lines, int sig, std::size_t* lines_at_kill) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<std::string> args{"griplab", "campaign", cf, "--out", out, "--jobs", "2"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    ::_exit(cli_main(static_cast<int>(argv.size()), argv.data()));
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    if (lines(read(out + "/runs.jsonl")).size() >= min_lines) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  *lines_at_kill = lines(read(out + "/runs.jsonl")).size();
  ::kill(pid, sig);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

void expect_complete_without_duplicates(const std::string& out, int samples, int controllers) {
  const auto ls = lines(read(out + "/runs.jsonl"));
  ASSERT_EQ(ls.size(), static_cast<std::size_t>(samples * controllers));
  std::set<std::pair<int, std::string>> keys;
  for (const auto& l : ls) {
    const Json j = Json::parse(l);
    EXPECT_TRUE(j["error"].get<std::string>().empty()) << l;
    keys.emplace(j["sample"].get<int>(), j["controller"].get<std::string>());
  }
  EXPECT_EQ(keys.size(), ls.size());  // no duplicate; with the count, no gap
  EXPECT_EQ(lines(read(out + "/runs.csv")).size(), ls.size() + 1);
  EXPECT_TRUE(load_json_file(out + "/summary.json")["complete"].get<bool>());
}

TEST(Campaign, KillNineThenResumeLosesNothingAndDuplicatesNothing) {
  TempDir t;
  const int samples = 8;
  const std::string cf = write_campaign(t, small_campaign(samples));
  std::size_t at_kill = 0;
  const int status = run_and_signal(cf, t / "out", 2, SIGKILL, &at_kill);
  ASSERT_TRUE(WIFSIGNALED(status));
  const std::size_t recorded = lines(read(t / "out/runs.jsonl")).size();
  ASSERT_LT(recorded, static_cast<std::size_t>(samples * 2)) << "the child finished before the kill; the test proves nothing";
  EXPECT_GE(recorded, at_kill);
  // A kill in mid-write leaves a truncated line: simulate it.
  std::ofstream(t / "out/runs.jsonl", std::ios::app) << "{\"sample\": 7, \"controller\": \"abs=basel";
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "out", "--resume", "--jobs", "2"}), 0);
  expect_complete_without_duplicates(t / "out", samples, 2);
  // The resumed result equals an uninterrupted one.
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "ref", "--jobs", "1"}), 0);
  EXPECT_EQ(deterministic_rows(t / "out/runs.csv"), deterministic_rows(t / "ref/runs.csv"));
}

TEST(Campaign, SigintStopsCleanlyAndResumeCompletes) {
  TempDir t;
  const int samples = 8;
  const std::string cf = write_campaign(t, small_campaign(samples));
  std::size_t at_kill = 0;
  const int status = run_and_signal(cf, t / "out", 1, SIGINT, &at_kill);
  ASSERT_TRUE(WIFEXITED(status));
  const std::size_t recorded = lines(read(t / "out/runs.jsonl")).size();
  if (recorded < static_cast<std::size_t>(samples * 2)) {
    EXPECT_EQ(WEXITSTATUS(status), 130);
    const Json s = load_json_file(t / "out/summary.json");  // written for what is done
    EXPECT_FALSE(s["complete"].get<bool>());
    EXPECT_EQ(s["runs"].get<std::size_t>(), recorded);
  }
  ASSERT_EQ(cli({"campaign", cf, "--out", t / "out", "--resume"}), 0);
  expect_complete_without_duplicates(t / "out", samples, 2);
}

}  // namespace
}  // namespace griplab
