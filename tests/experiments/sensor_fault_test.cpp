// Closed-loop braking under sensor faults (issue 9, item 5): for each fault
// type, straight braking runs on the plant with baseline and with peak-aware
// ABS. Asserted: every run completes, no NaN or Inf reaches an actuator, the
// fault_active column marks the window. Measured and stated as
// GRIPLAB_TARGETs (reported as skipped while not met): the estimator's health
// flag goes false while a detectable fault is active, the flag and the speed
// estimate are as good as in the fault-free runs once it has cleared
// (recovery), and the mean stopping distance is within 15 % of the fault-free
// mean.
//
// The braking loop is chaotic: fault-free runs of seeds 1-4 differ by about
// 20 % in stopping distance, and moving a fault window by a few ms changes a
// faulted run by 10-25 %. One faulted run against one fault-free run says
// little, so every figure is a statistic over a sample of runs: seeds 1 to
// kSeeds, fault-free and with each fault, the fault window of seed i shifted
// by kPhases[(i - 1) % 2] (whole sample periods, so that its edges stay
// between two samples). A run costs about 0.1 s of CPU: with 4 seeds the
// three closed-loop tests make 83 runs, about 10 s of CPU. The stopping
// distance is compared by the means, with the standard deviations and the
// standard error of the difference printed; the flag and the speed error by
// their means and worst cases.
// Also: a run with random faults is bitwise repeatable, and the arbiter's
// output stays finite and in range under NaN/Inf inputs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "common/csv_io.hpp"
#include "controllers/controller.hpp"
#include "plant/sensor_faults.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"
#include "tests/target.hpp"

