// Sensor fault injection: each fault's effect on the samples in closed form
// (a stuck reading stays at the last value before the fault, a dropout gives
// invalid samples, a delay shifts by exactly N samples, a bias step adds
// exactly b, saturation clips), the window edges, the spike and loss rates
// against binomial bounds, bitwise determinism per seed, the untouched
// channels and noise streams, the parser's errors naming the key, and no
// allocation per sample.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <map>
#include <cstdlib>
#include <new>
#include <cstring>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "plant/sensor_faults.hpp"
#include "plant/sensors.hpp"

#include "tests/allocation_counter.hpp"  // this program's global operator new counts calls

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

std::vector<SensorFault> parse(const std::string& text) {
  Json j = Json::parse(text);
  JsonObject o(j, "scenario.json", "sensors");
  return parse_sensor_config(o).faults;
}

std::string parse_error(const std::string& text) {
  try {
    parse(text);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// A frame of the IMU and wheel channels, all fresh, with value k + offset
// per channel (ax = k, ay = k + 100, ..., omega_rr = k + 700) at t = k dt.
SensorFrame synthetic(int k, double dt) {
  SensorFrame f;
  f.t = k * dt;
  f.ax = k, f.ay = k + 100.0, f.r = k + 200.0, f.p = k + 300.0;
  for (int w = 0; w < kNumWheels; ++w) f.omega[w] = k + 400.0 + 100.0 * w;
  f.valid = kFaultImuChannels | kFaultWheelChannels;
  return f;
}

// Noiseless sensors on a braking truth (wheel speeds falling linearly).
SensorConfig quiet_config() {
  SensorConfig c;
  for (NoiseModel* m : {&c.imu.ax, &c.imu.ay, &c.imu.r, &c.imu.p}) *m = NoiseModel{true, 0, 0, 0, 0, 0};
  c.wheel_speed.noise_rel = 0.0;
  c.wheel_speed.timer_resolution = 0.0;
  return c;
}

TruthFrame braking_truth(double t) {
  TruthFrame tr;
  tr.t = t;
  for (int w = 0; w < kNumWheels; ++w) tr.omega[w] = 80.0 - 10.0 * t + w;  // rad/s
  tr.ax = -8.0;
  tr.r = 0.1 * t;
  return tr;
}

// Wheel-speed samples (NaN: not valid) of wheel w over `seconds` at 1 kHz plant steps.
std::vector<std::pair<double, double>> wheel_samples(const SensorConfig& c, int w, double seconds, std::uint64_t seed = 1) {
  SensorSuite s(c, load_vehicle_file(kSedan), seed);
  std::vector<std::pair<double, double>> out;
  SensorFrame f;
  const int n = static_cast<int>(std::lround(seconds / 1e-3));
  for (int i = 0; i <= n; ++i) {
    const TruthFrame tr = braking_truth(i * 1e-3);
    if (!s.sample(tr, &f)) continue;
    // A sample time on the wheel group's grid: the channel was due.
    if (std::abs(std::remainder(tr.t, 1.0 / c.wheel_speed.rate_hz)) > 1e-9) continue;
    out.emplace_back(tr.t, f.has(omega_bit(w)) ? f.omega[w] : std::nan(""));
  }
  return out;
}

TEST(SensorFaults, ParsesEveryTypeWithItsKeysAndDefaults) {
  const auto f = parse(R"({"faults": [
    {"type": "wheel_speed_dropout", "wheel": "fl", "start_s": 1.0, "end_s": 1.5},
    {"type": "wheel_speed_dropout", "wheel": "rr", "output": "zero"},
    {"type": "wheel_speed_stuck", "wheel": "fr", "start_s": 2, "value_rad_per_s": 12.5},
    {"type": "wheel_speed_spikes", "wheel": "rl", "amplitude_rad_per_s": 20, "probability": 0.1},
    {"type": "imu_bias_step", "axis": "ax", "bias_mps2": 0.8},
    {"type": "imu_bias_step", "axis": "r", "bias_rad_per_s": -0.02},
    {"type": "gyro_saturation", "axis": "p", "limit_rad_per_s": 0.3},
    {"type": "lost_samples", "channel": "imu", "probability": 0.5},
    {"type": "delayed_samples", "channel": "omega_rr", "delay_samples": 4}]})");
  ASSERT_EQ(f.size(), 9u);
  EXPECT_EQ(f[0].type, SensorFaultType::kWheelSpeedDropout);
  EXPECT_EQ(f[0].channels, omega_bit(kFL));
  EXPECT_EQ(f[0].start, 1.0);
  EXPECT_EQ(f[0].end, 1.5);
  EXPECT_FALSE(f[0].output_zero);
  EXPECT_TRUE(f[1].output_zero);
  EXPECT_EQ(f[1].start, 0.0);
  EXPECT_TRUE(std::isinf(f[1].end));  // no end_s: never clears
  EXPECT_TRUE(f[2].has_value);
  EXPECT_EQ(f[2].value, 12.5);
  EXPECT_EQ(f[3].amplitude, 20.0);
  EXPECT_EQ(f[3].probability, 0.1);
  EXPECT_EQ(f[4].channels, static_cast<std::uint32_t>(kHasAx));
  EXPECT_EQ(f[4].bias, 0.8);
  EXPECT_EQ(f[5].channels, static_cast<std::uint32_t>(kHasR));
  EXPECT_EQ(f[5].bias, -0.02);
  EXPECT_EQ(f[6].limit, 0.3);
  EXPECT_EQ(f[7].channels, kFaultImuChannels);
  EXPECT_EQ(f[8].channels, omega_bit(kRR));
  EXPECT_EQ(f[8].delay_samples, 4);
  EXPECT_TRUE(parse("{}").empty());
}

