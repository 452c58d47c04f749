#include "plant/actuators.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

double BrakeHydraulics::step(double p, double command, double dt) const {
  const double target = std::clamp(command, 0.0, v_.max_pressure);
  // Exact first-order step, then the modulator's rate limits.
  double rate = (target - p) * -std::expm1(-dt / v_.brake_lag) / dt;
  rate = std::clamp(rate, -v_.brake_dump_rate, v_.brake_build_rate);
  return std::clamp(p + rate * dt, 0.0, v_.max_pressure);
}

double BrakeHydraulics::pad_friction(double v) const {
  return std::max(0.2, 1.0 + v_.pad_friction_speed_slope * std::max(0.0, v - 10.0));
}

double BrakeHydraulics::torque(int wheel, double pressure, double v) const {
  return v_.brake_gain[axle_of(wheel)] * pressure * pad_friction(v);
}

PerAxle<double> ackermann_angles(double delta, double ackermann, double track, double L) {
  // tan d_left = L tan d / (L - A t/2 tan d): the inner wheel (left in a
  // left turn) steers more. Exact Ackermann for A = 1.
  const double tn = std::tan(delta), k = 0.5 * ackermann * track * tn;
  return {std::atan2(L * tn, L - k), std::atan2(L * tn, L + k)};
}

PerWheel<double> road_wheel_angles(const VehicleParams& v, double steer_sw, double phi, const PerAxle<double>& fy_axle) {
  const double delta = steer_sw / v.steering_ratio;
  PerAxle<double> front = ackermann_angles(delta, v.ackermann, v.track[kFront], v.wheelbase());
  PerWheel<double> d{};
  for (int w = 0; w < kNumWheels; ++w) {
    const int ax = axle_of(w);
    const double base = ax == kFront ? front[is_left(w) ? 0 : 1] : 0.0;
    d[w] = base + v.roll_steer[ax] * phi + v.compliance_steer[ax] * fy_axle[ax];
  }
  return d;
}

double engine_step(const VehicleParams& v, double torque, double command, double dt) {
  const double target = std::clamp(command, -v.max_drive_torque, v.max_drive_torque);
  return torque + (target - torque) * -std::expm1(-dt / v.engine_lag);
}

PerWheel<double> differential_split(const VehicleParams& v, double torque) {
  PerWheel<double> t{};
  switch (v.driven) {
    case DrivenAxle::kFront: t[kFL] = t[kFR] = 0.5 * torque; break;
    case DrivenAxle::kRear: t[kRL] = t[kRR] = 0.5 * torque; break;
    case DrivenAxle::kAll: t.fill(0.25 * torque); break;
  }
  return t;
}

}  // namespace griplab
