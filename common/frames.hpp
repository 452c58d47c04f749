// The signal frames that cross layer boundaries (DESIGN.md, "The loop").
// Plain value types, SI units, wheel arrays ordered fl, fr, rl, rr.
//
// Frames: vehicle frame ISO 8855 (x forward, y left, z up), origin at the
// sprung-mass CG projected on nothing: velocities are of the CG.
// Tire forces are in each wheel's own frame (x along the wheel heading in the
// road plane, y to its left, z up), forces *on the tire from the road*.
// Slip ratio kappa = (omega R_e - v_x) / |v_x| (negative when braking);
// slip angle alpha = atan(v_y / |v_x|) of the contact patch in the wheel frame
// (ISO-W: Fy < 0 for alpha > 0).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include "common/wheel.hpp"

namespace griplab {

// What the driver (or a driver model) asks for.
struct DriverCommand {
  double steer_sw = 0.0;        // steering-wheel angle, rad (positive left)
  double brake_pressure = 0.0;  // master-cylinder pressure demand, Pa
  double throttle = 0.0;        // 0..1 of the powertrain's maximum drive torque
};

// What goes to the plant's actuators.
struct Actuation {
  PerWheel<double> pressure_cmd{};  // wheel brake pressure command, Pa
  double drive_torque_cmd = 0.0;    // total torque at the driven axle's differential input, N m
  double steer_sw = 0.0;            // steering-wheel angle, rad
};

// Validity bits of a SensorFrame channel.
enum SensorBit : std::uint32_t {
  kHasAx = 1u << 0,
  kHasAy = 1u << 1,
  kHasR = 1u << 2,
  kHasP = 1u << 3,
  kHasOmegaFL = 1u << 4,  // kHasOmegaFL << w for wheel w
  kHasSteer = 1u << 8,
  kHasPressure = 1u << 9,
  kHasVx = 1u << 10,
  kHasVy = 1u << 11,
  kHasTierod = 1u << 12,
  kHasDriveTorque = 1u << 13,
};
inline constexpr std::uint32_t omega_bit(int wheel) { return kHasOmegaFL << wheel; }

// What the sensors give, at their own rates; `valid` says which channels carry
// a fresh, usable sample in this frame (a channel switched off never does).
struct SensorFrame {
  double t = 0.0;        // s
  double ax = 0.0;       // longitudinal specific force at the IMU, m/s^2
  double ay = 0.0;       // lateral specific force at the IMU, m/s^2
  double r = 0.0;        // yaw rate, rad/s
  double p = 0.0;        // roll rate, rad/s
  PerWheel<double> omega{};     // wheel angular speeds, rad/s
  double steer_sw = 0.0;        // steering-wheel angle, rad
  PerWheel<double> pbrake{};    // wheel brake pressures, Pa
  double vx = 0.0, vy = 0.0;    // ground-speed sensor at its mounting point, m/s
  PerAxle<double> tierod{};     // tie-rod forces left, right (front axle), N
  PerWheel<double> drive_torque{};  // drive torque at each wheel, N m
  std::uint32_t valid = 0;      // SensorBit mask
  // Measurement time of the sample of channel c (c the bit position of its
  // SensorBit: ax 0, ay 1, r 2, p 3, omega_W 4 + W), s: the time stamp (or
  // rolling counter) of its CAN message, by which a receiver tells a delayed
  // sample from a fresh one. A fresh sample has sample_t[c] == t; a delayed
  // one an earlier time. NaN: not stamped (a log without the columns, a frame
  // built by hand), taken as t. Meaningful only while the channel is valid.
  static constexpr int kStampedChannels = 8;
  std::array<double, kStampedChannels> sample_t{
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
      std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  bool has(std::uint32_t bit) const { return (valid & bit) != 0; }
  // Measurement time of channel c's sample (t when not stamped).
  double sample_time(int c) const { return std::isnan(sample_t[c]) ? t : sample_t[c]; }
  // How old channel c's sample is at t (0 for a fresh or unstamped sample), s.
  double sample_age(int c) const { return t - sample_time(c); }
};

// The plant's truth. Only metrics and, explicitly, an oracle see it.
struct TruthFrame {
  double t = 0.0;
  double x = 0.0, y = 0.0, psi = 0.0;  // CG position in the road frame, m; heading, rad
  double vx = 0.0, vy = 0.0;           // CG velocity in the vehicle frame, m/s
  double ax = 0.0, ay = 0.0;           // CG acceleration in the vehicle frame (no gravity), m/s^2
  double r = 0.0, p = 0.0, q = 0.0;    // yaw, roll, pitch rates, rad/s
  double phi = 0.0, theta = 0.0;       // roll, pitch angles, rad
  PerWheel<double> omega{};            // rad/s
  PerWheel<double> fx{}, fy{}, fz{}, mz{};  // wheel frame, N and N m
  PerWheel<double> kappa{}, alpha{};   // transient slips as the tire model used them
  PerWheel<double> mu{};               // road friction factor under each wheel
  PerWheel<double> stiffness_scale{};  // the road's slip-stiffness factor under each wheel
  PerWheel<double> steer{};            // road-wheel steer angles, rad
  PerWheel<double> pressure{};         // wheel brake pressures, Pa
  PerWheel<double> brake_torque{};     // applied brake torque capacity, N m
  PerWheel<double> drive_torque{};     // N m
  // Added by the plant (additive): vx, vy, ax, ay above are in the
  // yaw-aligned horizontal frame (ISO intermediate axes); p, q, r are the
  // body-frame angular velocity components.
  double z = 0.0, vz = 0.0, az = 0.0;  // CG height above the road, vertical velocity, acceleration (no gravity)
  double pdot = 0.0, qdot = 0.0, rdot = 0.0;  // body-frame angular accelerations, rad/s^2
  PerWheel<double> suspension_travel{};  // wheel centre up relative to the chassis, from static, m
  PerWheel<double> pad_friction{};       // pad friction factor (1 = nominal) of each brake
  double steer_sw = 0.0;                 // steering-wheel angle applied, rad
};

// Number of states of the 21-state estimator (seed): vx, vy, r, p, phi,
// omega x4, Fx x4, dFx x4, Fy_axle x2, dFy_axle x2.
inline constexpr int kEstimatorStates = 21;

// What the EKBF says about the tire forces and the motion.
struct TireForceEstimate {
  double t = 0.0;
  bool valid = false;    // false until the filter has started
  bool healthy = true;   // false while a channel group disagrees with the filter persistently
  // Per wheel: its speed channel has not been over the innovation gate for
  // the last 0.1 s (its force and slip are trustworthy enough to learn from).
  PerWheel<bool> wheel_consistent{true, true, true, true};
  // SensorBit mask of the stamped channels whose latest sample came stale
  // (SensorFrame::sample_t before the t of the frame that brought it: a
  // delayed message); cleared by the channel's next fresh sample. The
  // estimate is still built on them (not compensated): a consumer that
  // needs fresh speeds must not take them as such.
  std::uint32_t stale = 0;
  // Per wheel: held by its brake (its last speed reading was 0, below the
  // sensor's minimum, while its brake is applied). Its wheel equation no
  // longer ties its Fx to a measured wheel acceleration, so its own fx (and
  // fx_var) is not observable; the sum over the locked wheels is (the total
  // through ax, minus the rolling wheels'): fx_locked_sum, with its variance
  // from the covariance (cross terms included). 0 when no wheel is locked.
  PerWheel<bool> locked{};
  double fx_locked_sum = 0.0, fx_locked_sum_var = 0.0;
  double vx = 0.0, vy = 0.0, r = 0.0, p = 0.0, phi = 0.0;
  PerWheel<double> omega{};
  PerWheel<double> fx{};     // per-wheel longitudinal force, N
  PerAxle<double> fy_axle{}; // per-axle lateral force, N
  PerWheel<double> fy{};     // per-wheel lateral force by normal-load partition, N
  PerWheel<double> fz{};     // normal loads by static load transfer, N
  PerWheel<double> kappa{}, alpha{};
  PerAxle<double> mz_front{};  // aligning moment of fl, fr from tie rods (NaN when not measured)
  // Variances (diagonal of the propagated covariance) of the quantities above.
  double vx_var = 0.0, vy_var = 0.0;
  PerWheel<double> fx_var{}, fy_var{}, fz_var{}, kappa_var{}, alpha_var{};
  PerAxle<double> fy_axle_var{};
  Eigen::Matrix<double, kEstimatorStates, kEstimatorStates> P =
      Eigen::Matrix<double, kEstimatorStates, kEstimatorStates>::Zero();  // filter covariance
  double nis = 0.0;   // normalised innovation squared of the last update
  int nis_dof = 0;    // its degrees of freedom (measurements used)
};

// The Bayesian friction belief under one wheel.
struct WheelFriction {
  double mu_map = 1.0;      // maximum a posteriori road friction factor
  double mu_mean = 1.0;     // posterior mean
  double mu_lo = 0.0;       // 90 % credible interval
  double mu_hi = 2.0;
  double fx_peak = 0.0;     // peak longitudinal force at the current normal load, N
  double fy_peak = 0.0;     // peak lateral force, N
  double kappa_peak = 0.0;  // |slip ratio| of peak braking force (positive number)
  double alpha_peak = 0.0;  // |slip angle| of peak lateral force, rad
  bool confident = false;   // the interval is narrow enough to act on
};

struct FrictionBelief {
  double t = 0.0;
  PerWheel<WheelFriction> wheel{};
};

}  // namespace griplab
