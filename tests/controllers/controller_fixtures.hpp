// Shared fixtures of the controller tests: the default vehicle and synthetic
// sensor frames (no plant).
#pragma once

#include <string>

#include "common/frames.hpp"
#include "common/vehicle_params.hpp"
#include "controllers/controller.hpp"

namespace griplab::test {

inline VehicleParams sedan() {
  return load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
}

// All four wheels at circumferential speeds v_w (m/s), IMU ax, yaw rate r.
inline SensorFrame frame(const VehicleParams& v, double t, const PerWheel<double>& v_wheel, double ax = 0.0,
                         double r = 0.0, double steer_sw = 0.0) {
  SensorFrame s;
  s.t = t;
  for (int w = 0; w < kNumWheels; ++w) s.omega[w] = v_wheel[w] / v.wheel_radius;
  s.ax = ax;
  s.r = r;
  s.steer_sw = steer_sw;
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | omega_bit(0) | omega_bit(1) | omega_bit(2) | omega_bit(3);
  return s;
}

inline PerWheel<double> all(double x) { return {x, x, x, x}; }

inline ControlInputs inputs(const SensorFrame* s, double t, double dt, double brake_pa, double throttle = 0.0,
                            double steer_sw = 0.0) {
  ControlInputs in;
  in.sensors = s;
  in.t = t;
  in.dt = dt;
  in.driver.brake_pressure = brake_pa;
  in.driver.throttle = throttle;
  in.driver.steer_sw = steer_sw;
  return in;
}

}  // namespace griplab::test