TEST(SensorFaults, BadKeysAndValuesNameTheKey) {
  struct Case {
    const char* json;
    const char* key;
  };
  const Case cases[] = {
      {R"({"faults": {"type": "lost_samples"}})", "sensors.faults"},
      {R"({"faults": [{"type": "wheel_speed_dropout", "wheel": "fl", "strat_s": 1}]})", "sensors.faults[0].strat_s"},
      {R"({"faults": [{"type": "wheel_speed_stuck", "wheel": "fl", "amplitude_rad_per_s": 3}]})", "sensors.faults[0].amplitude_rad_per_s"},
      {R"({"faults": [{"type": "wheel_speed_dropout", "wheel": "front"}]})", "sensors.faults[0].wheel"},
      {R"({"faults": [{"type": "wheel_speed_dropout"}]})", "sensors.faults[0].wheel"},
      {R"({"faults": [{"wheel": "fl"}]})", "sensors.faults[0].type"},
      {R"({"faults": [{"type": "brake_fade"}]})", "sensors.faults[0].type"},
      {R"({"faults": [{}, {"type": "wheel_speed_dropout", "wheel": "fl", "start_s": 2, "end_s": 1}]})", "sensors.faults[0].type"},
      {R"({"faults": [{"type": "wheel_speed_dropout", "wheel": "fl", "start_s": 2, "end_s": 1}]})", "sensors.faults[0].end_s"},
      {R"({"faults": [{"type": "wheel_speed_dropout", "wheel": "fl", "start_s": -1}]})", "sensors.faults[0].start_s"},
      {R"({"faults": [{"type": "wheel_speed_dropout", "wheel": "fl", "output": "nan"}]})", "sensors.faults[0].output"},
      {R"({"faults": [{"type": "wheel_speed_spikes", "wheel": "fl", "probability": 0.1}]})", "sensors.faults[0].amplitude_rad_per_s"},
      {R"({"faults": [{"type": "wheel_speed_spikes", "wheel": "fl", "amplitude_rad_per_s": 5, "probability": 1.5}]})", "sensors.faults[0].probability"},
      {R"({"faults": [{"type": "imu_bias_step", "axis": "ax", "bias_rad_per_s": 0.1}]})", "sensors.faults[0].bias_mps2"},
      {R"({"faults": [{"type": "imu_bias_step", "axis": "q", "bias_rad_per_s": 0.1}]})", "sensors.faults[0].axis"},
      {R"({"faults": [{"type": "gyro_saturation", "axis": "ax", "limit_rad_per_s": 1}]})", "sensors.faults[0].axis"},
      {R"({"faults": [{"type": "gyro_saturation", "axis": "r", "limit_rad_per_s": 0}]})", "sensors.faults[0].limit_rad_per_s"},
      {R"({"faults": [{"type": "lost_samples", "channel": "omega_fx", "probability": 0.5}]})", "sensors.faults[0].channel"},
      {R"({"faults": [{"type": "delayed_samples", "channel": "ax"}]})", "sensors.faults[0].delay_samples"},
      {R"({"faults": [{"type": "delayed_samples", "channel": "ax", "delay_samples": 1000}]})", "sensors.faults[0].delay_samples"},
      {R"({"faults": [{"type": "delayed_samples", "channel": "ax", "delay_samples": 2.5}]})", "sensors.faults[0].delay_samples"},
  };
  for (const Case& c : cases) {
    const std::string e = parse_error(c.json);
    EXPECT_NE(e.find(c.key), std::string::npos) << c.json << " -> '" << e << "'";
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
}

TEST(SensorFaults, StuckWheelKeepsTheLastReadingBeforeTheFault) {
  SensorConfig c = quiet_config();
  SensorFault f;
  f.type = SensorFaultType::kWheelSpeedStuck;
  f.channels = omega_bit(kFR);
  f.start = 1.0025;  // window edges between samples (5 ms apart)
  f.end = 1.5025;
  c.faults = {f};
  const auto faulty = wheel_samples(c, kFR, 2.0);
  c.faults.clear();
  const auto clean = wheel_samples(c, kFR, 2.0);
  ASSERT_EQ(faulty.size(), clean.size());
  double before = std::nan("");
  int in_window = 0;
  std::size_t last_in = 0;
  for (std::size_t i = 0; i < clean.size(); ++i) {
    const double t = clean[i].first;
    if (t < f.start) {
      EXPECT_EQ(faulty[i].second, clean[i].second) << t;
      before = clean[i].second;
    } else if (t < f.end) {
      EXPECT_EQ(faulty[i].second, before) << t;  // stuck, and still flagged valid
      ++in_window;
      last_in = i;
    } else {
      EXPECT_EQ(faulty[i].second, clean[i].second) << t;  // recovered at once
    }
  }
  EXPECT_EQ(in_window, 100);  // 0.5 s at 200 Hz
  // The truth fell by 5 rad/s meanwhile, so stuck is not the same as clean.
  EXPECT_GT(before - clean[last_in].second, 4.9);
}

TEST(SensorFaults, DropoutGivesInvalidSamplesOnItsWheelOnly) {
  SensorConfig c = quiet_config();
  SensorFault f;
  f.type = SensorFaultType::kWheelSpeedDropout;
  f.channels = omega_bit(kRL);
  f.start = 0.5025;
  f.end = 0.8025;
  c.faults = {f};
  SensorSuite s(c, load_vehicle_file(kSedan), 3);
  SensorFrame fr;
  int invalid = 0, other_valid = 0;
  for (int i = 0; i <= 1000; ++i) {
    const TruthFrame tr = braking_truth(i * 1e-3);
    s.sample(tr, &fr);
    EXPECT_EQ(s.faults_active() == 1u, tr.t >= f.start && tr.t < f.end) << tr.t;
    if (!fr.has(omega_bit(kFL))) continue;  // not a wheel sample
    ++other_valid;
    EXPECT_TRUE(fr.has(omega_bit(kFR)) && fr.has(omega_bit(kRR)));
    const bool in = tr.t >= f.start && tr.t < f.end;
    EXPECT_EQ(fr.has(omega_bit(kRL)), !in) << tr.t;
    invalid += in;
  }
  EXPECT_EQ(other_valid, 201);
  EXPECT_EQ(invalid, 60);

  // "output": "zero": a valid sample reading 0.
  c.faults[0].output_zero = true;
  const auto z = wheel_samples(c, kRL, 1.0);
  for (const auto& [t, y] : z) {
    if (t >= f.start && t < f.end) { EXPECT_EQ(y, 0.0) << t; }
    else if (t > 0.1) { EXPECT_GT(y, 60.0) << t; }
  }
}

TEST(SensorFaults, DelayShiftsByExactlyNSamplesOfTheChannel) {
  SensorFault f;
  f.type = SensorFaultType::kDelayedSamples;
  f.channels = kHasAy | omega_bit(kFL);
  f.start = 0.0975;  // k = 20 at dt = 5 ms
  f.end = 0.1975;    // k = 40
  f.delay_samples = 3;
  SensorFaultInjector inj({f}, 9);
  const double dt = 0.005;
  for (int k = 0; k < 60; ++k) {
    SensorFrame s = synthetic(k, dt);
    const SensorFrame clean = s;
    inj.apply(&s);
    const bool in = k >= 20 && k < 40;
    EXPECT_EQ(s.valid, clean.valid);
    EXPECT_EQ(s.ay, in ? clean.ay - 3.0 : clean.ay) << k;
    EXPECT_EQ(s.omega[kFL], in ? clean.omega[kFL] - 3.0 : clean.omega[kFL]) << k;
    EXPECT_EQ(s.ax, clean.ax);
    EXPECT_EQ(s.omega[kFR], clean.omega[kFR]);
    // The delayed sample keeps its own measurement time (its message's time
    // stamp): 3 samples before the frame's; the others are stamped now.
    EXPECT_EQ(s.sample_time(1), in ? (k - 3) * dt : s.t) << k;
    EXPECT_EQ(s.sample_time(4 + kFL), in ? (k - 3) * dt : s.t) << k;
    EXPECT_EQ(s.sample_age(4 + kFL) > 0.0, in) << k;
    EXPECT_EQ(s.sample_time(0), s.t);
    EXPECT_EQ(s.sample_time(4 + kFR), s.t);
  }
  // Frames in which the channel is not fresh do not count as samples.
  SensorFaultInjector inj2({f}, 9);
  int fed = 0;
  for (int k = 0; k < 60; ++k) {
    SensorFrame s = synthetic(k, dt);
    if (k % 2 == 1) s.valid &= ~kHasAy;  // ay at half the rate
    const double y = s.ay;
    inj2.apply(&s);
    if (!(s.valid & kHasAy) && k % 2 == 1) continue;
    ++fed;
    if (k >= 20 && k < 40) { EXPECT_EQ(s.ay, y - 6.0) << k; }  // 3 samples of ay = 6 frames
  }
  EXPECT_EQ(fed, 30);
  // A delay longer than the history at the fault's start: no sample yet.
  f.start = 0.0;
  SensorFaultInjector inj3({f}, 9);
  for (int k = 0; k < 5; ++k) {
    SensorFrame s = synthetic(k, dt);
    inj3.apply(&s);
    EXPECT_EQ(s.has(kHasAy), k >= 3) << k;
    if (k >= 3) { EXPECT_EQ(s.ay, synthetic(k - 3, dt).ay); }
  }
}

TEST(SensorFaults, BiasStepAndSaturationInClosedForm) {
  SensorFault bias;
  bias.type = SensorFaultType::kImuBiasStep;
  bias.channels = kHasR;
  bias.start = 0.0475;  // k = 10
  bias.end = 0.0975;    // k = 20
  bias.bias = 0.25;
  SensorFault sat;
  sat.type = SensorFaultType::kGyroSaturation;
  sat.channels = kHasP;
  sat.limit = 310.0;  // p = k + 300: clips from k = 10 on
  SensorFaultInjector inj({bias, sat}, 1);
  for (int k = 0; k < 40; ++k) {
    SensorFrame s = synthetic(k, 0.005);
    const SensorFrame clean = s;
    inj.apply(&s);
    const bool in = k >= 10 && k < 20;
    EXPECT_EQ(s.r, in ? clean.r + 0.25 : clean.r) << k;
    EXPECT_EQ(s.p, std::min(clean.p, 310.0)) << k;
    EXPECT_EQ(inj.active(), in ? 3u : 2u) << k;
    EXPECT_EQ(s.valid, clean.valid);
    EXPECT_EQ(s.ax, clean.ax);
  }
  // Saturation clips both signs.
  sat.channels = kHasR;
  sat.limit = 0.5;
  SensorFaultInjector neg({sat}, 1);
  SensorFrame s = synthetic(0, 0.005);
  s.r = -3.0;
  neg.apply(&s);
  EXPECT_EQ(s.r, -0.5);
}

TEST(SensorFaults, SpikeAndLossRatesAgreeWithTheirProbability) {
  SensorFault spikes;
  spikes.type = SensorFaultType::kWheelSpeedSpikes;
  spikes.channels = omega_bit(kRR);
  spikes.amplitude = 30.0;
  spikes.probability = 0.2;
  SensorFault lost;
  lost.type = SensorFaultType::kLostSamples;
  lost.channels = kFaultImuChannels;
  lost.probability = 0.3;
  SensorFaultInjector inj({spikes, lost}, 42);
  const int n = 20000;
  int n_spike = 0, n_up = 0, n_lost = 0;
  for (int k = 0; k < n; ++k) {
    SensorFrame s = synthetic(k, 0.005);
    const SensorFrame clean = s;
    inj.apply(&s);
    const double d = s.omega[kRR] - clean.omega[kRR];
    if (d != 0.0) {
      ++n_spike;
      n_up += d > 0.0;
      EXPECT_EQ(std::abs(d), 30.0) << k;
    }
    // A lost message takes all of its channels; the wheels stay.
    const std::uint32_t imu = s.valid & kFaultImuChannels;
    EXPECT_TRUE(imu == 0 || imu == kFaultImuChannels) << k;
    n_lost += imu == 0;
    EXPECT_EQ(s.valid & kFaultWheelChannels, kFaultWheelChannels);
  }
  // Binomial: 5 standard deviations.
  auto within = [&](int count, double p) { return std::abs(count - n * p) < 5.0 * std::sqrt(n * p * (1 - p)); };
  EXPECT_TRUE(within(n_spike, 0.2)) << n_spike;
  EXPECT_TRUE(within(n_lost, 0.3)) << n_lost;
  EXPECT_LT(std::abs(n_up - 0.5 * n_spike), 5.0 * std::sqrt(0.25 * n_spike)) << n_up << " of " << n_spike;

  // A spike never makes a wheel speed negative.
  SensorFaultInjector low({spikes}, 42);
  for (int k = 0; k < 200; ++k) {
    SensorFrame s = synthetic(k, 0.005);
    s.omega[kRR] = 5.0;
    low.apply(&s);
    EXPECT_GE(s.omega[kRR], 0.0);
  }
}

TEST(SensorFaults, TheSuiteStampsEverySampleAndADelayedOneWithItsOwnTime) {
  const SensorConfig clean_c = quiet_config();
  SensorConfig c = clean_c;
  c.faults = parse(R"({"faults": [
    {"type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 4, "start_s": 0.2025, "end_s": 0.4025}]})");
  const VehicleParams v = load_vehicle_file(kSedan);
  SensorSuite s(c, v, 3), clean(clean_c, v, 3);
  SensorFrame f, g;
  int delayed = 0, fresh = 0;
  std::map<double, double> fl;  // clean fl readings by their time
  for (int i = 0; i <= 600; ++i) {
    const TruthFrame tr = braking_truth(i * 1e-3);
    if (clean.sample(tr, &g) && g.has(omega_bit(kFL))) fl[g.t] = g.omega[kFL];
    if (!s.sample(tr, &f)) continue;
    for (int ch = 0; ch < 4; ++ch)
      if (f.has(1u << ch)) { EXPECT_EQ(f.sample_time(ch), f.t) << ch; }
    if (!f.has(omega_bit(kFL))) continue;
    const bool in = f.t >= 0.2025 && f.t < 0.4025;
    const double tau = f.sample_time(4 + kFL);
    if (in) {
      // 4 wheel samples (one every 5 ms at 80 rad/s) before: the value and
      // the time stamp of that sample.
      EXPECT_NEAR(tau, f.t - 0.020, 1e-12) << f.t;
      ASSERT_EQ(fl.count(tau), 1u) << f.t;
      EXPECT_EQ(f.omega[kFL], fl[tau]) << f.t;
      ++delayed;
    } else {
      EXPECT_EQ(tau, f.t);
      EXPECT_EQ(f.omega[kFL], fl[f.t]) << f.t;
      ++fresh;
    }
    for (int w = 1; w < kNumWheels; ++w) EXPECT_EQ(f.sample_time(4 + w), tau);
  }
  EXPECT_EQ(delayed, 40);
  EXPECT_GT(fresh, 70);
}

TEST(SensorFaults, SameSeedSameOutputAndOtherChannelsUntouched) {
  SensorConfig c;  // default noise on every channel
  c.faults = parse(R"({"faults": [
    {"type": "wheel_speed_spikes", "wheel": "fl", "amplitude_rad_per_s": 10, "probability": 0.3, "start_s": 0.2},
    {"type": "lost_samples", "channel": "wheel_speed", "probability": 0.2, "start_s": 0.4},
    {"type": "imu_bias_step", "axis": "ay", "bias_mps2": 0.5, "start_s": 0.3025, "end_s": 0.6025}]})");
  const VehicleParams v = load_vehicle_file(kSedan);
  auto record = [&](const SensorConfig& cfg, std::uint64_t seed) {
    SensorSuite s(cfg, v, seed);
    std::vector<SensorFrame> out;
    SensorFrame f;
    for (int i = 0; i <= 1000; ++i) {
      if (s.sample(braking_truth(i * 1e-3), &f)) out.push_back(f);
    }
    return out;
  };
  const auto a = record(c, 5), b = record(c, 5), other = record(c, 6);
  ASSERT_EQ(a.size(), b.size());
  bool differs = false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].valid, b[i].valid);
    for (int w = 0; w < kNumWheels; ++w) EXPECT_EQ(std::memcmp(&a[i].omega[w], &b[i].omega[w], sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(&a[i].ay, &b[i].ay, sizeof(double)), 0);
    if (i < other.size()) differs = differs || a[i].valid != other[i].valid || a[i].omega[kFL] != other[i].omega[kFL];
  }
  EXPECT_TRUE(differs);  // another seed draws other spikes and losses

  // Without the faults: the channels they do not touch, and the noise of the
  // ones they do outside their windows, are bitwise the same.
  SensorConfig clean_cfg = c;
  clean_cfg.faults.clear();
  const auto clean = record(clean_cfg, 5);
  ASSERT_EQ(clean.size(), a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double t = a[i].t;
    EXPECT_EQ(a[i].ax, clean[i].ax);
    EXPECT_EQ(a[i].r, clean[i].r);
    EXPECT_EQ(a[i].pbrake[kFL], clean[i].pbrake[kFL]);
    if (t < 0.2 && clean[i].has(omega_bit(kFL))) { EXPECT_EQ(a[i].omega[kFL], clean[i].omega[kFL]) << t; }
    if (a[i].has(omega_bit(kFR))) { EXPECT_EQ(a[i].omega[kFR], clean[i].omega[kFR]) << t; }
    if (t < 0.3025 || t >= 0.6025) { EXPECT_EQ(a[i].ay, clean[i].ay) << t; }
    else if (clean[i].has(kHasAy)) { EXPECT_NEAR(a[i].ay - clean[i].ay, 0.5, 1e-12) << t; }
  }
}

