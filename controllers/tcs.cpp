#include "controllers/tcs.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

Tcs::Tcs(const VehicleParams& v, const ControllerParams& p)
    : radius_(v.wheel_radius),
      inertia_(v.wheel_inertia),
      gain_(v.brake_gain),
      max_pressure_(v.max_pressure),
      all_wheel_(v.driven == DrivenAxle::kAll),
      p_(p) {
  for (int w = 0; w < kNumWheels; ++w) {
    const bool front = axle_of(w) == kFront;
    switch (v.driven) {
      case DrivenAxle::kFront: share_[w] = front ? 0.5 : 0.0; break;
      case DrivenAxle::kRear: share_[w] = front ? 0.0 : 0.5; break;
      case DrivenAxle::kAll: share_[w] = 0.25; break;
    }
  }
}

double Tcs::reference_speed(const PerWheel<double>& v_wheel) const {
  if (all_wheel_) return *std::min_element(v_wheel.begin(), v_wheel.end());
  double sum = 0.0;
  int n = 0;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!driven(w)) {
      sum += v_wheel[w];
      ++n;
    }
  }
  return n > 0 ? sum / n : 0.0;
}

Tcs::Output Tcs::step(const Input& in, State* st) const {
  Output out = in.aware ? step_aware(in, st) : step_baseline(in, st);
  out.torque_limit = std::clamp(std::isfinite(out.torque_limit) ? out.torque_limit : 0.0, 0.0,
                                std::max(0.0, in.torque_driver));
  for (int w = 0; w < kNumWheels; ++w) {
    const double pw = out.pressure[w];
    out.pressure[w] = std::isfinite(pw) ? std::clamp(pw, 0.0, max_pressure_) : 0.0;
    if (out.pressure[w] > 0.0) out.active = true;
  }
  if (out.torque_limit < in.torque_driver) out.active = true;
  return out;
}

Tcs::Output Tcs::step_baseline(const Input& in, State* st) const {
  Output out;
  st->slip_integral = PerWheel<double>{};
  const double v_nd = reference_speed(in.v_wheel);
  const double th = p_.tcs_slip_threshold * std::max(v_nd, 0.0) + p_.tcs_slip_offset;
  double mean_spin = 0.0;
  int n = 0;
  for (int w = 0; w < kNumWheels; ++w) {
    if (driven(w)) {
      mean_spin += in.v_wheel[w] - v_nd;
      ++n;
    }
  }
  mean_spin /= std::max(1, n);
  const double e = mean_spin - th;
  const double i_max = p_.tcs_torque_integral_gain > 0.0 ? std::max(0.0, in.torque_driver) / p_.tcs_torque_integral_gain : 0.0;
  st->engine_integral = std::clamp(st->engine_integral + e * in.dt, 0.0, i_max);
  const double reduction = std::clamp(p_.tcs_torque_gain * e + p_.tcs_torque_integral_gain * st->engine_integral, 0.0,
                                      std::max(0.0, in.torque_driver));
  out.torque_limit = in.torque_driver - reduction;

  // Brake: per driven axle, on the faster wheel.
  const double pi_max = p_.tcs_brake_integral_gain > 0.0 ? 0.5 * max_pressure_ / p_.tcs_brake_integral_gain : 0.0;
  for (int axle = 0; axle < kNumAxles; ++axle) {
    const int l = wheel_of(axle, true), r = wheel_of(axle, false);
    if (!driven(l)) continue;
    const double d = in.v_wheel[l] - in.v_wheel[r];
    const int fast = d > 0.0 ? l : r;
    const int slow = d > 0.0 ? r : l;
    const bool spinning = in.v_wheel[fast] - v_nd > th;
    const double eb = std::abs(d) - p_.tcs_brake_threshold;
    st->brake_integral[slow] = 0.0;
    if (spinning || st->brake_integral[fast] > 0.0) {
      st->brake_integral[fast] = std::clamp(st->brake_integral[fast] + eb * in.dt, 0.0, pi_max);
    }
    out.pressure[fast] = p_.tcs_brake_gain * std::max(0.0, eb) * (spinning ? 1.0 : 0.0) +
                         p_.tcs_brake_integral_gain * st->brake_integral[fast];
  }
  return out;
}

Tcs::Output Tcs::step_aware(const Input& in, State* st) const {
  Output out;
  st->engine_integral = 0.0;
  double limit = 0.0;
  PerWheel<double> net_fast{};
  for (int w = 0; w < kNumWheels; ++w) {
    st->brake_integral[w] = 0.0;
    if (!driven(w)) continue;
    const double s_target = p_.tcs_target_slip_fraction * in.kappa_peak[w];
    const double v = in.v_wx[w];
    const double omega_target = (v + s_target * std::max(v, p_.tcs_min_speed)) / radius_;
    const double ff = radius_ * in.fx_peak[w] + inertia_ * (1.0 + s_target) * std::max(0.0, in.a_x) / radius_;
    const double err = in.omega[w] - omega_target;
    // Slip-error integral (units: N m), rate normalised by the belief's secant
    // slope R F_peak / s* (see the header).
    const double rf = radius_ * std::max(0.0, in.fx_peak[w]);
    // Clamped to +-s*: beyond the peak the wheel-speed terms act; the integral
    // only trims the steady error.
    const double slip_err = std::clamp(err * radius_ / std::max(v, p_.tcs_min_speed), -s_target, s_target);
    double& j = st->slip_integral[w];
    if (s_target > 0.0 && std::isfinite(slip_err) && std::isfinite(j)) {
      j -= p_.tcs_slip_integral_gain * (rf / s_target) * slip_err * in.dt;
      j = std::clamp(j, 0.0, std::max(0.0, share_[w] * std::max(0.0, in.torque_driver) - rf));
    } else {
      j = 0.0;
    }
    const double net_slow = ff - inertia_ * p_.tcs_engine_speed_gain * err + j;
    // The brake follows the raised engine torque, so that it does not fight
    // it on equal wheels.
    net_fast[w] = ff - inertia_ * p_.tcs_brake_speed_gain * err + j;
    limit = std::max(limit, net_slow / share_[w]);
  }
  out.torque_limit = limit;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!driven(w)) continue;
    const double tb = share_[w] * std::max(0.0, in.torque_actual) - net_fast[w];
    out.pressure[w] = std::max(0.0, tb) / gain_[axle_of(w)];
  }
  return out;
}

}  // namespace griplab
