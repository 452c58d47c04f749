#include "estimation/sensor_health.hpp"

#include <algorithm>
#include <cmath>

#include "common/units.hpp"

namespace griplab {

namespace {
constexpr double kRepeatRateGain = 0.02;  // exponential average of the repeat rate (~50 samples)
constexpr double kRepeatRateFloor = 1e-3; // the learnt repeat rate is taken as at least this
constexpr int kMinRepeats = 3;            // never fewer repeats than this for a stuck verdict
constexpr int kMinChanges = 20;           // a channel must have changed this often before a run counts (evidence of noise)
constexpr double kLimFriction = 1.5;      // road force on one wheel at most this x half the vehicle weight
constexpr double kPadMargin = 1.5;        // brake torque capacity at most this x the nominal (pad friction)
constexpr double kNoiseSigmas = 5.0;      // readings may differ by this many sqrt(2) sigma_omega of noise
constexpr double kClip = 5.0;             // normalised innovations clipped to +- this in the CUSUM
constexpr double kRangeTolerance = 1e-6;  // relative: a reading this close to the range is at the range
}  // namespace

SensorHealth::SensorHealth(const EstimatorParams& p) {
  params_.enabled = p.sensor_checks;
  params_.repeat_false_alarm = p.repeat_false_alarm;
  params_.gyro_range = p.gyro_range;
  params_.cusum_drift = p.wheel_cusum_drift;
  params_.cusum_threshold = p.wheel_cusum_threshold;
  params_.min_speed = p.health_min_speed;
  params_.fault_hold = p.fault_hold;
  params_.intermittent_window = p.intermittent_window;
  wheel_radius_ = p.wheel_radius;
  wheel_inertia_ = p.wheel_inertia > 0.0 ? p.wheel_inertia : 1.0;
  f_lim_ = kLimFriction * 0.5 * p.mass * kGravity;
  sigma_omega_ = p.sigma_omega;
  sigma_omega_rel_ = p.sigma_omega_rel;
  t_zero_ = p.wheel_speed_min > 0.0 ? 2.0 * kPi / (p.wheel_teeth * p.wheel_speed_min) : 0.0;
}

void SensorHealth::flag(int ch, double t) {
  last_fault_t_ = t;
  if (ch >= kZOmegaFL && ch < kZOmegaFL + kNumWheels) wheel_fault_t_[ch - kZOmegaFL] = t;
}

// true: the reading repeats the channel's previous one exactly for at least
// the run length that a noisy channel gives with probability below
// repeat_false_alarm.
bool SensorHealth::repeat_check(int ch, double value) {
  Repeat& r = rep_[ch];
  if (!r.seen) {
    r.seen = true;
    r.last = value;
    return false;
  }
  const bool same = value == r.last;
  if (same) {
    if (r.run == 0) {  // a run starts: its threshold from the rate learnt before it
      const double rate = std::max(r.rate, kRepeatRateFloor);
      r.threshold = rate >= 1.0 ? 1000000 : std::max(kMinRepeats, static_cast<int>(std::ceil(std::log(params_.repeat_false_alarm) / std::log(rate))));
    }
    ++r.run;
  } else {
    r.run = 0;
    if (r.changes < kMinChanges) ++r.changes;
  }
  const bool stuck = same && r.changes >= kMinChanges && r.run >= r.threshold;
  if (!stuck) r.rate += kRepeatRateGain * ((same ? 1.0 : 0.0) - r.rate);  // a stuck run does not teach the rate
  r.last = value;
  return stuck;
}

std::uint32_t SensorHealth::screen(const SensorFrame& s, const PerWheel<double>& brake_torque, const PerWheel<double>& drive_torque) {
  excluded_now_ = 0;
  clipped_now_ = 0;
  if (!params_.enabled) return 0;
  const double t = s.t;
  if (last_t_ >= 0.0 && t > last_t_) interval_ = std::min(interval_, t - last_t_);
  last_t_ = t;
  std::uint32_t out = 0;

  // IMU: repeats and the gyro range.
  const std::uint32_t imu_bits[4] = {kHasAx, kHasAy, kHasR, kHasP};
  const double imu[4] = {s.ax, s.ay, s.r, s.p};
  for (int c = 0; c < 4; ++c) {
    if (!s.has(imu_bits[c])) continue;
    const bool bad = !std::isfinite(imu[c]);
    bool clip = !bad && repeat_check(c, imu[c]);
    if (!bad && !clip && (c == kZR || c == kZP) && params_.gyro_range > 0.0)
      clip = std::abs(imu[c]) >= params_.gyro_range * (1.0 - kRangeTolerance);
    // A non-finite reading is excluded and a fault. A repeating / clipped
    // gyro reading says only |rate| >= the clip level: it is excluded (the
    // estimator feeds the yaw-rate channel the kinematic yaw rate instead)
    // and is a fault. A repeating accelerometer is only reported (clipped()).
    if (bad || (clip && (c == kZR || c == kZP))) {
      out |= 1u << c;
      flag(c, t);
    }
    if (clip) clipped_now_ |= 1u << c;
  }

  // Wheel speeds.
  for (int w = 0; w < kNumWheels; ++w) {
    if (!s.has(omega_bit(w))) continue;
    const int ch = kZOmegaFL + w;
    const double om = s.omega[w];
    bool bad = !std::isfinite(om) || om < 0.0;
    bool persistent = bad;
    if (!bad && om == 0.0) {
      // A 0 comes only after no edge for t_zero: sooner after a non-zero
      // reading, it is not the wheel. Then zeros until a non-zero reading.
      const double interval = interval_ < 1.0 ? interval_ : 0.0;
      if (zero_latched_[w] || (last_nonzero_t_[w] >= 0.0 && t - last_nonzero_t_[w] < t_zero_ - interval)) {
        zero_latched_[w] = true;
        bad = persistent = true;
      }
    } else if (!bad) {
      zero_latched_[w] = false;
      if (repeat_check(ch, om)) {
        bad = persistent = true;
      } else if (last_accepted_t_[w] >= 0.0 && last_accepted_[w] > 0.0) {
        // Rate bound since the last accepted reading (the readings are
        // window means: allow one more interval for the windows' spread).
        const double dt = t - last_accepted_t_[w] + std::min(interval_, 0.2);
        const double td = std::abs(drive_torque[w]);
        const double up = (wheel_radius_ * f_lim_ + td) / wheel_inertia_;
        const double down = (kPadMargin * std::max(brake_torque[w], 0.0) + td + wheel_radius_ * f_lim_) / wheel_inertia_;
        const double rel = sigma_omega_rel_ * std::max(om, last_accepted_[w]);
        const double sd = rel > 0.0 ? std::sqrt(sigma_omega_ * sigma_omega_ + rel * rel) : sigma_omega_;
        const double noise = kNoiseSigmas * std::sqrt(2.0) * sd;
        const double d = om - last_accepted_[w];
        bad = d > up * dt + noise || -d > down * dt + noise;
        if (bad) {
          // Intermittent: a second implausible reading within the window.
          if (t - reject_t_[w] <= params_.intermittent_window) persistent = true;
          reject_t_[w] = t;
        }
      }
      if (!bad) last_nonzero_t_[w] = t;
    }
    if (bad) {
      out |= 1u << ch;
      ++exclusions_[ch];
      if (persistent) flag(ch, t);
    } else {
      last_accepted_[w] = om;
      last_accepted_t_[w] = t;
    }
  }
  for (int c = 0; c < 4; ++c)
    if (out & (1u << c)) ++exclusions_[c];
  excluded_now_ = out;
  return out;
}

void SensorHealth::after_update(std::uint32_t used, const double* nu, const PerWheel<double>& omega_reading, double vx) {
  if (!params_.enabled) return;
  if (!(std::abs(vx) > params_.min_speed)) {  // near the stop: nothing judged
    g_plus_ = g_minus_ = 0.0;
    cusum_alarm_ = false;
    return;
  }
  double sum = 0.0;
  int n = 0;
  for (int w = 0; w < kNumWheels; ++w) {
    const int ch = kZOmegaFL + w;
    if (!(used & (1u << ch)) || !(omega_reading[w] > 0.0) || !std::isfinite(nu[ch])) continue;
    sum += std::clamp(nu[ch], -kClip, kClip);
    ++n;
  }
  if (n == 0) return;
  const double e = sum / n, k = params_.cusum_drift, h = params_.cusum_threshold;
  g_plus_ = std::min(2.0 * h, std::max(0.0, g_plus_ + e - k));
  g_minus_ = std::min(2.0 * h, std::max(0.0, g_minus_ - e - k));
  cusum_alarm_ = g_plus_ > h || g_minus_ > h;
}

}  // namespace griplab
