// Closed-loop braking under sensor faults (issue 9, item 5): for each fault
// type, a straight braking run on the plant with baseline and with peak-aware
// ABS. Asserted: the run completes, no NaN or Inf reaches an actuator, the
// fault_active column marks the window. Measured and stated as
// GRIPLAB_TARGETs (reported as skipped while not met): the estimator's health
// flag goes false while a detectable fault is active, the flag and the speed
// estimate are as good as in the fault-free run once it has cleared
// (recovery), and the stopping distance is within 15 % of the fault-free run.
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
// the car stops after about 3.2 s, so recovery is seen for 1.5 s.
constexpr double kStart = 1.0025, kEnd = 1.5025;  // between two 5 ms samples

struct FaultCase {
  const char* name;
  std::string fault;  // one element of sensors.faults, without the window
  bool detectable;    // the innovation test can see it (an invalid or missing sample it cannot)
};

std::vector<FaultCase> cases() {
  return {
      {"dropout", R"("type": "wheel_speed_dropout", "wheel": "fl")", false},
      {"dropout_zero", R"("type": "wheel_speed_dropout", "wheel": "fl", "output": "zero")", true},
      {"stuck", R"("type": "wheel_speed_stuck", "wheel": "fr")", true},
      {"spikes", R"("type": "wheel_speed_spikes", "wheel": "rl", "amplitude_rad_per_s": 20, "probability": 0.1)", true},
      {"imu_bias_step", R"("type": "imu_bias_step", "axis": "ax", "bias_mps2": 2.0)", true},
      {"lost_samples", R"("type": "lost_samples", "channel": "wheel_speed", "probability": 0.5)", false},
      {"delayed_samples", R"("type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 10)", true},
  };
}

std::vector<Override> base_overrides(const std::string& abs) {
  return {{"initial.speed_kph", "80"}, {"duration_s", "10"}, {"controller.abs", "\"" + abs + "\""}};
}

constexpr double kSettle = 0.3;     // s after the fault clears before the health flag is judged
constexpr double kRecover = 0.5;    // s after the fault clears before the speed estimate is judged
constexpr double kSlowSpeed = 3.0;  // m/s: below it the stop is near, nothing is judged

struct Outcome {
  bool finite = false;            // RunResult::finite: no NaN/Inf reached the plant
  bool actuation_finite = true;   // every logged pressure command finite and in range
  double stopping_distance = NAN; // NaN: did not stop
  double unhealthy_in_fault = 0;  // fraction of estimate samples flagged unhealthy in [start, end)
  double unhealthy_after = 0;     // ... in [end + kSettle, slow)
  double vx_error_after = 0;      // max |vx_est - vx_true| in [end + kRecover, slow), m/s
  int fault_rows = 0;             // rows with fault_active != 0
  bool fault_column_matches = true;
  std::string signals;
};

// A metric that does not apply (the car did not stop) is null.
double number_or_nan(const Json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : NAN;
}

