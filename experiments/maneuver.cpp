#include "experiments/maneuver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/error.hpp"
#include "common/units.hpp"
#include "experiments/replay.hpp"

namespace griplab {

Profile::Profile(std::vector<std::pair<double, double>> knots) : knots_(std::move(knots)) {}

double Profile::operator()(double t) const {
  if (knots_.empty()) return 0.0;
  if (t <= knots_.front().first) return knots_.front().second;
  if (t >= knots_.back().first) return knots_.back().second;
  auto it = std::upper_bound(knots_.begin(), knots_.end(), t, [](double v, const auto& k) { return v < k.first; });
  const auto& hi = *it;
  const auto& lo = *(it - 1);
  const double s = (t - lo.first) / (hi.first - lo.first);
  return lo.second + s * (hi.second - lo.second);
}

double Profile::first_time_above(double level) const {
  for (std::size_t i = 0; i < knots_.size(); ++i) {
    if (knots_[i].second > level) {
      if (i == 0) return knots_[0].first;
      const auto& a = knots_[i - 1];
      const auto& b = knots_[i];
      return a.first + (level - a.second) / (b.second - a.second) * (b.first - a.first);
    }
  }
  return std::numeric_limits<double>::quiet_NaN();
}

namespace {

struct TypeName {
  const char* name;
  ManeuverType type;
};
constexpr TypeName kTypes[] = {
    {"straight_brake", ManeuverType::kStraightBrake},
    {"brake_ramp", ManeuverType::kBrakeRamp},
    {"brake_in_turn", ManeuverType::kBrakeInTurn},
    {"ramp_steer", ManeuverType::kRampSteer},
    {"sine_with_dwell", ManeuverType::kSineWithDwell},
    {"slowly_increasing_steer", ManeuverType::kSlowlyIncreasingSteer},
    {"double_lane_change", ManeuverType::kDoubleLaneChange},
    {"accelerate", ManeuverType::kAccelerate},
    {"cruise", ManeuverType::kCruise},
    {"profile", ManeuverType::kProfile},
    {"replay", ManeuverType::kReplay},
    {"slip_sweep", ManeuverType::kSlipSweep},
};

Profile parse_profile(JsonObject& m, const std::string& key, double scale) {
  if (!m.has(key)) {
    m.accept(key);
    return {};
  }
  const Json& a = m.raw(key);
  if (!a.is_array() || a.empty()) m.fail(key, "expected a non-empty array of [time_s, value] pairs");
  std::vector<std::pair<double, double>> knots;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::string k = key + "[" + std::to_string(i) + "]";
    if (!a[i].is_array() || a[i].size() != 2 || !a[i][0].is_number() || !a[i][1].is_number())
      m.fail(k, "expected a [time_s, value] pair of numbers");
    const double t = a[i][0].get<double>(), v = a[i][1].get<double>();
    if (!std::isfinite(t) || !std::isfinite(v)) m.fail(k, "expected finite numbers");
    if (!knots.empty() && t <= knots.back().first) m.fail(k, "expected times that increase");
    knots.emplace_back(t, v * scale);
  }
  return Profile(std::move(knots));
}

}  // namespace

const char* maneuver_type_names() {
  return "straight_brake, brake_ramp, brake_in_turn, ramp_steer, sine_with_dwell, slowly_increasing_steer, double_lane_change, accelerate, "
         "cruise, profile, replay, slip_sweep";
}

