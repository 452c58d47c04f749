#include "controllers/tcs.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

Tcs::Tcs(const VehicleParams& v, const ControllerParams& p)
    : radius_(v.wheel_radius),
      mass_(v.mass),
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
  if (std::isfinite(in.a_x) && std::isfinite(in.dt)) {
    st->accel_hold = std::max(std::max(0.0, in.a_x), st->accel_hold - p_.tcs_accel_hold_decay * std::max(0.0, in.dt));
  }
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
  st->cautious_engaged = false;
  if (st->aware_last) {
    // Bumpless hand-over from the estimator-aware law: the reduction goes on
    // from the torque that law allowed instead of restarting at the driver's.
    st->aware_last = false;
    const double reduction = std::max(0.0, in.torque_driver) - std::max(0.0, st->limit_last);
    st->engine_integral = p_.tcs_torque_integral_gain > 0.0 && std::isfinite(reduction)
                              ? std::max(0.0, reduction) / p_.tcs_torque_integral_gain
                              : 0.0;
  }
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
  // Targets, measured slips and the feed-forward force of each driven wheel.
  PerWheel<double> s_target{}, slip_err{}, err{}, force{}, slope{};
  bool all_confident = true;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!driven(w)) continue;
    s_target[w] = p_.tcs_target_slip_fraction * in.kappa_peak[w];
    const double v = in.v_wx[w];
    const double v_slip = std::max(v, p_.tcs_min_speed);
    const double omega_target = (v + s_target[w] * v_slip) / radius_;
    err[w] = in.omega[w] - omega_target;
    // Clamped to +-s*: beyond the peak the wheel-speed terms act; the integral
    // only trims the steady error.
    slip_err[w] = std::clamp(err[w] * radius_ / v_slip, -s_target[w], s_target[w]);
    // The belief's secant slope R F_peak / s* sets the integral's rate; the
    // feed-forward is its peak when confident, else the cautious peak of mu_lo.
    slope[w] = std::max(0.0, in.fx_peak[w]);
    const bool conf = in.confident[w];
    force[w] = conf ? slope[w] : std::clamp(in.mu_lo_ratio[w], 0.0, 1.0) * slope[w];
    if (!std::isfinite(force[w])) force[w] = 0.0;
    all_confident = all_confident && conf;
  }
  // The measured acceleration floors the driven wheels' peaks (header).
  double sum_force = 0.0;
  for (int w = 0; w < kNumWheels; ++w) sum_force += force[w];
  const double proven = (1.0 - p_.tcs_belief_margin) * mass_ * st->accel_hold;
  if (in.accel_floor && sum_force > 0.0 && proven > sum_force) {
    const double k = proven / sum_force;
    for (int w = 0; w < kNumWheels; ++w) force[w] *= k;
  }
  // Spin as the baseline sees it (its dead band against the non-driven
  // wheels): at walking pace the wheel-speed slip of a gripping wheel swings
  // far beyond its target while the tire's force builds up over its
  // relaxation length, so this, not the target slip, decides engagement.
  PerWheel<bool> spinning{};
  bool spin = false;
  {
    const double v_nd = reference_speed(in.v_wheel);
    const double th = p_.tcs_slip_threshold * std::max(v_nd, 0.0) + p_.tcs_slip_offset;
    for (int w = 0; w < kNumWheels; ++w) {
      spinning[w] = driven(w) && in.v_wheel[w] - v_nd > th;
      spin = spin || spinning[w];
    }
  }
  if (!all_confident && !(st->aware_last && st->cautious_engaged)) {
    // Unconfident and not engaged: the baseline runs until it sees spin, then
    // the cautious law takes over.
    if (!spin) return step_baseline(in, st);
    st->aware_last = false;
  }
  if (!st->aware_last) {
    // First step of the law (after the baseline or a reset), no carry-over.
    // J from 0 (on a confident belief, and on a wheel that spins: its torque
    // drops to the feed-forward at once); on an unconfident belief a wheel
    // below its target slip keeps the driver's torque (J at its maximum: on
    // split friction the gripping wheel is not the one to cut).
    for (int w = 0; w < kNumWheels; ++w) {
      const double j_max = std::max(0.0, share_[w] * std::max(0.0, in.torque_driver) - radius_ * force[w]);
      st->slip_integral[w] = driven(w) && !all_confident && !spinning[w] ? j_max : 0.0;
      st->ff_force[w] = force[w];
      st->ff_confident[w] = in.confident[w];
    }
  }
  st->cautious_engaged = true;
  st->engine_integral = 0.0;
  st->brake_integral = PerWheel<double>{};
  double limit = 0.0;
  PerWheel<double> net_fast{};
  for (int w = 0; w < kNumWheels; ++w) {
    if (!driven(w)) continue;
    const double ff = radius_ * force[w] + inertia_ * (1.0 + s_target[w]) * std::max(0.0, in.a_x) / radius_;
    // Slip-error integral (units: N m), rate normalised by the belief's secant
    // slope R F_peak / s* (see the header).
    const double rf = radius_ * force[w];
    const double j_max = std::max(0.0, share_[w] * std::max(0.0, in.torque_driver) - rf);
    double& j = st->slip_integral[w];
    // A change of the belief's flag moves the feed-forward: carry J over so
    // that the net torque does not jump.
    if (in.confident[w] != st->ff_confident[w] && std::isfinite(st->ff_force[w])) {
      j += radius_ * (st->ff_force[w] - force[w]);
    }
    st->ff_force[w] = force[w];
    st->ff_confident[w] = in.confident[w];
    if (s_target[w] > 0.0 && std::isfinite(slip_err[w]) && std::isfinite(j)) {
      j -= p_.tcs_slip_integral_gain * (radius_ * slope[w] / s_target[w]) * slip_err[w] * in.dt;
      j = std::clamp(j, 0.0, j_max);
    } else {
      j = 0.0;
    }
    const double net_slow = ff - inertia_ * p_.tcs_engine_speed_gain * err[w] + j;
    // The brake follows the raised engine torque, so that it does not fight
    // it on equal wheels.
    net_fast[w] = ff - inertia_ * p_.tcs_brake_speed_gain * err[w] + j;
    limit = std::max(limit, net_slow / share_[w]);
  }
  out.torque_limit = limit;
  bool braking = false;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!driven(w)) continue;
    const double t_w = share_[w] * std::max(0.0, in.torque_actual);
    // Confident: the wheel is braked down to its own peak (split friction).
    // Unconfident: the cautious peak is a lower bound, not this wheel's peak,
    // so the brake acts on the measured spin only, and at most cancels the
    // wheel's drive torque (at walking pace, with the tire's force lagging by
    // its relaxation length, a net braking torque stopped the wheel and set
    // up an oscillation).
    const double tb = all_confident ? std::max(0.0, t_w - net_fast[w])
                                    : std::clamp(inertia_ * p_.tcs_brake_speed_gain * err[w], 0.0, t_w);
    out.pressure[w] = tb / gain_[axle_of(w)];
    braking = braking || out.pressure[w] > 0.0;
  }
  // Unconfident and the law passes the driver's torque: back to the baseline.
  if (!all_confident && limit >= in.torque_driver && !braking) st->cautious_engaged = false;
  st->aware_last = true;
  st->limit_last = std::min(limit, std::max(0.0, in.torque_driver));
  return out;
}

}  // namespace griplab