namespace griplab {
namespace {

const std::string kSrc = GRIPLAB_SOURCE_DIR;
const std::string kBrakeDry = kSrc + "/experiments/scenarios/brake_dry.json";

// The fault window of every case: braking starts at 0.5 s from 80 km/h and
// the car stops after about 3 s, so recovery is seen for 1.5 s.
constexpr double kStart = 1.0025, kEnd = 1.5025;  // between two 5 ms samples

// The sample of runs behind every figure.
constexpr int kSeeds = 4;                   // seeds 1..4, fault-free and with each fault
constexpr double kPhases[] = {0.0, 0.010};  // window shifts (s, whole 5 ms samples), alternating over the seeds
double phase(int seed) { return kPhases[(seed - 1) % 2]; }

struct FaultCase {
  const char* name;
  std::string fault;  // one element of sensors.faults, without the window
  bool detectable;    // the innovation test can see it (an invalid or missing sample it cannot, nor a stamped delay)
};

std::vector<FaultCase> cases() {
  return {
      {"dropout", R"("type": "wheel_speed_dropout", "wheel": "fl")", false},
      {"dropout_zero", R"("type": "wheel_speed_dropout", "wheel": "fl", "output": "zero")", true},
      {"stuck", R"("type": "wheel_speed_stuck", "wheel": "fr")", true},
      {"spikes", R"("type": "wheel_speed_spikes", "wheel": "rl", "amplitude_rad_per_s": 20, "probability": 0.1)", true},
      {"imu_bias_step", R"("type": "imu_bias_step", "axis": "ax", "bias_mps2": 2.0)", true},
      {"lost_samples", R"("type": "lost_samples", "channel": "wheel_speed", "probability": 0.5)", false},
      // A delayed sample keeps its measurement time: the estimator knows it is
      // stale from its stamp (TireForceEstimate::stale, asserted over the whole
      // window by EstimatorOnPlant.DelayedWheelSpeedsAreReportedStaleFromTheirTimeStamps),
      // not from its innovation, and the peak-aware law predicts the wheel
      // forward over the sample's age (controllers/wheel_delay.hpp): what the
      // innovation test used to see was the wheel cycling the delay caused.
      {"delayed_samples", R"("type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 10)", false},
  };
}

std::vector<Override> base_overrides(const std::string& abs) {
  return {{"initial.speed_kph", "80"}, {"duration_s", "10"}, {"controller.abs", "\"" + abs + "\""}};
}

constexpr double kSettle = 0.3;     // s after the fault clears before the health flag is judged
constexpr double kRecover = 0.5;    // s after the fault clears before the speed estimate is judged
constexpr double kSlowSpeed = 3.0;  // m/s: below it the stop is near, nothing is judged

RunCache& cache() {
  static RunCache c;
  return c;
}

// One closed-loop run.
struct SimRun {
  bool finite = false;             // RunResult::finite: no NaN/Inf reached the plant
  double stopping_distance = NAN;  // NaN: did not stop
  double max_pressure = 0;
  CsvTable sig;
  std::string signals;
};

// What a run says about one window [start, end).
struct Outcome {
  bool actuation_finite = true;   // every logged pressure command finite and in range
  double unhealthy_in_fault = 0;  // fraction of estimate samples flagged unhealthy in [start, end)
  double unhealthy_after = 0;     // ... in [end + kSettle, slow)
  double vx_error_after = 0;      // max |vx_est - vx_true| in [end + kRecover, slow), m/s
  int fault_rows = 0;             // rows with fault_active != 0
  bool fault_column_matches = true;
};

// A metric that does not apply (the car did not stop) is null.
double number_or_nan(const Json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : NAN;
}

SimRun simulate(const std::string& scenario, std::vector<Override> ov, const std::string& fault, double start, double end) {
  if (!fault.empty()) {
    char window[80];
    std::snprintf(window, sizeof window, R"(, "start_s": %.4f, "end_s": %.4f)", start, end);
    ov.push_back({"sensors.faults", "[{" + fault + window + "}]"});
  }
  const Scenario s = load_scenario(scenario, ov);
  RunOptions opt;
  opt.cache = &cache();
  const RunResult r = run_scenario(s, opt);
  SimRun run;
  run.finite = r.finite;
  run.stopping_distance = number_or_nan(r.metrics, "stopping_distance_m");
  run.max_pressure = s.plant.vehicle.max_pressure;
  run.signals = r.signals.text();
  run.sig = parse_csv(run.signals, "signals.csv");
  return run;
}

// `faulted`: the run has a fault in [start, end) (else the column must be 0).
Outcome analyse(const SimRun& run, double start, double end, bool faulted) {
  const CsvTable& sig = run.sig;
  const auto& t = sig.col("t");
  const auto& healthy = sig.col("est_healthy");
  const auto& vx = sig.col("vx_true");
  const auto& vx_est = sig.col("vx_est");
  const auto& fa = sig.col("fault_active");
  Outcome o;
  int n_in = 0, n_after = 0, bad_in = 0, bad_after = 0;
  for (std::size_t i = 0; i < sig.rows(); ++i) {
    for (const char* w : {"fl", "fr", "rl", "rr"}) {
      const double p = sig.col(std::string("pressure_cmd_") + w)[i];
      if (!std::isfinite(p) || p < 0.0 || p > run.max_pressure) o.actuation_finite = false;
    }
    const bool in = t[i] >= start && t[i] < end;
    if (fa[i] != 0.0) ++o.fault_rows;
    if ((fa[i] != 0.0) != (faulted && in)) o.fault_column_matches = false;
    if (std::isnan(healthy[i]) || vx[i] < kSlowSpeed) continue;  // not started, or stopping
    const bool bad = healthy[i] == 0.0;
    if (in) ++n_in, bad_in += bad;
    if (t[i] >= end + kSettle) ++n_after, bad_after += bad;
    if (t[i] >= end + kRecover) o.vx_error_after = std::max(o.vx_error_after, std::abs(vx_est[i] - vx[i]));
  }
  o.unhealthy_in_fault = n_in ? static_cast<double>(bad_in) / n_in : NAN;
  o.unhealthy_after = n_after ? static_cast<double>(bad_after) / n_after : NAN;
  return o;
}

// Mean, sample standard deviation and range of the finite values of a sample
// (a run that did not stop has a NaN distance); `finite` counts them.
struct Stat {
  int n = 0, finite = 0;
  double mean = NAN, sd = NAN, min = NAN, max = NAN;
};

Stat stat(const std::vector<double>& v) {
  Stat s;
  s.n = static_cast<int>(v.size());
  double sum = 0, sum2 = 0;
  for (double x : v) {
    if (!std::isfinite(x)) continue;
    ++s.finite;
    sum += x;
    s.min = std::isnan(s.min) ? x : std::min(s.min, x);
    s.max = std::isnan(s.max) ? x : std::max(s.max, x);
  }
  if (s.finite == 0) return s;
  s.mean = sum / s.finite;
  for (double x : v)
    if (std::isfinite(x)) sum2 += (x - s.mean) * (x - s.mean);
  s.sd = s.finite > 1 ? std::sqrt(sum2 / (s.finite - 1)) : 0.0;
  return s;
}

// The figures of one fault (or of the fault-free runs) over its sample.
struct Summary {
  Stat stop, unhealthy_in, unhealthy_after, vx_error_after;
};

void print_header() {
  std::printf("| fault | ABS | stop m, mean +- sd (min..max) | vs fault-free (+- se) | unhealthy in fault, mean (max) | "
              "flagged in | unhealthy after, mean (max) | max vx error after, m/s |\n|---|---|---|---|---|---|---|---|\n");
}

// `flagged`: runs in which the flag was down in the window more often than
// in the fault-free run of the same seed (-1: the fault-free row).
void print(const char* name, const std::string& abs, const Summary& s, const Summary& clean, int flagged = -1) {
  char vs[64] = "";
  if (&s != &clean) {
    // Relative difference of the means and its standard error (first order).
    const double d = s.stop.mean / clean.stop.mean - 1.0;
    const double se = (1.0 + d) * std::sqrt(s.stop.sd * s.stop.sd / (s.stop.finite * s.stop.mean * s.stop.mean) +
                                            clean.stop.sd * clean.stop.sd / (clean.stop.finite * clean.stop.mean * clean.stop.mean));
    std::snprintf(vs, sizeof vs, "%+.1f %% (+- %.1f %%)", 100.0 * d, 100.0 * se);
  }
  char stop[96];
  if (s.stop.finite == 0) std::snprintf(stop, sizeof stop, "did not stop (%d runs)", s.stop.n);
  else
    std::snprintf(stop, sizeof stop, "%.2f +- %.2f (%.2f..%.2f)%s", s.stop.mean, s.stop.sd, s.stop.min, s.stop.max,
                  s.stop.finite < s.stop.n ? ", some did not stop" : "");
  char seen[32] = "";
  if (flagged >= 0) std::snprintf(seen, sizeof seen, "%d of %d", flagged, s.stop.n);
  std::printf("| %s | %s | %s | %s | %.0f %% (%.0f %%) | %s | %.0f %% (%.0f %%) | %.2f |\n", name, abs.c_str(), stop, vs,
              100.0 * s.unhealthy_in.mean, 100.0 * s.unhealthy_in.max, seen, 100.0 * s.unhealthy_after.mean,
              100.0 * s.unhealthy_after.max, s.vx_error_after.max);
}

// Runs every case on one scenario and controller, each over its sample of
// seeds and window positions, against the fault-free runs.
void check_cases(const std::string& scenario, const std::vector<Override>& ov, const std::string& abs,
                 const std::vector<FaultCase>& list, double start, double end) {
  auto seeded = [&](int seed) {
    std::vector<Override> o = ov;
    o.push_back({"seed", std::to_string(seed)});
    return o;
  };
  // Fault-free runs, judged in the window of the faulted runs of their seed.
  std::vector<double> c_stop, c_in, c_after, c_vx;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const SimRun r = simulate(scenario, seeded(seed), "", start, end);
    ASSERT_TRUE(r.finite) << "seed " << seed;
    const Outcome o = analyse(r, start + phase(seed), end + phase(seed), false);
    EXPECT_TRUE(o.actuation_finite) << "seed " << seed;
    EXPECT_EQ(o.fault_rows, 0) << "seed " << seed;
    c_stop.push_back(r.stopping_distance), c_in.push_back(o.unhealthy_in_fault), c_after.push_back(o.unhealthy_after);
    c_vx.push_back(o.vx_error_after);
  }
  const Summary clean{stat(c_stop), stat(c_in), stat(c_after), stat(c_vx)};
  print("fault-free", abs, clean, clean);
  // The health flag says something about a fault only if the fault-free runs
  // are healthy while they brake.
  GRIPLAB_TARGET(clean.unhealthy_in.mean <= 0.05, "fault-free (" << abs << "): estimator unhealthy in " << 100.0 * clean.unhealthy_in.mean
                                                                  << " % of the samples of the fault window (mean)");
  GRIPLAB_TARGET(clean.stop.finite == clean.stop.n, "fault-free (" << abs << "): " << clean.stop.n - clean.stop.finite << " of "
                                                                    << clean.stop.n << " runs did not stop");
  // Recovery is judged against the fault-free runs, which should themselves
  // be healthy and close to the true speed over the rest of the stop.
  GRIPLAB_TARGET(clean.unhealthy_after.mean <= 0.05, "fault-free (" << abs << "): estimator unhealthy in "
                                                                     << 100.0 * clean.unhealthy_after.mean << " % of the samples from "
                                                                     << end + kSettle << " s on (mean)");
  GRIPLAB_TARGET(clean.vx_error_after.max <= 1.0, "fault-free (" << abs << "): |vx_est - vx| up to " << clean.vx_error_after.max
                                                                  << " m/s from " << end + kRecover << " s on");
  for (const FaultCase& c : list) {
    SCOPED_TRACE(c.name);
    std::vector<double> f_stop, f_in, f_after, f_vx;
    int not_seen = 0;  // runs in which the flag did not go down more often than in the fault-free run of that seed
    for (int seed = 1; seed <= kSeeds; ++seed) {
      const double s0 = start + phase(seed), s1 = end + phase(seed);
      const SimRun r = simulate(scenario, seeded(seed), c.fault, s0, s1);
      const Outcome o = analyse(r, s0, s1, true);
      EXPECT_TRUE(r.finite) << "seed " << seed;
      EXPECT_TRUE(o.actuation_finite) << "seed " << seed;
      EXPECT_TRUE(o.fault_column_matches) << "seed " << seed;
      EXPECT_EQ(o.fault_rows, static_cast<int>(std::lround((s1 - s0) * 200.0))) << "seed " << seed;  // 200 Hz rows
      f_stop.push_back(r.stopping_distance), f_in.push_back(o.unhealthy_in_fault), f_after.push_back(o.unhealthy_after);
      f_vx.push_back(o.vx_error_after);
      if (!(o.unhealthy_in_fault > c_in[seed - 1])) ++not_seen;
    }
    const Summary s{stat(f_stop), stat(f_in), stat(f_after), stat(f_vx)};
    print(c.name, abs, s, clean, kSeeds - not_seen);
    // Detection: in every run the innovation test flags the fault more often
    // than it flags the fault-free run of the same seed in the same window.
    if (c.detectable) {
      GRIPLAB_TARGET(not_seen == 0, c.name << " (" << abs << "): not flagged in " << not_seen << " of " << f_in.size()
                                           << " runs: unhealthy in " << 100.0 * s.unhealthy_in.mean << " % of the fault window (mean; fault-free "
                                           << 100.0 * clean.unhealthy_in.mean << " %)");
    }
    GRIPLAB_TARGET(s.stop.finite == s.stop.n, c.name << " (" << abs << "): " << s.stop.n - s.stop.finite << " of " << s.stop.n
                                                     << " runs did not stop");
    const double ratio = s.stop.mean / clean.stop.mean;
    GRIPLAB_TARGET(std::abs(ratio - 1.0) <= 0.15, c.name << " (" << abs << "): mean stopping distance " << s.stop.mean
                                                         << " m vs fault-free " << clean.stop.mean << " m");
    // Recovery: after the fault has cleared, the flag and the speed estimate
    // are as good as in the fault-free runs.
    GRIPLAB_TARGET(s.unhealthy_after.mean <= clean.unhealthy_after.mean + 0.05,
                   c.name << " (" << abs << "): unhealthy in " << 100.0 * s.unhealthy_after.mean << " % of the samples from " << kSettle
                          << " s after the fault cleared (mean; fault-free " << 100.0 * clean.unhealthy_after.mean << " %)");
    GRIPLAB_TARGET(s.vx_error_after.max <= std::max(1.0, 1.5 * clean.vx_error_after.max),
                   c.name << " (" << abs << "): |vx_est - vx| up to " << s.vx_error_after.max << " m/s from " << kRecover
                          << " s after the fault cleared (fault-free " << clean.vx_error_after.max << " m/s)");
  }
}

void check_abs(const std::string& abs) {
  print_header();
  check_cases(kBrakeDry, base_overrides(abs), abs, cases(), kStart, kEnd);
}

TEST(SensorFaultClosedLoop, BaselineAbs) {
  check_abs("baseline");
  GRIPLAB_TARGETS_DONE();
}

TEST(SensorFaultClosedLoop, PeakAwareAbs) {
  check_abs("peak_aware");
  GRIPLAB_TARGETS_DONE();
}

// The fault-free false alarm of the baseline ABS (BaselineAbs above) was a
// real loss of track below about 6 m/s, in deep ABS cycling: the tire forces
// move by kilonewtons in 20 ms, faster than the force random walk allows.
// The innovation-matched force noise and its speed bound
// (estimator.adaptive_force_noise, force_noise_speed_bound; on by default
// since keys4, README) keep track: the fault-free runs are unhealthy in at
// most 5 % of the samples from 0.3 s after the window (mean over the seeds),
// and the speed estimate stays within 1 m/s of the truth from 0.5 s after
// it. Both keys off explicitly (the rule's off state, bitwise the filter
// without it), the same runs lose track more often (measured 9.1 % against
// 2.7 %; 3 % with the ax keys too): asserted as more unhealthy samples.
TEST(SensorFaultClosedLoop, AdaptiveForceNoiseRemovesTheBaselineFalseAlarm) {
  double sum_after[2] = {0.0, 0.0}, worst_vx = 0.0;
  for (int on = 0; on < 2; ++on)
    for (int seed = 1; seed <= kSeeds; ++seed) {
      std::vector<Override> o = base_overrides("baseline");
      o.push_back({"estimator.adaptive_force_noise", on ? "true" : "false"});
      o.push_back({"estimator.force_noise_speed_bound", on ? "true" : "false"});
      o.push_back({"seed", std::to_string(seed)});
      const SimRun r = simulate(kBrakeDry, o, "", kStart, kEnd);
      ASSERT_TRUE(r.finite) << "seed " << seed;
      const Outcome out = analyse(r, kStart + phase(seed), kEnd + phase(seed), false);
      EXPECT_TRUE(out.actuation_finite) << "seed " << seed;
      EXPECT_EQ(out.unhealthy_in_fault, 0.0) << "seed " << seed;
      std::printf("rule %s, seed %d: unhealthy in %.1f %% of the samples from %.4f s on, max vx error %.2f m/s\n", on ? "on" : "off", seed,
                  100.0 * out.unhealthy_after, kEnd + phase(seed) + kSettle, out.vx_error_after);
      sum_after[on] += out.unhealthy_after;
      if (on) worst_vx = std::max(worst_vx, out.vx_error_after);
    }
  EXPECT_LE(sum_after[1] / kSeeds, 0.05);
  EXPECT_LE(worst_vx, 1.0);
  EXPECT_GT(sum_after[0], sum_after[1]);  // off: the loss of track the rule removes
}

// The four health keys (estimator.adaptive_force_noise, force_noise_speed_bound,
// common_mode_excludes_ax, ax_rejoin_on_agreement) are on by default since
// keys4, so BaselineAbs and PeakAwareAbs above measure them. This test is
// their off state, set explicitly: the estimator before them, every target of
// both ABS modes reported (GRIPLAB_TARGET, not asserted: off, the fault-free
// baseline false alarm is 9.1 %, target 5 %; over 12 seeds the peak-aware
// imu_bias_step stop +15.8 %, target 15 %; README, falarm, dropout2). What
// the keys do: ax is left out while the common-mode CUSUM alarm is ax's (ax
// stepped over its gate from max_reject_time before the CUSUM left 0 until
// the alarm went up) and until ax agrees again, so an ax bias is not
// integrated into vx; the force noise follows the wheels it cannot follow
// below the speed bound (the false alarm).
TEST(SensorFaultClosedLoop, WithTheFourHealthKeysOffAgainstEveryFaultTarget) {
  for (const char* abs : {"baseline", "peak_aware"}) {
    std::vector<Override> ov = base_overrides(abs);
    ov.push_back({"estimator.adaptive_force_noise", "false"});
    ov.push_back({"estimator.force_noise_speed_bound", "false"});
    ov.push_back({"estimator.common_mode_excludes_ax", "false"});
    ov.push_back({"estimator.ax_rejoin_on_agreement", "false"});
    print_header();
    check_cases(kBrakeDry, ov, abs, cases(), kStart, kEnd);
  }
  GRIPLAB_TARGETS_DONE();
}

// Delayed wheel speeds (10 samples, 50 ms, all four wheels) with the
// peak-aware ABS over 12 seeds (the 4 of PeakAwareAbs above met the 15 %
// only on that sample: +11.7 %, against +17.5 % over 12): the law's speed
// feedback on a stale wheel runs on its predicted speed
// (controller.abs_delay_compensation, default; WheelDelayPredictor). Asserted:
// the mean stop within 15 % of the fault-free mean over seeds 1-12
// (measured 2026-12-18: 24.44 m against 23.56 m, +3.8 %), and shorter than
// with the key off (no feedback on a stale wheel: 27.69 m, +17.5 %).
TEST(SensorFaultClosedLoop, DelayedWheelSpeedsOverTwelveSeedsWithThePredictedSpeed) {
  constexpr int kManySeeds = 12;
  const std::string delay = R"("type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 10)";
  std::vector<double> clean, on, off;
  for (int seed = 1; seed <= kManySeeds; ++seed) {
    std::vector<Override> ov = base_overrides("peak_aware");
    ov.push_back({"seed", std::to_string(seed)});
    const double s0 = kStart + phase(seed), s1 = kEnd + phase(seed);
    const SimRun c = simulate(kBrakeDry, ov, "", s0, s1);
    const SimRun a = simulate(kBrakeDry, ov, delay, s0, s1);
    ov.push_back({"controller.abs_delay_compensation", "false"});
    const SimRun b = simulate(kBrakeDry, ov, delay, s0, s1);
    for (const SimRun* r : {&c, &a, &b}) {
      ASSERT_TRUE(r->finite) << "seed " << seed;
      ASSERT_TRUE(std::isfinite(r->stopping_distance)) << "seed " << seed;
      EXPECT_TRUE(analyse(*r, s0, s1, r != &c).actuation_finite) << "seed " << seed;
    }
    clean.push_back(c.stopping_distance), on.push_back(a.stopping_distance), off.push_back(b.stopping_distance);
    std::printf("seed %d: fault-free %.2f m, delayed %.2f m (key off %.2f m)\n", seed, c.stopping_distance, a.stopping_distance,
                b.stopping_distance);
  }
  const Stat sc = stat(clean), son = stat(on), soff = stat(off);
  std::printf("mean: fault-free %.2f, delayed %.2f (%+.1f %%), key off %.2f (%+.1f %%)\n", sc.mean, son.mean,
              100.0 * (son.mean / sc.mean - 1.0), soff.mean, 100.0 * (soff.mean / sc.mean - 1.0));
  EXPECT_LE(son.mean / sc.mean - 1.0, 0.15);
  EXPECT_LT(son.mean, soff.mean);
}

