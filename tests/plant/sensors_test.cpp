// Sensor models: closed forms of the specific force, tooth-wheel period
// measurement, rates, switches, and bitwise determinism per seed.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "common/units.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

void quiet(NoiseModel& m) { m = NoiseModel{m.enabled, 0, 0, 0, 0, 0}; }

SensorConfig noiseless() {
  SensorConfig c;
  quiet(c.imu.ax);
  quiet(c.imu.ay);
  quiet(c.imu.r);
  quiet(c.imu.p);
  quiet(c.steer.noise);
  quiet(c.pressure.noise);
  quiet(c.drive_torque.noise);
  quiet(c.ground_speed.vx);
  quiet(c.ground_speed.vy);
  quiet(c.tierod.noise);
  c.wheel_speed.noise_rel = 0.0;
  c.wheel_speed.timer_resolution = 0.0;
  c.ground_speed.enabled = true;
  c.tierod.enabled = true;
  return c;
}

TEST(Sensors, SpecificForceIncludesGravityThroughRollAndPitchAndLeverArm) {
  VehicleParams v = load_vehicle_file(kSedan);
  v.imu_x = 0.5;
  v.imu_y = -0.2;
  v.imu_z = 0.1;
  SensorSuite s(noiseless(), v, 1);
  TruthFrame t;
  t.phi = 0.05;
  t.theta = -0.03;
  t.ax = 1.5;
  t.ay = 2.0;
  t.r = 0.4;
  t.rdot = 0.7;
  SensorFrame f;
  ASSERT_TRUE(s.sample(t, &f));
  ASSERT_TRUE(f.has(kHasAx) && f.has(kHasAy));
  // f = Rx(phi)^T Ry(theta)^T (a - g) + alpha x r + omega x (omega x r), omega = (0, 0, r).
  const double g = kGravity;
  const double fx = std::cos(t.theta) * t.ax - std::sin(t.theta) * g - t.rdot * v.imu_y - t.r * t.r * v.imu_x;
  const double fy = std::cos(t.phi) * t.ay + std::sin(t.phi) * (std::sin(t.theta) * t.ax + std::cos(t.theta) * g) +
                    t.rdot * v.imu_x - t.r * t.r * v.imu_y;
  EXPECT_NEAR(f.ax, fx, 1e-12);
  EXPECT_NEAR(f.ay, fy, 1e-12);
  EXPECT_EQ(f.r, t.r);
}

TEST(Sensors, ToothWheelReadsOmegaAndZeroBelowMinimumSpeed) {
  const VehicleParams v = load_vehicle_file(kSedan);
  SensorConfig c = noiseless();
  c.wheel_speed.timer_resolution = 1e-6;
  SensorSuite s(c, v, 1);
  TruthFrame t;
  t.omega = {50.0, 10.0, 3.0, 1.0};  // rad/s; min speed 2 rad/s
  SensorFrame f;
  PerWheel<double> last{-1.0, -1.0, -1.0, -1.0};
  PerWheel<int> samples{};
  for (int i = 0; i <= 2000; ++i) {
    t.t = i * 1e-3;
    if (!s.sample(t, &f)) continue;
    for (int w = 0; w < kNumWheels; ++w)
      if (f.has(omega_bit(w))) last[w] = f.omega[w], ++samples[w];
  }
  // A new reading at 200 Hz where a tooth period (2 pi / 48 / omega) fits in
  // a 5 ms window (omega above 26 rad/s), else once per period: over 2 s,
  // 2 omega 48 / (2 pi) readings (153 at 10 rad/s, 46 at 3 rad/s).
  EXPECT_NEAR(samples[0], 401.0, 1.0);
  EXPECT_NEAR(samples[1], 2.0 * 10.0 * 48 / (2 * kPi), 2.0);
  EXPECT_NEAR(samples[2], 2.0 * 3.0 * 48 / (2 * kPi), 2.0);
  EXPECT_GT(samples[3], 0);  // below min speed: reads 0 (after the time-out)
  // Period measurement with 1 us timer quantisation: error below 1e-6 / (tooth period).
  EXPECT_NEAR(last[0], 50.0, 50.0 * 1e-6 / (2 * kPi / 48 / 50.0) * 2);
  EXPECT_NEAR(last[1], 10.0, 10.0 * 1e-6 / (2 * kPi / 48 / 10.0) * 2);
  EXPECT_NEAR(last[2], 3.0, 3.0 * 1e-6 / (2 * kPi / 48 / 3.0) * 2);
  EXPECT_EQ(last[3], 0.0);
}

TEST(Sensors, RatesAndSwitches) {
  const VehicleParams v = load_vehicle_file(kSedan);
  SensorConfig c;
  c.imu.rate_hz = 100.0;
  c.steer.enabled = false;
  c.imu.p.enabled = false;
  SensorSuite s(c, v, 3);
  TruthFrame t;
  SensorFrame f;
  int imu = 0, wheel = 0;
  for (int i = 1; i <= 1000; ++i) {
    t.t = i * 1e-3;
    s.sample(t, &f);
    EXPECT_FALSE(f.has(kHasSteer));
    EXPECT_FALSE(f.has(kHasP));
    EXPECT_FALSE(f.has(kHasVx));      // ground speed off by default
    EXPECT_FALSE(f.has(kHasTierod));  // tie rods off by default
    imu += f.has(kHasAx);
    wheel += f.has(omega_bit(kRR));
  }
  EXPECT_EQ(imu, 100);
  EXPECT_EQ(wheel, 200);
}

