// griplab plot: runs the built binary on synthetic run and comparison
// directories and checks that it writes real PNG files (magic bytes, an IHDR
// with a plausible size, more than a few kB), skips what is missing, and
// reports bad input on one stderr line with exit code 2.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/csv_io.hpp"
#include "common/wheel.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kBinary = GRIPLAB_BINARY_DIR "/experiments/griplab";

bool have_matplotlib() {
  return std::system("/usr/bin/python3 -c 'import matplotlib, numpy' >/dev/null 2>&1") == 0;
}

struct Result {
  int code = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Result run_griplab(const std::string& args, const fs::path& tmp) {
  const fs::path out = tmp / "stdout.txt", err = tmp / "stderr.txt";
  const std::string cmd = "'" + kBinary + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  int st = std::system(cmd.c_str());
  Result r;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

// Big-endian 32-bit integer at `off`.
unsigned be32(const std::string& s, std::size_t off) {
  return (unsigned(static_cast<unsigned char>(s[off])) << 24) | (unsigned(static_cast<unsigned char>(s[off + 1])) << 16) |
         (unsigned(static_cast<unsigned char>(s[off + 2])) << 8) | unsigned(static_cast<unsigned char>(s[off + 3]));
}

void expect_png(const fs::path& p) {
  SCOPED_TRACE(p.string());
  ASSERT_TRUE(fs::is_regular_file(p));
  const std::string s = slurp(p);
  ASSERT_GT(s.size(), 24u);
  EXPECT_EQ(s.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_EQ(s.substr(12, 4), "IHDR");
  const unsigned w = be32(s, 16), h = be32(s, 20);
  EXPECT_GE(w, 400u);
  EXPECT_GE(h, 300u);
  EXPECT_LE(w, 5000u);
  // A blank figure compresses to a few kB; curves, text and legends do not.
  EXPECT_GT(s.size(), 15000u);
}

class PlotCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built";
    if (!have_matplotlib()) GTEST_SKIP() << "/usr/bin/python3 lacks matplotlib (Debian python3-matplotlib)";
    tmp_ = fs::temp_directory_path() / ("griplab_plot_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(tmp_);
    fs::create_directories(tmp_);
  }
  void TearDown() override {
    if (!tmp_.empty()) fs::remove_all(tmp_);
  }
  fs::path tmp_;
};

// A 3 s straight stop from 100 km/h with every SPEC column of signals.csv.
// `with_friction`: false leaves the friction belief all NaN (a run without it).
void write_run(const fs::path& dir, bool with_friction) {
  using griplab::kWheelNames;
  std::vector<std::string> h = {"t", "x", "y", "psi"};
  for (const char* s : {"vx", "vy", "r", "p", "phi"}) h.push_back(std::string(s) + "_true");
  for (const char* q : {"omega", "fx", "fy", "fz", "mz", "kappa", "alpha", "mu"})
    for (auto w : kWheelNames) h.push_back(std::string(q) + "_" + std::string(w) + "_true");
  for (const char* s : {"vx", "vy", "r", "p", "phi"}) h.push_back(std::string(s) + "_est");
  for (const char* q : {"omega", "fx"})
    for (auto w : kWheelNames) h.push_back(std::string(q) + "_" + std::string(w) + "_est");
  h.push_back("fy_f_est");
  h.push_back("fy_r_est");
  for (const char* q : {"fy", "fz", "kappa", "alpha"})
    for (auto w : kWheelNames) h.push_back(std::string(q) + "_" + std::string(w) + "_est");
  for (const char* q : {"est", "lo", "hi"})
    for (auto w : kWheelNames) h.push_back("mu_" + std::string(w) + "_" + q);
  for (const char* q : {"pressure", "steer", "drive_torque"})
    for (auto w : kWheelNames) h.push_back(std::string(q) + "_" + std::string(w));

  griplab::CsvWriter csv(h);
  const double nan = std::nan("");
  const double R = 0.31, dt = 0.005;
  double x = 0.0;
  for (int k = 0; k * dt <= 3.0; ++k) {
    const double t = k * dt;
    const double vx = std::max(0.0, 27.78 - 9.0 * std::max(0.0, t - 0.3));
    x += vx * dt;
    const double kappa = t > 0.3 && vx > 0.1 ? -0.08 * (1.0 + 0.5 * std::sin(25.0 * t)) : 0.0;
    std::vector<double> v;
    v.insert(v.end(), {t, x, 0.02 * t * t, 0.001 * t});
    v.insert(v.end(), {vx, 0.01 * std::sin(t), 0.02 * std::sin(t), 0.0, 0.001});
    for (int w = 0; w < 4; ++w) v.push_back(vx * (1.0 + kappa) / R);                           // omega
    for (int w = 0; w < 4; ++w) v.push_back(-3500.0 * std::sin(1.6 * std::atan(12.0 * -kappa)));  // fx
    for (int w = 0; w < 4; ++w) v.push_back(100.0 * std::sin(t + w));                          // fy
    for (int w = 0; w < 4; ++w) v.push_back(w < 2 ? 3000.0 + 800.0 * (t > 0.3) : 2400.0 - 800.0 * (t > 0.3));
    for (int w = 0; w < 4; ++w) v.push_back(5.0 * std::sin(t));  // mz
    for (int w = 0; w < 4; ++w) v.push_back(kappa);
    for (int w = 0; w < 4; ++w) v.push_back(0.002 * std::sin(t));
    for (int w = 0; w < 4; ++w) v.push_back(w % 2 == 0 ? 0.9 : 0.2);  // split friction
    v.insert(v.end(), {vx + 0.05 * std::sin(7.0 * t), 0.0, 0.02 * std::sin(t), 0.0, 0.0});
    for (int w = 0; w < 4; ++w) v.push_back(vx * (1.0 + kappa) / R + 0.1);
    for (int w = 0; w < 4; ++w) v.push_back(-3400.0 * std::sin(1.6 * std::atan(12.0 * -kappa)));
    v.push_back(180.0 * std::sin(t));
    v.push_back(200.0 * std::sin(t));
    for (int w = 0; w < 4; ++w) v.push_back(95.0 * std::sin(t + w));
    for (int w = 0; w < 4; ++w) v.push_back(w < 2 ? 3100.0 : 2300.0);
    for (int w = 0; w < 4; ++w) v.push_back(kappa * 1.1);
    for (int w = 0; w < 4; ++w) v.push_back(0.0021 * std::sin(t));
    for (int q = 0; q < 3; ++q)
      for (int w = 0; w < 4; ++w) {
        const double truth = w % 2 == 0 ? 0.9 : 0.2;
        const double est = truth + (1.0 - truth) * std::exp(-2.0 * t);
        const double half = 0.05 + 0.3 * std::exp(-2.0 * t);
        v.push_back(!with_friction ? nan : q == 0 ? est : q == 1 ? est - half : est + half);
      }
    for (int w = 0; w < 4; ++w) v.push_back(t > 0.3 ? 1.2e7 * (1.0 + 0.2 * std::sin(25.0 * t)) : 0.0);
    for (int w = 0; w < 4; ++w) v.push_back(0.0);
    for (int w = 0; w < 4; ++w) v.push_back(0.0);
    ASSERT_EQ(v.size(), h.size());
    csv.row(v);
  }
  csv.write((dir / "signals.csv").string());
}

const std::vector<std::string> kRunPngs = {"speeds.png",    "slips.png",         "slip_angles.png", "forces_x.png",
                                           "forces_y.png",  "forces_y_axle.png", "forces_z.png",    "pressures.png",
                                           "friction.png",  "path.png"};

TEST_F(PlotCommand, RunDirectoryGivesEveryPlot) {
  write_run(tmp_, true);
  Result r = run_griplab("plot '" + tmp_.string() + "'", tmp_);
  ASSERT_EQ(r.code, 0) << r.err;
  for (const auto& p : kRunPngs) {
    expect_png(tmp_ / p);
    EXPECT_NE(r.out.find(p), std::string::npos) << "stdout does not list " << p;
  }
}

TEST_F(PlotCommand, AllNanColumnsAreSkipped) {
  write_run(tmp_, false);
  Result r = run_griplab("plot '" + tmp_.string() + "'", tmp_);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "friction.png")) << "a friction plot with no friction data";
  expect_png(tmp_ / "speeds.png");
  expect_png(tmp_ / "forces_x.png");
}

