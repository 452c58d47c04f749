// Shared fixtures of the controller tests: the default vehicle and synthetic
// sensor frames (no plant).
#pragma once

#include <string>

#include "common/error.hpp"
#include "common/frames.hpp"
#include "common/json_io.hpp"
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

// Parses a `controller` object's text into *p; returns the InputError's
// message, or "" when the keys are accepted.
inline std::string parse_controller(const std::string& text, ControllerParams* p) {
  const Json j = parse_json_text(text, "s.json");
  JsonObject o(j, "s.json", "controller");
  try {
    parse_controller_keys(o, p);
  } catch (const InputError& e) {
    return std::string(e.what());
  }
  return std::string();
}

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

// The peak-aware law's inputs: a valid, healthy estimate at 20 m/s and a
// confident belief on every wheel (peak 4200 N front, 2900 N rear, at slip 0.11).
struct PeakCase {
  VehicleParams v = sedan();
  ControllerParams p;
  TireForceEstimate est;
  FrictionBelief bel;
  PeakCase() {
    est.valid = true;
    est.healthy = true;
    est.vx = 20.0;
    for (int w = 0; w < kNumWheels; ++w) {
      bel.wheel[w].confident = true;
      bel.wheel[w].fx_peak = axle_of(w) == kFront ? 4200.0 : 2900.0;
      bel.wheel[w].kappa_peak = 0.11;
    }
  }
  // The wheel speed at the law's target slip.
  double target_speed() const { return est.vx * (1.0 - p.abs_target_slip_fraction * 0.11); }
};

}  // namespace griplab::test