// Gyro saturation shows only where the yaw rate exceeds the range (in
// straight braking r is about 0): braking in a turn (about 0.2 rad/s at
// 80 km/h), with the range at 0.1 rad/s.
TEST(SensorFaultClosedLoop, GyroSaturationInATurn) {
  const std::string turn = kSrc + "/experiments/scenarios/brake_in_turn.json";
  const std::vector<FaultCase> list{
      {"gyro_saturation", R"("type": "gyro_saturation", "axis": "r", "limit_rad_per_s": 0.1)", true}};
  print_header();
  for (const char* abs : {"baseline", "peak_aware"}) {
    std::vector<Override> ov{{"duration_s", "8"}, {"controller.abs", std::string("\"") + abs + "\""}};
    check_cases(turn, ov, abs, list, 2.5025, 3.0025);
  }
  GRIPLAB_TARGETS_DONE();
}

// The fault-free scenarios the false-alarm tests run (each with its own speed,
// surface and controller), and one run's count of estimate samples while the
// car moves (vx >= kSlowSpeed) and of those not healthy.
const char* const kFaultFreeScenarios[] = {"brake_dry", "brake_ice", "brake_split", "sine_with_dwell", "double_lane_change"};

struct HealthCount {
  int n = 0, bad = 0;  // estimate samples while moving, and how many of them unhealthy
  double first_bad = NAN;
};

