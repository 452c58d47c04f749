#include "estimation/estimator_params.hpp"

#include <cmath>
#include <string>

#include "common/error.hpp"
#include "common/units.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

double rolling_radius_at(const MagicFormula& tire, double fz) {
  // Omega depends weakly on R_e: two passes, as the plant's initial state.
  const double v_ref = tire.longvl() > 0.0 ? tire.longvl() : 16.7;  // LONGVL, the .tir default 16.7 m/s when absent
  const double re = tire.effective_rolling_radius(fz, v_ref / tire.unloaded_radius());
  return tire.effective_rolling_radius(fz, v_ref / re);
}

double nominal_rolling_radius(const MagicFormula& tire, const VehicleParams& v) {
  double sum = 0.0;
  for (int a = 0; a < kNumAxles; ++a) sum += rolling_radius_at(tire, v.static_fz(a));
  return sum / kNumAxles;
}

EstimatorParams estimator_params_from_vehicle(const VehicleParams& v) {
  EstimatorParams p;
  // The plant rolls on the tire's effective rolling radius, not on the
  // vehicle file's wheel_radius_m (volvo_v40: 0.312 against 0.305, a
  // free-rolling slip offset of +0.02 in the estimate; uahl_vehicle: 0.320
  // against 0.337, -0.05).
  if (v.tire_file.empty()) {
    p.wheel_radius = v.wheel_radius;
  } else {
    const MagicFormula tire(load_tir_file(v.tire_file));
    p.wheel_radius = nominal_rolling_radius(tire, v);
    p.unloaded_radius = tire.unloaded_radius();
    // dR_e/dFz by a central difference of +-20 % about the mean static load.
    const double fz0 = 0.5 * (v.static_fz(kFront) + v.static_fz(kRear));
    p.rolling_radius_static_fz = fz0;
    p.rolling_radius_load_slope =
        (rolling_radius_at(tire, 1.2 * fz0) - rolling_radius_at(tire, 0.8 * fz0)) / (0.4 * fz0);
  }
  p.mass = v.mass;
  p.sprung_mass = v.sprung_mass();
  p.yaw_inertia = v.yaw_inertia;
  p.roll_inertia = v.roll_inertia;
  p.a = v.a;
  p.b = v.b;
  p.cg_height = v.cg_height;
  p.track = v.track;
  p.roll_center_height = v.roll_center_height;
  const double L = v.wheelbase();
  // Roll. The wheels camber with the body and move along its vertical (the
  // plant's sliding pillar with the roll centre set by the jacking force), so
  // a contact lies where the body's vertical through its wheel meets the road
  // and the CG is h tan(phi) outboard of the contacts' mid-line. Moment
  // balance about the CG (steady), with the wheels' gyroscopic moment
  // r sum(I_w omega_w) = a_y sum(I_w) / R:
  //   sum_a dFz_a t_a = m h (a_y + g tan phi) + a_y sum(I_w) / R.
  // Per axle, the vertical balance of each wheel along the body's vertical
  // (spring and bar K_s = 0.5 k t^2 + k_arb, the roll-centre jacking force
  // h_rc Y_a / t, the tires K_t = 0.5 k_t t^2 in series) gives
  //   dFz_a t_a (1 + K_s / K_t) = K_s phi + h_rc (Y_a + Fz_a phi)   (first order;
  // TireForceEstimator::fill_estimate uses the exact form), with Y_a = m_a a_y,
  // Fz_a = m_a g, m_a = m (b | a) / L. Summed over the axles and solved for phi:
  //   phi (sum K_ser - m g h + g sum f_a h_rc,a m_a) = a_y (m h + sum(I_w) / R - sum f_a h_rc,a m_a),
  //   K_ser = K_s K_t / (K_s + K_t), f_a = K_t / (K_s + K_t).
  // The model's steady roll, (K_phi - m_s g h') phi = m_s h' a_y, is that
  // balance with m_s h' = m h + sum(I_w) / R - sum f_a h_rc,a m_a and
  // K_phi = sum K_ser + g sum(I_w) / R (its gravity term m_s g h' phi counts
  // the gyroscopic part of h', which has no weight). The textbook h' = h -
  // h_axis of the sprung mass alone gave m_s h' 16 % short on the sedan (the
  // unsprung masses' and the wheels' gyroscopic moments, and the roll centres'
  // share taken at the tires rather than at the springs), and a roll angle 13 %
  // low at the limit.
  const double kt = v.tire_vertical_stiffness > 0.0 ? v.tire_vertical_stiffness : 200000.0;  // 0 in the file = the VehicleParams default
  const double gyro = 4.0 * v.wheel_inertia / p.wheel_radius;  // kg m: sum(I_w) / R
  double k_ser = 0.0, geometric = 0.0;
  for (int a = 0; a < kNumAxles; ++a) {
    const double t2 = v.track[a] * v.track[a];
    const double k_susp = 0.5 * v.spring[a] * t2 + v.antiroll[a], k_tire = 0.5 * kt * t2;
    p.suspension_roll_stiffness[a] = k_susp;
    p.tire_roll_stiffness[a] = k_tire;
    p.suspension_roll_damping[a] = 0.5 * v.damper[a] * t2;
    k_ser += k_susp * k_tire / (k_susp + k_tire);
    const double m_a = v.mass * (a == kFront ? v.b : v.a) / L;
    geometric += k_tire / (k_susp + k_tire) * v.roll_center_height[a] * m_a;
  }
  p.roll_arm = (v.mass * v.cg_height + gyro - geometric) / p.sprung_mass;
  p.roll_stiffness = k_ser + kGravity * gyro;
  p.roll_damping = p.suspension_roll_damping[kFront] + p.suspension_roll_damping[kRear];
  p.wheel_inertia = v.wheel_inertia;
  p.brake_gain = v.brake_gain;
  p.steering_ratio = v.steering_ratio;
  p.ackermann = v.ackermann;
  p.roll_steer = v.roll_steer;
  p.compliance_steer = v.compliance_steer;
  p.drag = 0.5 * v.air_density * v.drag_area;
  p.rolling_resistance = v.rolling_resistance;
  // Quasi-static pitch on the springs, pitch centre at the ground:
  // K_theta = 2 (k_f a^2 + k_r b^2), theta = -m_s h a_x / K_theta (nose down when braking).
  const double k_theta = 2.0 * (v.spring[kFront] * v.a * v.a + v.spring[kRear] * v.b * v.b);
  p.pitch_gain = -p.sprung_mass * v.cg_height / k_theta;
  p.pitch_inertia = v.pitch_inertia;
  p.unsprung_mass = v.unsprung_mass;
  p.spring = v.spring;
  p.damper = v.damper;
  p.suspension_travel = v.suspension_travel;
  p.bump_stop_stiffness = v.bump_stop_stiffness;
  p.tire_vertical_stiffness = kt;
  p.tire_vertical_damping = v.tire_vertical_damping > 0.0 ? v.tire_vertical_damping : 500.0;  // 0 = the VehicleParams default
  p.imu_x = v.imu_x;
  p.imu_y = v.imu_y;
  p.imu_z = v.imu_z;
  p.tierod_cz = v.tierod_cz;
  p.tierod_cy = v.tierod_cy;
  p.tierod_cm = v.tierod_cm;
  return p;
}

