// Sensor-level fault detection for the tire-force estimator (issue 9, item 5).
//
// The filter's own innovation gate sees a fault only while the filter has not
// yet followed it: with the force random walks free to absorb a wrong
// reading, a stuck wheel, an ax bias or a delay disagree for a few samples and
// then look consistent. These checks use what a wrong reading cannot fake:
//
//  1. Repeats (stuck value, clipped / saturated reading): a noisy channel
//     does not give the same value bit for bit several samples in a row. Per
//     channel (ax, ay, r, p, each wheel speed above 0) the rate of exact
//     repeats is learnt (exponential average over ~50 samples, started at 0.5
//     so that a new channel is not trusted to be noisy); a run of n repeats
//     is a fault when rate^n < repeat_false_alarm, n >= 3, and the channel
//     has changed at least 20 times before (evidence that it is noisy). A
//     noise-free channel that stays constant (rate ~ 1) is never flagged; one
//     that changed for a while and then holds a value exactly (a noise-free
//     wheel sensor at steady speed) would be. A wheel speed is excluded
//     until its reading changes.
//  2. Gyro range: a yaw or roll rate reading at the gyro's range
//     (gyro_range, when known) is clipped.
//     A gyro reading caught by 1 or 2 is excluded and is a fault (healthy
//     goes false); the estimator then feeds the yaw-rate channel the
//     kinematic yaw rate a_y / v_x, bounded by the clip level (see
//     TireForceEstimator). A repeating accelerometer reading is only
//     reported (clipped()). (Before 2026-12-17 h-sh a clipped gyro was only
//     reported: excluding the yaw rate without a substitute let the yaw-rate
//     / speed cross-covariance build up and threw vx by about 1.5 m/s when
//     the gyro came back, and the flag sent the peak-aware ABS to the
//     baseline law in the turn.)
//  3. Wheel-speed physics:
//     - rate bound: between two accepted readings a wheel cannot change speed
//       faster than its torques allow: down by (1.5 T_b + |T_d| + R F_lim) / Iw,
//       up by (R F_lim + |T_d|) / Iw (the brake only opposes the motion),
//       F_lim = 1.5 x half the vehicle weight, plus 5 sqrt(2) sigma_omega of
//       noise. A reading outside is excluded (a spike, an open circuit).
//     - zero reading: the tooth-wheel sensor reads 0 only after no edge for
//       2 pi / (teeth omega_min); a 0 sooner than that (minus one sample
//       interval) after a non-zero reading is not the wheel (an open circuit
//       reads as a standing wheel). Zeros are then excluded until the next
//       non-zero reading.
//     Two excluded readings of a wheel within intermittent_window make the
//     wheel faulty (spikes); a single one only excludes the sample.
//  4. Persistent mean of the wheel-speed innovations (bias, delay): an ax
//     bias is absorbed by the force states and then shows as a common
//     innovation of all four wheel speeds (measured: +4 sigma for +2 m/s^2),
//     a delay of the wheel speeds likewise. A two-sided CUSUM on the mean of
//     the fused wheels' normalised innovations (each clipped to +-5, so an
//     outlier counts as 5 sigma), with drift k and threshold h, statistic
//     capped at 2 h so that it clears within h / k samples after the fault.
//     Fault-free braking has a common-mode mean of about -1 sigma (the
//     wheel-reading model's residual lag), so k = 2. It runs only above
//     min_speed and on non-zero wheel readings (near the stop the ABS cycles
//     wheels through 0 and the reading model is coarse).
//
// The estimator leaves the wheel speeds that checks 1 and 3 reject (and
// non-finite or clipped IMU readings, a clipped yaw rate being replaced by
// its kinematic value) out of the update (an excluded wheel gets no
// free-rolling pseudo-measurement either), publishes healthy = false while
// a wheel check, the CUSUM, a clipped gyro or a non-finite IMU reading
// holds a fault (and for fault_hold after it), and per wheel
// wheel_consistent = false while the wheel is excluded or faulty.
//
// Per-step path: no allocation, no I/O, no virtual calls.
#pragma once