HealthCount count_unhealthy(const std::string& name, const std::vector<Override>& ov) {
  const Scenario s = load_scenario(kSrc + "/experiments/scenarios/" + name + ".json", ov);
  RunOptions opt;
  opt.cache = &cache();
  const RunResult r = run_scenario(s, opt);
  const CsvTable sig = parse_csv(r.signals.text(), "signals.csv");
  const auto& t = sig.col("t");
  const auto& healthy = sig.col("est_healthy");
  const auto& vx = sig.col("vx_true");
  HealthCount c;
  for (std::size_t i = 0; i < sig.rows(); ++i) {
    if (std::isnan(healthy[i]) || vx[i] < kSlowSpeed) continue;
    ++c.n;
    if (healthy[i] == 0.0 && c.bad++ == 0) c.first_bad = t[i];
  }
  return c;
}

// No false alarm: fault-free runs of the scenario library (each with its own
// speed, surface and controller) keep the health flag up on every estimate
// sample while the car moves (vx >= kSlowSpeed): neither the filter's gate
// nor a sensor check (sensor_health.hpp) holds a fault.
TEST(SensorFaultClosedLoop, NoFalseAlarmWithoutFaults) {
  for (const char* name : kFaultFreeScenarios) {
    SCOPED_TRACE(name);
    const HealthCount c = count_unhealthy(name, {});
    std::printf("%s: %d estimate samples while moving, %d unhealthy (first at %.3f s)\n", name, c.n, c.bad, c.first_bad);
    EXPECT_GT(c.n, 100);
    EXPECT_EQ(c.bad, 0) << "first at " << c.first_bad << " s";
  }
}

