// Metrics of a closed-loop run (SPEC "Output of griplab run", metrics.json).
// Definitions (README "Metrics"):
// - stopping_distance_m: path length from brake onset until the speed is
//   below 0.1 m/s; stop_time_s the time it takes; mean_decel_mps2 = v0 / stop_time_s.
// - ideal_stopping_distance_m: v0^2 / (2 mu_peak g) integrated along the
//   straight path from the onset position, mu_peak the plant tire's peak
//   friction coefficient (peak |Fx| / Fz at the static load) on the road under
//   each wheel, averaged over the four wheels.
// - wheel_lock_time_s: for each wheel, the time its speed omega R is below 5 %
//   of the vehicle speed while the vehicle is above 5 m/s; the largest of the
//   four. wheel_lock_longest_s: the longest single episode.
// - lateral_deviation_m: max |y - y(onset)| after brake onset (braking maneuvers).
// - max_abs_sideslip_deg: max |atan(vy / vx)| while vx > 2 m/s.
// - max_abs_yaw_rate_error_dps: max |r - r_ref|, r_ref of the linear bicycle
//   model (plant tire's cornering stiffness at the static loads, the
//   vehicle's understeer gradient) bounded by mu g / vx, while vx > 5 m/s.
// - estimation.*: RMS errors of the estimates against the plant's truth over
//   the estimator updates while vx > 1 m/s; NEES over the 15 states that have
//   a truth (vx vy r p phi, omega x4, Fx x4, Fy axle x2), NIS of the update.
// - friction.*: final estimate and truth (means over the wheels), and the
//   convergence time: from brake onset (or the maneuver start) to the time
//   after which every wheel's estimate stays within 0.05 of the truth.
// - sine with dwell: yaw-rate ratios (FMVSS 126) and lateral displacement.
// A metric that does not apply is null.
#pragma once

#include <string>
#include <vector>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "experiments/maneuver.hpp"
#include "experiments/scenario.hpp"
#include "plant/vehicle_plant.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

// The plant's understeer gradient K_us = m / L (b / C_f - a / C_r), rad s^2/m,
// with C_f, C_r each axle's cornering stiffness of the plant's tire at the
// static loads (the yaw-rate-error metric's reference, and what the split-
// friction driver knows of his car); 0 when L or a stiffness is not positive.
double plant_understeer_gradient(const VehiclePlant& plant);

class MetricsRecorder {
 public:
  MetricsRecorder(const Scenario& s, const VehiclePlant& plant, const DriverModel& driver, long n_steps);
  // After each plant step (no allocation: storage reserved up front).
  void on_step(const TruthFrame& tr, const DriverCommand& cmd);
  // After each estimator update.
  void on_estimate(const TruthFrame& tr, const TireForceEstimate& e, const FrictionBelief& b);
  Json finish(double wall_s);
  std::string summary() const { return summary_; }

 private:
  double mu_peak_of(double mu) const;
  double ideal_distance(double x0, double y0, double v0) const;

  const Scenario* s_;
  const VehiclePlant* plant_;
  double brake_onset_, steer_begin_, steer_end_;
  double dt_;
  // per step (plant rate)
  std::vector<double> t_, x_, y_, vx_, vy_, r_, steer_sw_;
  std::vector<PerWheel<double>> omega_;
  std::vector<PerWheel<double>> mu_;
  // estimation sums
  long n_est_ = 0, n_nees_ = 0, n_nis_ = 0;
  PerWheel<double> se_fx_{}, se_fy_{}, se_fz_{}, max_fx_{}, max_fy_{}, max_fz_{};
  PerAxle<double> se_fya_{}, max_fya_{};
  double se_vx_ = 0, se_vy_ = 0, se_r_ = 0, nees_sum_ = 0, nis_sum_ = 0, nis_dof_sum_ = 0;
  // friction time series (estimator rate)
  std::vector<double> fr_t_, fr_err_;
  std::vector<int> fr_cover_;
  PerWheel<double> mu_est_last_{}, mu_true_last_{};
  bool have_belief_ = false;
  std::string summary_;
  mutable std::vector<std::pair<double, double>> mu_peak_cache_;
};

}  // namespace griplab
