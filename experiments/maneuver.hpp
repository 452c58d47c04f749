// Maneuvers and the driver models that perform them (DESIGN.md "drivers").
//
// A maneuver is a scenario's "maneuver" object; DriverModel turns it into a
// DriverCommand at each plant step. Open-loop profiles are piecewise-linear
// functions of time; the path follower is a preview (pure-pursuit) steering
// law on the truth position (a driver sees the road; controllers never see
// truth) with a PI speed loop on throttle. Angles in the file are
// steering-wheel degrees, pressures bar, speeds km/h; inside SI.
#pragma once

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"

namespace griplab {

// y(t) by linear interpolation between (t, y) knots, held beyond the ends.
class Profile {
 public:
  Profile() = default;
  explicit Profile(std::vector<std::pair<double, double>> knots);
  double operator()(double t) const;
  bool empty() const { return knots_.empty(); }
  // First time at which the profile exceeds `level` (NaN if never).
  double first_time_above(double level) const;

 private:
  std::vector<std::pair<double, double>> knots_;
};

enum class ManeuverType {
  kStraightBrake,     // pedal step (with ramp) at start_s, steering held straight
  kBrakeRamp,         // pressure ramp at rate_bar_per_s from start_s up to pressure_bar
  kBrakeInTurn,       // steady steer, then brake at start_s
  kRampSteer,         // constant speed, steering ramp at rate_deg_per_s from start_s to max_deg
  kSineWithDwell,     // FMVSS 126: coast, 0.7 Hz sine with 500 ms dwell at 3/4 cycle
  kSlowlyIncreasingSteer,  // FMVSS 126 characterisation: constant speed, 13.5 deg/s ramp
  kDoubleLaneChange,  // ISO 3888-2 with the path follower
  kAccelerate,        // throttle step at start_s (traction)
  kCruise,            // hold speed, no excitation
  kProfile,           // user-given piecewise-linear steer, pressure, throttle
  kReplay,            // a measured log's steering, brake pressure and speed (experiments/replay.hpp)
  kSlipSweep,         // pedal pressure regulates the measured slip of one axle along a slow ramp through the peak
};

struct Maneuver {
  ManeuverType type = ManeuverType::kStraightBrake;
  std::string type_name = "straight_brake";
  double start = 0.5;             // s
  double pressure = 150e5;        // Pa, pedal (master-cylinder) demand
  double ramp = 0.15;             // s to build the pedal pressure (straight_brake, brake_in_turn)
  double rate = 0.0;              // Pa/s (brake_ramp) or rad/s steering-wheel (ramp_steer)
  double steer = 0.0;             // steering-wheel angle, rad (brake_in_turn hold, ramp_steer max, sine amplitude)
  double amplitude_factor = 0.0;  // sine_with_dwell: amplitude as a multiple of delta_0.3g (0 = use steer)
  double frequency = 0.7;         // Hz (sine_with_dwell)
  double dwell = 0.5;             // s (sine_with_dwell)
  double throttle = 1.0;          // 0..1 (accelerate)
  double hold_speed = -1.0;       // m/s to hold with the speed loop (<0: the initial speed; 0: no speed loop)
  bool follow_lane = false;       // path follower holds y = 0 (split-friction braking)
  double lane_offset = 3.5;       // m: double lane change lateral offset (gate B centre)
  // Path follower's yaw-rate loop (see DriverModel::path_steer): the road-wheel
  // angle adds g * ((L + K_us v^2) / v) * (v kappa_aim - r), kappa_aim the
  // pure-pursuit arc's curvature, r the yaw rate the driver feels, K_us the
  // car's understeer gradient (DriverModel::set_understeer_gradient; 0: the
  // kinematic L / v). 0: pure pursuit alone.
  double driver_yaw_gain = 0.0;   // g, dimensionless [driver_yaw_gain]
  double driver_delay = 0.0;      // s: the command the driver applies is this old [driver_delay_s]
  double driver_lag = 0.0;        // s: first-order (neuromuscular) lag after the delay [driver_lag_s]
  double driver_steer_rate = 0.0; // rad/s steering wheel, largest rate (0: unlimited) [driver_steer_rate_deg_per_s]
  // The driver with the yaw-rate loop (driver_yaw_gain > 0) also corrects an
  // accumulated lane offset: an integral of the offset e = y - y_ref at the
  // car adds the curvature kappa_i to the aim, dkappa_i/dt = -(2 / ld^2) e / T_i,
  // with the pure-pursuit arc's own proportional gain 2 / ld^2 and the
  // integral time T_i = c ld / v, c this key (preview times). c = 2 makes the
  // kinematic follower's closed loop the third-order Butterworth
  // s^3 + 2a s^2 + 2a^2 s + a^3, a = v / ld (see DriverModel::path_steer).
  // 0 (the default): off. Ignored without the yaw-rate loop (pure pursuit is
  // unchanged). Off by default: with c = 2 every split run's lateral
  // deviation falls, but the largest yaw rate rises in 49 of 108 runs
  // (README, drv120).
  double driver_lane_integral = 0.0;  // c, preview times [driver_lane_integral_preview_times]
  Profile steer_profile, pressure_profile, throttle_profile;  // kProfile
  // kReplay: steer_profile and pressure_profile from the log, the speed loop follows speed_profile.
  Profile speed_profile;
  std::string replay_log, replay_mapping;  // absolute paths
  double replay_t_from = 0.0, replay_t_to = -1.0;  // s of the log (t_to < 0: to its end)
  double replay_initial_speed = -1.0;  // m/s, the log's first speed
  // kSlipSweep: the slip magnitude |kappa| of the swept wheels (the larger of
  // the axle's two, or of all four) follows slip_from + rate (t - start) up to
  // slip_to, then holds it, until the measured speed falls below
  // release_speed, where the pedal is released. rate here is 1/s. With
  // sweep_back the reference, having reached slip_to, ramps back down at the
  // same rate to slip_from and holds that (a triangle, symmetric in time
  // about its apex: an error of the estimates that drifts linearly in time
  // or speed, or lags the slip, has opposite effects on the two passes and
  // cancels to first order in a fit of both).
  int sweep_axle = 0;             // 0 front, 1 rear, 2 all four wheels
  double slip_from = 0.0, slip_to = 0.3;
  bool sweep_back = false;
  double release_speed = 5.0;     // m/s
  double loop_bandwidth = -1.0;   // rad/s, natural frequency of the slip loop (<0: 1 / (5 brake_lag))
};

Maneuver parse_maneuver(JsonObject& m);
// The slip sweep's reference |kappa| at tb = t - start_s >= 0 (kSlipSweep keys).
double sweep_reference_at(const Maneuver& m, double tb);
const char* maneuver_type_names();  // for messages and --help

// Reference lateral position of the ISO 3888-2 double lane change centre line at x (m),
// with `offset` the lateral offset of gate B's centre; smooth (cosine) transitions.
double iso3888_2_centerline(double x, double offset, double vehicle_width);

class DriverModel {
 public:
  DriverModel(const Maneuver& m, const VehicleParams& v, double initial_speed);
  // The command at time t; `truth` gives what a human driver perceives
  // (position, heading, speed). `sensors` is the latest value of each sensor
  // channel (what the test car's instrumentation reads); the slip sweep
  // measures slip from it alone (wheel speeds, ground speed, yaw rate) and
  // brakes nothing without a ground-speed reading.
  DriverCommand command(double t, double dt, const TruthFrame& truth, const SensorFrame* sensors = nullptr);
  // Slip sweep: the reference |kappa| and the measured |kappa| of the swept
  // wheels (the larger) at the last command; NaN before the sweep, after its
  // release and for the other maneuvers.
  double sweep_reference() const { return sweep_ref_; }
  double sweep_measured() const { return sweep_meas_; }
  // Time the brake pedal is first pressed (NaN when the maneuver does not brake).
  double brake_onset() const;
  // For sine with dwell: the end of the steering input (completion of steer), s (NaN otherwise).
  double steer_end() const;
  double steer_begin() const;
  // The lane-offset integral's curvature, 1/m (0 without it).
  double lane_integral_curvature() const { return kappa_i_; }
  // The car's understeer gradient K_us, rad s^2/m (steady-state road-wheel
  // steer = (L + K_us v^2) r / v), which the driver's yaw-rate loop uses as
  // his internal model of the car (0, the default: the kinematic L / v).
  void set_understeer_gradient(double k_us) { k_us_ = std::isfinite(k_us) ? k_us : 0.0; }