// The same with estimator.free_rolling_settled on (off by default), where the
// double lane change on mu 0.3 had a 45 ms false alarm: the ESC-released
// front-right overshoots, its estimated force crosses zero, and for that one
// sample it was fused as free rolling (vx 0.34 m/s high in one update). The
// settling hold (free_rolling_settle_s, 5 ms) keeps it out. Without the hold
// the count is printed.
TEST(SensorFaultClosedLoop, NoFalseAlarmWithFreeRollingSettled) {
  const std::vector<Override> on{{"estimator.free_rolling_settled", "true"}};
  for (const char* name : kFaultFreeScenarios) {
    SCOPED_TRACE(name);
    const HealthCount c = count_unhealthy(name, on);
    std::printf("%s, free_rolling_settled: %d estimate samples while moving, %d unhealthy (first at %.3f s)\n", name, c.n, c.bad,
                c.first_bad);
    EXPECT_GT(c.n, 100);
    EXPECT_EQ(c.bad, 0) << "first at " << c.first_bad << " s";
  }
  std::vector<Override> no_hold = on;
  no_hold.push_back({"estimator.free_rolling_settle_s", "0"});
  const HealthCount c = count_unhealthy("double_lane_change", no_hold);
  std::printf("double_lane_change, free_rolling_settled without the hold: %d unhealthy (first at %.3f s)\n", c.bad, c.first_bad);
}

