// Actuator models of the plant (issue 3, item 4). Units SI.
//
// BrakeHydraulics (per wheel): an ABS modulator between the pressure command
// and the wheel cylinder, dp/dt = (p_cmd - p) / brake_lag, clamped to
// [-brake_dump_rate, +brake_build_rate], p_cmd clamped to [0, max_pressure].
// Brake torque capacity T = brake_gain[axle] p mu_pad(v) with the pad
// friction factor mu_pad = max(0.2, 1 + pad_friction_speed_slope max(0, v - 10))
// over the rubbing speed v = |omega| R (the estimator assumes mu_pad = 1).
// Steering: road-wheel angle delta = steer_sw / steering_ratio; front wheels
// by Ackermann geometry with factor A (cot d_outer - cot d_inner = A t / L),
// plus roll steer (rad per rad of body roll) and compliance steer (rad per N
// of axle lateral force) on each axle.
// Powertrain: engine torque T' = (T_cmd - T) / engine_lag, T_cmd clamped to
// +-max_drive_torque, through an open differential (equal torque to each
// driven wheel; with all-wheel drive, T/4 to each wheel).
#pragma once

#include "common/vehicle_params.hpp"

namespace griplab {

class BrakeHydraulics {
 public:
  explicit BrakeHydraulics(const VehicleParams& v) : v_(v) {}
  // Advances one wheel's pressure by dt towards the command; returns it.
  double step(double pressure, double command, double dt) const;
  // Pad friction factor at a rubbing speed (m/s).
  double pad_friction(double rubbing_speed) const;
  double torque(int wheel, double pressure, double rubbing_speed) const;

 private:
  const VehicleParams& v_;
};

// Front road-wheel angles (left, right) of a rack angle delta (rad) by
// Ackermann geometry with factor `ackermann` (0: parallel steer).
PerAxle<double> ackermann_angles(double delta, double ackermann, double track, double wheelbase);

// Road-wheel steer angles of all four wheels: steering-wheel angle, body roll
// angle phi (rad, ISO: positive right side down), axle lateral forces (N).
PerWheel<double> road_wheel_angles(const VehicleParams& v, double steer_sw, double phi, const PerAxle<double>& fy_axle);

// Engine torque after one step of lag; per-wheel split of a torque.
double engine_step(const VehicleParams& v, double torque, double command, double dt);
PerWheel<double> differential_split(const VehicleParams& v, double torque);

}  // namespace griplab
