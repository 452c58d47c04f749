// The 21-state tire-force estimator of Ray (1995 IEEE TCST 3(1); 1997
// Automatica 33(10)): the 8-DOF estimation model (estimation_model.hpp)
// augmented with per-wheel Fx and per-axle Fy and their first derivatives as
// second-order random walks, filtered by the generic EKBF (ekbf.hpp), then
// post-processed (Ray 1997, section 4; seed eq. 1, 2):
//   normal loads  Fz_w = static + longitudinal and lateral load transfer from
//                 measured ax, ay, the roll angle and the estimated yaw and roll
//                 accelerations;
//   per-wheel Fy  by normal-load partition of the axle Fy;
//   slips         kappa = (omega R - v_wx) / |v_wx|, alpha = atan(v_wy / |v_wx|)
//                 from the wheel-centre velocity resolved in the wheel frame;
//   aligning moment of fl, fr from the tie-rod forces when measured:
//                 Mz = (F_tierod - cz Fz - cy Fy) / cm, else NaN.
// Units SI. Offline use over a log is the same sequence of update() calls.
//
// Per-step path: no heap allocation, no I/O, no virtual calls.
#pragma once

#include <cstdint>
#include <string>

#include "common/frames.hpp"
#include "estimation/ekbf.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/pitch_model.hpp"
#include "estimation/sensor_health.hpp"

namespace griplab {

// The filter configuration the estimator runs with: the process-noise
// intensities and sensor variances of `p` on the state and measurement
// vectors, its form, sub-step, gating and down-weighting.
Ekbf<EstimationModel>::Config estimator_filter_config(const EstimatorParams& p);

class TireForceEstimator {
 public:
  explicit TireForceEstimator(const EstimatorParams& params);

  // Feeds one SensorFrame. Uses only the channels whose valid bit is set;
  // propagates the model from the last time to s.t (inputs held from the
  // previous frame, i.e. zero-order hold), then fuses. The filter starts at
  // the first frame with a moving wheel (reading > 0) or a ground speed, or
  // after 0.05 s of zero wheel speeds (at rest); until then the estimate's
  // `valid` is false. Start: vx from the ground-speed sensor if valid, else
  // from the wheel speeds; forces from the measured accelerations.
  const TireForceEstimate& update(const SensorFrame& s);
  const TireForceEstimate& estimate() const { return est_; }

  // After the first update: which states lose observability with the
  // channels seen so far (one line per finding; "all states observable" if none).
  std::string observability_note() const;

  // Channels (SensorBit mask) seen valid at least once.
  std::uint32_t channels_seen() const { return seen_; }
  const EstimatorParams& params() const { return params_; }
  const EstimationModel& model() const { return filter_.model(); }
  const Ekbf<EstimationModel>& filter() const { return filter_; }
  // Number of updates in which a channel group was rejected by the gate.
  const std::array<long, kEstGroups>& rejections() const { return filter_.rejections(); }
  // The sensor-level fault checks (what they excluded, their CUSUM).
  const SensorHealth& sensor_health() const { return health_; }
  // Per wheel, the scale s_w of the adaptive force noise
  // (EstimatorParams::adaptive_force_noise; 1: nothing added).
  const PerWheel<double>& force_noise_scale() const { return force_noise_scale_; }
  // Per wheel, v_max,w of the scale's speed bound (EstimatorParams::force_noise_max_speed);
  // 0 until the reading interval is known.
  const PerWheel<double>& force_noise_max_speed() const { return force_noise_vmax_; }
  // The accelerometer's ax was left out of the last update because the
  // common-mode CUSUM was in alarm (EstimatorParams::common_mode_excludes_ax).
  bool ax_excluded() const { return ax_excluded_; }
  // With ax_rejoin_on_agreement, while ax is suspect: its normalised
  // innovation against the full S = H P H' + R at the last frame's prior
  // (NaN when not computed).
  double ax_shadow_innovation() const { return ax_nu_; }
  // The pitch and heave model behind the normal loads' longitudinal transfer
  // (used when EstimatorParams::pitch_dynamics is set).
  const PitchModel& pitch_model() const { return pitch_; }
  // The model's longitudinal force bias EstInput::x_bias, N
  // (EstimatorParams::x_bias_time; 0 while off).
  double x_bias() const { return x_bias_; }

