#include "experiments/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include <Eigen/Cholesky>

#include "common/units.hpp"

namespace griplab {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Json num(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

bool is_braking(ManeuverType t) {
  return t == ManeuverType::kStraightBrake || t == ManeuverType::kBrakeRamp || t == ManeuverType::kBrakeInTurn || t == ManeuverType::kProfile;
}

}  // namespace

double plant_understeer_gradient(const VehiclePlant& plant) {
  const VehicleParams& v = plant.vehicle();
  const double L = v.wheelbase();
  const double cf = 2.0 * std::abs(plant.tire().kya(plant.static_fz()[kFL]));
  const double cr = 2.0 * std::abs(plant.tire().kya(plant.static_fz()[kRL]));
  return L > 0.0 && cf > 0.0 && cr > 0.0 ? v.mass / L * (v.b / cf - v.a / cr) : 0.0;
}

MetricsRecorder::MetricsRecorder(const Scenario& s, const VehiclePlant& plant, const DriverModel& driver, long n_steps)
    : s_(&s), plant_(&plant), brake_onset_(driver.brake_onset()), steer_begin_(driver.steer_begin()), steer_end_(driver.steer_end()), dt_(plant.dt()) {
  const std::size_t n = static_cast<std::size_t>(n_steps) + 1;
  for (auto* v : {&t_, &x_, &y_, &vx_, &vy_, &r_, &steer_sw_}) v->reserve(n);
  omega_.reserve(n);
  mu_.reserve(n);
  fr_t_.reserve(n / 2 + 8);
  fr_err_.reserve(n / 2 + 8);
  fr_cover_.reserve(n / 2 + 8);
  mu_peak_cache_.reserve(16);
}

void MetricsRecorder::on_step(const TruthFrame& tr, const DriverCommand& cmd) {
  t_.push_back(tr.t);
  x_.push_back(tr.x);
  y_.push_back(tr.y);
  vx_.push_back(tr.vx);
  vy_.push_back(tr.vy);
  r_.push_back(tr.r);
  steer_sw_.push_back(cmd.steer_sw);
  omega_.push_back(tr.omega);
  mu_.push_back(tr.mu);
}

void MetricsRecorder::on_estimate(const TruthFrame& tr, const TireForceEstimate& e, const FrictionBelief& b) {
  if (!e.valid || tr.vx < 1.0) return;
  ++n_est_;
  for (int w = 0; w < 4; ++w) {
    se_fx_[w] += std::pow(e.fx[w] - tr.fx[w], 2);
    se_fy_[w] += std::pow(e.fy[w] - tr.fy[w], 2);
    se_fz_[w] += std::pow(e.fz[w] - tr.fz[w], 2);
    max_fx_[w] = std::max(max_fx_[w], std::abs(tr.fx[w]));
    max_fy_[w] = std::max(max_fy_[w], std::abs(tr.fy[w]));
    max_fz_[w] = std::max(max_fz_[w], std::abs(tr.fz[w]));
  }
  for (int a = 0; a < 2; ++a) {
    const double fya = tr.fy[2 * a] + tr.fy[2 * a + 1];
    se_fya_[a] += std::pow(e.fy_axle[a] - fya, 2);
    max_fya_[a] = std::max(max_fya_[a], std::abs(fya));
  }
  se_vx_ += std::pow(e.vx - tr.vx, 2);
  se_vy_ += std::pow(e.vy - tr.vy, 2);
  se_r_ += std::pow(e.r - tr.r, 2);
  // NEES over the states with a truth (estimation_model.hpp state layout).
  static constexpr int idx[15] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 17, 18};
  Eigen::Matrix<double, 15, 1> err;
  const double tv[15] = {tr.vx, tr.vy, tr.r, tr.p, tr.phi, tr.omega[0], tr.omega[1], tr.omega[2], tr.omega[3],
                         tr.fx[0], tr.fx[1], tr.fx[2], tr.fx[3], tr.fy[0] + tr.fy[1], tr.fy[2] + tr.fy[3]};
  const double ev[15] = {e.vx, e.vy, e.r, e.p, e.phi, e.omega[0], e.omega[1], e.omega[2], e.omega[3],
                         e.fx[0], e.fx[1], e.fx[2], e.fx[3], e.fy_axle[0], e.fy_axle[1]};
  Eigen::Matrix<double, 15, 15> P;
  for (int i = 0; i < 15; ++i) {
    err(i) = ev[i] - tv[i];
    for (int j = 0; j < 15; ++j) P(i, j) = e.P(idx[i], idx[j]);
  }
  Eigen::LDLT<Eigen::Matrix<double, 15, 15>> ldlt(P);
  if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
    const double nees = err.dot(ldlt.solve(err));
    if (std::isfinite(nees)) {
      nees_sum_ += nees;
      ++n_nees_;
    }
  }
  if (e.nis_dof > 0 && std::isfinite(e.nis)) {
    nis_sum_ += e.nis;
    nis_dof_sum_ += e.nis_dof;
    ++n_nis_;
  }
  // Friction belief against the road under each wheel.
  if (tr.vx > 2.0) {
    double err_max = 0.0;
    int covered = 0;
    for (int w = 0; w < 4; ++w) {
      err_max = std::max(err_max, std::abs(b.wheel[w].mu_mean - tr.mu[w]));
      covered += (b.wheel[w].mu_lo <= tr.mu[w] && tr.mu[w] <= b.wheel[w].mu_hi) ? 1 : 0;
    }
    fr_t_.push_back(tr.t);
    fr_err_.push_back(err_max);
    fr_cover_.push_back(covered);
  }
  for (int w = 0; w < 4; ++w) {
    mu_est_last_[w] = b.wheel[w].mu_mean;
    mu_true_last_[w] = tr.mu[w];
  }
  have_belief_ = true;
}