TEST_F(PlotCommand, EstimateDirectoryPlotsTheEstimateColumns) {
  // griplab estimate writes estimates.csv: the estimate columns of signals.csv, no truth.
  write_run(tmp_, true);
  griplab::CsvTable all = griplab::read_csv((tmp_ / "signals.csv").string());
  fs::remove(tmp_ / "signals.csv");
  std::vector<std::string> h;
  std::vector<int> idx;
  for (std::size_t c = 0; c < all.header.size(); ++c) {
    const std::string& n = all.header[c];
    const bool est = n.size() > 4 && n.compare(n.size() - 4, 4, "_est") == 0;
    const bool band = n.rfind("mu_", 0) == 0 && (n.find("_lo") != std::string::npos || n.find("_hi") != std::string::npos);
    if (n == "t" || est || band) {
      h.push_back(n);
      idx.push_back(static_cast<int>(c));
    }
  }
  griplab::CsvWriter w(h);
  for (std::size_t r = 0; r < all.rows(); ++r) {
    std::vector<double> v;
    for (int c : idx) v.push_back(all.columns[static_cast<std::size_t>(c)][r]);
    w.row(v);
  }
  w.write((tmp_ / "estimates.csv").string());
  Result r = run_griplab("plot '" + tmp_.string() + "'", tmp_);
  ASSERT_EQ(r.code, 0) << r.err;
  expect_png(tmp_ / "speeds.png");
  expect_png(tmp_ / "forces_x.png");
  expect_png(tmp_ / "friction.png");
  EXPECT_FALSE(fs::exists(tmp_ / "path.png")) << "a path without x, y";
  EXPECT_FALSE(fs::exists(tmp_ / "pressures.png")) << "pressures without pressure columns";
}

