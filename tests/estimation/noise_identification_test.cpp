// Sensor-noise identification on synthetic logs: known white noise on smooth
// signals with a manoeuvre around a steady segment.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "estimation/noise_identification.hpp"

namespace griplab {
namespace {

// 200 Hz, 6 s: strong manoeuvre for t < 2 and t > 4, steady cruise between.
std::vector<SensorFrame> synthetic(double sd_acc, double sd_rate, double sd_omega, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<SensorFrame> f;
  for (int k = 0; k < 1200; ++k) {
    SensorFrame s;
    s.t = k * 0.005;
    const bool steady = s.t >= 2.0 && s.t < 4.0;
    const double m = steady ? 0.0 : 1.0;
    s.ax = -0.3 + m * 6.0 * std::sin(9.0 * s.t) + sd_acc * n(rng);
    s.ay = 0.1 + 0.05 * s.t + m * 5.0 * std::sin(11.0 * s.t) + sd_acc * n(rng);
    s.r = 0.01 + m * 0.5 * std::sin(8.0 * s.t) + sd_rate * n(rng);
    s.p = m * 0.2 * std::sin(13.0 * s.t) + sd_rate * n(rng);
    for (int w = 0; w < 4; ++w) s.omega[w] = 80.0 + m * 20.0 * std::sin(10.0 * s.t + w) + sd_omega * n(rng);
    s.valid = kHasAx | kHasAy | kHasR | kHasP | 0xF0u;
    // The accelerometer samples every other frame: the estimate uses fresh samples only.
    if (k % 2) s.valid &= ~(kHasAx | kHasAy);
    f.push_back(s);
  }
  return f;
}

TEST(NoiseIdentification, SensorSigmasFromSteadySegment) {
  for (const auto& [acc, rate, om] : {std::tuple{0.05, 0.002, 0.1}, std::tuple{0.3, 0.02, 0.5}}) {
    const auto f = synthetic(acc, rate, om, 3);
    const SensorNoiseEstimate e = identify_sensor_noise(f, 1.0, 0.3);
    EXPECT_GE(e.t_from, 2.0 - 1e-9);
    EXPECT_LE(e.t_to, 4.0);
    // 100 (accelerometer) to 200 second differences: MAD standard error ~10 %; 25 % bound.
    EXPECT_NEAR(e.sigma_ax, acc, 0.25 * acc);
    EXPECT_NEAR(e.sigma_ay, acc, 0.25 * acc);
    EXPECT_NEAR(e.sigma_r, rate, 0.2 * rate);
    EXPECT_NEAR(e.sigma_p, rate, 0.2 * rate);
    EXPECT_NEAR(e.sigma_omega, om, 0.1 * om);  // four wheels pooled
    EXPECT_NEAR(e.mean_speed, 80.0 * 0.3, 0.1);
    EXPECT_TRUE(std::isnan(e.sigma_vx));  // no ground-speed sensor
  }
}

TEST(NoiseIdentification, AbsentChannelsKeepTheirDefaults) {
  auto f = synthetic(0.05, 0.002, 0.1, 5);
  for (auto& s : f) s.valid &= ~kHasP;
  EstimatorParams p;
  NoiseIdentOptions opt;
  opt.process_noise = false;
  const NoiseIdentResult r = identify_noise(f, p, opt);
  const Json j = r.noise_file();
  EXPECT_FALSE(j.contains("sigma_p_radps"));
  EXPECT_TRUE(j.contains("sigma_ax_mps2"));
  EXPECT_FALSE(r.notes.empty());
}

}  // namespace
}  // namespace griplab