double MetricsRecorder::mu_peak_of(double mu) const {
  for (const auto& [m, p] : mu_peak_cache_)
    if (m == mu) return p;
  double sum = 0.0;
  for (int w = 0; w < 4; ++w) {
    const double fz = plant_->static_fz()[w];
    sum += plant_->tire().peak_fx(fz, road_for_mu(mu)).force / fz;
  }
  const double p = sum / 4.0;
  mu_peak_cache_.emplace_back(mu, p);
  return p;
}

double MetricsRecorder::ideal_distance(double x0, double y0, double v0) const {
  // v dv/dx = -g mu_peak(x): integrate along the straight path from the onset.
  const VehicleParams& v = plant_->vehicle();
  const Road& road = plant_->road();
  double v2 = v0 * v0, x = 0.0;
  const double dx = 0.01;
  while (v2 > 0.0 && x < 1e5) {
    double mu_sum = 0.0;
    for (int w = 0; w < 4; ++w) mu_sum += mu_peak_of(road.mu_at(x0 + x + v.wheel_x(w), y0 + v.wheel_y(w)));
    const double a = kGravity * mu_sum / 4.0;
    if (a <= 0.0) return kNaN;
    if (v2 <= 2.0 * a * dx) return x + v2 / (2.0 * a);
    v2 -= 2.0 * a * dx;
    x += dx;
  }
  return x;
}