TEST_F(PlotCommand, ComparisonGivesGroupedStoppingDistances) {
  // compare.csv has text columns (scenario, controller): written by hand.
  std::ofstream f(tmp_ / "compare.csv");
  f << "scenario,controller,stopping_distance_m,ideal_stopping_distance_m,wheel_lock_time_s,lateral_deviation_m\n";
  const char* sc[] = {"brake_dry", "brake_wet", "brake_ice"};
  const double mu[] = {1.0, 0.7, 0.1};
  const char* ctl[] = {"baseline", "peak_aware", "oracle"};
  for (int s = 0; s < 3; ++s)
    for (int c = 0; c < 3; ++c) {
      const double ideal = 27.78 * 27.78 / (2.0 * mu[s] * 9.81);
      f << sc[s] << ',' << ctl[c] << ',' << ideal * (1.2 - 0.08 * c) << ',' << ideal << ',' << 0.2 * (2 - c) << ",\n";
    }
  f.close();
  Result r = run_griplab("plot '" + tmp_.string() + "'", tmp_);
  ASSERT_EQ(r.code, 0) << r.err;
  expect_png(tmp_ / "stopping_distance.png");
  expect_png(tmp_ / "compare_metrics.png");
}

bool one_line(const std::string& s) { return !s.empty() && s.back() == '\n' && s.find('\n') == s.size() - 1; }

TEST_F(PlotCommand, BadInputIsOneLineAndExitCode2) {
  Result r = run_griplab("plot '" + (tmp_ / "no_such_dir").string() + "'", tmp_);
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("no_such_dir: no such directory"), std::string::npos) << r.err;

  // Nothing it knows how to plot.
  fs::create_directories(tmp_ / "empty");
  r = run_griplab("plot '" + (tmp_ / "empty").string() + "'", tmp_);
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("nothing to plot"), std::string::npos) << r.err;

  // A signals.csv with a short row names the file and line.
  fs::create_directories(tmp_ / "bad");
  std::ofstream(tmp_ / "bad" / "signals.csv") << "t,vx_true\n0,1\n0.1\n";
  r = run_griplab("plot '" + (tmp_ / "bad").string() + "'", tmp_);
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("signals.csv:3: expected 2 fields, got 1"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "bad" / "speeds.png"));
}

}  // namespace