Maneuver parse_maneuver(JsonObject& m) {
  Maneuver out;
  out.type_name = m.string("type");
  bool found = false;
  for (const auto& t : kTypes)
    if (out.type_name == t.name) {
      out.type = t.type;
      found = true;
    }
  if (!found) m.fail("type", "unknown maneuver '" + out.type_name + "', expected one of " + maneuver_type_names());

  using T = ManeuverType;
  const T ty = out.type;
  out.start = m.nonnegative_or("start_s", ty == T::kCruise ? 0.0 : 0.5);
  out.follow_lane = m.boolean_or("follow_lane", false);
  out.driver_yaw_gain = m.nonnegative_or("driver_yaw_gain", 0.0);
  out.driver_delay = m.nonnegative_or("driver_delay_s", 0.0);
  if (out.driver_delay > 1.0) m.fail("driver_delay_s", "expected at most 1 s");
  out.driver_lag = m.nonnegative_or("driver_lag_s", 0.0);
  out.driver_steer_rate = deg_to_rad(m.nonnegative_or("driver_steer_rate_deg_per_s", 0.0));
  out.driver_lane_integral = m.nonnegative_or("driver_lane_integral_preview_times", 0.0);
  if (out.driver_lane_integral > 0.0 && out.driver_lane_integral <= 0.5)
    m.fail("driver_lane_integral_preview_times", "expected 0 (off) or more than 0.5 (the follower's loop is unstable below)");
  const double hold_kph = m.number_or("hold_speed_kph", -1.0);
  out.hold_speed = hold_kph < 0 ? -1.0 : kph_to_mps(hold_kph);
  switch (ty) {
    case T::kStraightBrake:
      out.pressure = bar_to_pa(m.positive_or("pressure_bar", 150.0));
      out.ramp = m.nonnegative_or("ramp_s", 0.15);
      out.hold_speed = hold_kph < 0 ? 0.0 : out.hold_speed;
      break;
    case T::kBrakeRamp:
      out.pressure = bar_to_pa(m.positive_or("pressure_bar", 150.0));
      out.rate = bar_to_pa(m.positive_or("rate_bar_per_s", 60.0));
      out.hold_speed = hold_kph < 0 ? 0.0 : out.hold_speed;
      break;
    case T::kBrakeInTurn:
      out.pressure = bar_to_pa(m.positive_or("pressure_bar", 150.0));
      out.ramp = m.nonnegative_or("ramp_s", 0.15);
      out.steer = deg_to_rad(m.number("steer_deg"));
      out.hold_speed = hold_kph < 0 ? -1.0 : out.hold_speed;  // hold until braking starts
      break;
    case T::kRampSteer:
      out.rate = deg_to_rad(m.positive_or("rate_deg_per_s", 10.0));
      out.steer = deg_to_rad(m.positive_or("max_deg", 120.0));
      break;
    case T::kSlowlyIncreasingSteer:
      out.rate = deg_to_rad(m.positive_or("rate_deg_per_s", 13.5));
      out.steer = deg_to_rad(m.positive_or("max_deg", 270.0));
      break;
    case T::kSineWithDwell:
      out.frequency = m.positive_or("frequency_hz", 0.7);
      out.dwell = m.nonnegative_or("dwell_s", 0.5);
      out.amplitude_factor = m.nonnegative_or("amplitude_factor", 0.0);
      out.steer = deg_to_rad(m.number_or("amplitude_deg", 0.0));
      if (out.amplitude_factor == 0.0 && out.steer == 0.0)
        m.fail("amplitude_deg", "expected amplitude_deg or amplitude_factor (multiple of delta_0.3g)");
      out.hold_speed = hold_kph < 0 ? 0.0 : out.hold_speed;  // FMVSS 126: coast
      break;
    case T::kDoubleLaneChange:
      out.lane_offset = m.number_or("lane_offset_m", -1.0);
      break;
    case T::kAccelerate:
      out.throttle = m.number_or("throttle", 1.0);
      if (out.throttle < 0.0 || out.throttle > 1.0) m.fail("throttle", "expected a number between 0 and 1");
      out.hold_speed = 0.0;
      break;
    case T::kCruise: break;
    case T::kProfile:
      out.steer_profile = parse_profile(m, "steer_deg", deg_to_rad(1.0));
      out.pressure_profile = parse_profile(m, "pressure_bar", bar_to_pa(1.0));
      out.throttle_profile = parse_profile(m, "throttle", 1.0);
      out.hold_speed = hold_kph < 0 ? 0.0 : out.hold_speed;
      break;
    case T::kReplay: {
      out.start = 0.0;
      out.replay_log = resolve_path(m.file(), m.string("log"));
      const std::string map = m.string_or("mapping", "");
      out.replay_mapping = map.empty() ? "" : resolve_path(m.file(), map);
      out.replay_t_from = m.nonnegative_or("t_from_s", 0.0);
      out.replay_t_to = m.number_or("t_to_s", -1.0);
      const ReplayProfiles rp = load_replay_profiles(out.replay_log, out.replay_mapping, out.replay_t_from, out.replay_t_to);
      out.steer_profile = rp.steer_sw;
      out.pressure_profile = rp.pressure;
      out.speed_profile = rp.speed;
      out.replay_initial_speed = rp.initial_speed;
      out.hold_speed = rp.initial_speed;
      break;
    }
    case T::kSlipSweep: {
      const std::string axle = m.string_or("axle", "front");
      if (axle == "front") out.sweep_axle = 0;
      else if (axle == "rear") out.sweep_axle = 1;
      else if (axle == "all") out.sweep_axle = 2;
      else m.fail("axle", "expected front, rear or all");
      out.slip_from = m.nonnegative_or("slip_from", 0.0);
      out.slip_to = m.positive_or("slip_to", 0.3);
      if (out.slip_to >= 1.0) m.fail("slip_to", "expected a slip below 1 (1 is a locked wheel)");
      if (out.slip_from >= out.slip_to) m.fail("slip_from", "expected a slip below slip_to");
      out.rate = m.positive_or("rate_per_s", 0.075);
      out.sweep_back = m.boolean_or("sweep_back", false);
      out.release_speed = kph_to_mps(m.positive_or("release_speed_kph", 18.0));
      out.loop_bandwidth = m.positive_or("loop_bandwidth_radps", -1.0);
      out.hold_speed = hold_kph < 0 ? 0.0 : out.hold_speed;
      break;
    }
  }
  // Catches unit slips (Pa or kPa given as bar): brake systems stay below about 250 bar.
  if (out.pressure > bar_to_pa(1000.0)) m.fail("pressure_bar", "expected a brake pressure of at most 1000 bar");
  m.finish();
  return out;
}