Json MetricsRecorder::finish(double wall_s) {
  Json m;
  const std::size_t n = t_.size();
  const ManeuverType type = s_->maneuver.type;
  const bool braking = is_braking(type) && std::isfinite(brake_onset_);
  const double Rw = plant_->vehicle().wheel_radius;

  // Stopping.
  double stop_dist = kNaN, stop_time = kNaN, decel = kNaN, ideal = kNaN, lat_dev = kNaN, v0 = kNaN;
  if (braking && n > 0) {
    std::size_t i0 = 0;
    while (i0 < n && t_[i0] < brake_onset_) ++i0;
    if (i0 < n) {
      v0 = std::hypot(vx_[i0], vy_[i0]);
      double d = 0.0;
      lat_dev = 0.0;
      for (std::size_t i = i0; i < n; ++i) {
        const double sp = std::hypot(vx_[i], vy_[i]);
        lat_dev = std::max(lat_dev, std::abs(y_[i] - y_[i0]));
        if (sp < 0.1) {
          stop_dist = d;
          stop_time = t_[i] - t_[i0];
          break;
        }
        d += sp * dt_;
      }
      if (std::isfinite(stop_time) && stop_time > 0) decel = v0 / stop_time;
      ideal = ideal_distance(x_[i0], y_[i0], v0);
    }
  }
  m["stopping_distance_m"] = num(stop_dist);
  m["stop_time_s"] = num(stop_time);
  m["mean_decel_mps2"] = num(decel);
  m["ideal_stopping_distance_m"] = num(ideal);
  m["stopping_distance_ratio"] = num(stop_dist / ideal);
  m["brake_speed_mps"] = num(v0);
  m["lateral_deviation_m"] = num(lat_dev);

  // Wheel lock.
  {
    PerWheel<double> total{}, longest{}, run{};
    for (std::size_t i = 0; i < n; ++i) {
      for (int w = 0; w < 4; ++w) {
        const bool locked = vx_[i] > 5.0 && omega_[i][w] * Rw < 0.05 * vx_[i];
        if (locked) {
          total[w] += dt_;
          run[w] += dt_;
          longest[w] = std::max(longest[w], run[w]);
        } else {
          run[w] = 0.0;
        }
      }
    }
    m["wheel_lock_time_s"] = *std::max_element(total.begin(), total.end());
    m["wheel_lock_longest_s"] = *std::max_element(longest.begin(), longest.end());
  }

  // Sideslip and yaw-rate error.
  {
    const VehicleParams& v = plant_->vehicle();
    const double L = v.wheelbase();
    const double kus = plant_understeer_gradient(*plant_);
    double beta_max = 0.0, yaw_err = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (vx_[i] > 2.0) beta_max = std::max(beta_max, std::abs(std::atan2(vy_[i], vx_[i])));
      if (vx_[i] > 5.0) {
        const double delta = steer_sw_[i] / v.steering_ratio;
        double rref = vx_[i] * delta / (L + kus * vx_[i] * vx_[i]);
        double mu = 0.0;
        for (int w = 0; w < 4; ++w) mu += mu_peak_of(mu_[i][w]) / 4.0;
        const double bound = mu * kGravity / vx_[i];
        rref = std::clamp(rref, -bound, bound);
        yaw_err = std::max(yaw_err, std::abs(r_[i] - rref));
      }
    }
    m["max_abs_sideslip_deg"] = rad_to_deg(beta_max);
    m["max_abs_yaw_rate_error_dps"] = rad_to_deg(yaw_err);
    m["understeer_gradient_rad_per_mps2"] = kus;
  }

  // FMVSS 126 sine with dwell.
  if (type == ManeuverType::kSineWithDwell && n > 0) {
    auto at = [&](double t) {
      const std::size_t i = std::min(n - 1, static_cast<std::size_t>(std::max(0.0, std::round((t - t_[0]) / dt_))));
      return i;
    };
    const double f = s_->maneuver.frequency;
    const double cos_t = steer_end_;
    // First local yaw-rate peak after the second steering reversal (the
    // lobe of the second half cycle, sign opposite to the first).
    const double sign2 = s_->maneuver.steer >= 0 ? -1.0 : 1.0;
    double peak = 0.0;
    for (std::size_t i = at(steer_begin_ + 0.5 / f); i < at(cos_t + 1.75); ++i) peak = std::max(peak, sign2 * r_[i]);
    const bool in_run = cos_t + 1.75 <= t_.back();
    m["yaw_rate_peak_dps"] = rad_to_deg(peak);
    m["yaw_rate_ratio_1s"] = in_run && peak > 0 ? num(sign2 * r_[at(cos_t + 1.0)] / peak) : Json(nullptr);
    m["yaw_rate_ratio_1_75s"] = in_run && peak > 0 ? num(sign2 * r_[at(cos_t + 1.75)] / peak) : Json(nullptr);
    m["lateral_displacement_m"] = steer_begin_ + 1.07 <= t_.back() ? num(std::abs(y_[at(steer_begin_ + 1.07)] - y_[at(steer_begin_)])) : Json(nullptr);
    m["steer_amplitude_deg"] = rad_to_deg(std::abs(s_->maneuver.steer));
  } else {
    m["yaw_rate_ratio_1s"] = nullptr;
    m["yaw_rate_ratio_1_75s"] = nullptr;
    m["lateral_displacement_m"] = nullptr;
  }

  // Estimation.
  Json est;
  const bool have_est = n_est_ > 0;
  double fx_rel_max = 0.0;
  for (int w = 0; w < 4; ++w) {
    const std::string W(kWheelNames[w]);
    const double fx = std::sqrt(se_fx_[w] / n_est_);
    est["fx_" + W + "_rmse_N"] = have_est ? num(fx) : Json(nullptr);
    est["fy_" + W + "_rmse_N"] = have_est ? num(std::sqrt(se_fy_[w] / n_est_)) : Json(nullptr);
    est["fz_" + W + "_rmse_N"] = have_est ? num(std::sqrt(se_fz_[w] / n_est_)) : Json(nullptr);
    if (max_fx_[w] > 0) fx_rel_max = std::max(fx_rel_max, fx / max_fx_[w]);
  }
  est["fy_f_rmse_N"] = have_est ? num(std::sqrt(se_fya_[0] / n_est_)) : Json(nullptr);
  est["fy_r_rmse_N"] = have_est ? num(std::sqrt(se_fya_[1] / n_est_)) : Json(nullptr);
  est["fx_rmse_rel_max"] = have_est ? num(fx_rel_max) : Json(nullptr);
  est["vx_rmse_mps"] = have_est ? num(std::sqrt(se_vx_ / n_est_)) : Json(nullptr);
  est["vy_rmse_mps"] = have_est ? num(std::sqrt(se_vy_ / n_est_)) : Json(nullptr);
  est["r_rmse_radps"] = have_est ? num(std::sqrt(se_r_ / n_est_)) : Json(nullptr);
  est["nees_mean"] = n_nees_ ? num(nees_sum_ / n_nees_) : Json(nullptr);
  est["nees_dof"] = 15;
  est["nis_mean"] = n_nis_ ? num(nis_sum_ / n_nis_) : Json(nullptr);
  est["nis_dof_mean"] = n_nis_ ? num(nis_dof_sum_ / n_nis_) : Json(nullptr);
  est["samples"] = n_est_;
  m["estimation"] = est;

  // Friction.
  Json fr;
  double mu_e_final = kNaN, mu_t_final = kNaN;
  if (have_belief_) {
    double e = 0, t = 0;
    for (int w = 0; w < 4; ++w) e += mu_est_last_[w] / 4, t += mu_true_last_[w] / 4;
    mu_e_final = e, mu_t_final = t;
    fr["mu_est_final"] = num(e);
    fr["mu_true_final"] = num(t);
    for (int w = 0; w < 4; ++w) fr["mu_" + std::string(kWheelNames[w]) + "_est_final"] = num(mu_est_last_[w]);
    const double t0 = std::isfinite(brake_onset_) ? brake_onset_ : s_->maneuver.start;
    double conv = kNaN;
    if (!fr_err_.empty() && fr_err_.back() <= 0.05) {
      std::size_t i = fr_err_.size();
      while (i > 0 && fr_err_[i - 1] <= 0.05) --i;
      conv = std::max(0.0, fr_t_[i] - t0);
      long cov = 0, tot = 0;
      for (std::size_t j = i; j < fr_cover_.size(); ++j) cov += fr_cover_[j], tot += 4;
      fr["coverage_90"] = tot ? num(static_cast<double>(cov) / tot) : Json(nullptr);
    } else {
      fr["coverage_90"] = nullptr;
    }
    fr["convergence_time_s"] = num(conv);
  } else {
    fr["mu_est_final"] = nullptr;
    fr["mu_true_final"] = nullptr;
    fr["convergence_time_s"] = nullptr;
  }
  m["friction"] = fr;

  const double sim = n * dt_;
  m["runtime"] = Json{{"wall_s", wall_s}, {"sim_s", sim}, {"real_time_factor", wall_s > 0 ? sim / wall_s : 0.0}};

  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%s: stop %.2f m (ideal %.2f m, ratio %.3f) in %.2f s, wheel lock %.3f s, lateral %.2f m, sideslip %.2f deg\n"
                "estimation: Fx rmse max %.1f %% of peak, vx rmse %.3f m/s; friction final %.3f (true %.3f); %.0fx real time",
                s_->name.c_str(), stop_dist, ideal, stop_dist / ideal, stop_time, m["wheel_lock_time_s"].get<double>(), lat_dev,
                m["max_abs_sideslip_deg"].get<double>(), 100.0 * fx_rel_max, have_est ? std::sqrt(se_vx_ / n_est_) : kNaN,
                mu_e_final, mu_t_final,
                wall_s > 0 ? sim / wall_s : 0.0);
  summary_ = buf;
  return m;
}

}  // namespace griplab
