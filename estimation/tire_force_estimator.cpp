#include "estimation/tire_force_estimator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/units.hpp"

namespace griplab {

namespace {

using Model = EstimationModel;
using Filter = Ekbf<EstimationModel>;


// SensorFrame channels -> measurement vector and its valid mask.
std::uint32_t measurement(const SensorFrame& s, Filter::MeasVec* z) {
  z->setZero();
  std::uint32_t m = 0;
  auto put = [&](std::uint32_t bit, int ch, double v) {
    if (s.has(bit)) {
      (*z)(ch) = v;
      m |= 1u << ch;
    }
  };
  put(kHasAx, kZAx, s.ax);
  put(kHasAy, kZAy, s.ay);
  put(kHasR, kZR, s.r);
  put(kHasP, kZP, s.p);
  for (int w = 0; w < kNumWheels; ++w) put(omega_bit(w), kZOmegaFL + w, s.omega[w]);
  put(kHasVx, kZVx, s.vx);
  put(kHasVy, kZVy, s.vy);
  return m;
}

constexpr double kSlipSpeedFloor = 0.5;  // m/s: slips are computed with |v| at least this
constexpr double kStartWait = 0.05;      // s of all-zero wheel speeds taken as a car at rest
constexpr double kMaxFriction = 1.5;     // |force state| at most this times m g
constexpr double kMaxForceRate = 2.0e6;  // N/s: |dF/dt| at most (a 30 Hz swing of +-10 kN)
constexpr double kMinSlipStiffness = 10.0;  // C_kappa / Fz at least this (typical 15-25)
constexpr double kFreeSpeedFloor = 0.05;    // m/s added to the free-rolling pseudo-measurement's sd
constexpr double kFreeSettle = 0.2;         // s a wheel must have been free before it counts as free rolling
constexpr double kFreeLoadFloor = 0.02;     // smallest load fraction the free-rolling slip bound takes (a lifted wheel: bound 50 x the static one)
constexpr double kWheelQuiet = 0.1;         // s since a wheel's speed was over the gate before it counts as consistent
constexpr double kMaxWindow = 0.2;       // s: a wheel-speed window longer than this is taken as this long
constexpr double kSideslipAccel = 0.5;   // m/s^2: sd of dvy/dt in the kinematic yaw rate a_y / vx (clipped gyro)

}  // namespace

Ekbf<EstimationModel>::Config estimator_filter_config(const EstimatorParams& p) {
  using Model = EstimationModel;
  Ekbf<EstimationModel>::Config c;
  c.form = p.form;
  c.max_substep = p.max_substep;
  c.q.setZero();
  c.q(Model::kVx) = c.q(Model::kVy) = p.q_v;
  c.q(Model::kR) = c.q(Model::kP) = p.q_r;
  c.q(Model::kPhi) = p.q_phi;
  for (int w = 0; w < kNumWheels; ++w) {
    c.q(Model::kOmega + w) = p.q_omega;
    c.q(Model::kFx + w) = p.q_f;
    c.q(Model::kDFx + w) = p.q_dfx;
  }
  for (int a = 0; a < kNumAxles; ++a) {
    c.q(Model::kFy + a) = p.q_f;
    c.q(Model::kDFy + a) = p.q_dfy;
  }
  c.r(kZAx) = p.sigma_ax * p.sigma_ax + p.ax_model_error * p.ax_model_error;
  c.r(kZAy) = p.sigma_ay * p.sigma_ay;
  c.r(kZR) = p.sigma_r * p.sigma_r;
  c.r(kZP) = p.sigma_p * p.sigma_p;
  for (int w = 0; w < kNumWheels; ++w) c.r(kZOmegaFL + w) = p.sigma_omega * p.sigma_omega;
  c.r(kZVx) = p.sigma_vx * p.sigma_vx;
  c.r(kZVy) = p.sigma_vy * p.sigma_vy;
  c.gating = p.gating;
  c.gate_probability = p.gate_probability;
  c.max_reject_time = p.max_reject_time;
  c.reject_inflation = p.reject_inflation;
  c.downweight.fill(p.downweight_outliers);
  return c;
}

TireForceEstimator::TireForceEstimator(const EstimatorParams& params)
    : params_(params),
      filter_(EstimationModel(params), estimator_filter_config(params)),
      health_(params),
      pitch_(params),
      shadow_(EstimationModel(params), estimator_filter_config(params)),
      wheel_gate_(chi_square_quantile(1, params.gate_probability)) {
  est_.mz_front = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
}

EstInput TireForceEstimator::input_from(const SensorFrame& s) const {
  EstInput u = u_;  // channels not in this frame are held
  if (s.has(kHasSteer)) {
    const double d = s.steer_sw / params_.steering_ratio;
    const double L = params_.a + params_.b, t = params_.track[kFront];
    const double td = std::tan(d), A = params_.ackermann;
    for (int w = 0; w < 2; ++w)  // Ackermann: cot d_w = cot d -+ A t / (2 L), inner wheel steers more
      u.steer0[w] = std::atan2(L * td, L - side_sign(w) * 0.5 * A * t * td);
    u.steer0[kRL] = u.steer0[kRR] = 0.0;
  }
  if (s.has(kHasPressure))
    for (int w = 0; w < kNumWheels; ++w) u.brake_torque[w] = params_.brake_gain[axle_of(w)] * std::max(s.pbrake[w], 0.0);
  if (s.has(kHasDriveTorque)) u.drive_torque = s.drive_torque;
  // The loads of the last estimate (before the first: the static loads) for
  // the model's Fy split and rolling resistance.
  if (est_.valid) {
    u.fz = est_.fz;
  } else {
    const double L = params_.a + params_.b;
    for (int w = 0; w < kNumWheels; ++w) u.fz[w] = 0.5 * params_.mass * kGravity * (axle_of(w) == kFront ? params_.b : params_.a) / L;
  }
  // The free-rolling pseudo-measurement's loaded radius, linear in the load
  // about the mean static load (free_rolling_loaded_radius), the load taken
  // within [0, 3 Fz_0] (the line is not extrapolated further).
  if (params_.free_rolling_loaded_radius && params_.rolling_radius_static_fz > 0.0) {
    const double fz0 = params_.rolling_radius_static_fz;
    for (int w = 0; w < kNumWheels; ++w)
      u.free_radius[w] = std::isfinite(u.fz[w]) ? params_.wheel_radius + params_.rolling_radius_load_slope *
                                                                            (std::clamp(u.fz[w], 0.0, 3.0 * fz0) - fz0)
                                                : 0.0;
  }
  return u;
}

const TireForceEstimate& TireForceEstimator::update(const SensorFrame& s) {
  seen_ |= s.valid;
  // Delayed messages (SensorFrame::sample_t): published in the estimate's
  // `stale` mask. They are fused as they are, the wheel-reading model taking
  // its window between measurement times (wheel_reading_model): moving a
  // 50 ms old wheel speed to now by the filter's own prediction, dropping
  // it, or keeping the belief from its slips were each measured worse in
  // closed-loop ABS braking (README, "per-channel sample time").
  for (int c = 0; c < SensorFrame::kStampedChannels; ++c) {
    if (!s.has(1u << c)) continue;
    if (s.sample_time(c) < s.t) stale_ |= 1u << c;
    else stale_ &= ~(1u << c);
  }
  Filter::MeasVec z;
  const std::uint32_t mask = measurement(s, &z);
  EstInput u_new = input_from(s);
  u_new.x_bias = x_bias_;
  // The ay lever term's yaw acceleration from the gyro (ay_lever_gyro_rdot):
  // its reading's difference quotient, low-passed.
  if (params_.ay_lever_gyro_rdot) {
    if (s.has(kHasR) && std::isfinite(s.r)) {
      if (gyro_prev_t_ >= 0.0 && s.t > gyro_prev_t_) {
        const double dt = s.t - gyro_prev_t_;
        const double raw = (s.r - gyro_prev_r_) / dt;
        gyro_rdot_ = gyro_rdot_valid_ ? gyro_rdot_ + dt / (params_.gyro_rdot_filter + dt) * (raw - gyro_rdot_) : raw;
        gyro_rdot_valid_ = true;
      }
      gyro_prev_r_ = s.r;
      gyro_prev_t_ = s.t;
    }
    u_new.rdot_lever_given = gyro_rdot_valid_;
    u_new.rdot_lever = gyro_rdot_;
  }
  std::uint32_t start_unread = 0;  // wheel channels whose start-up reading of 0 is not a speed
  if (!started_) {
    // A tooth-wheel sensor reads 0 until its first edges: wait for a moving
    // wheel or a ground speed, or kStartWait s of zeros (a car at rest).
    bool moving = s.has(kHasVx);
    for (int w = 0; w < kNumWheels; ++w) moving = moving || (s.has(omega_bit(w)) && s.omega[w] > 0.0);
    if (first_t_ < 0.0) first_t_ = s.t;
    if (!moving && s.t - first_t_ < kStartWait) {
      u_ = u_new;
      est_.t = s.t;
      return est_;  // valid == false
    }
    const EstimatorParams& p = params_;
    Filter::StateVec x0 = Filter::StateVec::Zero();
    double vx = 0.0;
    if (s.has(kHasVx)) {
      vx = s.vx;
    } else {
      int n = 0;
      for (int w = 0; w < kNumWheels; ++w)
        if (s.has(omega_bit(w))) vx += s.omega[w] * p.wheel_radius, ++n;
      vx = n ? vx / n : 0.0;
    }
    x0(Model::kVx) = vx;
    x0(Model::kVy) = s.has(kHasVy) ? s.vy : 0.0;
    x0(Model::kR) = s.has(kHasR) ? s.r : 0.0;
    x0(Model::kP) = s.has(kHasP) ? s.p : 0.0;
    // A reading of 0 is "below wheel_speed_min" (or no tooth period yet: a
    // ground-speed sensor starts the filter at the first frame, before the
    // tooth wheels have completed one), not a speed: such a wheel starts at
    // the car's speed when that is above the minimum. Started at 0 while the
    // car moves, the next reading's jump of omega went into the forces
    // (characterise_lateral, 16.7 m/s: +-300 N, and up to 6.5 kN through the
    // rolling resistance's tanh, whose slope at 0 is c_rr Fz R^2 / v_rr).
    // That reading is then not fused in this first update either.
    for (int w = 0; w < kNumWheels; ++w) {
      const double rolling = vx / p.wheel_radius;
      const bool reads = s.has(omega_bit(w)) && (s.omega[w] > 0.0 || !(std::abs(rolling) > p.wheel_speed_min));
      x0(Model::kOmega + w) = reads ? s.omega[w] : rolling;
      if (!reads) start_unread |= 1u << (kZOmegaFL + w);
    }
    const double ax = s.has(kHasAx) ? s.ax : 0.0, ay = s.has(kHasAy) ? s.ay : 0.0;
    const double L = p.a + p.b;
    for (int w = 0; w < kNumWheels; ++w) x0(Model::kFx + w) = 0.25 * p.mass * ax;
    x0(Model::kFy + kFront) = p.mass * ay * p.b / L;
    x0(Model::kFy + kRear) = p.mass * ay * p.a / L;
    Filter::StateVec sd;
    sd << p.p0_v, p.p0_v, p.p0_rate, p.p0_rate, p.p0_phi, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_omega, p.p0_force,
        p.p0_force, p.p0_force, p.p0_force, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_dforce, p.p0_force, p.p0_force,
        p.p0_dforce, p.p0_dforce;
    filter_.reset(s.t, x0, sd.cwiseProduct(sd).asDiagonal());
    if (bias_on()) {
      // x0 does not depend on b: V = 0, b at its prior.
      x_bias_ = u_new.x_bias = 0.0;
      x_bias_var_ = std::pow(p.x_bias_sd * p.mass, 2);
      x_bias_t_ = -1.0;
      x_bias_V_.setZero();
      shadow_.sync_from(filter_, x_bias_V_);
    }
    started_ = true;
  } else {
    inflate_force_noise(s.t - filter_.time());
    if (bias_on()) {
      shadow_.sync_from(filter_, bias_delta() * x_bias_V_);
      EstInput us = u_;
      us.x_bias += bias_delta();
      shadow_.predict(s.t, us);
    }
    filter_.predict(s.t, u_);
  }
  // Sensor-level checks (sensor_health.hpp): the torques over the interval
  // just propagated and those from now on (the larger counts).
  PerWheel<double> tb, td;
  for (int w = 0; w < kNumWheels; ++w) {
    tb[w] = std::max(u_.brake_torque[w], u_new.brake_torque[w]);
    td[w] = std::max(std::abs(u_.drive_torque[w]), std::abs(u_new.drive_torque[w]));
  }
  std::uint32_t used_mask = mask & ~health_.screen(s, tb, td) & ~start_unread;
  // A common-mode alarm (an ax bias or a wheel-speed delay) leaves ax out
  // while it holds: fused, a biased ax is integrated into vx, which the wheel
  // speeds do not observe in braking (the slips are free), and vx stays off
  // by the bias times its duration long after the fault (README, falarm;
  // off by default: EstimatorParams::common_mode_excludes_ax).
  u_ = u_new;
  pitch_to(s.t);
  ax_excluded_ = exclude_ax(s, used_mask);
  if (ax_excluded_) used_mask &= ~(1u << kZAx);
  Filter::MeasVec r = filter_.config().r;
  if ((mask & health_.clipped() & (1u << kZR)) && kinematic_yaw_rate(s, &z, &r)) used_mask |= 1u << kZR;
  if (used_mask) {
    wheel_reading_model(s, &r);
    const std::uint32_t all = used_mask | free_rolling(s, used_mask, &r);
    if (bias_on()) {
      EstInput us = u_;
      us.x_bias += bias_delta();
      shadow_.update(z, all, us, r);
    }
    const auto& info = filter_.update(z, all, u_, r);
    if (bias_on()) bias_sensitivity(&info);
    constrain_forces();
    hold_locked_forces(s, used_mask);
    double nu[kEstMeasurements];
    for (int c = 0; c < kEstMeasurements; ++c)
      nu[c] = info.innovation_var(c) > 0.0 ? info.innovation(c) / std::sqrt(info.innovation_var(c)) : 0.0;
    const bool was_alarm = health_.cusum_alarm();
    health_.after_update(info.used, nu, s.omega, filter_.x()(Model::kVx));
    if ((info.used & (1u << kZAx)) && nu[kZAx] * nu[kZAx] > wheel_gate_) ax_jump_t_ = s.t;
    if (!(health_.cusum_plus() > 0.0) && !(health_.cusum_minus() > 0.0)) cusum_rise_t_ = -1.0;
    else if (cusum_rise_t_ < 0.0) cusum_rise_t_ = s.t;
    if (health_.cusum_alarm() && !was_alarm) cusum_alarm_t_ = s.t;
    adapt_force_noise(s.t, info.used, nu);
    adapt_x_bias(s.t, info, tb);
  } else if (bias_on()) {
    bias_sensitivity(nullptr);
  }
  fill_estimate(s);
  return est_;
}

// Two-stage X-force bias (EstimatorParams::x_bias_time; Friedland 1969).
// The shadow filter started this step from the filter at x + delta V and run
// with b + delta (same P, gating clocks, frames, masks and variances) gives
// by finite difference the bias-free filter's sensitivity recursion
// V <- (I - K H)(Phi V + G) and, per channel, S_c = d h_c(x^-) / d b =
// (nu_c - nu_shadow,c) / delta: how much of b the measurement still sees
// after the filter's own states took their share. Taken only when the two
// filters fused and gated the same channels (else V is kept: a channel gated
// in one and not the other makes the difference a gain change, not a
// derivative). `info`: this step's update, or null after a predict alone.
void TireForceEstimator::bias_sensitivity(const Filter::UpdateInfo* info) {
  x_bias_ok_ = false;
  if (info) {
    const Filter::UpdateInfo& i1 = shadow_.last_update();
    if (i1.used != info->used || i1.rejected != info->rejected) return;
  }
  const Filter::StateVec V = (shadow_.x() - filter_.x()) / bias_delta();
  if (!V.allFinite()) return;
  x_bias_V_ = V;
  if (!info) return;
  const Filter::UpdateInfo& i1 = shadow_.last_update();
  for (int c = 0; c < kEstMeasurements; ++c) x_bias_S_[c] = (info->innovation(c) - i1.innovation(c)) / bias_delta();
  x_bias_ok_ = true;
}

// The scalar Kalman update of b from every sensor channel fused and not
// gated: P_b^-1 += sum S_c^2 / C_c, db = P_b sum S_c nu_c / C_c (C_c the
// filter's innovation variance, the channels' correlations ignored; nu_c
// clipped to 3 sqrt(C_c), so that one outlier moves b by a bounded step),
// then x += V db (the bias-free filter's state re-referred to the new b).
// b is a random walk (x_bias_drift per x_bias_time, its variance capped at
// the prior's), held (its variance still growing) in braking, below
// health_min_speed and while ax is not fused.
void TireForceEstimator::adapt_x_bias(double t, const Filter::UpdateInfo& info, const PerWheel<double>& tb) {
  const EstimatorParams& p = params_;
  if (!bias_on()) return;
  const double dt = x_bias_t_ < 0.0 ? 0.0 : t - x_bias_t_;
  x_bias_t_ = t;
  const double var0 = std::pow(p.x_bias_sd * p.mass, 2);
  if (dt > 0.0) x_bias_var_ = std::min(var0, x_bias_var_ + std::pow(p.x_bias_drift * p.mass, 2) * dt / p.x_bias_time);
  if (!x_bias_ok_ || !(info.used & (1u << kZAx))) return;
  if (!(std::abs(filter_.x()(Model::kVx)) > p.health_min_speed)) return;
  for (int w = 0; w < kNumWheels; ++w)
    if (tb[w] >= p.free_rolling_torque) return;
  const std::uint32_t fused = info.used & ~info.rejected;
  double info_b = 1.0 / x_bias_var_, num = 0.0;
  for (int c = 0; c < kEstMeasurements; ++c) {
    const double C = info.innovation_var(c);
    if (!(fused & (1u << c)) || !(C > 0.0)) continue;
    const double S = x_bias_S_[c], lim = 3.0 * std::sqrt(C);
    info_b += S * S / C;
    num += S * std::clamp(info.innovation(c), -lim, lim) / C;
  }
  const double var = 1.0 / info_b;
  const double bmax = p.x_bias_max * p.mass;
  const double db = std::clamp(x_bias_ + var * num, -bmax, bmax) - x_bias_;
  if (!std::isfinite(db)) return;
  x_bias_var_ = var;
  x_bias_ += db;
  u_.x_bias = x_bias_;
  filter_.mutable_x() += x_bias_V_ * db;
}

// Whether ax is left out of this frame's update (EstimatorParams::
// common_mode_excludes_ax, ax_rejoin_on_agreement); `used`: the channels the
// sensor checks let through. Runs at the prior (after the prediction, with
// this frame's inputs).
bool TireForceEstimator::exclude_ax(const SensorFrame& s, std::uint32_t used) {
  ax_nu_ = std::numeric_limits<double>::quiet_NaN();
  if (!params_.common_mode_excludes_ax || !(used & (1u << kZAx))) {
    ax_suspect_ = false;
    return false;
  }
  const bool alarm = health_.cusum_alarm();
  if (!params_.ax_rejoin_on_agreement) return alarm;
  // The alarm is ax's when ax itself was over its gate (a step that the
  // forces then took up) from max_reject_time before the wheels began to
  // disagree (the CUSUM left 0) until the alarm went up: the cause comes
  // before its effect. A wrong brake model or a wheel-speed delay makes the
  // wheels disagree while ax stays inside its gate; ax going over its gate
  // later, while the wheels' alarm holds, is not what raised it (pad friction
  // x0.8 with the identified noise file: alarm at 0.425 s, ax over its gate
  // first at 0.755 s as the wrong brake torques pull the forces' sum off;
  // counted, it left ax out for the rest of the ramp; README, keys4).
  if (alarm && cusum_rise_t_ >= 0.0 && ax_jump_t_ >= cusum_rise_t_ - params_.max_reject_time && ax_jump_t_ <= cusum_alarm_t_)
    ax_suspect_ = true;
  if (!ax_suspect_) return false;
  // ax's innovation against the full S = H P H' + R at the prior: what the
  // state predicted from the other channels says of it.
  Filter::MeasJac H;
  Filter::MeasVec zp;
  filter_.jacobians(filter_.x(), u_, nullptr, &H, nullptr, &zp);
  const Filter::StateVec h = H.row(kZAx).transpose();
  const double S = h.dot(filter_.P() * h) + filter_.config().r(kZAx);
  ax_nu_ = S > 0.0 ? (s.ax - zp(kZAx)) / std::sqrt(S) : std::numeric_limits<double>::quiet_NaN();
  if (!alarm && std::isfinite(ax_nu_) && ax_nu_ * ax_nu_ <= wheel_gate_) ax_suspect_ = false;
  return ax_suspect_;
}

// Innovation-matched force process noise (EstimatorParams::adaptive_force_noise).
// The intensity q_dfx (s_w - 1) on top of the filter's own, as variance added
// to dFx_w over the interval before it is propagated.
void TireForceEstimator::inflate_force_noise(double dt) {
  if (!params_.adaptive_force_noise || !(dt > 0.0)) return;
  bool any = false;
  for (int w = 0; w < kNumWheels; ++w) any = any || force_noise_scale_[w] > 1.0;
  if (!any) return;
  Filter::StateMat& P = filter_.mutable_P();
  for (int w = 0; w < kNumWheels; ++w)
    if (force_noise_scale_[w] > 1.0) P(Model::kDFx + w, Model::kDFx + w) += params_.q_dfx * (force_noise_scale_[w] - 1.0) * dt;
}

// Per wheel, each fused reading over the one-channel gate G raises s_w by
// min(nu^2 / G, kMaxGrowth)^g, each inside it lowers s_w by exp(-g): s_w
// grows while the wheel's readings keep leaving the gate (the filter has lost
// the wheel-tire transient) and returns to 1 within a few readings once they
// are back inside. Frozen while the sensor checks hold a fault of the wheel
// or the common mode: a fault must be detected, not absorbed into the force.
void TireForceEstimator::adapt_force_noise(double t, std::uint32_t used, const double* nu) {
  if (!params_.adaptive_force_noise) return;
  constexpr double kMaxGrowth = 10.0;  // nu^2 / G counts as at most this (one spike's effect is bounded)
  const EstimatorParams& p = params_;
  const double g = p.force_noise_gain;
  if (p.force_noise_speed_bound && !(wheel_interval_ < kMaxWindow)) return;  // no reading interval yet: no bound, no adaptation
  if (p.force_noise_speed_bound && wheel_interval_ != force_noise_vmax_interval_) {
    // v_max,w = C_kappa R^2 / (Iw omega_f) (EstimatorParams::force_noise_max_speed).
    const double gain = p.wheel_radius / p.wheel_inertia;
    const double omega_f = std::pow(p.q_dfx * gain * gain / (p.sigma_omega * p.sigma_omega * wheel_interval_), 1.0 / 6.0);
    const double L = p.a + p.b;
    for (int w = 0; w < kNumWheels; ++w) {
      const double fz_static = 0.5 * p.mass * kGravity * (axle_of(w) == kFront ? p.b : p.a) / L;
      force_noise_vmax_[w] = p.force_noise_max_speed > 0.0
                                 ? p.force_noise_max_speed
                                 : kMinSlipStiffness * fz_static * p.wheel_radius * gain / omega_f;
    }
    force_noise_vmax_interval_ = wheel_interval_;
  }
  const double v = std::max(std::abs(filter_.x()(Model::kVx)), kSlipSpeedFloor);
  for (int w = 0; w < kNumWheels; ++w) {
    const int ch = kZOmegaFL + w;
    const double ratio = force_noise_vmax_[w] / v;
    const double r2 = ratio * ratio;
    const double bound = p.force_noise_speed_bound ? std::clamp(r2 * r2 * r2, 1.0, p.force_noise_max_scale) : p.force_noise_max_scale;
    if (!(used & (1u << ch)) || health_.wheel_fault(w, t)) {
      force_noise_scale_[w] = std::min(force_noise_scale_[w], bound);
      continue;
    }
    const double e = nu[ch] * nu[ch];
    const double step = e > wheel_gate_ ? std::pow(std::min(e / wheel_gate_, kMaxGrowth), g) : std::exp(-g);
    force_noise_scale_[w] = std::clamp(force_noise_scale_[w] * step, 1.0, bound);
  }
}

// The pitch model (pitch_model.hpp) to time t with its input held since the
// last frame, and the ax measurement's pitch at the state the update
// linearises about moved to the model's (EstInput::pitch_offset). The first
// frame starts it in fill_estimate.
void TireForceEstimator::pitch_to(double t) {
  u_.pitch_offset = 0.0;
  if (!params_.pitch_dynamics || pitch_t_ < 0.0) return;
  pitch_.advance(t - pitch_t_, pitch_in_);
  pitch_t_ = t;
  const Filter::StateVec& x = filter_.x();
  Filter::StateVec xdot;
  filter_.model().evaluate(x, u_, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  const double ax_cg = xdot(Model::kVx) - x(Model::kR) * x(Model::kVy);
  const double offset = pitch_.pitch() - params_.pitch_gain * ax_cg;
  if (std::isfinite(offset)) u_.pitch_offset = offset;
}

// The pitch model's input for the next interval, from the corrected measured
// ax alone: the axles' forces split by the model's axle loads and every wheel
// decelerating with the car (domega/dt = ax / R). The EKBF's per-wheel Fx and
// domega/dt would be closer in ABS cycling (on the plant's brake_dry onset,
// rear Fz RMSE 37 against 45-70 N offline), but they carry a faulty wheel
// sensor's error into every load; measured in the closed loop, this form was
// better on the default suite and under the sensor faults.
void TireForceEstimator::set_pitch_input(double ax, double vx) {
  const EstimatorParams& p = params_;
  pitch_in_.ax = ax;
  pitch_in_.vx = vx;
  const double nf = pitch_.axle_load(kFront), nr = pitch_.axle_load(kRear);
  const double share = nf + nr > 0.0 ? nf / (nf + nr) : 0.5;
  pitch_in_.fx = {share * p.mass * ax, (1.0 - share) * p.mass * ax};
  const double spin = 2.0 * p.wheel_inertia * ax / p.wheel_radius;
  pitch_in_.spin_torque = {spin, spin};
}

// Projects the force states onto their physical range (state constraint by
// clipping): |Fx_w| and |Fy_axle| at most kMaxFriction times the vehicle's
// weight, |dF/dt| at most kMaxForceRate. Inactive in normal operation; it
// keeps the random walks from running away in a transient the model cannot
// follow (the wheel-tire oscillation of ABS cycling at low speed).
void TireForceEstimator::constrain_forces() {
  Filter::StateVec& x = filter_.mutable_x();
  const double f_max = kMaxFriction * params_.mass * kGravity;
  auto clip = [&](int i, double lim) {
    if (x(i) > lim) x(i) = lim;
    else if (x(i) < -lim) x(i) = -lim;
    else return false;
    return true;
  };
  for (int w = 0; w < kNumWheels; ++w) {
    if (clip(Model::kFx + w, f_max)) x(Model::kDFx + w) = 0.0;
    clip(Model::kDFx + w, kMaxForceRate);
  }
  for (int a = 0; a < kNumAxles; ++a) {
    if (clip(Model::kFy + a, f_max)) x(Model::kDFy + a) = 0.0;
    clip(Model::kDFy + a, kMaxForceRate);
  }
}

// Locked-wheel hold (EstimatorParams::locked_hold): for each wheel whose last
// speed reading (one the sensor checks let through) was 0 and whose brake capacity exceeds the tire's torque
// R |Fx_w| (the brake holds it: its wheel equation has no Fx_w in it), the
// pseudo-measurement dFx_w/dt = 0, standard deviation locked_force_rate x the
// static wheel load per second, as a sequential scalar update of the state
// and covariance (K = P e / (P_dd + sd^2), exact for a linear channel). The
// filter's own update has already run; this one only conditions on the extra
// channel.
void TireForceEstimator::hold_locked_forces(const SensorFrame& s, std::uint32_t used) {
  const EstimatorParams& p = params_;
  for (int w = 0; w < kNumWheels; ++w)
    if (used & (1u << (kZOmegaFL + w))) {
      reads_zero_[w] = !(s.omega[w] > 0.0);
      last_reading_[w] = s.omega[w];
    }
  Filter::StateVec& x = filter_.mutable_x();
  const double L = p.a + p.b;
  bool changed = false;
  // A wheel-speed reading that did not come (no tooth edge since the last
  // one, while the sensor reads at least every wheel_interval_) bounds the
  // wheel's mean speed since its last reading: below B = tooth pitch / elapsed.
  // Where the state's omega is above B, the pseudo-measurement omega = B with
  // sd B / 2 (loose: a wheel spinning up can be faster now than its mean).
  // Tried and measured worse (compare, 2026-12-17): the bound on the window
  // mean omega - (elapsed / 2) domega/dt (the brake's held regime,
  // domega/dt = -omega / 5 ms, linearises it poorly: dry with the baseline ABS
  // 14.2 -> 21.2 %, split with the oracle 11.1 -> 19.2 %), and no bound while
  // the model spins the wheel up (that is how the estimate loses a locking
  // wheel: snow with the oracle 11.8 -> 28.7 %).
  const double pitch = 2.0 * kPi / p.wheel_teeth;
  for (int w = 0; w < kNumWheels && p.missing_reading_bound; ++w) {
    if (s.has(omega_bit(w)) || !(seen_ & omega_bit(w)) || t_omega_[w] < 0.0 || (health_.excluded() & (1u << (kZOmegaFL + w)))) continue;
    const double elapsed = s.t - t_omega_[w];
    if (!(elapsed > 1.5 * wheel_interval_)) continue;
    // Only for a wheel last read slow enough that its edges come less than
    // about once per sample interval (tooth period >= half the interval): at
    // speed a missing sample is a dropout, not a slow wheel.
    if (!(last_reading_[w] * wheel_interval_ <= 2.0 * pitch)) continue;
    const double B = pitch / elapsed;
    const int o = Model::kOmega + w;
    if (!(x(o) > B)) continue;
    Filter::StateMat& P = filter_.mutable_P();
    const double S = P(o, o) + 0.25 * B * B;
    if (!(S > 0.0)) continue;
    const Filter::StateVec k = P.col(o) / S;
    x -= k * (x(o) - B);
    const Filter::StateVec po = P.col(o);
    P.noalias() -= k * po.transpose();
    changed = true;
  }
  for (int w = 0; w < kNumWheels && p.locked_hold; ++w) {
    if (!reads_zero_[w] || !(u_.brake_torque[w] > p.wheel_radius * std::abs(x(Model::kFx + w)))) continue;
    const double fz_static = 0.5 * p.mass * kGravity * (axle_of(w) == kFront ? p.b : p.a) / L;
    const double sd = p.locked_force_rate * fz_static;
    const int d = Model::kDFx + w;
    Filter::StateMat& P = filter_.mutable_P();
    const double S = P(d, d) + sd * sd;
    if (!(S > 0.0)) continue;
    const Filter::StateVec k = P.col(d) / S;
    x -= k * x(d);
    const Filter::StateVec pd = P.col(d);
    P.noalias() -= k * pd.transpose();
    changed = true;
  }
  if (changed) {
    Filter::StateMat& P = filter_.mutable_P();
    P = 0.5 * (P + P.transpose()).eval();
  }
}

// Free-rolling pseudo-measurements (z = 0 for omega_w R - v_wx) of the wheels
// with a fresh, non-zero speed reading and brake capacity and |drive torque|
// below free_rolling_torque; variances into *r. Returns their channel bits.
std::uint32_t TireForceEstimator::free_rolling(const SensorFrame& s, std::uint32_t wheels, Filter::MeasVec* r) {
  const EstimatorParams& p = params_;
  if (!p.free_rolling) return 0;
  const Filter::StateVec& x = filter_.x();
  const double L = p.a + p.b;
  std::uint32_t bits = 0;
  for (int w = 0; w < kNumWheels; ++w) {
    // Free for at least kFreeSettle: the spin-up after an ABS dump and the
    // tire's relaxation have settled.
    if (u_.brake_torque[w] >= p.free_rolling_torque || std::abs(u_.drive_torque[w]) >= p.free_rolling_torque) {
      free_since_[w] = -1.0;
      settled_since_[w] = -1.0;
      continue;
    }
    if (free_since_[w] < 0.0) free_since_[w] = s.t;
    const bool settled_now = p.wheel_radius * std::abs(x(Model::kFx + w)) < p.free_rolling_torque;
    if (!settled_now) settled_since_[w] = -1.0;
    else if (settled_since_[w] < 0.0) settled_since_[w] = s.t;
    if (s.t - free_since_[w] < kFreeSettle) continue;
    if (!(wheels & (1u << (kZOmegaFL + w))) || !(s.omega[w] > p.wheel_speed_min)) continue;
    // Settled (EstimatorParams::free_rolling_settled): the road no longer
    // spins the wheel up (or down). After a dump from deep slip the wheel
    // recovers under its tire's force alone, R Fx_w = -Iw domega/dt, and on
    // a low-friction road that force is small, so the recovery outlasts
    // kFreeSettle (sedan, ice: still at slip -0.074 0.2 s after the release,
    // R Fx = 85 N m); the pseudo-measurement's slip bound |Fx| / (10 Fz) holds
    // only in the linear part of the curve, and that wheel is past the peak.
    if (p.free_rolling_settled && (!settled_now || s.t - settled_since_[w] < p.free_rolling_settle)) continue;
    const double fz_static = 0.5 * p.mass * kGravity * (axle_of(w) == kFront ? p.b : p.a) / L;
    // The slip stiffness scales with the wheel's load: with the last
    // estimate's load where it is lower than the static one (never higher:
    // the bound only loosens). The rear inner wheel braking in a turn carries
    // 150-300 N of its static 3700 N; still spinning up at slip -0.04..-0.06
    // 0.2 s after its release, it was fused with a slip bound 15 x too tight
    // and pulled vx 0.15 m/s low in 35 ms (brake_in_turn seed 7; README, freeload).
    double fz = fz_static;
    if (p.free_rolling_dynamic_load && std::isfinite(u_.fz[w])) fz = std::clamp(u_.fz[w], kFreeLoadFloor * fz_static, fz_static);
    const double slip = p.free_slip + std::abs(x(Model::kFx + w)) / (kMinSlipStiffness * fz);
    const double sd = slip * std::max(std::abs(x(Model::kVx)), 1.0) + kFreeSpeedFloor;
    (*r)(kZFreeFL + w) = sd * sd;
    bits |= 1u << (kZFreeFL + w);
  }
  return bits;
}

// The kinematic yaw rate for a clipped yaw gyro. At the CG a_y = dvy/dt + r vx,
// so r = a_y / vx, the sideslip acceleration dvy/dt being unknown: it enters
// as noise of sd kSideslipAccel. a_y is the measured specific force corrected
// for gravity through roll and the IMU lever arm (as in fill_estimate). The
// clipped reading still says |r| >= its level L with its sign, so the value
// fused is sign * max(L, sign * a_y / vx). Wheel-speed kinematics (the rear
// track's speed difference) are not used: under braking the wheels' slips
// differ by up to the ABS slip band, which at 20 m/s is metres per second.
// Only above health_min_speed (a_y / vx grows without bound as vx -> 0).
bool TireForceEstimator::kinematic_yaw_rate(const SensorFrame& s, Filter::MeasVec* z, Filter::MeasVec* r) const {
  const EstimatorParams& p = params_;
  const Filter::StateVec& x = filter_.x();
  const double vx = x(Model::kVx);
  if (!s.has(kHasAy) || !std::isfinite(s.ay) || !std::isfinite(s.r) || !(std::abs(vx) > p.health_min_speed)) return false;
  Filter::StateVec xdot;
  filter_.model().evaluate(x, u_, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  const double phi = x(Model::kPhi), rr = x(Model::kR), pr = x(Model::kP);
  const double ay = (s.ay - kGravity * std::sin(phi)) / std::cos(phi) - xdot(Model::kR) * p.imu_x + xdot(Model::kP) * p.imu_z +
                    (rr * rr + pr * pr) * p.imu_y;
  const double sign = s.r >= 0.0 ? 1.0 : -1.0;
  (*z)(kZR) = sign * std::max(std::abs(s.r), sign * ay / vx);
  (*r)(kZR) = (p.sigma_ay * p.sigma_ay + kSideslipAccel * kSideslipAccel) / (vx * vx) + p.sigma_r * p.sigma_r;
  return true;
}

// The tooth-wheel reading of wheel w is the mean speed over the window from
// the last edge before its previous reading to the last edge before now. For
// a speed changing at a constant rate that is omega(t - lag) with
//   lag = since / 2 + (age_prev + age_now) / 2,  E[age] = A / 2,
//   A = min(tooth period 2 pi / (teeth |omega|), sample interval),
// (an edge comes within the last tooth period, and a reading is only made
// when one came within the last sample interval), and the ages add
// domega/dt^2 A^2 / 24 of variance. A reading of 0 says only "below
// wheel_speed_min": its variance is wheel_speed_min^2 / 3 (uniform in [0, min]).
void TireForceEstimator::wheel_reading_model(const SensorFrame& s, Filter::MeasVec* r) {
  const EstimatorParams& p = params_;
  const double pitch = 2.0 * kPi / p.wheel_teeth;
  Filter::StateVec xdot;
  filter_.model().evaluate(filter_.x(), u_, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  for (int w = 0; w < kNumWheels; ++w) {
    u_.omega_lag[w] = 0.0;
    if (!s.has(omega_bit(w))) continue;
    // The window between measurement times (a delayed sample's is earlier
    // than its frame's; the first delayed one repeats an older time: no window).
    const double tau = s.sample_time(4 + w);
    const double since = t_omega_[w] >= 0.0 ? std::clamp(tau - t_omega_[w], 0.0, kMaxWindow) : 0.0;
    t_omega_[w] = tau;
    if (since > 0.0) wheel_interval_ = std::min(wheel_interval_, since);
    if (!(s.omega[w] > 0.0)) {
      (*r)(kZOmegaFL + w) += p.wheel_speed_min * p.wheel_speed_min / 3.0;
      continue;
    }
    (*r)(kZOmegaFL + w) += p.sigma_omega_rel * p.sigma_omega_rel * s.omega[w] * s.omega[w];
    const double om = std::max({std::abs(filter_.x()(Model::kOmega + w)), p.wheel_speed_min, 0.1});
    const double A = std::min(pitch / om, wheel_interval_);
    u_.omega_lag[w] = 0.5 * since + 0.5 * A;
    const double wd = xdot(Model::kOmega + w);
    (*r)(kZOmegaFL + w) += wd * wd * A * A / 24.0;
  }
}

void TireForceEstimator::fill_estimate(const SensorFrame& s) {
  const EstimatorParams& p = params_;
  const Filter::StateVec& x = filter_.x();
  const Filter::StateMat& P = filter_.P();
  TireForceEstimate& e = est_;
  e.t = s.t;
  e.valid = true;
  e.vx = x(Model::kVx);
  e.vy = x(Model::kVy);
  e.r = x(Model::kR);
  e.p = x(Model::kP);
  e.phi = x(Model::kPhi);
  e.vx_var = P(Model::kVx, Model::kVx);
  e.vy_var = P(Model::kVy, Model::kVy);
  for (int w = 0; w < kNumWheels; ++w) {
    e.omega[w] = x(Model::kOmega + w);
    e.fx[w] = x(Model::kFx + w);
    e.fx_var[w] = P(Model::kFx + w, Model::kFx + w);
  }
  for (int a = 0; a < kNumAxles; ++a) {
    e.fy_axle[a] = x(Model::kFy + a);
    e.fy_axle_var[a] = P(Model::kFy + a, Model::kFy + a);
  }

  // Accelerations at the CG: measured where available (Ray 1997 sec. 4),
  // else the model's; the yaw and roll accelerations are the model's.
  Filter::StateVec xdot;
  Filter::MeasVec zp;  // h only when a measured acceleration is missing (its cost is that of f)
  PerWheel<double> cos_delta, sin_delta;  // of the steer angles, for the slip kinematics below
  filter_.model().evaluate(x, u_, &xdot, s.has(kHasAx) && s.has(kHasAy) ? nullptr : &zp, &cos_delta, &sin_delta);
  const double rdot = xdot(Model::kR), pdot = xdot(Model::kP), r = e.r, pr = e.p, phi = e.phi;
  const double ax_m = s.has(kHasAx) ? s.ax : zp(kZAx);
  const double ay_m = s.has(kHasAy) ? s.ay : zp(kZAy);
  const double ax_lever = ax_m + rdot * p.imu_y + r * r * p.imu_x - r * pr * p.imu_z;
  double ax = ax_lever / (1.0 - kGravity * p.pitch_gain);  // quasi-static pitch
  if (p.pitch_dynamics) {
    // The pitch model (pitch_model.hpp), at this frame (pitch_to): its pitch
    // removes gravity from the measured ax, its pitch acceleration the IMU's
    // lever arm. At the first frame it starts settled at the quasi-static
    // pitch's ax (a log may start while braking).
    if (pitch_t_ < 0.0) {
      pitch_.reset();
      set_pitch_input(ax, e.vx);
      pitch_.settle(pitch_in_);
      pitch_t_ = s.t;
    }
    ax = ax_lever + kGravity * std::sin(pitch_.pitch()) - pitch_.pitch_accel() * p.imu_z;
    if (std::isfinite(ax)) set_pitch_input(ax, e.vx);
  }
  double ay = (ay_m - kGravity * std::sin(phi)) / std::cos(phi) - rdot * p.imu_x + pdot * p.imu_z + (r * r + pr * pr) * p.imu_y;

  // Normal loads. Longitudinal: static transfer m a_x h / L, or with
  // pitch_dynamics each axle's load from the pitch model (its dynamic
  // transfer, the static one plus the pitch's CG shift in the steady state). Lateral, per
  // axle, from the estimated roll (the model's roll balance is the whole
  // vehicle's, estimator_params.cpp): the vertical balance of each wheel
  // along the body's vertical, which it cambers with (spring and bar K_s,
  // damper C_s, the roll-centre jacking force h_rc (Y_a cos phi + Fz_a sin phi) / t
  // of the axle's lateral force in body axes, the tires K_t in series, and
  // the wheels' lateral forces' component along the rolled vertical,
  // (Y_r - Y_l) (t / 2) sin phi, Y split by load as below), is exactly
  //   dFz_a t_a (cos phi + K_s / K_t - (Y_a / Fz_a) sin phi)
  //     = K_s tan phi + C_s p + h_rc (Y_a cos phi + Fz_a sin phi),
  // Y_a the axle's lateral force from the measured a_y and the model's yaw
  // acceleration, Fz_a the axle's load.
  const double m = p.mass, g = kGravity, L = p.a + p.b, h = p.cg_height;
  PerAxle<double> fy_inertial = {m * ay * p.b / L + p.yaw_inertia * rdot / L, m * ay * p.a / L - p.yaw_inertia * rdot / L};
  const double dlong = -m * ax * h / (2.0 * L);  // per front wheel (+ when braking)
  const double var_ax = p.sigma_ax * p.sigma_ax, var_ay = p.sigma_ay * p.sigma_ay;
  const double cphi = std::cos(phi), sphi = std::sin(phi), tphi = sphi / cphi;
  for (int a = 0; a < kNumAxles; ++a) {
    const double stat = 0.5 * m * g * (a == kFront ? p.b : p.a) / L;
    const double dl = a == kFront ? dlong : -dlong;
    const double half = p.pitch_dynamics ? 0.5 * pitch_.axle_load(a) : stat + dl;  // one wheel's share of the axle's load
    const double fz_axle = std::max(2.0 * half, 1e-3 * m * g);
    const double ks = p.suspension_roll_stiffness[a], hrc = p.roll_center_height[a], t = p.track[a];
    const double ya = fy_inertial[a];
    // Floor: the bracket is 1 + K_s / K_t - O(0.1) for any car that does not roll over.
    const double den = std::max(cphi + ks / p.tire_roll_stiffness[a] - ya / fz_axle * sphi, 0.5);
    const double dlat = (ks * tphi + p.suspension_roll_damping[a] * pr + hrc * (ya * cphi + fz_axle * sphi)) / (den * t);
    // d dlat / d ay, d dlat / d phi, d dlat / d p, d dlong / d ax (for the variance), to first order
    const double j_ay = m * (a == kFront ? p.b : p.a) / L * hrc / (den * t);
    const double j_phi = (ks + hrc * fz_axle) / (den * t);
    const double j_p = p.suspension_roll_damping[a] / (den * t);
    const double j_ax = m * h / (2.0 * L);
    const double var = j_ax * j_ax * var_ax + j_ay * j_ay * var_ay + j_phi * j_phi * P(Model::kPhi, Model::kPhi) +
                       j_p * j_p * P(Model::kP, Model::kP) + 2.0 * j_phi * j_p * P(Model::kPhi, Model::kP);
    const int wl = wheel_of(a, true), wr = wheel_of(a, false);
    e.fz[wl] = std::max(half - dlat, 0.0);
    e.fz[wr] = std::max(half + dlat, 0.0);
    e.fz_var[wl] = e.fz_var[wr] = var;
    // Per-wheel Fy by normal-load partition.
    const double sum = e.fz[wl] + e.fz[wr];
    const double sl = sum > 0.0 ? e.fz[wl] / sum : 0.5;
    e.fy[wl] = sl * e.fy_axle[a];
    e.fy[wr] = (1.0 - sl) * e.fy_axle[a];
    e.fy_var[wl] = sl * sl * e.fy_axle_var[a];
    e.fy_var[wr] = (1.0 - sl) * (1.0 - sl) * e.fy_axle_var[a];
  }

  // Slip kinematics, with first-order variances over (vx, vy, r, omega).
  for (int w = 0; w < kNumWheels; ++w) {
    const int a = axle_of(w);
    const double xw = a == kFront ? p.a : -p.b, yw = side_sign(w) * 0.5 * p.track[a];
    const double c = cos_delta[w], sn = sin_delta[w];
    const double vxw = e.vx - r * yw, vyw = e.vy + r * xw;
    const double vl = vxw * c + vyw * sn, vt = -vxw * sn + vyw * c;
    const double den = std::max(std::abs(vl), kSlipSpeedFloor);
    const double wR = e.omega[w] * p.wheel_radius;
    e.kappa[w] = (wR - vl) / den;
    e.alpha[w] = std::atan(vt / den);
    // Gradients w.r.t. (vx, vy, r, omega_w).
    Eigen::Vector4d dvl(c, sn, -yw * c + xw * sn, 0.0), dvt(-sn, c, yw * sn + xw * c, 0.0);
    Eigen::Vector4d jk = -dvl / den;
    if (std::abs(vl) > kSlipSpeedFloor) jk -= (wR - vl) / (den * den) * (vl > 0 ? 1.0 : -1.0) * dvl;
    jk(3) = p.wheel_radius / den;
    const double q = 1.0 / (1.0 + (vt / den) * (vt / den));
    Eigen::Vector4d ja = q * dvt / den;
    if (std::abs(vl) > kSlipSpeedFloor) ja -= q * vt / (den * den) * (vl > 0 ? 1.0 : -1.0) * dvl;
    const int idx[4] = {Model::kVx, Model::kVy, Model::kR, Model::kOmega + w};
    Eigen::Matrix4d Pk;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) Pk(i, j) = P(idx[i], idx[j]);
    e.kappa_var[w] = jk.dot(Pk * jk);
    e.alpha_var[w] = ja.dot(Pk * ja);
  }

  // Aligning moments of the front wheels from the tie rods (seed eq. 1, 2).
  for (int side = 0; side < 2; ++side) {
    const int w = side == 0 ? kFL : kFR;
    e.mz_front[side] = s.has(kHasTierod) && p.tierod_cm != 0.0
                           ? (s.tierod[side] - p.tierod_cz * e.fz[w] - p.tierod_cy * e.fy[w]) / p.tierod_cm
                           : std::numeric_limits<double>::quiet_NaN();
  }

  const auto& info = filter_.last_update();
  e.nis = info.nis;
  e.nis_dof = info.dof;
  // Unhealthy while a channel group disagrees with the filter persistently
  // (over the gate for max_reject_time): a fault, or lost track; a single
  // spike, down-weighted, is not.
  // Also unhealthy while the sensor checks hold a fault (sensor_health.hpp).
  e.healthy = !filter_.rejecting_for(p.max_reject_time) && !health_.fault(s.t);
  e.stale = stale_;
  // Locked wheels (TireForceEstimate::locked) and the observable sum of their forces.
  e.fx_locked_sum = e.fx_locked_sum_var = 0.0;
  for (int w = 0; w < kNumWheels; ++w) {
    e.locked[w] = reads_zero_[w] && u_.brake_torque[w] >= p.free_rolling_torque;
    if (!e.locked[w]) continue;
    e.fx_locked_sum += x(Model::kFx + w);
    for (int o = 0; o < kNumWheels; ++o)
      if (reads_zero_[o] && u_.brake_torque[o] >= p.free_rolling_torque) e.fx_locked_sum_var += P(Model::kFx + w, Model::kFx + o);
  }
  for (int w = 0; w < kNumWheels; ++w) {
    if (info.rejected & (1u << (kZOmegaFL + w))) wheel_flag_t_[w] = s.t;
    // A wheel whose speed has not been read for kWheelQuiet (a lost signal:
    // a healthy tooth-wheel sensor gives a reading, 0 when slow, at least
    // every pitch / min_speed = 65 ms) is not consistent either: its speed
    // state runs open loop, so its slip and force are not measured (measured,
    // README dropout2: with an invalid dropout the friction belief of the
    // wheel became confident on 0.05 or 1.29 from them).
    const bool unread = t_omega_[w] >= 0.0 && s.t - t_omega_[w] > kWheelQuiet;
    e.wheel_consistent[w] = !(s.t - wheel_flag_t_[w] < kWheelQuiet) && !health_.wheel_fault(w, s.t) &&
                            !(health_.excluded() & (1u << (kZOmegaFL + w))) && !unread;
  }
  e.P = P;
}

std::string TireForceEstimator::observability_note() const {
  const std::uint32_t s = seen_;
  std::string out;
  auto add = [&](const std::string& line) { out += line + "\n"; };
  int wheels = 0;
  for (int w = 0; w < kNumWheels; ++w)
    if (s & omega_bit(w)) ++wheels;
  if (wheels == 0) add("no wheel speeds: per-wheel Fx not observable (only their sum, through ax); wheel speeds integrated open loop");
  else if (wheels < kNumWheels)
    for (int w = 0; w < kNumWheels; ++w)
      if (!(s & omega_bit(w))) add("no omega_" + std::string(kWheelNames[w]) + ": Fx_" + std::string(kWheelNames[w]) + " observable only through ax (with the other wheels)");
  if (!(s & kHasAx)) add("no ax: total Fx observable only through the wheel equations (relies on the brake/drive torque model)");
  if (!(s & kHasAy)) add("no ay: the sum of the axle Fy observable only through yaw and roll dynamics (weakly)");
  if (!(s & kHasR)) add("no r: yaw rate and the front/rear split of Fy weakly observable");
  if (!(s & kHasP)) add("no p: roll rate and roll angle observable only through gravity in ay (weakly); load transfer less accurate");
  if (!(s & kHasVx)) add("no vx: vx and the slip ratios not observable (vx integrated from the forces; drifts)");
  if (!(s & kHasVy)) add("no vy: vy and the slip angles not observable (vy integrated from the forces; drifts)");
  if (!(s & kHasSteer)) add("no steer: road-wheel steer taken as 0 (only roll and compliance steer)");
  if (!(s & kHasPressure)) add("no brake pressure: brake torque taken as 0 (Fx biased while braking)");
  if (!(s & kHasTierod)) add("no tie-rod forces: aligning moments not estimated (NaN)");
  if (out.empty()) out = "all states observable with this sensor set\n";
  return out;
}

}  // namespace griplab