double iso3888_2_centerline(double x, double offset, double vehicle_width) {
  // ISO 3888-2 gates (shared/data/reference/abs_esc_reference_numbers.md):
  // A 12 m, gap 13.5 m, B 11 m, gap 12.5 m, C 12 m. Centre of A at 0, B at
  // `offset`, C at the centre of a 3 m gate whose right edge is A's right edge.
  const double width_a = 1.1 * vehicle_width + 0.25;
  const double y_c = 0.5 * (3.0 - width_a);
  auto blend = [](double s) { return 0.5 - 0.5 * std::cos(kPi * std::clamp(s, 0.0, 1.0)); };
  if (x < 12.0) return 0.0;
  if (x < 25.5) return offset * blend((x - 12.0) / 13.5);
  if (x < 36.5) return offset;
  if (x < 49.0) return offset + (y_c - offset) * blend((x - 36.5) / 12.5);
  return y_c;
}

DriverModel::DriverModel(const Maneuver& m, const VehicleParams& v, double initial_speed)
    : m_(m), v_(&v), sweep_ref_(std::numeric_limits<double>::quiet_NaN()), sweep_meas_(std::numeric_limits<double>::quiet_NaN()) {
  target_speed_ = m_.hold_speed < 0.0 ? initial_speed : m_.hold_speed;
  if (m_.driver_delay > 0.0) delay_line_.resize(static_cast<std::size_t>(std::ceil(m_.driver_delay / kDelayStep)) + 4);
  if (m_.type == ManeuverType::kDoubleLaneChange && m_.lane_offset < 0.0) {
    const double width_a = 1.1 * v.width + 0.25, width_b = v.width + 1.0;
    m_.lane_offset = 0.5 * width_b + 0.5 * width_a + 1.0;
  }
}

