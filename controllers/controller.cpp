#include "controllers/controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/error.hpp"
#include "common/units.hpp"
#include "controllers/abs_baseline.hpp"
#include "controllers/abs_peak_aware.hpp"
#include "controllers/esc.hpp"
#include "controllers/tcs.hpp"
#include "controllers/wheel_delay.hpp"

namespace griplab {

// ---------------------------------------------------------------- names

namespace {

[[noreturn]] void bad_mode(const std::string& name, const std::string& where, const char* valid) {
  std::string msg = "unknown controller mode \"" + name + "\", expected one of: " + valid;
  throw InputError(where.empty() ? msg : where + ": " + msg);
}

}  // namespace

AbsMode parse_abs_mode(const std::string& name, const std::string& where) {
  if (name == "off") return AbsMode::kOff;
  if (name == "baseline") return AbsMode::kBaseline;
  if (name == "peak_aware") return AbsMode::kPeakAware;
  if (name == "oracle") return AbsMode::kOracle;
  bad_mode(name, where, "off, baseline, peak_aware, oracle");
}

TcsMode parse_tcs_mode(const std::string& name, const std::string& where) {
  if (name == "off") return TcsMode::kOff;
  if (name == "baseline") return TcsMode::kBaseline;
  if (name == "estimator_aware") return TcsMode::kEstimatorAware;
  if (name == "oracle") return TcsMode::kOracle;
  bad_mode(name, where, "off, baseline, estimator_aware, oracle");
}

EscMode parse_esc_mode(const std::string& name, const std::string& where) {
  if (name == "off") return EscMode::kOff;
  if (name == "baseline") return EscMode::kBaseline;
  if (name == "estimator_aware") return EscMode::kEstimatorAware;
  if (name == "oracle") return EscMode::kOracle;
  bad_mode(name, where, "off, baseline, estimator_aware, oracle");
}

const char* to_string(AbsMode m) {
  switch (m) {
    case AbsMode::kOff: return "off";
    case AbsMode::kBaseline: return "baseline";
    case AbsMode::kPeakAware: return "peak_aware";
    case AbsMode::kOracle: return "oracle";
  }
  return "?";
}
const char* to_string(TcsMode m) {
  switch (m) {
    case TcsMode::kOff: return "off";
    case TcsMode::kBaseline: return "baseline";
    case TcsMode::kEstimatorAware: return "estimator_aware";
    case TcsMode::kOracle: return "oracle";
  }
  return "?";
}
const char* to_string(EscMode m) {
  switch (m) {
    case EscMode::kOff: return "off";
    case EscMode::kBaseline: return "baseline";
    case EscMode::kEstimatorAware: return "estimator_aware";
    case EscMode::kOracle: return "oracle";
  }
  return "?";
}

// ---------------------------------------------------------------- keys

namespace {

enum class Range { kPositive, kNonnegative, kFraction, kAny };

void read(JsonObject& j, const char* key, double* value, double scale, Range range) {
  if (!j.has(key)) return;
  const double v = j.number(key);
  bool ok = true;
  const char* expected = "";
  switch (range) {
    case Range::kPositive: ok = v > 0.0; expected = "a number > 0"; break;
    case Range::kNonnegative: ok = v >= 0.0; expected = "a number >= 0"; break;
    case Range::kFraction: ok = v > 0.0 && v <= 1.0; expected = "a number in (0, 1]"; break;
    case Range::kAny: break;
  }
  if (!ok) j.fail(key, std::string("expected ") + expected + ", got " + std::to_string(v));
  *value = v * scale;
}

}  // namespace

void parse_controller_keys(JsonObject& j, ControllerParams* p) {
  const std::string where = j.file().empty() ? "" : j.file() + ": ";
  if (j.has("abs")) p->abs = parse_abs_mode(j.string("abs"), where + j.key_path("abs"));
  if (j.has("tcs")) p->tcs = parse_tcs_mode(j.string("tcs"), where + j.key_path("tcs"));
  if (j.has("esc")) p->esc = parse_esc_mode(j.string("esc"), where + j.key_path("esc"));
  const double bar = 1e5;
  using R = Range;
  // Baseline ABS.
  read(j, "abs_decel_threshold_mps2", &p->abs_decel_threshold, 1.0, R::kPositive);
  read(j, "abs_accel_threshold_mps2", &p->abs_accel_threshold, 1.0, R::kPositive);
  read(j, "abs_accel_high_threshold_mps2", &p->abs_accel_high_threshold, 1.0, R::kPositive);
  read(j, "abs_slip_threshold", &p->abs_slip_threshold, 1.0, R::kFraction);
  read(j, "abs_hold_slip", &p->abs_hold_slip, 1.0, R::kNonnegative);
  read(j, "abs_slip_offset_mps", &p->abs_slip_offset, 1.0, R::kNonnegative);
  read(j, "abs_slow_build_rate_per_s", &p->abs_slow_build_rate, 1.0, R::kPositive);
  read(j, "abs_slow_build_min_rate_bar_per_s", &p->abs_slow_build_min_rate, bar, R::kPositive);
  read(j, "abs_dump_pulse_s", &p->abs_dump_pulse, 1.0, R::kNonnegative);
  read(j, "abs_fast_build_rate_bar_per_s", &p->abs_fast_build_rate, bar, R::kPositive);
  read(j, "abs_dump_rate_bar_per_s", &p->abs_dump_rate, bar, R::kPositive);
  read(j, "abs_min_speed_mps", &p->abs_min_speed, 1.0, R::kNonnegative);
  read(j, "wheel_signal_timeout_s", &p->wheel_signal_timeout, 1.0, R::kNonnegative);
  read(j, "abs_accel_filter_s", &p->abs_accel_filter, 1.0, R::kNonnegative);
  read(j, "abs_accel_filter_speed_mps", &p->abs_accel_filter_speed, 1.0, R::kNonnegative);
  read(j, "abs_hold_time_s", &p->abs_hold_time, 1.0, R::kNonnegative);
  read(j, "abs_rebuild_fraction", &p->abs_rebuild_fraction, 1.0, R::kNonnegative);
  read(j, "abs_exit_time_s", &p->abs_exit_time, 1.0, R::kNonnegative);
  read(j, "abs_dump_fraction", &p->abs_dump_fraction, 1.0, R::kFraction);
  read(j, "ref_decel_max_mps2", &p->ref_decel_max, 1.0, R::kPositive);
  read(j, "ref_decel_min_mps2", &p->ref_decel_min, 1.0, R::kPositive);
  read(j, "ref_decel_margin_mps2", &p->ref_decel_margin, 1.0, R::kAny);
  read(j, "ref_decel_cap_margin_mps2", &p->ref_decel_cap_margin, 1.0, R::kNonnegative);
  read(j, "ref_decel_filter_s", &p->ref_decel_filter, 1.0, R::kNonnegative);
  read(j, "ref_accel_max_mps2", &p->ref_accel_max, 1.0, R::kPositive);
  read(j, "ref_peak_rise_mps2", &p->ref_peak_rise, 1.0, R::kNonnegative);
  read(j, "ref_peak_rise_time_s", &p->ref_peak_rise_time, 1.0, R::kNonnegative);
  read(j, "ref_peak_interval_s", &p->ref_peak_interval, 1.0, R::kNonnegative);
  read(j, "ref_peak_slip", &p->ref_peak_slip, 1.0, R::kNonnegative);
  p->rear_select_low = j.boolean_or("rear_select_low", p->rear_select_low);
  p->abs_hand_back_ramp = j.boolean_or("abs_hand_back_ramp", p->abs_hand_back_ramp);
  // A build-up delay given in pressure (either pressure key, and neither
  // moment key) is used as given: the moment form is turned off.
  if ((j.has("yaw_moment_delay_rate_bar_per_s") || j.has("yaw_moment_delay_initial_bar")) &&
      !j.has("yaw_moment_delay_moment_rate_Nm_per_s") && !j.has("yaw_moment_delay_moment_initial_Nm"))
    p->yaw_moment_delay_moment_rate = 0.0;
  read(j, "yaw_moment_delay_rate_bar_per_s", &p->yaw_moment_delay_rate, bar, R::kNonnegative);
  read(j, "yaw_moment_delay_initial_bar", &p->yaw_moment_delay_initial, bar, R::kNonnegative);
  read(j, "yaw_moment_split_ratio", &p->yaw_moment_split_ratio, 1.0, R::kFraction);
  read(j, "yaw_moment_delay_moment_rate_Nm_per_s", &p->yaw_moment_delay_moment_rate, 1.0, R::kNonnegative);
  read(j, "yaw_moment_delay_moment_initial_Nm", &p->yaw_moment_delay_moment_initial, 1.0, R::kNonnegative);
  read(j, "yaw_moment_delay_reference_speed_kph", &p->yaw_moment_delay_reference_speed, 1.0 / 3.6, R::kNonnegative);
  read(j, "yaw_moment_yaw_rate_gate_radps", &p->yaw_moment_yaw_rate_gate, 1.0, R::kNonnegative);
  // Peak-aware ABS.
  read(j, "abs_target_slip_fraction", &p->abs_target_slip_fraction, 1.0, R::kPositive);
  read(j, "abs_speed_gain_per_s", &p->abs_speed_gain, 1.0, R::kNonnegative);
  read(j, "abs_integral_gain_per_s2", &p->abs_integral_gain, 1.0, R::kNonnegative);
  read(j, "abs_integral_limit", &p->abs_integral_limit, 1.0, R::kNonnegative);
  read(j, "abs_radius_filter_s", &p->abs_radius_filter, 1.0, R::kNonnegative);
  read(j, "abs_radius_min_speed_mps", &p->abs_radius_min_speed, 1.0, R::kNonnegative);
  read(j, "abs_radius_max_throttle", &p->abs_radius_max_throttle, 1.0, R::kFraction);
  read(j, "abs_plausibility_offset_mps", &p->abs_plausibility_offset, 1.0, R::kPositive);
  read(j, "abs_plausibility_fraction", &p->abs_plausibility_fraction, 1.0, R::kNonnegative);
  p->abs_reference_estimate_cap = j.boolean_or("abs_reference_estimate_cap", p->abs_reference_estimate_cap);
  read(j, "abs_peak_min_speed_mps", &p->abs_peak_min_speed, 1.0, R::kNonnegative);
  read(j, "abs_belief_margin", &p->abs_belief_margin, 1.0, R::kFraction);
  read(j, "abs_accel_hold_decay_mps3", &p->abs_accel_hold_decay, 1.0, R::kNonnegative);
  read(j, "abs_belief_upper_margin", &p->abs_belief_upper_margin, 1.0, R::kNonnegative);
  read(j, "abs_lower_bound_ratio", &p->abs_lower_bound_ratio, 1.0, R::kNonnegative);
  if (p->abs_lower_bound_ratio > 1.0) j.fail("abs_lower_bound_ratio", "expected a fraction in [0, 1] (0: off)");
  read(j, "abs_lower_bound_lateral_max", &p->abs_lower_bound_lateral_max, 1.0, R::kNonnegative);
  if (p->abs_lower_bound_lateral_max > 1.0) j.fail("abs_lower_bound_lateral_max", "expected a fraction in [0, 1]");
  p->abs_lower_bound_healthy_wheel = j.boolean_or("abs_lower_bound_healthy_wheel", p->abs_lower_bound_healthy_wheel);
  read(j, "abs_rise_probe_sigma", &p->abs_rise_probe_sigma, 1.0, R::kNonnegative);
  p->abs_lower_bound_probe = j.boolean_or("abs_lower_bound_probe", p->abs_lower_bound_probe);
  if (p->abs_belief_upper_margin >= 1.0) j.fail("abs_belief_upper_margin", "expected a fraction in [0, 1) (0: off)");
  p->abs_per_wheel_fallback = j.boolean_or("abs_per_wheel_fallback", p->abs_per_wheel_fallback);
  read(j, "abs_fault_return_s", &p->abs_fault_return, 1.0, R::kNonnegative);
  p->abs_follower_lower_bound = j.boolean_or("abs_follower_lower_bound", p->abs_follower_lower_bound);
  p->abs_delay_compensation = j.boolean_or("abs_delay_compensation", p->abs_delay_compensation);
  read(j, "abs_delay_torque_filter_s", &p->abs_delay_torque_filter, 1.0, R::kNonnegative);
  // TCS.
  read(j, "tcs_slip_threshold", &p->tcs_slip_threshold, 1.0, R::kNonnegative);
  read(j, "tcs_slip_offset_mps", &p->tcs_slip_offset, 1.0, R::kNonnegative);
  read(j, "tcs_torque_gain_Nm_per_mps", &p->tcs_torque_gain, 1.0, R::kNonnegative);
  read(j, "tcs_torque_integral_gain_Nm_per_mps_s", &p->tcs_torque_integral_gain, 1.0, R::kNonnegative);
  read(j, "tcs_brake_gain_bar_per_mps", &p->tcs_brake_gain, bar, R::kNonnegative);
  read(j, "tcs_brake_integral_gain_bar_per_mps_s", &p->tcs_brake_integral_gain, bar, R::kNonnegative);
  read(j, "tcs_brake_threshold_mps", &p->tcs_brake_threshold, 1.0, R::kNonnegative);
  read(j, "tcs_target_slip_fraction", &p->tcs_target_slip_fraction, 1.0, R::kPositive);
  read(j, "tcs_engine_speed_gain_per_s", &p->tcs_engine_speed_gain, 1.0, R::kNonnegative);
  read(j, "tcs_brake_speed_gain_per_s", &p->tcs_brake_speed_gain, 1.0, R::kNonnegative);
  read(j, "tcs_min_speed_mps", &p->tcs_min_speed, 1.0, R::kPositive);
  read(j, "tcs_slip_integral_gain_per_s", &p->tcs_slip_integral_gain, 1.0, R::kNonnegative);
  read(j, "tcs_belief_margin", &p->tcs_belief_margin, 1.0, R::kFraction);
  read(j, "tcs_accel_hold_decay_mps3", &p->tcs_accel_hold_decay, 1.0, R::kNonnegative);
  // ESC.
  read(j, "esc_cornering_stiffness_front_N_per_rad", &p->esc_cornering_stiffness_front, 1.0, R::kPositive);
  read(j, "esc_cornering_stiffness_rear_N_per_rad", &p->esc_cornering_stiffness_rear, 1.0, R::kPositive);
  read(j, "esc_mu_nominal", &p->esc_mu_nominal, 1.0, R::kPositive);
  read(j, "esc_yaw_bound_factor", &p->esc_yaw_bound_factor, 1.0, R::kPositive);
  read(j, "esc_yaw_deadband_radps", &p->esc_yaw_deadband, 1.0, R::kNonnegative);
  read(j, "esc_yaw_gain_Nm_per_radps", &p->esc_yaw_gain, 1.0, R::kNonnegative);
  read(j, "esc_sideslip_gain_Nm_per_rad", &p->esc_sideslip_gain, 1.0, R::kNonnegative);
  read(j, "esc_sideslip_rate_gain_Nm_per_radps", &p->esc_sideslip_rate_gain, 1.0, R::kNonnegative);
  read(j, "esc_sideslip_limit_coeff", &p->esc_sideslip_limit_coeff, 1.0, R::kNonnegative);
  read(j, "esc_min_speed_mps", &p->esc_min_speed, 1.0, R::kNonnegative);
  read(j, "esc_max_pressure_bar", &p->esc_max_pressure, bar, R::kNonnegative);
  read(j, "esc_torque_reduction", &p->esc_torque_reduction, 1.0, R::kFraction);
  read(j, "esc_accel_filter_s", &p->esc_accel_filter, 1.0, R::kNonnegative);
  read(j, "esc_mu_floor_hold_s", &p->esc_mu_floor_hold, 1.0, R::kNonnegative);
  read(j, "esc_mu_floor_decay_per_s", &p->esc_mu_floor_decay, 1.0, R::kNonnegative);
  read(j, "esc_mu_floor_margin_mps2", &p->esc_mu_floor_margin, 1.0, R::kNonnegative);
  read(j, "esc_mu_floor_rel_margin", &p->esc_mu_floor_rel_margin, 1.0, R::kNonnegative);
  read(j, "esc_sideslip_gate_fraction", &p->esc_sideslip_gate_fraction, 1.0, R::kNonnegative);
  if (p->ref_decel_min > p->ref_decel_max) {
    j.fail("ref_decel_min_mps2", "must not exceed ref_decel_max_mps2");
  }
  j.finish();
}

// ---------------------------------------------------------------- stack

struct ControlStack::Impl {
  Impl(const VehicleParams& v, const ControllerParams& p)
      : kin(v.wheel_radius, p),
        delay(v, p.abs_delay_torque_filter),
        ref(p),
        base(p),
        peak(v, p),
        axle(p, front_yaw_moment_per_pa(v)),
        tcs(v, p),
        esc(v, p) {}
  WheelKinematics kin;
  WheelDelayPredictor delay;
  ReferenceSpeed ref;
  BaselineAbs base;
  PeakAwareAbs peak;
  AxleLogic axle;
  Tcs tcs;
  Esc esc;