 private:
  EstInput input_from(const SensorFrame& s) const;
  void fill_estimate(const SensorFrame& s);
  void constrain_forces();
  // Locked wheels (last reading 0, brake capacity above the tire's torque):
  // the pseudo-measurement dFx_w/dt = 0 (EstimatorParams::locked_hold).
  void hold_locked_forces(const SensorFrame& s, std::uint32_t used);
  // Innovation-matched force process noise (EstimatorParams::adaptive_force_noise):
  // the extra dFx variance over the interval dt before a prediction, and the
  // per-wheel scale's update from the wheels' normalised innovations.
  void inflate_force_noise(double dt);
  bool exclude_ax(const SensorFrame& s, std::uint32_t used);
  void adapt_force_noise(double t, std::uint32_t used, const double* normalised_innovation);
  // The two-stage X-force bias (EstimatorParams::x_bias_time): the
  // sensitivity from the shadow filter, then b's scalar update; `tb`: each
  // wheel's brake capacity over the interval.
  bool bias_on() const { return params_.x_bias_time > 0.0; }
  double bias_delta() const { return kBiasDelta * params_.mass; }
  void bias_sensitivity(const Ekbf<EstimationModel>::UpdateInfo* info);
  void adapt_x_bias(double t, const Ekbf<EstimationModel>::UpdateInfo& info, const PerWheel<double>& tb);
  void pitch_to(double t);
  void set_pitch_input(double ax, double vx);
  // `wheels`: the measurement mask (a wheel excluded by the sensor checks gets none).
  std::uint32_t free_rolling(const SensorFrame& s, std::uint32_t wheels, Ekbf<EstimationModel>::MeasVec* r);
  // A clipped yaw gyro: its channel gets the kinematic yaw rate (into *z, *r);
  // false where that is not available (no ay, too slow).
  bool kinematic_yaw_rate(const SensorFrame& s, Ekbf<EstimationModel>::MeasVec* z, Ekbf<EstimationModel>::MeasVec* r) const;
  // Sets u_.omega_lag and adds the reading-model variances to *r.
  void wheel_reading_model(const SensorFrame& s, Ekbf<EstimationModel>::MeasVec* r);

  EstimatorParams params_;
  Ekbf<EstimationModel> filter_;
  SensorHealth health_;
  PitchModel pitch_;
  PitchModel::Input pitch_in_{};  // its input, held since the last frame
  double pitch_t_ = -1.0;         // time it has been integrated to (< 0: not started)
  EstInput u_{};           // inputs held since the last frame
  TireForceEstimate est_{};
  std::uint32_t seen_ = 0;
  bool started_ = false;
  double first_t_ = -1.0;  // time of the first frame
  PerWheel<double> t_omega_{-1.0, -1.0, -1.0, -1.0};  // measurement time of each wheel's last reading
  // SensorBit mask of the stamped channels (SensorFrame::sample_t) whose
  // latest sample came stale (stamped before its frame: a delayed message).
  std::uint32_t stale_ = 0;
  double wheel_interval_ = 1e9;
  PerWheel<double> free_since_{-1.0, -1.0, -1.0, -1.0};
  PerWheel<double> settled_since_{-1.0, -1.0, -1.0, -1.0};  // since when R |Fx_w| < free_rolling_torque (free_rolling_settled)
  PerWheel<bool> reads_zero_{};  // each wheel's last reading was 0 (below wheel_speed_min)
  PerWheel<double> last_reading_{};  // each wheel's last reading the sensor checks let through, rad/s
  PerWheel<double> force_noise_scale_{1.0, 1.0, 1.0, 1.0};  // s_w of the adaptive force noise
  // Speed bound of the adaptive force noise (EstimatorParams::force_noise_max_speed):
  // v_max,w for the reading interval it was computed for.
  PerWheel<double> force_noise_vmax_{0.0, 0.0, 0.0, 0.0};
  double force_noise_vmax_interval_ = -1.0;
  bool ax_excluded_ = false;
  // Two-stage X-force bias (EstimatorParams::x_bias_time).
  static constexpr double kBiasDelta = 0.01;  // m/s^2: the shadow filter's step in b, over the mass
  Ekbf<EstimationModel> shadow_;  // the filter, started each step at x + delta V, with b + delta
  double x_bias_ = 0.0;      // b = EstInput::x_bias, N
  // The gyro's yaw acceleration (ay_lever_gyro_rdot): last reading, its time,
  // the low-passed derivative and whether it has one.
  double gyro_prev_r_ = 0.0, gyro_prev_t_ = -1.0, gyro_rdot_ = 0.0;
  bool gyro_rdot_valid_ = false;
  double x_bias_var_ = 0.0;  // its variance, N^2
  double x_bias_t_ = -1.0;   // time of its last update (< 0: none)
  bool x_bias_ok_ = false;   // this step's S and V are derivatives (the two filters gated alike)
  Ekbf<EstimationModel>::StateVec x_bias_V_ = Ekbf<EstimationModel>::StateVec::Zero();  // V = dx/db, 1/N in x's units
  std::array<double, kEstMeasurements> x_bias_S_{};  // S_c = d h_c(x^-) / d b
  bool ax_suspect_ = false;  // left out since a common-mode alarm, until it agrees again (ax_rejoin_on_agreement)
  double ax_nu_ = 0.0;       // ax_shadow_innovation()
  double ax_jump_t_ = -1e9;     // last frame on which fused ax was over its one-channel gate
  double cusum_rise_t_ = -1.0;  // frame on which the common-mode CUSUM last left 0 (< 0: at 0)
  double cusum_alarm_t_ = -1e9;  // frame on which the common-mode CUSUM's alarm last went up
  double wheel_gate_ = 0.0;  // chi2(1, gate_probability): the gate of one wheel-speed channel
  PerWheel<double> wheel_flag_t_{-1e9, -1e9, -1e9, -1e9};  // last time each wheel's speed was over the gate
};

}  // namespace griplab