double DriverModel::brake_onset() const {
  using T = ManeuverType;
  switch (m_.type) {
    case T::kStraightBrake:
    case T::kBrakeRamp:
    case T::kBrakeInTurn:
    case T::kSlipSweep: return m_.start;
    case T::kProfile: return m_.pressure_profile.first_time_above(0.0);
    case T::kReplay: return m_.pressure_profile.first_time_above(0.0);
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

double DriverModel::steer_begin() const {
  return m_.type == ManeuverType::kSineWithDwell ? m_.start : std::numeric_limits<double>::quiet_NaN();
}

double DriverModel::steer_end() const {
  return m_.type == ManeuverType::kSineWithDwell ? m_.start + 1.0 / m_.frequency + m_.dwell : std::numeric_limits<double>::quiet_NaN();
}

double DriverModel::sine_with_dwell(double t) const {
  // FMVSS 126: delta = A sin(2 pi f tau); at 3/4 cycle (-A) hold for the dwell,
  // then complete the last quarter cycle back to zero.
  const double tau = t - m_.start;
  const double w = 2.0 * kPi * m_.frequency;
  const double t34 = 0.75 / m_.frequency;
  const double A = m_.steer;
  if (tau <= 0.0) return 0.0;
  if (tau < t34) return A * std::sin(w * tau);
  if (tau < t34 + m_.dwell) return -A;
  const double tau2 = tau - m_.dwell;
  if (tau2 < 1.0 / m_.frequency) return A * std::sin(w * tau2);
  return 0.0;
}

namespace {
constexpr double kPreviewMin = 6.0;   // m, shortest preview distance of the path follower
constexpr double kPreviewTime = 0.6;  // s, preview time above kPreviewMin / kPreviewTime
}  // namespace

double DriverModel::lane_reference(double x) const {
  return m_.type == ManeuverType::kDoubleLaneChange ? iso3888_2_centerline(x - m_.start * target_speed_, m_.lane_offset, v_->width) : 0.0;
}

double DriverModel::path_steer(const TruthFrame& tr) const {
  // Pure pursuit on the reference centre line y_ref(x).
  const double L = v_->wheelbase();
  const double ld = std::max(kPreviewMin, kPreviewTime * std::abs(tr.vx));
  const double x_t = tr.x + ld;
  const double y_ref = lane_reference(x_t);
  const double dxw = x_t - tr.x, dyw = y_ref - tr.y;
  const double c = std::cos(tr.psi), s = std::sin(tr.psi);
  const double dx = c * dxw + s * dyw, dy = -s * dxw + c * dyw;
  const double eta = std::atan2(dy, dx);
  double delta = std::atan(2.0 * L * std::sin(eta) / ld);  // pure pursuit
  if (m_.driver_yaw_gain > 0.0) {
    // The driver with the yaw-rate loop also knows his car: the steady-state
    // steer of a curvature kappa at speed v is (L + K_us v^2) kappa, so both
    // the pure-pursuit arc and the yaw-rate loop use L_eff = L + K_us v^2 (a
    // human operator adapts his gain to the controlled element's, McRuer's
    // crossover model; K_us 0: the kinematic L). An oversteering car's
    // L + K_us v^2 falls towards 0 at its critical speed; it is held at L / 4
    // or more so the loop does not vanish.
    const double v = std::max(1.0, std::abs(tr.vx));
    // The yaw-rate gain L_eff / v is held below the speed where the preview
    // reaches its 6 m floor (10 m/s): there the follower stops scaling with
    // speed, and r / v, noisy with the ABS's brake pulses, no longer is a
    // curvature.
    const double v_gain = std::max(v, kPreviewMin / kPreviewTime);
    const double L_eff = std::max(0.25 * L, L + k_us_ * v_gain * v_gain);
    // The aim: the pure-pursuit arc plus the lane-offset integral (0 when off).
    const double kappa_aim = 2.0 * std::sin(eta) / ld + kappa_i_;
    delta = std::atan(L_eff * kappa_aim);
    delta += m_.driver_yaw_gain * (L_eff / v_gain) * (v * kappa_aim - tr.r);
  }
  return std::clamp(v_->steering_ratio * delta, -deg_to_rad(540.0), deg_to_rad(540.0));
}

// The lane-offset integral of the driver with the yaw-rate loop. Pure
// pursuit on a straight lane, small angles, the car following the aimed
// curvature kappa (kinematic): y' = v psi, psi' = v kappa, eta = -y / ld - psi,
// so with kappa = 2 eta / ld + kappa_i and dkappa_i/dt = -(2 / ld^2) y / T_i,
//   s^3 + 2a s^2 + 2a^2 s + 2a^2 / T_i = 0,  a = v / ld (1 / 0.6 s above 10 m/s).
// Without the integral (T_i -> inf) the follower is the PD pair
// s^2 + 2a s + 2a^2 (wn = sqrt(2) a, zeta = 0.71): a ramping disturbance (the
// split's growing yaw moment) then needs a growing steer that only a growing
// offset provides, so the course error stays constant and the car drifts.
// With the integral a constant disturbance leaves no offset and a ramp a
// bounded one. T_i = c ld / v; Routh: stable for c > 1/2; c = 2 gives the
// third-order Butterworth s^3 + 2a s^2 + 2a^2 s + a^3 (poles -a and
// a (-1/2 +- i sqrt(3)/2)), the maximally flat loop of this structure. No
// constant is fitted to a run. Below 10 m/s the preview holds at 6 m, so
// a = v / 6 m falls with v and the integral fades to nothing at rest. The
// curvature is bounded by the steering clamp's (no wind-up beyond it).
void DriverModel::integrate_lane_offset(const TruthFrame& tr, double dt) {
  if (m_.driver_yaw_gain <= 0.0 || m_.driver_lane_integral <= 0.0 || !(dt > 0.0)) return;
  const double v = std::abs(tr.vx);
  const double ld = std::max(kPreviewMin, kPreviewTime * v);
  const double e = tr.y - lane_reference(tr.x);
  if (!std::isfinite(e) || !std::isfinite(v)) return;
  const double k_max = std::tan(std::min(deg_to_rad(540.0) / v_->steering_ratio, 1.2)) / v_->wheelbase();
  kappa_i_ = std::clamp(kappa_i_ - 2.0 * e * v / (m_.driver_lane_integral * ld * ld * ld) * dt, -k_max, k_max);
}

// The slip_sweep reference tb after start_s: a ramp from slip_from to slip_to
// held there, or with sweep_back a triangle back down to slip_from.
double sweep_reference_at(const Maneuver& m, double tb) {
  const double up = m.slip_from + m.rate * tb;
  if (up <= m.slip_to || !m.sweep_back) return std::min(m.slip_to, up);
  // Back down at the same rate: symmetric about the apex at (slip_to - slip_from) / rate.
  return std::max(m.slip_from, 2.0 * m.slip_to - up);
}

// Slip sweep. The swept wheel's spin, linearised about the operating point
// (s = |kappa| = 1 - omega R / v, braking):
//   ds/dt = b p - a (s - s0) + ...,  b = R k_b / (v I_w),  a = R^2 C_s / (v I_w),
// with k_b the wheel's brake gain (N m/Pa), I_w its spin inertia and C_s =
// d|Fx|/ds the tire's slope. Under pressure control alone (no slip feedback)
// the pole -a crosses zero at the peak (C_s = 0) and past it the wheel locks;
// a PI law p = K_p e + K_i int e, e = s_ref - s, places the closed loop at
//   lambda^2 + (b K_p + a) lambda + b K_i = 0,
// so K_p = 2 zeta w_n / b, K_i = w_n^2 / b (scheduled on the measured speed)
// give the roots of lambda^2 + 2 zeta w_n lambda + w_n^2 when a is small,
// and stay stable past the peak while 2 zeta w_n > |a| = R^2 |C_s| / (v I_w):
// a falling slope of 0.3 Fz at 5 kN, R 0.3 m, I_w 1 kg m^2 and 5 m/s is
// 27 1/s. w_n defaults to 1 / (5 brake_lag) (20 rad/s at 10 ms), well below
// the hydraulics' and the control rate's bandwidths; zeta = 1. Following a
// ramp of rate r, the loop lags by r a / w_n^2: largest below the peak where
// the tire is steep (0.02 at |kappa| 0.07 on the sedan dry at 0.075 1/s),
// vanishing at the peak (a -> 0), so the top of the curve is swept at the
// ramp's rate. The default rate 0.075 1/s (`rate_per_s`) is 4x below the
// extraction's quasi-static limit (0.3 1/s); the force's relaxation lag in
// slip, r sigma / v, is below 0.0075 (5 % of a 0.15 peak) for sigma <= 0.5 m
// down to the release speed (5 m/s); and 0 -> 0.3 takes 4 s, what a stop
// from 160 km/h lasts at 1 g (a road of less friction leaves more time).
DriverCommand DriverModel::slip_sweep(double t, double dt, const SensorFrame* sen) {
  DriverCommand c;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  sweep_ref_ = kNaN;
  sweep_meas_ = kNaN;
  const double tb = t - m_.start;
  if (tb <= 0.0 || sweep_released_ || sen == nullptr || !sen->has(kHasVx) || !std::isfinite(sen->vx)) return c;
  const double r = sen->has(kHasR) && std::isfinite(sen->r) ? sen->r : 0.0;
  if (sen->vx < m_.release_speed) {
    sweep_released_ = true;
    return c;
  }
  // The larger measured slip of the swept wheels, each against its own
  // ground speed (the sensor's vx less the yaw rate's share at the wheel).
  double s = -std::numeric_limits<double>::infinity();
  int ws = -1;
  for (int w = 0; w < kNumWheels; ++w) {
    if (m_.sweep_axle != 2 && axle_of(w) != m_.sweep_axle) continue;
    if (!sen->has(omega_bit(w)) || !std::isfinite(sen->omega[w])) continue;
    const double vw = sen->vx - r * v_->wheel_y(w);
    const double sw = 1.0 - sen->omega[w] * v_->wheel_radius / vw;
    if (sw > s) s = sw, ws = w;
  }
  if (ws < 0) return c;  // no wheel speed of the swept wheels: no brake
  const double ref = sweep_reference_at(m_, tb);
  sweep_ref_ = ref;
  sweep_meas_ = s;
  const double wn = m_.loop_bandwidth > 0.0 ? m_.loop_bandwidth : 1.0 / (5.0 * std::max(v_->brake_lag, 1e-3));
  const double kb = v_->brake_gain[axle_of(ws)];
  const double b = v_->wheel_radius * kb / (sen->vx * v_->wheel_inertia);  // 1/(s Pa)
  const double kp = 2.0 * wn / b, ki = wn * wn / b;
  const double e = ref - s;
  const double pmax = v_->max_pressure;
  // Integration stops while the output saturates in the direction of e.
  const double p_try = kp * e + sweep_integral_ + ki * e * dt;
  if (!((p_try >= pmax && e > 0.0) || (p_try <= 0.0 && e < 0.0)))
    sweep_integral_ = std::clamp(sweep_integral_ + ki * e * dt, 0.0, pmax);
  c.brake_pressure = std::clamp(kp * e + sweep_integral_, 0.0, pmax);
  return c;
}

// The path follower as a person applies it: what the follower decided
// driver_delay_s ago (perception and reaction), then no faster than
// driver_steer_rate_deg_per_s at the wheel. Both off by default.
double DriverModel::driver_output(double t, double steer, double dt) {
  double out = steer;
  if (!delay_line_.empty()) {
    const std::size_t n = delay_line_.size();
    if (delay_count_ == 0 || t - delay_line_[(delay_next_ + n - 1) % n].first >= kDelayStep - 1e-9) {
      delay_line_[delay_next_] = {t, steer};
      delay_next_ = (delay_next_ + 1) % n;
      delay_count_ = std::min(delay_count_ + 1, n);
    }
    // Newest sample at least driver_delay_s old; before there is one, the first.
    out = delay_line_[(delay_next_ + n - delay_count_) % n].second;
    for (std::size_t k = 1; k <= delay_count_; ++k) {
      const auto& smp = delay_line_[(delay_next_ + n - k) % n];
      if (smp.first <= t - m_.driver_delay + 1e-9) {
        out = smp.second;
        break;
      }
    }
  }
  // Neuromuscular lag: first order towards the delayed decision.
  if (m_.driver_lag > 0.0 && steer_started_ && dt > 0.0) out = steer_applied_ + (dt / (m_.driver_lag + dt)) * (out - steer_applied_);
  if (m_.driver_steer_rate > 0.0 && steer_started_ && dt > 0.0) {
    const double step = m_.driver_steer_rate * dt;
    out = std::clamp(out, steer_applied_ - step, steer_applied_ + step);
  }
  steer_applied_ = out;
  steer_started_ = true;
  return out;
}

DriverCommand DriverModel::command(double t, double dt, const TruthFrame& tr, const SensorFrame* sensors) {
  using T = ManeuverType;
  DriverCommand c;
  const double tb = t - m_.start;
  switch (m_.type) {
    case T::kSlipSweep: c = slip_sweep(t, dt, sensors); break;
    case T::kStraightBrake:
      c.brake_pressure = tb <= 0.0 ? 0.0 : (m_.ramp > 0.0 ? m_.pressure * std::min(1.0, tb / m_.ramp) : m_.pressure);
      break;
    case T::kBrakeRamp: c.brake_pressure = tb <= 0.0 ? 0.0 : std::min(m_.pressure, m_.rate * tb); break;
    case T::kBrakeInTurn:
      c.steer_sw = m_.steer;
      c.brake_pressure = tb <= 0.0 ? 0.0 : (m_.ramp > 0.0 ? m_.pressure * std::min(1.0, tb / m_.ramp) : m_.pressure);
      break;
    case T::kRampSteer:
    case T::kSlowlyIncreasingSteer: c.steer_sw = tb <= 0.0 ? 0.0 : std::min(m_.steer, m_.rate * tb); break;
    case T::kSineWithDwell: c.steer_sw = sine_with_dwell(t); break;
    case T::kDoubleLaneChange: break;
    case T::kAccelerate: c.throttle = tb <= 0.0 ? 0.0 : m_.throttle; break;
    case T::kCruise: break;
    case T::kProfile:
      c.steer_sw = m_.steer_profile(t);
      c.brake_pressure = std::max(0.0, m_.pressure_profile(t));
      c.throttle = std::clamp(m_.throttle_profile(t), 0.0, 1.0);
      break;
    case T::kReplay:
      c.steer_sw = m_.steer_profile(t);
      c.brake_pressure = std::max(0.0, m_.pressure_profile(t));
      target_speed_ = m_.speed_profile(t);
      break;
  }
  if (m_.follow_lane || m_.type == T::kDoubleLaneChange) {
    c.steer_sw = driver_output(t, path_steer(tr), dt);
    integrate_lane_offset(tr, dt);
  }
  // Speed loop (PI on throttle) while the maneuver holds a speed and does not brake.
  const bool braking = c.brake_pressure > 0.0 || (m_.type == T::kBrakeInTurn && tb > 0.0);
  if (target_speed_ > 0.0 && !braking && m_.type != T::kAccelerate) {
    const double e = target_speed_ - tr.vx;
    speed_integral_ = std::clamp(speed_integral_ + e * dt, -5.0, 5.0);
    c.throttle = std::clamp(0.15 * e + 0.05 * speed_integral_ + 0.04, 0.0, 1.0);
  }
  return c;
}

}  // namespace griplab