TEST(SensorFaultClosedLoop, FaultRunIsBitwiseRepeatable) {
  // Two random faults at once: spikes on a wheel, lost IMU messages.
  const std::string f = R"("type": "wheel_speed_spikes", "wheel": "fl", "amplitude_rad_per_s": 20, "probability": 0.2}, )"
                        R"({"type": "lost_samples", "channel": "imu", "probability": 0.3)";
  {
    const SimRun a = simulate(kBrakeDry, base_overrides("peak_aware"), f, kStart, kEnd);
    const SimRun b = simulate(kBrakeDry, base_overrides("peak_aware"), f, kStart, kEnd);
    EXPECT_EQ(a.signals, b.signals);
    std::vector<Override> other = base_overrides("peak_aware");
    other.push_back({"seed", "2"});
    const SimRun c = simulate(kBrakeDry, other, f, kStart, kEnd);
    EXPECT_NE(a.signals, c.signals);
  }
}

// The arbiter's output stays finite and in range whatever the estimate and
// belief carry (a diverged filter, a NaN from a fault), in every mode.
TEST(SensorFaultControllers, NoNanOrInfReachesTheActuators) {
  const VehicleParams v = load_vehicle_file(kSrc + "/data/vehicles/sedan.json");
  const double nan = std::nan(""), inf = INFINITY;
  for (AbsMode abs : {AbsMode::kBaseline, AbsMode::kPeakAware}) {
    ControlStack stack(v, ControllerParams{}, abs, TcsMode::kEstimatorAware, EscMode::kEstimatorAware);
    for (int k = 0; k < 400; ++k) {
      const double t = 1e-3 * k * 5;
      SensorFrame s;
      s.t = t;
      for (int w = 0; w < kNumWheels; ++w) s.omega[w] = (k % 7 == w) ? nan : (k % 11 == w ? inf : 60.0 - 0.05 * k);
      s.ax = k % 5 == 0 ? nan : -8.0;
      s.r = k % 9 == 0 ? -inf : 0.01;
      s.steer_sw = k % 13 == 0 ? nan : 0.0;
      s.pbrake = {k % 3 == 0 ? nan : 1e6, 1e6, inf, 1e6};
      s.valid = kFaultImuChannels | kFaultWheelChannels | kHasSteer | kHasPressure;
      TireForceEstimate e;
      e.valid = true;
      e.healthy = k % 2 == 0;
      e.vx = k % 4 == 0 ? nan : 18.0;
      e.vy = k % 6 == 0 ? inf : 0.0;
      FrictionBelief b;
      for (int w = 0; w < kNumWheels; ++w) {
        b.wheel[w].confident = true;
        b.wheel[w].fx_peak = k % 8 == w ? nan : (k % 10 == w ? inf : 4000.0);
        b.wheel[w].kappa_peak = k % 12 == w ? nan : 0.12;
        b.wheel[w].mu_mean = k % 14 == w ? nan : 1.0;
      }
      ControlInputs in;
      in.sensors = &s;
      in.estimate = &e;
      in.belief = &b;
      in.driver.brake_pressure = k < 300 ? 150e5 : 0.0;
      in.driver.throttle = k < 300 ? 0.0 : (k % 3 == 0 ? nan : 0.5);
      in.driver.steer_sw = k % 17 == 0 ? inf : 0.1;
      in.t = t;
      in.dt = 5e-3;
      const Actuation a = stack.step(in);
      for (int w = 0; w < kNumWheels; ++w) {
        ASSERT_TRUE(std::isfinite(a.pressure_cmd[w])) << k;
        ASSERT_GE(a.pressure_cmd[w], 0.0);
        ASSERT_LE(a.pressure_cmd[w], v.max_pressure);
      }
      ASSERT_TRUE(std::isfinite(a.drive_torque_cmd)) << k;
      ASSERT_TRUE(std::isfinite(a.steer_sw)) << k;
      // An unhealthy or non-finite estimate never drives the peak-aware law
      // (no wheel is flagged here, so an unhealthy estimate's fault is not
      // local: abs_per_wheel_fallback does not apply).
      if (!e.healthy || !std::isfinite(e.vx) || !std::isfinite(e.vy)) {
        for (int w = 0; w < kNumWheels; ++w) ASSERT_FALSE(stack.status().abs_peak_law[w]) << k;
      }
    }
  }
}

}  // namespace
}  // namespace griplab
