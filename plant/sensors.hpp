// Sensor models of the plant: what an ESC sensor cluster gives.
//
// - IMU at the vehicle's imu_x/y/z point (body frame, from the CG): ax, ay are
//   specific force f = R^T (a_P - g) of that point in the body frame, with
//   a_P = a_CG + alpha x r + omega x (omega x r) (so gravity enters through
//   roll and pitch); r and p the body yaw and roll rates. Each channel:
//   y = quantise(x + b + n), b = b0 + random walk (b0 ~ N(bias, bias_sd^2),
//   db = bias_walk dW), n white with standard deviation noise_sd.
// - Wheel speeds: a tooth wheel of `teeth` teeth read by period measurement:
//   edge times are interpolated inside the plant step and quantised to the
//   timer resolution; a sample is 2 pi / teeth times the number of edges in
//   the window over their time span (the last edge of the previous window
//   opens the next); magnitude only; times (1 + noise); 0 below min speed or
//   when no edge has come for 2 pi / teeth / min speed. A window without a
//   complete period gives no sample (the channel is not valid in that frame:
//   the reading is not repeated as if it were new).
// - Steering-wheel angle, wheel brake pressures, drive torque per wheel:
//   value + offset + noise, quantised.
// - Optional ground-speed sensor: vx, vy of its mounting point (body x, y
//   directions in the road plane).
// - Optional tie-rod force sensors (Ray's white paper, eq. (1, 2)):
//   F_l = c_z Fz_fl + c_y Fy_fl + c_m Mz_fl, F_r likewise, plus noise.
// Every channel group has its own rate (default 200 Hz), sampled on the plant
// grid, and can be switched off. Noise streams are seeded from the scenario
// seed and the channel, so switching one channel off leaves the others' noise
// unchanged. Units SI (m/s^2, rad/s, rad, Pa, N, N m).
// Sensor faults (plant/sensor_faults.hpp, key `faults`) act on the frame last.
#pragma once

#include <cstdint>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "plant/sensor_faults.hpp"

namespace griplab {

// Noise of one scalar channel, in the channel's SI unit.
struct NoiseModel {
  bool enabled = true;
  double noise_sd = 0.0;   // white noise standard deviation per sample
  double bias = 0.0;       // mean of the initial bias (a fixed offset)
  double bias_sd = 0.0;    // standard deviation of the initial bias
  double bias_walk = 0.0;  // bias random walk, unit / sqrt(s)
  double quantum = 0.0;    // quantisation step (0 = none)
};

struct SensorConfig {
  struct Imu {
    bool enabled = true;
    double rate_hz = 200.0;
    NoiseModel ax{true, 0.05, 0.0, 0.02, 0.002, 0.005};    // m/s^2
    NoiseModel ay{true, 0.05, 0.0, 0.02, 0.002, 0.005};    // m/s^2
    NoiseModel r{true, 0.002, 0.0, 0.001, 1e-4, 1e-4};     // rad/s
    NoiseModel p{true, 0.002, 0.0, 0.001, 1e-4, 1e-4};     // rad/s
  } imu;
  struct WheelSpeed {
    bool enabled = true;
    double rate_hz = 200.0;
    int teeth = 48;
    double timer_resolution = 1e-6;  // s
    double noise_rel = 0.001;        // relative white noise of a reading
    double min_speed = 2.0;          // rad/s; reads 0 below
  } wheel_speed;
  struct Steer {
    bool enabled = true;
    double rate_hz = 200.0;
    NoiseModel noise{true, 0.001, 0.0, 0.0, 0.0, 0.0017};  // rad (0.1 deg steps)
  } steer;
  struct Pressure {
    bool enabled = true;
    double rate_hz = 200.0;
    NoiseModel noise{true, 0.2e5, 0.0, 0.0, 0.0, 0.1e5};   // Pa
  } pressure;
  struct DriveTorque {
    bool enabled = true;
    double rate_hz = 200.0;
    NoiseModel noise{true, 5.0, 0.0, 0.0, 0.0, 0.0};        // N m
  } drive_torque;
  struct GroundSpeed {
    bool enabled = false;
    double rate_hz = 200.0;
    double x = 0.0, y = 0.0, z = 0.0;                      // mounting point from the CG, m
    NoiseModel vx{true, 0.02, 0.0, 0.0, 0.0, 0.0};         // m/s
    NoiseModel vy{true, 0.02, 0.0, 0.0, 0.0, 0.0};         // m/s
  } ground_speed;
  struct Tierod {
    bool enabled = false;
    double rate_hz = 200.0;
    NoiseModel noise{true, 20.0, 0.0, 0.0, 0.0, 0.0};       // N
  } tierod;
  std::vector<SensorFault> faults;  // injected faults, in the order they apply
};

// Parses the scenario's "sensors" object (keys in README.md ("The truth plant")); unknown
// keys and bad values are InputErrors naming the key.
SensorConfig parse_sensor_config(JsonObject& sensors);

class SensorSuite {
 public:
  SensorSuite(const SensorConfig& config, const VehicleParams& vehicle, std::uint64_t seed);

  // Called every plant step with the truth after it (truth.t advancing by the
  // plant dt). Fills `out` (t, the fresh channels and their `valid` bits;
  // other channels are left as they were) and returns true if any channel
  // sampled now. No allocation.
  bool sample(const TruthFrame& truth, SensorFrame* out);

  const SensorConfig& config() const { return config_; }
  // Bit i set: config().faults[i] was active at the last sample() call.
  std::uint32_t faults_active() const { return faults_.active(); }

  struct NoiseState {
    double bias = 0.0;
    std::uint64_t rng[4] = {0, 0, 0, 0};  // xoshiro256** state
  };

 private:
  struct Group {
    double period = 0.0;     // s
    double next_t = 0.0;     // next sample time, s
    bool due(double t);      // advances next_t when t reached it
  };
  double noisy(const NoiseModel& m, NoiseState& s, double x, double dt_since);

  SensorConfig config_;
  VehicleParams vehicle_;
  Group imu_, wheel_, steer_, pressure_, drive_, ground_, tierod_;
  double last_t_ = 0.0;
  bool first_ = true;
  // Noise streams: ax, ay, r, p, steer, 4 pressures, 4 drive torques, vx, vy,
  // 2 tie rods, 4 wheel speeds.
  NoiseState ns_ax_, ns_ay_, ns_r_, ns_p_, ns_steer_, ns_vx_, ns_vy_;
  PerWheel<NoiseState> ns_press_{}, ns_drive_{}, ns_wheel_{};
  PerAxle<NoiseState> ns_tierod_{};
  double imu_last_t_ = 0.0, ground_last_t_ = 0.0;
  // Tooth wheels.
  struct ToothWheel {
    double angle = 0.0;        // rad, unwrapped |angle| travelled
    double next_edge = 0.0;    // rad of the next tooth edge
    double last_edge_t = -1.0; // s, quantised time of the last edge (< 0: none yet)
    double window_first_t = -1.0;
    int window_edges = 0;      // edges counted since window_first_t
    double last_reading = 0.0;
  };
  PerWheel<ToothWheel> tooth_{};
  SensorFaultInjector faults_;
};

}  // namespace griplab