Outcome run(const std::string& scenario, std::vector<Override> ov, const std::string& fault, double start, double end) {
  if (!fault.empty()) {
    char window[80];
    std::snprintf(window, sizeof window, R"(, "start_s": %.4f, "end_s": %.4f)", start, end);
    ov.push_back({"sensors.faults", "[{" + fault + window + "}]"});
  }
  const Scenario s = load_scenario(scenario, ov);
  const RunResult r = run_scenario(s);
  Outcome o;
  o.finite = r.finite;
  o.stopping_distance = number_or_nan(r.metrics, "stopping_distance_m");
  o.signals = r.signals.text();
  const CsvTable sig = parse_csv(o.signals, "signals.csv");
  const auto& t = sig.col("t");
  const auto& healthy = sig.col("est_healthy");
  const auto& vx = sig.col("vx_true");
  const auto& vx_est = sig.col("vx_est");
  const auto& fa = sig.col("fault_active");
  const double max_p = s.plant.vehicle.max_pressure;
  int n_in = 0, n_after = 0, bad_in = 0, bad_after = 0;
  for (std::size_t i = 0; i < sig.rows(); ++i) {
    for (const char* w : {"fl", "fr", "rl", "rr"}) {
      const double p = sig.col(std::string("pressure_cmd_") + w)[i];
      if (!std::isfinite(p) || p < 0.0 || p > max_p) o.actuation_finite = false;
    }
    const bool in = t[i] >= start && t[i] < end;
    if (fa[i] != 0.0) ++o.fault_rows;
    if (!fault.empty() && (fa[i] != 0.0) != in) o.fault_column_matches = false;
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

void print(const char* name, const std::string& abs, const Outcome& o, const Outcome& clean) {
  std::printf("| %-16s | %-10s | %7.2f | %+6.1f %% | %5.0f %% | %5.0f %% | %7.2f |\n", name, abs.c_str(), o.stopping_distance,
              100.0 * (o.stopping_distance / clean.stopping_distance - 1.0), 100.0 * o.unhealthy_in_fault,
              100.0 * o.unhealthy_after, o.vx_error_after);
}

// Runs every case on one scenario and controller, against its fault-free run.
void check_cases(const std::string& scenario, const std::vector<Override>& ov, const std::string& abs,
                 const std::vector<FaultCase>& list, double start, double end) {
  const Outcome clean = run(scenario, ov, "", start, end);
  ASSERT_TRUE(clean.finite);
  EXPECT_TRUE(clean.actuation_finite);
  EXPECT_EQ(clean.fault_rows, 0);
  print("fault-free", abs, clean, clean);
  // The health flag says something about a fault only if the fault-free run
  // is healthy while it brakes.
  GRIPLAB_TARGET(clean.unhealthy_in_fault <= 0.05, "fault-free (" << abs << "): estimator unhealthy in "
                                                                   << 100.0 * clean.unhealthy_in_fault << " % of the samples of the fault window");
  GRIPLAB_TARGET(std::isfinite(clean.stopping_distance), "fault-free (" << abs << "): did not stop");
  // Recovery is judged against the fault-free run, which should itself be
  // healthy and close to the true speed over the rest of the stop.
  GRIPLAB_TARGET(clean.unhealthy_after <= 0.05, "fault-free (" << abs << "): estimator unhealthy in " << 100.0 * clean.unhealthy_after
                                                                << " % of the samples from " << end + kSettle << " s on");
  GRIPLAB_TARGET(clean.vx_error_after <= 1.0, "fault-free (" << abs << "): |vx_est - vx| up to " << clean.vx_error_after
                                                              << " m/s from " << end + kRecover << " s on");
  for (const FaultCase& c : list) {
    SCOPED_TRACE(c.name);
    const Outcome o = run(scenario, ov, c.fault, start, end);
    print(c.name, abs, o, clean);
    EXPECT_TRUE(o.finite);
    EXPECT_TRUE(o.actuation_finite);
    EXPECT_TRUE(o.fault_column_matches);
    EXPECT_EQ(o.fault_rows, static_cast<int>(std::lround((end - start) * 200.0)));  // 200 Hz rows
    // Detection: the innovation test flags the fault more often than it
    // flags the fault-free run in the same window.
    if (c.detectable) {
      GRIPLAB_TARGET(o.unhealthy_in_fault > clean.unhealthy_in_fault,
                     c.name << " (" << abs << "): not flagged: unhealthy in " << 100.0 * o.unhealthy_in_fault
                            << " % of the fault window (fault-free " << 100.0 * clean.unhealthy_in_fault << " %)");
    }
    const double ratio = o.stopping_distance / clean.stopping_distance;
    GRIPLAB_TARGET(std::abs(ratio - 1.0) <= 0.15, c.name << " (" << abs << "): stopping distance " << o.stopping_distance
                                                         << " m vs fault-free " << clean.stopping_distance << " m");
    // Recovery: after the fault has cleared, the flag and the speed estimate
    // are as good as in the fault-free run.
    GRIPLAB_TARGET(o.unhealthy_after <= clean.unhealthy_after + 0.05,
                   c.name << " (" << abs << "): unhealthy in " << 100.0 * o.unhealthy_after << " % of the samples from " << kSettle
                          << " s after the fault cleared (fault-free " << 100.0 * clean.unhealthy_after << " %)");
    GRIPLAB_TARGET(o.vx_error_after <= std::max(1.0, 1.5 * clean.vx_error_after),
                   c.name << " (" << abs << "): |vx_est - vx| up to " << o.vx_error_after << " m/s from " << kRecover
                          << " s after the fault cleared (fault-free " << clean.vx_error_after << " m/s)");
  }
}

void check_abs(const std::string& abs) {
  std::printf("| fault | abs | stop m | vs fault-free | unhealthy in fault | unhealthy after | max vx error after, m/s |\n");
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

// Gyro saturation shows only where the yaw rate exceeds the range (in
// straight braking r is about 0): braking in a turn (about 0.2 rad/s at
// 80 km/h), with the range at 0.1 rad/s.
TEST(SensorFaultClosedLoop, GyroSaturationInATurn) {
  const std::string turn = kSrc + "/experiments/scenarios/brake_in_turn.json";
  const std::vector<FaultCase> list{
      {"gyro_saturation", R"("type": "gyro_saturation", "axis": "r", "limit_rad_per_s": 0.1)", true}};
  for (const char* abs : {"baseline", "peak_aware"}) {
    std::vector<Override> ov{{"duration_s", "8"}, {"controller.abs", std::string("\"") + abs + "\""}};
    check_cases(turn, ov, abs, list, 2.5025, 3.0025);
  }
  GRIPLAB_TARGETS_DONE();
}

TEST(SensorFaultClosedLoop, FaultRunIsBitwiseRepeatable) {
  // Two random faults at once: spikes on a wheel, lost IMU messages.
  const std::string f = R"("type": "wheel_speed_spikes", "wheel": "fl", "amplitude_rad_per_s": 20, "probability": 0.2}, )"
                        R"({"type": "lost_samples", "channel": "imu", "probability": 0.3)";
  {
    const Outcome a = run(kBrakeDry, base_overrides("peak_aware"), f, kStart, kEnd);
    const Outcome b = run(kBrakeDry, base_overrides("peak_aware"), f, kStart, kEnd);
    EXPECT_EQ(a.signals, b.signals);
    std::vector<Override> other = base_overrides("peak_aware");
    other.push_back({"seed", "2"});
    const Outcome c = run(kBrakeDry, other, f, kStart, kEnd);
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
      // An unhealthy or non-finite estimate never drives the peak-aware law.
      if (!e.healthy || !std::isfinite(e.vx) || !std::isfinite(e.vy)) {
        for (int w = 0; w < kNumWheels; ++w) ASSERT_FALSE(stack.status().abs_peak_law[w]) << k;
      }
    }
  }
}

}  // namespace
}  // namespace griplab