TEST(Sensors, TierodForceIsRaysEquation) {
  const VehicleParams v = load_vehicle_file(kSedan);
  SensorSuite s(noiseless(), v, 1);
  TruthFrame t;
  t.fz = {3000, 2800, 0, 0};
  t.fy = {500, 450, 0, 0};
  t.mz = {-20, -15, 0, 0};
  SensorFrame f;
  ASSERT_TRUE(s.sample(t, &f));
  ASSERT_TRUE(f.has(kHasTierod));
  EXPECT_NEAR(f.tierod[0], v.tierod_cz * 3000 + v.tierod_cy * 500 + v.tierod_cm * -20, 1e-9);
  EXPECT_NEAR(f.tierod[1], v.tierod_cz * 2800 + v.tierod_cy * 450 + v.tierod_cm * -15, 1e-9);
}

std::vector<SensorFrame> record(std::uint64_t seed, SensorConfig c) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(kSedan);
  pc.initial_speed = 20.0;
  VehiclePlant plant(pc);
  SensorSuite s(c, plant.vehicle(), seed);
  Actuation a;
  a.steer_sw = 0.6;
  a.pressure_cmd.fill(bar_to_pa(20.0));
  std::vector<SensorFrame> out;
  SensorFrame f;
  for (int i = 0; i < 1000; ++i) {
    plant.step(a);
    if (s.sample(plant.truth(), &f)) out.push_back(f);
  }
  return out;
}

bool same_bits(const SensorFrame& a, const SensorFrame& b) {
  auto eq = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
  bool ok = eq(a.t, b.t) && eq(a.ax, b.ax) && eq(a.ay, b.ay) && eq(a.r, b.r) && eq(a.p, b.p) && eq(a.steer_sw, b.steer_sw) &&
            eq(a.vx, b.vx) && eq(a.vy, b.vy) && a.valid == b.valid;
  for (int w = 0; w < kNumWheels; ++w) ok = ok && eq(a.omega[w], b.omega[w]) && eq(a.pbrake[w], b.pbrake[w]);
  return ok;
}

TEST(Sensors, SameSeedSameBitsOtherSeedOtherNoise) {
  SensorConfig c;
  c.ground_speed.enabled = true;
  const auto a = record(7, c), b = record(7, c), d = record(8, c);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), d.size());
  int differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(same_bits(a[i], b[i])) << "frame " << i;
    differ += a[i].ax != d[i].ax;
  }
  EXPECT_GT(differ, static_cast<int>(a.size()) / 2);
  // Switching a channel off leaves the other channels' noise as it was.
  SensorConfig c2 = c;
  c2.imu.ay.enabled = false;
  const auto e = record(7, c2);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].ax, e[i].ax);
}

TEST(Sensors, NoiseStatisticsMatchTheConfiguration) {
  const VehicleParams v = load_vehicle_file(kSedan);
  SensorConfig c = noiseless();
  c.imu.r.noise_sd = 0.01;
  c.imu.r.bias = 0.002;
  SensorSuite s(c, v, 11);
  TruthFrame t;
  SensorFrame f;
  double sum = 0, sum2 = 0;
  int n = 0;
  for (int i = 0; i < 200000; ++i) {
    t.t = i * 1e-3;
    if (s.sample(t, &f) && f.has(kHasR)) {
      sum += f.r;
      sum2 += f.r * f.r;
      ++n;
    }
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.002, 4 * 0.01 / std::sqrt(n));
  EXPECT_NEAR(sd, 0.01, 0.01 * 0.03);
}

TEST(Sensors, ParseSensorConfigKeysUnitsAndErrors) {
  Json j = Json::parse(R"({"imu": {"rate_hz": 100, "ax": {"noise_sd_mps2": 0.1}, "r": {"bias_walk_rad_per_s_per_sqrt_s": 1e-3}},
                           "wheel_speed": {"teeth": 60, "min_speed_rad_per_s": 1.0},
                           "pressure": {"noise_sd_bar": 0.5, "quantum_bar": 0.2},
                           "ground_speed": {"enabled": true, "x_m": 1.0, "vx": {"noise_sd_mps": 0.05}},
                           "tierod": {"enabled": true}})");
  JsonObject o(j, "scenario.json", "sensors");
  const SensorConfig c = parse_sensor_config(o);
  EXPECT_EQ(c.imu.rate_hz, 100.0);
  EXPECT_EQ(c.imu.ax.noise_sd, 0.1);
  EXPECT_EQ(c.imu.r.bias_walk, 1e-3);
  EXPECT_EQ(c.wheel_speed.teeth, 60);
  EXPECT_NEAR(c.pressure.noise.noise_sd, 0.5e5, 1e-9);
  EXPECT_NEAR(c.pressure.noise.quantum, 0.2e5, 1e-9);
  EXPECT_TRUE(c.ground_speed.enabled);
  EXPECT_EQ(c.ground_speed.x, 1.0);
  EXPECT_TRUE(c.tierod.enabled);

  for (const char* bad : {R"({"imu": {"rate": 100}})", R"({"imux": {}})", R"({"imu": {"ax": {"noise_sd": 0.1}}})",
                          R"({"wheel_speed": {"teeth": 0}})", R"({"steer": {"rate_hz": -5}})", R"({"pressure": {"noise_sd_Pa": 1}})"}) {
    Json jb = Json::parse(bad);
    JsonObject ob(jb, "scenario.json", "sensors");
    EXPECT_THROW(parse_sensor_config(ob), InputError) << bad;
  }
  try {
    Json jb = Json::parse(R"({"imu": {"ay": {"noise_sd_mps": 1}}})");
    JsonObject ob(jb, "s.json", "sensors");
    parse_sensor_config(ob);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("sensors.imu.ay.noise_sd_mps"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace griplab
