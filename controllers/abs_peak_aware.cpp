#include "controllers/abs_peak_aware.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

PeakAwareAbs::PeakAwareAbs(const VehicleParams& v, const ControllerParams& p)
    : radius_(v.wheel_radius), inertia_(v.wheel_inertia), gain_(v.brake_gain), max_pressure_(v.max_pressure), p_(p) {}

double PeakAwareAbs::target_omega(const WheelInput& in) const {
  const double s_target = p_.abs_target_slip_fraction * in.kappa_peak;
  const double re = in.rolling_radius > 0.0 ? in.rolling_radius : radius_;
  return in.v_wx * (1.0 - s_target) / re;
}

double PeakAwareAbs::feedforward_torque(const WheelInput& in) const {
  const double s_target = p_.abs_target_slip_fraction * in.kappa_peak;
  return radius_ * in.fx_peak + inertia_ * (1.0 - s_target) * in.a_dec / radius_;
}

double PeakAwareAbs::torque_without_integral(const WheelInput& in) const {
  return feedforward_torque(in) + inertia_ * p_.abs_speed_gain * (in.omega - target_omega(in));
}

double PeakAwareAbs::step(int wheel, const WheelInput& in, WheelState* ws) const {
  const double gain = gain_[axle_of(wheel)];
  const double t_lim = p_.abs_integral_limit * radius_ * std::max(0.0, in.fx_peak);
  const double error = in.omega - target_omega(in);
  double torque = torque_without_integral(in) + ws->integral;
  double pressure = torque / gain;
  const bool limiting = pressure < in.demand;
  if (limiting) {
    ws->integral = std::clamp(ws->integral + inertia_ * p_.abs_integral_gain * error * in.dt, -t_lim, t_lim);
    torque = torque_without_integral(in) + ws->integral;
    pressure = torque / gain;
  } else {
    ws->integral = 0.0;  // the driver's demand rules: no history to carry
  }
  ws->limiting = limiting;
  if (!std::isfinite(pressure)) pressure = 0.0;
  return std::clamp(pressure, 0.0, max_pressure_);
}

void PeakAwareAbs::align(int wheel, const WheelInput& in, double p_applied, WheelState* ws) const {
  const double t_lim = p_.abs_integral_limit * radius_ * std::max(0.0, in.fx_peak);
  const double want = p_applied * gain_[axle_of(wheel)] - torque_without_integral(in);
  ws->integral = std::isfinite(want) ? std::clamp(want, -t_lim, t_lim) : 0.0;
}

}  // namespace griplab