  WheelKinematics::State kin_st;
  WheelDelayPredictor::State delay_st;
  ReferenceSpeed::State ref_st;
  BaselineAbs::State base_st;
  PeakAwareAbs::State peak_st;
  AxleLogic::State axle_st;
  Tcs::State tcs_st;
  Esc::State esc_st;

  PerWheel<double> p_model{};    // modulator model (when no pressure sensor), Pa
  PerWheel<bool> peak_used{};    // the peak-aware law ran on the wheel in the last step
  bool upper_contradicted = false;  // the regulated wheels' peaks promise more than the car's |a|
  PerWheel<bool> upper_wheels{};    // ... those wheels
  PerWheel<bool> lo_used{};       // the law ran on mu_lo's peaks on the wheel in the last step
  PerWheel<bool> lo_struck{};     // ... and the baseline had to hold or dump it since: no more take-over this stop
  PerWheel<double> peak_scale{1.0, 1.0, 1.0, 1.0};  // the law ran on this fraction of the belief's peaks (1: confident; (mu_lo / mu_mean) sqrt(1 - u^2): lower-bound take-over on its friction ellipse)
  PerWheel<double> rolling_radius{};  // calibrated effective rolling radius, m (0: not yet)
  PerWheel<double> hb_level{};   // hand-back ramp: the recent largest applied pressure (decaying), then the ramp's level, Pa
  bool hb_ramp = false;          // a hand-back ramp is under way
  bool handed_back = false;      // the peak-aware ABS has handed back under this brake application (until the brake is released)
  double t_abs = 0.0;            // time in this stop with some wheel below its demand, above the hand-back, s
  double t_front_split = 0.0;    // ... of it with the build-up delay's split test holding, s
  bool abs_was_active = false;   // some wheel was below its demand in the last step
  double torque_model = 0.0;     // engine lag model, N m
  double ax = 0.0;               // last longitudinal specific force, m/s^2
  double ay = 0.0;               // last lateral specific force, m/s^2
  double accel_hold = 0.0;       // largest recent |(ax, ay)|, decaying, m/s^2
  double steer_sw = 0.0;         // last steering-wheel angle, rad
  double clock = 0.0;            // sum of the control steps, s
  PerWheel<double> t_wheel_bad{-1e9, -1e9, -1e9, -1e9};  // last sign of a fault of the wheel's speed (clock), s
  double t_car_bad = -1e9;       // last unhealthy estimate with a fault that is not local (clock), s
};

ControlStack::ControlStack(const VehicleParams& vehicle, const ControllerParams& params, AbsMode abs, TcsMode tcs,
                           EscMode esc)
    : vehicle_(vehicle),
      params_(params),
      abs_mode_(abs),
      tcs_mode_(tcs),
      esc_mode_(esc),
      impl_(std::make_unique<Impl>(vehicle, params)) {
  params_.abs = abs;
  params_.tcs = tcs;
  params_.esc = esc;
}

ControlStack::ControlStack(const VehicleParams& vehicle, const ControllerParams& params)
    : ControlStack(vehicle, params, params.abs, params.tcs, params.esc) {}

ControlStack::~ControlStack() = default;

void ControlStack::reset() {
  impl_ = std::make_unique<Impl>(vehicle_, params_);
  status_ = ControlStatus{};
}

namespace {

double finite_or(double x, double def) { return std::isfinite(x) ? x : def; }

// Speed of wheel w's centre along its heading, from CG motion (vehicle frame).
double wheel_heading_speed(const VehicleParams& v, int w, double vx, double vy, double r, double delta) {
  const double ux = vx - r * v.wheel_y(w);
  const double uy = vy + r * v.wheel_x(w);
  const double d = axle_of(w) == kFront ? delta : 0.0;
  return ux * std::cos(d) + uy * std::sin(d);
}

// The yaw moment of a unit left-right brake-pressure difference on one axle:
// brake_gain / wheel_radius * track / 2, N m/Pa (0 if any is not positive).
double axle_yaw_moment_per_pa(const VehicleParams& v, int axle) {
  const double k = v.brake_gain[axle], R = v.wheel_radius, t = v.track[axle];
  if (!(k > 0.0) || !(R > 0.0) || !(t > 0.0)) return 0.0;
  return k / R * 0.5 * t;
}

bool estimate_finite(const TireForceEstimate* e) {
  return e != nullptr && e->valid && std::isfinite(e->vx) && std::isfinite(e->vy) && std::isfinite(e->r);
}

bool estimate_usable(const TireForceEstimate* e) { return estimate_finite(e) && e->healthy; }

// The wheel's peaks are a usable operating point: a finite positive peak
// force at a slip in (0, 1).
bool wheel_peaks_usable(const WheelFriction& f) {
  return std::isfinite(f.fx_peak) && f.fx_peak > 0.0 && std::isfinite(f.kappa_peak) && f.kappa_peak > 0.0 &&
         f.kappa_peak < 1.0;
}

bool wheel_belief_usable(const FrictionBelief* b, int w) {
  return b != nullptr && b->wheel[w].confident && wheel_peaks_usable(b->wheel[w]);
}

// The lower-bound take-over of the peak-aware ABS (ControllerParams::
// abs_lower_bound_ratio): an unconfident belief with finite peaks (those of
// mu_mean) and an established lower bound, mu_lo >= ratio * mu_mean. Returns
// mu_lo / mu_mean, or 0 when the belief does not qualify.
double wheel_lower_bound_ratio(const FrictionBelief* b, int w, double min_ratio) {
  if (b == nullptr || !(min_ratio > 0.0)) return 0.0;
  const WheelFriction& f = b->wheel[w];
  if (f.confident || !wheel_peaks_usable(f) || !std::isfinite(f.mu_lo) || !std::isfinite(f.mu_mean) ||
      !(f.mu_mean > 0.0) || !(f.mu_lo > 0.0) || f.mu_lo > f.mu_mean)
    return 0.0;
  const double ratio = f.mu_lo / f.mu_mean;
  return ratio >= min_ratio ? ratio : 0.0;
}

// Combined slip on mu_lo's curve (ControllerParams::
// abs_lower_bound_lateral_max): the fraction sqrt(1 - u^2) of mu_lo's
// friction ellipse left for the longitudinal force by the lateral force the
// tire carries, u = (|Fy| + z sigma_Fy) / (ratio fy_peak), z the one-sided
// 95 % quantile (mu_lo is the belief's 5 % quantile). 0 (the baseline law)
// when u exceeds max_use or an input is not finite.
constexpr double kLateralSigmas = 1.6448536269514722;

double lower_bound_combined_fraction(const WheelFriction& f, const TireForceEstimate& e, int w, double ratio,
                                     double max_use) {
  const double fy_cap = ratio * f.fy_peak;
  if (!std::isfinite(fy_cap) || !(fy_cap > 0.0) || !std::isfinite(e.fy[w]) || !std::isfinite(e.fy_var[w]) ||
      e.fy_var[w] < 0.0)
    return 0.0;
  const double u = (std::abs(e.fy[w]) + kLateralSigmas * std::sqrt(e.fy_var[w])) / fy_cap;
  if (u > max_use || !(u < 1.0)) return 0.0;
  return std::sqrt(1.0 - u * u);
}

// TCS on an unconfident belief: finite peaks and a finite interval whose
// lower end is below its mean (tcs.hpp: the law then acts on mu_lo's peak).
bool tcs_belief_cautious(const FrictionBelief* b, int w) {
  if (b == nullptr) return false;
  const WheelFriction& f = b->wheel[w];
  return std::isfinite(f.fx_peak) && f.fx_peak > 0.0 && std::isfinite(f.kappa_peak) && f.kappa_peak > 0.0 &&
         f.kappa_peak < 1.0 && std::isfinite(f.mu_lo) && std::isfinite(f.mu_mean) && f.mu_mean > 0.0 &&
         f.mu_lo >= 0.0 && f.mu_lo <= f.mu_mean;
}

// The largest pressure of a faulty wheel that follows its partner
// (ControllerParams::abs_follower_lower_bound): the peak-aware law's
// feed-forward on the peaks of the lower end of the wheel's belief,
// (mu_lo / mu_mean) fx_peak and kappa_peak. +inf when the belief is not
// confident or its peaks or interval are not finite (the partner's command
// then stands).
double follower_cap(const VehicleParams& v, const PeakAwareAbs& law, const FrictionBelief* b, int w, double a_dec) {
  const double none = std::numeric_limits<double>::infinity();
  if (!wheel_belief_usable(b, w)) return none;
  const WheelFriction& f = b->wheel[w];
  if (!std::isfinite(f.mu_lo) || !std::isfinite(f.mu_mean) || !(f.mu_mean > 0.0) || !(f.mu_lo >= 0.0) ||
      !std::isfinite(a_dec))
    return none;
  const double ratio = std::min(1.0, f.mu_lo / f.mu_mean);
  PeakAwareAbs::WheelInput in;
  in.fx_peak = ratio * f.fx_peak;
  in.kappa_peak = ratio * f.kappa_peak;
  in.a_dec = a_dec;
  const double gain = v.brake_gain[axle_of(w)];
  const double cap = law.feedforward_torque(in) / gain;
  return std::isfinite(cap) && gain > 0.0 ? std::max(0.0, cap) : none;
}

}  // namespace

Actuation ControlStack::step(const ControlInputs& in) {
  Impl& m = *impl_;
  const VehicleParams& v = vehicle_;
  const ControllerParams& p = params_;
  Actuation out;
  status_ = ControlStatus{};
  const double dt = std::isfinite(in.dt) && in.dt > 0.0 ? in.dt : 0.0;
  const double max_p = v.max_pressure;
  const double driver_p = std::clamp(finite_or(in.driver.brake_pressure, 0.0), 0.0, max_p);
  const double throttle = std::clamp(finite_or(in.driver.throttle, 0.0), 0.0, 1.0);
  const double steer_cmd = finite_or(in.driver.steer_sw, 0.0);
  out.steer_sw = steer_cmd;

  // --- signals
  if (in.sensors != nullptr) {
    const SensorFrame& s = *in.sensors;
    m.kin.step(s, &m.kin_st);
    if (s.has(kHasAx) && std::isfinite(s.ax)) m.ax = s.ax;
    if (s.has(kHasAy) && std::isfinite(s.ay)) m.ay = s.ay;
    m.steer_sw = s.has(kHasSteer) && std::isfinite(s.steer_sw) ? s.steer_sw : steer_cmd;
  } else {
    m.steer_sw = steer_cmd;
  }
  const double delta = m.steer_sw / v.steering_ratio;
  PerWheel<double> v_wheel{};
  PerWheel<double> p_actual{};
  const bool has_pressure = in.sensors != nullptr && in.sensors->has(kHasPressure);
  for (int w = 0; w < kNumWheels; ++w) {
    v_wheel[w] = m.kin.speed(m.kin_st, w);
    p_actual[w] = has_pressure && std::isfinite(in.sensors->pbrake[w]) ? in.sensors->pbrake[w] : m.p_model[w];
  }
  // Delayed wheel-speed messages (abs_delay_compensation): the brake-torque
  // history and the tire-torque observer of the wheel-speed predictor, which
  // the peak-aware law reads for a stale wheel (below). Only that law uses
  // the prediction: the baseline law, the reference and TCS keep the
  // readings as they come (measured: the baseline law on predicted speeds,
  // delayed wheel speeds over 12 seeds, 34.70 -> 36.22 m; its dump-rebuild
  // cycles move the tire torque with the slip faster than the predictor's
  // held tire torque follows).
  const double t_now = in.sensors != nullptr && !(std::isfinite(in.t) && in.t >= in.sensors->t) ? in.sensors->t : in.t;
  if (p.abs_delay_compensation && in.sensors != nullptr) {
    PerWheel<double> brake_torque{};
    for (int w = 0; w < kNumWheels; ++w) brake_torque[w] = v.brake_gain[axle_of(w)] * std::max(0.0, finite_or(p_actual[w], 0.0));
    m.delay.step(t_now, brake_torque, *in.sensors, &m.delay_st);
  }
  // Wheels whose speed the ABS cannot trust (abs_per_wheel_fallback, in the
  // modes that read the estimate): the estimator's per-wheel flag, or a
  // signal the kinematics found lost.
  const bool peak_mode = abs_mode_ == AbsMode::kPeakAware || abs_mode_ == AbsMode::kOracle;
  const bool abs_oracle = abs_mode_ == AbsMode::kOracle;
  const TireForceEstimate* abs_e = abs_oracle && in.oracle_estimate ? in.oracle_estimate : in.estimate;
  const bool per_wheel = peak_mode && p.abs_per_wheel_fallback;
  PerWheel<bool> faulty{};
  int n_faulty = 0;
  if (dt > 0.0) m.clock += dt;
  if (per_wheel) {
    // The estimator's per-wheel flag counts while it reports a fault
    // (healthy false): wheel_consistent alone also drops for 0.1 s after any
    // gate rejection, which the baseline law's own cycling causes, so that
    // reading it alone kept the wheels on the baseline law after a fault had
    // cleared (measured: delayed wheel speeds, seed 1, 26.6 -> 31.0 m).
    // A wheel stays faulty for abs_fault_return_s after its last sign (0 by
    // default: while the sign lasts).
    const bool unhealthy = abs_e != nullptr && abs_e->valid && !abs_e->healthy;
    for (int w = 0; w < kNumWheels; ++w) {
      const bool now = WheelKinematics::lost(m.kin_st, w) || (unhealthy && !abs_e->wheel_consistent[w]);
      if (now) m.t_wheel_bad[w] = m.clock;
      faulty[w] = now || m.clock - m.t_wheel_bad[w] < p.abs_fault_return;
      n_faulty += faulty[w] ? 1 : 0;
    }
  }
  status_.abs_wheel_faulty = faulty;
  // The reference leaves faulty wheels out while some wheel is not faulty
  // (a lost wheel already reads its substitute's speed).
  PerWheel<double> v_ref_in = v_wheel;
  if (n_faulty > 0 && n_faulty < kNumWheels) {
    int good = 0;
    while (faulty[good]) ++good;
    for (int w = 0; w < kNumWheels; ++w)
      if (faulty[w]) v_ref_in[w] = v_wheel[good];
  }
  const bool braking = driver_p > 0.0;
  bool in_cycle = false;
  for (int w = 0; w < kNumWheels; ++w) in_cycle = in_cycle || BaselineAbs::active(m.base_st.wheel[w]);
  double brake_torque = 0.0;
  for (int w = 0; w < kNumWheels; ++w) brake_torque += v.brake_gain[axle_of(w)] * std::max(0.0, p_actual[w]);
  const double decel_cap = brake_torque / (v.wheel_radius * v.mass) + p.ref_decel_cap_margin;
  m.ref.step(v_ref_in, braking, in_cycle, decel_cap, dt, &m.ref_st);
  const double v_ref = m.ref_st.v_ref;
  status_.v_ref = v_ref;
  status_.wheel_accel = m.kin_st.accel;

  // --- ESC (adds pressure on one wheel)
  PerWheel<double> esc_p{};
  bool esc_active = false;
  if (esc_mode_ != EscMode::kOff) {
    Esc::Input ei;
    ei.r = in.sensors != nullptr ? finite_or(in.sensors->r, 0.0) : 0.0;
    ei.delta = delta;
    ei.dt = dt;
    ei.vx = v_ref;
    ei.mu = p.esc_mu_nominal;
    if (esc_mode_ != EscMode::kBaseline) {
      ei.guards = true;
      ei.has_accel = in.sensors != nullptr && in.sensors->has(kHasAx) && in.sensors->has(kHasAy);
      if (ei.has_accel) {
        ei.ax = in.sensors->ax;
        ei.ay = in.sensors->ay;
      }
      const bool oracle = esc_mode_ == EscMode::kOracle;
      const TireForceEstimate* e = oracle && in.oracle_estimate ? in.oracle_estimate : in.estimate;
      const FrictionBelief* b = oracle && in.oracle_belief ? in.oracle_belief : in.belief;
      if (estimate_usable(e) && e->vx > 0.5) {
        ei.vx = e->vx;
        ei.has_beta = true;
        ei.beta = std::atan2(e->vy, e->vx);
        if (oracle) ei.r = e->r;
      }
      if (b != nullptr) {
        double sum = 0.0;
        int n = 0;
        for (int w = 0; w < kNumWheels; ++w) {
          if (b->wheel[w].confident && std::isfinite(b->wheel[w].mu_mean)) {
            sum += b->wheel[w].mu_mean;
            ++n;
          }
        }
        if (n > 0) ei.mu = std::max(0.05, sum / n);
      }
    }
    const Esc::Output eo = m.esc.step(ei, &m.esc_st);
    esc_p = eo.pressure;
    esc_active = eo.active;
    status_.r_ref = eo.r_ref;
    status_.esc_yaw_moment = eo.moment;
    status_.esc_active = eo.active;
  }

  PerWheel<double> demand{};
  for (int w = 0; w < kNumWheels; ++w) demand[w] = std::min(driver_p + esc_p[w], max_p);

  // --- ABS (lowers the demand)
  PerWheel<double> pressure = demand;
  if (abs_mode_ != AbsMode::kOff) {
    // A faulty wheel whose axle partner is not faulty takes the partner's
    // command (limit and cycle state); its own speed is not used.
    PerWheel<int> follows{-1, -1, -1, -1};
    for (int w = 0; w < kNumWheels; ++w)
      if (faulty[w] && !faulty[w ^ 1]) follows[w] = w ^ 1;  // fl<->fr, rl<->rr
    const bool oracle = abs_oracle;
    const TireForceEstimate* e = abs_e;
    const FrictionBelief* b = oracle && in.oracle_belief ? in.oracle_belief : in.belief;
    const bool est_plausible =
        peak_mode && estimate_finite(e) &&
        (oracle || std::abs(e->vx - v_ref) <= p.abs_plausibility_offset + p.abs_plausibility_fraction * v_ref);
    // An unhealthy estimate still serves the wheels that are not faulty when
    // the fault is local: some wheel is faulty and every axle keeps one that
    // is not (the estimator excludes the faulty wheel; its vx rests on the
    // others and on the IMU).
    const bool local_fault = per_wheel && n_faulty > 0 && (!faulty[kFL] || !faulty[kFR]) && (!faulty[kRL] || !faulty[kRR]);
    // After a fault that is not local the peak-aware law returns only once
    // the estimate has been healthy for abs_fault_return_s (a flag that
    // toggles, as under delayed wheel speeds, would switch the law every few
    // samples).
    if (per_wheel && estimate_finite(e) && !e->healthy && !local_fault) m.t_car_bad = m.clock;
    const bool est_ok = est_plausible && (e->healthy || local_fault) &&
                        !(per_wheel && m.clock - m.t_car_bad < p.abs_fault_return);
    // The baseline law's reference (abs_reference_estimate_cap): no higher
    // than the fastest wheel's heading speed from the estimate (not for the
    // oracle, whose figures stay the yardstick: with the true speed as its
    // cap its yaw rate on volvo_v40 split went to 11.9 deg/s, over the
    // lane tests' 10 deg/s).
    double v_ref_law = v_ref;
    if (peak_mode && !oracle && est_ok && p.abs_reference_estimate_cap) {
      double v_est = 0.0;
      for (int w = 0; w < kNumWheels; ++w) {
        // In the wheel speeds' units (omega times the nominal radius): the
        // heading speed over the wheel's calibrated rolling radius.
        const double re = m.rolling_radius[w];
        const double scale = re > 0.0 ? v.wheel_radius / re : 1.0;
        v_est = std::max(v_est, scale * wheel_heading_speed(v, w, e->vx, e->vy, e->r, delta));
      }
      // Not below the peak-aware hand-back speed while v_ref is above it:
      // the hand-back (and its ramp on split friction) is decided on v_ref,
      // and a capped reference under abs_min_speed would switch the
      // baseline off before it (measured: volvo_v40 split, seed 8, every
      // wheel released to the demand at 2 m/s, 13.4 deg/s of yaw).
      v_ref_law = std::max(std::min(v_ref, v_est), std::min(v_ref, p.abs_peak_min_speed));
    }
    status_.abs_v_ref_law = v_ref_law;
    BaselineAbs::Input bi;
    bi.v_wheel = v_wheel;
    bi.accel = m.kin_st.accel;
    bi.v_ref = v_ref_law;
    bi.demand = demand;
    bi.p_actual = p_actual;
    bi.dt = dt;
    bi.follow = m.kin_st.follow;
    m.base.step(bi, &m.base_st);

    // Rolling-radius calibration while the wheels roll freely: no brake, no
    // drive torque to speak of, a speed where slip noise is small.
    if (est_ok && driver_p <= 0.0 && throttle < p.abs_radius_max_throttle && dt > 0.0) {
      const double k = dt / (p.abs_radius_filter + dt);
      for (int w = 0; w < kNumWheels; ++w) {
        const double vw = wheel_heading_speed(v, w, e->vx, e->vy, e->r, delta);
        const double om = m.kin_st.omega[w];
        if (vw > p.abs_radius_min_speed && om > 0.0 && demand[w] <= 0.0 && !faulty[w]) {
          const double ratio = std::clamp(vw / om, 0.9 * v.wheel_radius, 1.1 * v.wheel_radius);
          double& re = m.rolling_radius[w];
          re = re > 0.0 ? re + k * (ratio - re) : ratio;
        }
      }
    }
    // The measured acceleration proves a minimum friction (held, decaying:
    // friction drops only with a change of surface, which the baseline law
    // handles): a belief whose peaks cannot explain it is contradicted.
    m.accel_hold = std::max(std::hypot(m.ax, m.ay), m.accel_hold - p.abs_accel_hold_decay * dt);
    bool belief_ok = true;
    if (peak_mode && !oracle && b != nullptr) {
      double sum_peak = 0.0;
      for (int w = 0; w < kNumWheels; ++w) sum_peak += finite_or(b->wheel[w].fx_peak, 0.0);
      belief_ok = sum_peak >= (1.0 - p.abs_belief_margin) * v.mass * m.accel_hold;
      // From above: the wheels the peak-aware law held below their demand in
      // the last step regulate at their believed peaks, and the other wheels
      // can only add braking force, so the car's m |a| must reach the sum of
      // those peaks; a belief that promises much more is stale (a friction
      // drop it has not followed yet).
      // Once contradicted, the same wheels' peaks are compared (they no
      // longer regulate) until their beliefs have come down.
      if (!m.upper_contradicted)
        for (int w = 0; w < kNumWheels; ++w) m.upper_wheels[w] = m.peak_used[w] && m.peak_st.wheel[w].limiting;
      double sum_regulated = 0.0;
      for (int w = 0; w < kNumWheels; ++w)
        if (m.upper_wheels[w]) sum_regulated += m.peak_scale[w] * finite_or(b->wheel[w].fx_peak, 0.0);
      m.upper_contradicted = braking && p.abs_belief_upper_margin > 0.0 &&
                             v.mass * std::hypot(m.ax, m.ay) < (1.0 - p.abs_belief_upper_margin) * sum_regulated;
      if (m.upper_contradicted) belief_ok = false;
    }
    status_.abs_belief_contradicted = !belief_ok;
    // Below abs_peak_min_speed (wheel-speed reference) the peak-aware ABS
    // hands back to the driver, as production ABS does at a few m/s: the
    // estimated slip is no longer resolvable, and a wheel that locks now
    // stops within a few metres.
    // The hand-back holds until the brake is released. Under the brake the
    // car only slows down: a reference back above abs_peak_min_speed is a
    // wheel spinning up after the law's last dump (the reference follows it
    // at up to ref_accel_max), not the car. Resuming the law for that step
    // dumped the wheels, and the next step below jumped them back to the
    // hand-back's level past its ramp (measured: volvo_v40 brake_split with
    // the lower-bound take-over, the reference at 3.00 / 2.99 m/s, 12 -> 54
    // bar within one 5 ms step).
    if (!braking) m.handed_back = false;
    if (peak_mode && !oracle && braking && v_ref < p.abs_peak_min_speed) m.handed_back = true;
    const bool hand_back = peak_mode && !oracle && m.handed_back;
    const double min_speed = p.abs_min_speed;
    PerWheel<bool> limited{};
    PerWheel<double> limit{};
    for (int w = 0; w < kNumWheels; ++w) {
      if (follows[w] >= 0) continue;  // after its partner, below
      BaselineAbs::WheelState& bws = m.base_st.wheel[w];
      const bool law_ok = est_ok && !faulty[w] && belief_ok && e->vx > min_speed;
      const bool confident = law_ok && wheel_belief_usable(b, w);
      // An unconfident belief with an established lower bound: the law on
      // mu_lo's peaks (abs_lower_bound_ratio; never for the oracle), in
      // place of the baseline's re-build only: after the baseline has
      // dumped the wheel once (its lock pressure is known, the wheel has
      // been through its peak) and while it is in its slow build. The
      // baseline keeps stepping underneath; when it would hold or dump
      // (the wheel decelerating at -a, or slipping past its threshold: a
      // wheel whose load falls, as a rear at the onset pitch, which an
      // estimated load does not show) it runs again itself.
      // One take-over per stop: when the baseline has to hold or dump a
      // wheel the law on mu_lo held (its lower bound or its load did not
      // hold), the wheel stays with the baseline until its belief is
      // confident or the driver releases the brake (the two laws would
      // otherwise alternate, each starting the other's worst cycle).
      if (m.lo_used[w] && bws.phase != kAbsSlowBuild) m.lo_struck[w] = true;
      if (!braking) m.lo_struck[w] = false;
      const bool rebuilding = bws.lock_known && bws.phase == kAbsSlowBuild;
      // The take-over also needs the wheel's own channel healthy
      // (abs_lower_bound_healthy_wheel): a healthy estimate, not only a
      // local fault elsewhere, and the wheel's speed consistent with it.
      const bool wheel_healthy =
          law_ok && (!p.abs_lower_bound_healthy_wheel || (e->healthy && e->wheel_consistent[w]));  // law_ok: e is finite
      const double lo_ratio = law_ok && !confident && !oracle && rebuilding && !m.lo_struck[w] && wheel_healthy
                                  ? wheel_lower_bound_ratio(b, w, p.abs_lower_bound_ratio)
                                  : 0.0;
      // ... and on mu_lo's friction ellipse: the longitudinal capacity the
      // lateral force leaves (0: the lateral demand is too high or too
      // uncertain, the baseline law runs).
      const double lo_combined =
          lo_ratio > 0.0 ? lower_bound_combined_fraction(b->wheel[w], *e, w, lo_ratio, p.abs_lower_bound_lateral_max)
                         : 0.0;
      m.lo_used[w] = lo_combined > 0.0;
      const bool use_peak = confident || lo_combined > 0.0;
      if (use_peak) {
        const double scale = confident ? 1.0 : lo_ratio;
        const double along = confident ? 1.0 : lo_combined;
        m.peak_scale[w] = scale * along;
        PeakAwareAbs::WheelInput pi;
        pi.v_wx = wheel_heading_speed(v, w, e->vx, e->vy, e->r, delta);
        pi.omega = m.kin_st.omega[w];
        pi.fx_peak = along * scale * b->wheel[w].fx_peak;
        pi.kappa_peak = along * scale * b->wheel[w].kappa_peak;
        pi.a_dec = std::max(0.0, -m.ax);
        pi.demand = demand[w];
        pi.dt = dt;
        pi.rolling_radius = m.rolling_radius[w];
        // A wheel whose speed messages come delayed (the estimate's `stale`,
        // from their time stamps): no speed feedback on an old speed, which
        // in a loop this fast drives the wheel into cycling (measured: 50 ms
        // delay, +22 % stopping distance with the feedback on 50 ms old
        // speeds, +12 % without). The law then applies the believed peak's
        // torque (feedforward) and its integral as it stands.
        // With abs_delay_compensation the feedback runs on the wheel's speed
        // now, predicted from its newest sample and the brake torque applied
        // since (WheelDelayPredictor; measured: delayed wheel speeds, 12
        // seeds, +17.5 % -> +3.8 % against the fault-free stop); without it,
        // or while the predictor cannot predict (no torque estimate yet, a
        // sample older than its history), there is no feedback.
        if (!oracle && ((e->stale & omega_bit(w)) || m.delay_st.stale[w])) {
          const double predicted = p.abs_delay_compensation ? m.delay.predict(w, t_now, m.delay_st)
                                                            : std::numeric_limits<double>::quiet_NaN();
          pi.omega = std::isfinite(predicted) ? predicted : m.peak.target_omega(pi);
        }
        PeakAwareAbs::WheelState& pws = m.peak_st.wheel[w];
        if (!m.peak_used[w]) {
          pws = PeakAwareAbs::WheelState{};
          if (BaselineAbs::active(bws)) m.peak.align(w, pi, BaselineAbs::output(bws, demand[w]), &pws);
        }
        double law = m.peak.step(w, pi, &pws);
        // The take-over under the baseline's re-build (abs_lower_bound_probe):
        // never below the slow build, which keeps the wheel going to its peak
        // (the evidence the belief needs to become confident).
        if (!confident && p.abs_lower_bound_probe) {
          const double rebuild = BaselineAbs::output(bws, demand[w]);
          if (rebuild > law) {
            law = rebuild;
            m.peak.align(w, pi, rebuild, &pws);
          }
        }
        pressure[w] = std::min(demand[w], law);
        limited[w] = law < demand[w];
        limit[w] = law;
        m.base.track(pressure[w], limited[w], &bws);
        status_.abs_peak_law[w] = true;
        status_.abs_lower_bound_law[w] = !confident;
      } else {
        // Hand-back on a suspected rise (abs_rise_probe_sigma): the wheel
        // delivers more than its believed peak, so the law's pressure is no
        // lock level; the baseline re-builds fast until the wheel slips.
        if (m.peak_used[w] && !oracle && p.abs_rise_probe_sigma > 0.0 && b != nullptr && estimate_finite(e) &&
            braking) {
          const double fx_peak = b->wheel[w].fx_peak;
          const double sd = std::sqrt(std::max(e->fx_var[w], 0.0));
          if (std::isfinite(fx_peak) && std::abs(e->fx[w]) - p.abs_rise_probe_sigma * sd > fx_peak) {
            bws.lock_known = false;
            status_.abs_rise_probe[w] = true;
          }
        }
        pressure[w] = BaselineAbs::output(bws, demand[w]);
        limited[w] = BaselineAbs::active(bws) && bws.p_cmd < demand[w];
        limit[w] = bws.p_cmd;
      }
      m.peak_used[w] = use_peak;
      status_.abs_phase[w] = bws.phase;
    }
    for (int w = 0; w < kNumWheels; ++w) {
      const int q = follows[w];
      if (q < 0) continue;
      // The partner's limit and cycle state, within the wheel's own demand:
      // on its return the wheel's own law starts from the level it has.
      BaselineAbs::WheelState& bws = m.base_st.wheel[w];
      bws = m.base_st.wheel[q];
      bws.p_cmd = std::clamp(bws.p_cmd, 0.0, std::max(0.0, demand[w]));
      limited[w] = limited[q];
      limit[w] = limit[q];
      pressure[w] = limited[q] ? std::min(demand[w], limit[q]) : demand[w];
      // Open loop: at most the torque of its own belief's lower bound
      // (abs_follower_lower_bound).
      const double cap = p.abs_follower_lower_bound ? follower_cap(v, m.peak, b, w, std::max(0.0, -m.ax)) : max_p;
      if (cap < pressure[w]) {
        pressure[w] = cap;
        limited[w] = true;
        limit[w] = cap;
        bws.p_cmd = std::min(bws.p_cmd, cap);
      }
      m.peak_used[w] = false;
      status_.abs_phase[w] = bws.phase;
      status_.abs_follows[w] = q;
    }
    const double yaw_rate = in.sensors != nullptr && in.sensors->has(kHasR) && std::isfinite(in.sensors->r)
                                ? in.sensors->r
                                : std::numeric_limits<double>::quiet_NaN();
    m.axle.apply(limited, limit, dt, &pressure, &m.axle_st, yaw_rate, v_ref);
    if (hand_back) pressure = demand;
    // Hand-back ramp (abs_hand_back_ramp): below the speed where this mode's
    // ABS ends, a stop the ABS was regulating goes on from each wheel's
    // recent largest pressure, rising at the rate that lets the brake-force
    // yaw moment grow no faster than the build-up delay's (every wheel
    // rising at q, the low side's wheels saturated: dM/dt <= q (m_f + m_r)).
    if (p.abs_hand_back_ramp) {
      const bool ended = peak_mode && !oracle ? hand_back : v_ref < p.abs_min_speed;
      const double m_f = front_yaw_moment_per_pa(v);
      const double m_r = axle_yaw_moment_per_pa(v, kRear);
      const double m_dot = m.axle.build_up_rate(v_ref) * m_f;  // N m/s (Pa/s of front difference x N m/Pa)
      const double q = m_f > 0.0 ? m_dot / (m_f + m_r) : m.axle.build_up_rate(v_ref);
      if (!braking) {
        m.hb_ramp = false;
        m.hb_level = pressure;
        m.t_abs = m.t_front_split = 0.0;
      } else if (ended) {
        // Only on split friction: the build-up delay's split test held for
        // more than half of the stop's ABS time. A uniform road's fronts
        // cycle near the same level (the test fires only transiently); there
        // the hand-back stays the jump to the demand.
        if (!m.hb_ramp && m.abs_was_active && m.t_front_split > 0.5 * m.t_abs) m.hb_ramp = true;
        if (m.hb_ramp) {
          bool done = true;
          for (int w = 0; w < kNumWheels; ++w) {
            m.hb_level[w] = std::min(pressure[w], m.hb_level[w] + q * dt);
            pressure[w] = m.hb_level[w];
            done = done && pressure[w] >= demand[w];
          }
          if (done) m.hb_ramp = false;
        } else {
          m.hb_level = pressure;
        }
      } else {
        m.hb_ramp = false;
        for (int w = 0; w < kNumWheels; ++w) m.hb_level[w] = std::max(pressure[w], m.hb_level[w] - q * dt);
        if (m.abs_was_active) m.t_abs += dt;
        if (m.abs_was_active && m.axle_st.front_split) m.t_front_split += dt;
      }
      status_.abs_hand_back_ramp = m.hb_ramp;
    }
    bool any_active = false;
    for (int w = 0; w < kNumWheels; ++w) any_active = any_active || pressure[w] < demand[w];
    m.abs_was_active = any_active;
    for (int w = 0; w < kNumWheels; ++w) status_.abs_active[w] = pressure[w] < demand[w];
  }

  // --- drive torque and TCS
  const double torque_driver = throttle * v.max_drive_torque;
  double torque = torque_driver;
  if (tcs_mode_ != TcsMode::kOff && driver_p <= 0.0) {
    Tcs::Input ti;
    ti.v_wheel = v_wheel;
    ti.omega = m.kin_st.omega;
    ti.torque_driver = torque_driver;
    double measured = 0.0;
    const bool has_torque = in.sensors != nullptr && in.sensors->has(kHasDriveTorque);
    if (has_torque) {
      for (int w = 0; w < kNumWheels; ++w) measured += finite_or(in.sensors->drive_torque[w], 0.0);
    }
    ti.torque_actual = has_torque ? measured : m.torque_model;
    ti.dt = dt;
    if (tcs_mode_ != TcsMode::kBaseline) {
      const bool oracle = tcs_mode_ == TcsMode::kOracle;
      const TireForceEstimate* e = oracle && in.oracle_estimate ? in.oracle_estimate : in.estimate;
      const FrictionBelief* b = oracle && in.oracle_belief ? in.oracle_belief : in.belief;
      // The law runs on a confident belief and, cautiously (tcs.hpp), on an
      // unconfident one whose peaks and interval are finite; the baseline
      // takes over when the estimate is unusable.
      bool ok = estimate_usable(e);
      for (int w = 0; w < kNumWheels && ok; ++w) {
        if (m.tcs.driven(w)) ok = wheel_belief_usable(b, w) || tcs_belief_cautious(b, w);
      }
      if (ok) {
        ti.aware = true;
        ti.accel_floor = !oracle;
        for (int w = 0; w < kNumWheels; ++w) {
          ti.v_wx[w] = wheel_heading_speed(v, w, e->vx, e->vy, e->r, delta);
          ti.fx_peak[w] = b->wheel[w].fx_peak;
          ti.kappa_peak[w] = b->wheel[w].kappa_peak;
          ti.confident[w] = wheel_belief_usable(b, w);
          ti.mu_lo_ratio[w] = ti.confident[w] ? 1.0 : b->wheel[w].mu_lo / b->wheel[w].mu_mean;
        }
      }
    }
    ti.a_x = std::max(0.0, m.ax);
    const Tcs::Output to = m.tcs.step(ti, &m.tcs_st);
    torque = std::min(torque, to.torque_limit);
    for (int w = 0; w < kNumWheels; ++w) pressure[w] += to.pressure[w];
    status_.tcs_active = to.active;
    status_.tcs_torque_limit = to.torque_limit;
  } else {
    m.tcs_st = Tcs::State{};
  }
  if (esc_active) torque *= p.esc_torque_reduction;

  // --- sanitize and clamp; advance the actuator models
  for (int w = 0; w < kNumWheels; ++w) {
    const double pw = finite_or(pressure[w], driver_p);
    out.pressure_cmd[w] = std::clamp(pw, 0.0, max_p);
    if (dt > 0.0) {
      const double lag = std::max(v.brake_lag, 1e-6);
      const double rate = (out.pressure_cmd[w] - m.p_model[w]) / lag;
      m.p_model[w] += std::clamp(rate, -v.brake_dump_rate, v.brake_build_rate) * dt;
    }
  }
  out.drive_torque_cmd = std::clamp(finite_or(torque, 0.0), 0.0, std::max(0.0, v.max_drive_torque));
  if (dt > 0.0) {
    const double lag = std::max(v.engine_lag, 1e-6);
    m.torque_model += (dt / (lag + dt)) * (out.drive_torque_cmd - m.torque_model);
  }
  return out;
}

// ---------------------------------------------------------------- oracle

void make_oracle_inputs(const OracleTruth& truth, TireForceEstimate* estimate, FrictionBelief* belief) {
  TireForceEstimate& e = *estimate;
  e.t = truth.t;
  e.valid = true;
  e.healthy = true;
  e.vx = truth.vx;
  e.vy = truth.vy;
  e.r = truth.r;
  e.omega = truth.omega;
  e.fx = truth.fx;
  e.fy = truth.fy;
  e.fz = truth.fz;
  e.kappa = truth.kappa;
  e.alpha = truth.alpha;
  e.fy_axle = {truth.fy[kFL] + truth.fy[kFR], truth.fy[kRL] + truth.fy[kRR]};
  FrictionBelief& b = *belief;
  b.t = truth.t;
  for (int w = 0; w < kNumWheels; ++w) {
    WheelFriction& f = b.wheel[w];
    f.mu_map = f.mu_mean = f.mu_lo = f.mu_hi = truth.mu[w];
    f.fx_peak = truth.fx_peak[w];
    f.fy_peak = truth.fy_peak[w];
    f.kappa_peak = truth.kappa_peak[w];
    f.alpha_peak = truth.alpha_peak[w];
    f.confident = true;
  }
}

}  // namespace griplab