void parse_estimator_keys(JsonObject& est, EstimatorParams* p) {
  const std::string form = est.string_or("form", "kalman_bucy");
  if (form == "kalman_bucy") p->form = FilterForm::kKalmanBucy;
  else if (form == "continuous_discrete") p->form = FilterForm::kContinuousDiscrete;
  else est.fail("form", "expected \"kalman_bucy\" or \"continuous_discrete\", got \"" + form + "\"");

  // Model errors: the estimator believes these, the plant does not.
  const double mass_scale = est.positive_or("mass_scale", 1.0);
  p->mass *= mass_scale;
  p->sprung_mass *= mass_scale;
  p->yaw_inertia *= est.positive_or("yaw_inertia_scale", 1.0);
  p->roll_inertia *= est.positive_or("roll_inertia_scale", 1.0);
  const double pad = est.positive_or("pad_friction_scale", 1.0);
  p->brake_gain[kFront] *= pad;
  p->brake_gain[kRear] *= pad;

  p->wheel_rolling_resistance = est.boolean_or("rolling_resistance", p->wheel_rolling_resistance);
  p->loaded_radius_lever = est.boolean_or("loaded_radius_lever", p->loaded_radius_lever);
  p->fy_load_split = est.boolean_or("fy_load_split", p->fy_load_split);
  p->pitch_dynamics = est.boolean_or("pitch_dynamics", p->pitch_dynamics);
  p->max_substep = est.positive_or("max_substep_s", p->max_substep);
  p->wheel_teeth = est.integer_or("wheel_teeth", p->wheel_teeth);
  if (p->wheel_teeth < 1 || p->wheel_teeth > 1000) est.fail("wheel_teeth", "expected a tooth count from 1 to 1000");
  p->wheel_speed_min = est.number_or("wheel_speed_min_radps", p->wheel_speed_min);
  if (!(p->wheel_speed_min >= 0.0 && p->wheel_speed_min < 100.0)) est.fail("wheel_speed_min_radps", "expected a speed from 0 to 100 rad/s");
  p->q_v = est.nonnegative_or("q_v_m2_per_s3", p->q_v);
  p->q_r = est.nonnegative_or("q_r_rad2_per_s3", p->q_r);
  p->q_phi = est.nonnegative_or("q_phi_rad2_per_s", p->q_phi);
  p->q_omega = est.nonnegative_or("q_omega_rad2_per_s3", p->q_omega);
  p->q_dfx = est.positive_or("q_dfx_N2_per_s3", p->q_dfx);
  p->q_dfy = est.positive_or("q_dfy_N2_per_s3", p->q_dfy);
  p->q_f = est.nonnegative_or("q_f_N2_per_s", p->q_f);
  p->sigma_ax = est.positive_or("sigma_ax_mps2", p->sigma_ax);
  p->sigma_ay = est.positive_or("sigma_ay_mps2", p->sigma_ay);
  p->ax_model_error = est.nonnegative_or("ax_model_error_mps2", p->ax_model_error);
  p->x_bias_time = est.nonnegative_or("x_bias_time_constant_s", p->x_bias_time);
  p->x_bias_sd = est.positive_or("x_bias_sd_mps2", p->x_bias_sd);
  p->x_bias_drift = est.nonnegative_or("x_bias_drift_mps2", p->x_bias_drift);
  p->x_bias_max = est.nonnegative_or("x_bias_max_mps2", p->x_bias_max);
  if (!(p->x_bias_max <= 5.0)) est.fail("x_bias_max_mps2", "expected an acceleration from 0 to 5 m/s^2");
  p->sigma_r = est.positive_or("sigma_r_radps", p->sigma_r);
  p->sigma_p = est.positive_or("sigma_p_radps", p->sigma_p);
  p->sigma_omega = est.positive_or("sigma_omega_radps", p->sigma_omega);
  p->sigma_omega_rel = est.nonnegative_or("sigma_omega_rel", p->sigma_omega_rel);
  if (!(p->sigma_omega_rel < 0.1)) est.fail("sigma_omega_rel", "expected a relative noise from 0 to 0.1 (exclusive)");
  p->sigma_vx = est.positive_or("sigma_vx_mps", p->sigma_vx);
  p->sigma_vy = est.positive_or("sigma_vy_mps", p->sigma_vy);
  p->gss_x = est.number_or("gss_x_m", p->gss_x);
  p->gss_y = est.number_or("gss_y_m", p->gss_y);
  p->gating = est.boolean_or("gating", p->gating);
  p->gate_probability = est.number_or("gate_probability", p->gate_probability);
  if (!(p->gate_probability > 0.5 && p->gate_probability < 1.0))
    est.fail("gate_probability", "expected a probability between 0.5 and 1 (exclusive)");
  p->max_reject_time = est.positive_or("max_reject_time_s", p->max_reject_time);
  p->reject_inflation = est.number_or("reject_inflation", p->reject_inflation);
  p->downweight_outliers = est.boolean_or("downweight_outliers", p->downweight_outliers);
  p->free_rolling = est.boolean_or("free_rolling", p->free_rolling);
  p->free_rolling_torque = est.number_or("free_rolling_torque_Nm", p->free_rolling_torque);
  if (!(p->free_rolling_torque >= 0.0 && p->free_rolling_torque < 1e4)) est.fail("free_rolling_torque_Nm", "expected a torque from 0 to 10000 N m");
  p->free_slip = est.number_or("free_slip", p->free_slip);
  if (!(p->free_slip > 0.0 && p->free_slip < 1.0)) est.fail("free_slip", "expected a slip between 0 and 1 (exclusive)");
  p->free_rolling_settled = est.boolean_or("free_rolling_settled", p->free_rolling_settled);
  p->free_rolling_settle = est.number_or("free_rolling_settle_s", p->free_rolling_settle);
  if (!(p->free_rolling_settle >= 0.0 && p->free_rolling_settle <= 10.0)) est.fail("free_rolling_settle_s", "expected a time from 0 to 10 s");
  p->free_rolling_dynamic_load = est.boolean_or("free_rolling_dynamic_load", p->free_rolling_dynamic_load);
  p->free_rolling_loaded_radius = est.boolean_or("free_rolling_loaded_radius", p->free_rolling_loaded_radius);
  p->ay_lever_gyro_rdot = est.boolean_or("ay_lever_gyro_rdot", p->ay_lever_gyro_rdot);
  p->gyro_rdot_filter = est.number_or("gyro_rdot_filter_s", p->gyro_rdot_filter);
  if (!(p->gyro_rdot_filter >= 0.0 && p->gyro_rdot_filter <= 1.0)) est.fail("gyro_rdot_filter_s", "expected a time constant from 0 to 1 s");
  p->locked_hold = est.boolean_or("locked_hold", p->locked_hold);
  p->missing_reading_bound = est.boolean_or("missing_reading_bound", p->missing_reading_bound);
  p->locked_force_rate = est.number_or("locked_force_rate_per_s", p->locked_force_rate);
  if (!(p->locked_force_rate > 0.0 && p->locked_force_rate < 1e3)) est.fail("locked_force_rate_per_s", "expected a rate between 0 and 1000 per s (exclusive)");
  p->adaptive_force_noise = est.boolean_or("adaptive_force_noise", p->adaptive_force_noise);
  p->force_noise_gain = est.number_or("force_noise_gain", p->force_noise_gain);
  if (!(p->force_noise_gain > 0.0 && p->force_noise_gain <= 2.0)) est.fail("force_noise_gain", "expected a gain in (0, 2]");
  p->force_noise_max_scale = est.number_or("force_noise_max_scale", p->force_noise_max_scale);
  if (!(p->force_noise_max_scale >= 1.0 && p->force_noise_max_scale <= 1e6)) est.fail("force_noise_max_scale", "expected a scale from 1 to 1e6");
  p->force_noise_speed_bound = est.boolean_or("force_noise_speed_bound", p->force_noise_speed_bound);
  p->force_noise_max_speed = est.nonnegative_or("force_noise_max_speed_mps", p->force_noise_max_speed);
  p->common_mode_excludes_ax = est.boolean_or("common_mode_excludes_ax", p->common_mode_excludes_ax);
  p->ax_rejoin_on_agreement = est.boolean_or("ax_rejoin_on_agreement", p->ax_rejoin_on_agreement);
  if (p->reject_inflation < 1.0) est.fail("reject_inflation", "expected a factor >= 1");
  p->sensor_checks = est.boolean_or("sensor_checks", p->sensor_checks);
  p->repeat_false_alarm = est.number_or("repeat_false_alarm", p->repeat_false_alarm);
  if (!(p->repeat_false_alarm > 0.0 && p->repeat_false_alarm < 0.1)) est.fail("repeat_false_alarm", "expected a probability between 0 and 0.1 (exclusive)");
  p->gyro_range = est.nonnegative_or("gyro_range_radps", p->gyro_range);
  p->wheel_cusum_drift = est.nonnegative_or("wheel_cusum_drift", p->wheel_cusum_drift);
  p->wheel_cusum_threshold = est.positive_or("wheel_cusum_threshold", p->wheel_cusum_threshold);
  p->health_min_speed = est.nonnegative_or("health_min_speed_mps", p->health_min_speed);
  p->fault_hold = est.nonnegative_or("fault_hold_s", p->fault_hold);
  p->intermittent_window = est.nonnegative_or("intermittent_window_s", p->intermittent_window);
  est.finish();
}