 private:
  double sine_with_dwell(double t) const;
  double path_steer(const TruthFrame& truth) const;
  // Advances the lane-offset integral (kappa_i_) by dt after a path_steer.
  void integrate_lane_offset(const TruthFrame& truth, double dt);
  double lane_reference(double x) const;
  double driver_output(double t, double steer, double dt);
  static constexpr double kDelayStep = 1e-3;  // s between samples of the delay line
  Maneuver m_;
  // Reaction delay line of the path follower (sized once, in the constructor).
  std::vector<std::pair<double, double>> delay_line_;  // (t, steer) at least 1 ms apart
  std::size_t delay_count_ = 0, delay_next_ = 0;
  double steer_applied_ = 0.0;
  bool steer_started_ = false;
  const VehicleParams* v_;
  double k_us_ = 0.0;
  double kappa_i_ = 0.0;  // 1/m, the lane-offset integral's curvature (driver_lane_integral)
  double target_speed_ = 0.0;
  double speed_integral_ = 0.0;
  DriverCommand slip_sweep(double t, double dt, const SensorFrame* sensors);
  double sweep_integral_ = 0.0;  // Pa, the PI loop's integral part
  bool sweep_released_ = false;
  double sweep_ref_, sweep_meas_;
};

}  // namespace griplab