#include <array>
#include <cstdint>

#include "common/frames.hpp"
#include "common/wheel.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

class SensorHealth {
 public:
  // Channels screened, in EstChannel order (ax, ay, r, p, omega fl..rr).
  static constexpr int kChannels = 8;

  explicit SensorHealth(const EstimatorParams& p);

  // Before the update: the channels (EstChannel bits) of frame s to exclude.
  // brake_torque, drive_torque: the estimator's torque inputs per wheel
  // (capacity, N m) over the interval since the last frame.
  std::uint32_t screen(const SensorFrame& s, const PerWheel<double>& brake_torque, const PerWheel<double>& drive_torque);

  // After the update: the fused channels' normalised innovations nu / sqrt(S)
  // (index EstChannel; only bits of `used` are read), the frame's wheel
  // readings and the speed estimate (below min_speed the CUSUM is reset).
  void after_update(std::uint32_t used, const double* normalised_innovation, const PerWheel<double>& omega_reading,
                    double vx);

  // A fault is held at time t (any channel, the CUSUM, or within fault_hold of one).
  // (A single implausible reading is excluded but is not a fault.)
  bool fault(double t) const { return t - last_fault_t_ < params_.fault_hold || cusum_alarm_; }
  // Wheel w has a fault held at t (its own, or the common-mode CUSUM).
  bool wheel_fault(int w, double t) const { return t - wheel_fault_t_[w] < params_.fault_hold || cusum_alarm_; }
  std::uint32_t excluded() const { return excluded_now_; }
  // The IMU channels that repeated or sat at the gyro range in this frame
  // (the gyros among them are also excluded).
  std::uint32_t clipped() const { return clipped_now_; }
  bool cusum_alarm() const { return cusum_alarm_; }
  double cusum_plus() const { return g_plus_; }
  double cusum_minus() const { return g_minus_; }
  // Number of samples excluded per channel so far.
  const std::array<long, kChannels>& exclusions() const { return exclusions_; }

 private:
  struct Repeat {
    bool seen = false;
    double last = 0.0;
    int run = 0;         // repeats of `last` so far
    int changes = 0;     // readings that differed from the previous one (counted up to kMinChanges)
    double rate = 0.5;   // learnt probability that a sample repeats the previous one exactly
    int threshold = 1000000;  // run length taken as stuck, fixed at the start of the run
  };
  bool repeat_check(int ch, double value);
  void flag(int ch, double t);  // a persistent fault of channel ch at t

  struct HealthParams {
    bool enabled = true;
    double repeat_false_alarm = 1e-6;
    double gyro_range = 0.0;
    double cusum_drift = 2.0, cusum_threshold = 10.0;
    double min_speed = 5.0;
    double fault_hold = 0.05;
    double intermittent_window = 0.1;
  } params_;
  double wheel_radius_, wheel_inertia_, f_lim_, sigma_omega_, t_zero_;
  double sigma_omega_rel_ = 0.0;  // EstimatorParams::sigma_omega_rel

  std::array<Repeat, kChannels> rep_{};
  PerWheel<double> last_accepted_{0.0, 0.0, 0.0, 0.0};
  PerWheel<double> last_accepted_t_{-1.0, -1.0, -1.0, -1.0};
  PerWheel<double> last_nonzero_t_{-1.0, -1.0, -1.0, -1.0};
  PerWheel<bool> zero_latched_{false, false, false, false};
  PerWheel<double> wheel_fault_t_{-1e9, -1e9, -1e9, -1e9};
  PerWheel<double> reject_t_{-1e9, -1e9, -1e9, -1e9};  // last excluded reading of each wheel
  double last_t_ = -1.0;
  double interval_ = 1e9;  // shortest interval between frames seen
  double last_fault_t_ = -1e9;
  std::uint32_t excluded_now_ = 0;
  std::uint32_t clipped_now_ = 0;
  double g_plus_ = 0.0, g_minus_ = 0.0;
  bool cusum_alarm_ = false;
  std::array<long, kChannels> exclusions_{};
};

}  // namespace griplab
