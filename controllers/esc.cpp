#include "controllers/esc.hpp"

#include <algorithm>
#include <cmath>

#include "common/units.hpp"

namespace griplab {

namespace {
double effective_stiffness(double c, double compliance) {
  const double den = 1.0 - c * compliance;
  return den > 0.05 ? c / den : c / 0.05;
}
}  // namespace

Esc::Esc(const VehicleParams& v, const ControllerParams& p)
    : mass_(v.mass), a_(v.a), b_(v.b), track_(v.track), radius_(v.wheel_radius), gain_(v.brake_gain), p_(p) {
  const double cf = effective_stiffness(p.esc_cornering_stiffness_front, v.compliance_steer[kFront]);
  const double cr = effective_stiffness(p.esc_cornering_stiffness_rear, v.compliance_steer[kRear]);
  const double l = a_ + b_;
  k_us_ = mass_ / l * (b_ / cf - a_ / cr);
}

double Esc::reference_yaw_rate(double delta, double vx, double mu) const {
  if (!(vx > 0.0) || !std::isfinite(delta)) return 0.0;
  const double l = a_ + b_;
  double den = l + k_us_ * vx * vx;
  // An oversteering vehicle above its critical speed has no steady state:
  // the bound below takes over.
  if (den < 0.1 * l) den = 0.1 * l;
  const double r_ss = vx * delta / den;
  const double bound = p_.esc_yaw_bound_factor * std::max(0.0, mu) * kGravity / vx;
  return std::clamp(r_ss, -bound, bound);
}

double Esc::sideslip_limit(double mu) const {
  return std::atan(p_.esc_sideslip_limit_coeff * std::max(0.0, mu) * kGravity);
}

double Esc::update_friction_floor(bool has_accel, double ax, double ay, double dt, State* st) const {
  const double h = std::isfinite(dt) && dt > 0.0 ? dt : 0.0;
  if (has_accel && std::isfinite(ax) && std::isfinite(ay)) {
    // The filter starts from rest (0): a first sample cannot raise the floor.
    const double k = p_.esc_accel_filter > 0.0 ? h / (p_.esc_accel_filter + h) : 1.0;
    st->ax_f += k * (ax - st->ax_f);
    st->ay_f += k * (ay - st->ay_f);
    st->accel_seen = true;
  }
  st->floor_age += h;
  const double over = st->floor_age - p_.esc_mu_floor_hold;
  double floor = over > 0.0 ? std::max(0.0, st->floor_peak - p_.esc_mu_floor_decay * over) : st->floor_peak;
  if (st->accel_seen) {
    const double a = std::hypot(st->ax_f, st->ay_f);
    const double u = std::max(0.0, a * (1.0 - p_.esc_mu_floor_rel_margin) - p_.esc_mu_floor_margin) / kGravity;
    if (u >= floor) {
      st->floor_peak = u;
      st->floor_age = 0.0;
      floor = u;
    }
  }
  return floor;
}

Esc::Output Esc::step(const Input& in, State* st) const {
  Output out;
  if (in.guards) out.mu_floor = update_friction_floor(in.has_accel, in.ax, in.ay, in.dt, st);
  const double mu = in.guards ? std::max(in.mu, out.mu_floor) : in.mu;
  out.mu = mu;
  if (in.has_beta && std::isfinite(in.beta)) {
    if (st->beta_seen && in.dt > 0.0) {
      const double raw = (in.beta - st->beta_prev) / in.dt;
      const double tau = 0.02;
      st->beta_rate += (in.dt / (tau + in.dt)) * (raw - st->beta_rate);
    }
    st->beta_prev = in.beta;
    st->beta_seen = true;
  } else {
    st->beta_seen = false;
    st->beta_rate = 0.0;
  }
  if (!(in.vx > p_.esc_min_speed) || !std::isfinite(in.r)) return out;
  out.r_ref = reference_yaw_rate(in.delta, in.vx, mu);
  const double e = in.r - out.r_ref;
  const double e_dz = std::copysign(std::max(0.0, std::abs(e) - p_.esc_yaw_deadband), e);
  double m = -p_.esc_yaw_gain * e_dz;
  // Guard (2): near the friction limit, or the yaw rate does not follow.
  out.beta_gate = !in.guards || e_dz != 0.0 ||
                  (st->accel_seen && std::hypot(st->ax_f, st->ay_f) >=
                                        p_.esc_sideslip_gate_fraction * mu * kGravity + p_.esc_mu_floor_margin);
  if (in.has_beta && std::isfinite(in.beta) && out.beta_gate) {
    const double lim = sideslip_limit(mu);
    if (std::abs(in.beta) > lim) {
      const double excess = in.beta - std::copysign(lim, in.beta);
      // The rate term acts only while the sideslip grows.
      const double rate = in.beta * st->beta_rate > 0.0 ? st->beta_rate : 0.0;
      m += p_.esc_sideslip_gain * excess + p_.esc_sideslip_rate_gain * rate;
    }
  }
  if (!std::isfinite(m) || m == 0.0) return out;
  out.moment = m;
  const bool left = m > 0.0;
  // Oversteer correction (M against the yaw rate): a front wheel; else a rear wheel.
  const double r_dir = std::abs(in.r) > 1e-3 ? in.r : out.r_ref;
  const bool oversteer = m * r_dir < 0.0;
  const int axle = oversteer ? kFront : kRear;
  const int w = wheel_of(axle, left);
  const double force = std::abs(m) / (0.5 * track_[axle]);
  const double pressure = radius_ * force / gain_[axle];
  out.wheel = w;
  out.pressure[w] = std::clamp(pressure, 0.0, p_.esc_max_pressure);
  out.active = out.pressure[w] > 0.0;
  return out;
}

}  // namespace griplab