namespace {

// Regularised lower incomplete gamma P(a, x) (Numerical Recipes 6.2).
double gamma_p(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double gln = std::lgamma(a);
  if (x < a + 1.0) {
    double ap = a, sum = 1.0 / a, del = sum;
    for (int n = 0; n < 500; ++n) {
      ap += 1.0;
      del *= x / ap;
      sum += del;
      if (std::abs(del) < std::abs(sum) * 1e-15) break;
    }
    return sum * std::exp(-x + a * std::log(x) - gln);
  }
  double b = x + 1.0 - a, c = 1.0 / 1e-300, d = 1.0 / b, h = d;
  for (int i = 1; i < 500; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < 1e-300) d = 1e-300;
    c = b + an / c;
    if (std::abs(c) < 1e-300) c = 1e-300;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-15) break;
  }
  return 1.0 - std::exp(-x + a * std::log(x) - gln) * h;
}

}  // namespace

double chi_square_quantile(int dof, double prob) {
  const double k = dof;
  // Wilson-Hilferty start, with the normal quantile by Acklam's rational approximation's tail form.
  const double t = std::sqrt(-2.0 * std::log(prob > 0.5 ? 1.0 - prob : prob));
  double zq = t - (2.515517 + 0.802853 * t + 0.010328 * t * t) / (1.0 + 1.432788 * t + 0.189269 * t * t + 0.001308 * t * t * t);
  if (prob < 0.5) zq = -zq;
  const double c = 2.0 / (9.0 * k);
  double x = k * std::pow(std::max(1.0 - c + zq * std::sqrt(c), 0.01), 3);
  // Newton on P(k/2, x/2) = prob; density of chi-square(k) at x.
  for (int i = 0; i < 50; ++i) {
    const double f = gamma_p(0.5 * k, 0.5 * x) - prob;
    const double pdf = std::exp((0.5 * k - 1.0) * std::log(x) - 0.5 * x - 0.5 * k * std::log(2.0) - std::lgamma(0.5 * k));
    const double step = f / pdf;
    double xn = x - step;
    if (xn <= 0.0) xn = 0.5 * x;
    if (std::abs(xn - x) < 1e-12 * x) {
      x = xn;
      break;
    }
    x = xn;
  }
  return x;
}

}  // namespace griplab