TEST(SensorFaults, SamplingWithEveryFaultDoesNotAllocate) {
  SensorConfig c;
  c.faults = parse(R"({"faults": [
    {"type": "wheel_speed_dropout", "wheel": "fl", "start_s": 0.1, "end_s": 0.5},
    {"type": "wheel_speed_stuck", "wheel": "fr", "start_s": 0.2},
    {"type": "wheel_speed_spikes", "wheel": "rl", "amplitude_rad_per_s": 5, "probability": 0.5},
    {"type": "imu_bias_step", "axis": "ay", "bias_mps2": 0.5},
    {"type": "gyro_saturation", "axis": "r", "limit_rad_per_s": 0.05},
    {"type": "lost_samples", "channel": "imu", "probability": 0.2},
    {"type": "delayed_samples", "channel": "wheel_speed", "delay_samples": 7}]})");
  SensorSuite s(c, load_vehicle_file(kSedan), 1);
  SensorFrame f;
  int sampled = 0;
  const long before = test::allocations();
  for (int i = 0; i <= 2000; ++i) sampled += s.sample(braking_truth(i * 1e-3), &f);
  EXPECT_EQ(test::allocations() - before, 0);
  EXPECT_EQ(sampled, 401);
  EXPECT_EQ(s.faults_active(), 0x7Eu);  // all but the dropout (ended at 0.5 s)
}

}  // namespace
}  // namespace griplab
