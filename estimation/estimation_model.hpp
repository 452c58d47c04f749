// The 8-DOF estimation model of Ray (1995 IEEE TCST 3(1), 1997 Automatica
// 33(10)), augmented with the tire forces as random walks: 21 states.
// Written once, templated on the scalar (evaluate), so that the filter can get
// its Jacobians by automatic differentiation (Eigen AutoDiffScalar); the
// hand-written sparse Jacobians (f_jacobian, h_jacobian, the same values to
// rounding) are what the filter uses (kAnalyticJacobian), AutoDiff is the
// fallback and the tests' reference.
//
// State x (21), SI:
//   0 vx, 1 vy (CG velocity, vehicle frame, m/s), 2 r (yaw rate), 3 p (roll
//   rate, rad/s), 4 phi (roll angle, rad), 5..8 omega_w (wheel speeds, rad/s),
//   9..12 Fx_w (N, wheel frame), 13..16 dFx_w/dt (N/s), 17..18 Fy_axle
//   (N, front, rear; wheel frame), 19..20 dFy_axle/dt (N/s).
// Input u (EstInput): road-wheel steer from the steering wheel, brake torque
//   capacity and drive torque per wheel.
//
// Steer of wheel w (axle a): delta_w = delta0_w + rs_a phi + cs_a Fy_a.
// Wheel w carries Fy_w = s_w Fy_a inside the model (per-axle states), s_w =
// Fz_w / (Fz_l + Fz_r) its share of the axle's normal load (the input loads,
// the estimator's own estimate; 1/2 without fy_load_split or loads); its
// force in the vehicle frame: X_w = Fx_w cos d - Fy_w sin d, Y_w = Fx_w sin d + Fy_w cos d.
// Chassis (yaw plane + roll about the roll axis, h' = roll_arm):
//   m (dvx/dt - r vy)                  = sum X_w - c_d vx |vx|
//   m (dvy/dt + r vx) - m_s h' dp/dt   = sum Y_w
//   Iz dr/dt                           = sum (x_w Y_w - y_w X_w)
//   (Ixx + m_s h'^2) dp/dt - m_s h' (dvy/dt + r vx) = m_s g h' sin phi - K_phi phi - C_phi p
//   dphi/dt = p
// (the two roll-coupled equations are solved for dp/dt and dvy/dt exactly).
// Wheels: Iw domega_w/dt = -R_l,w Fx_w + T_d,w - M_rr,w - B_w (R_l,w the force's
//   lever: R, or with loaded_radius_lever the loaded radius R0 - Fz_w / k_t at
//   the input load), the rolling
//   resistance as the plant's, M_rr,w = c_rr Fz_w R tanh(omega_w R / v_rr)
//   (Fz_w the input load), the brake torque as dry
//   friction: B_w = clamp(-R_l,w Fx_w + T_d,w - M_rr,w + Iw omega_w / tau_lock, -T_b,w, T_b,w)
//   (T_b,w against a spinning wheel; a locked wheel held while T_b,w suffices).
// Forces (second-order random walks): dF/dt = dF, d(dF)/dt = w (white noise).
//
// Measurements z (10): specific force at the IMU (position rho from the CG)
//   ax = a_x - dr/dt rho_y - r^2 rho_x + r p rho_z - g sin(theta_q)
//   ay = (a_y + dr/dt rho_x - dp/dt rho_z - (r^2 + p^2) rho_y) cos phi + g sin phi
//   with a_x = dvx/dt - r vy, a_y = dvy/dt + r vx, and theta_q = pitch_gain a_x
//   + pitch_offset the quasi-static pitch (springs only) moved to the pitch
//   dynamics' value at the linearisation point (EstInput), r, p, the wheel-speed readings
//   omega_w - lag_w domega_w/dt (a period measurement is the mean over a
//   window that ends before the sample; lag_w from the input), and the ground
//   speed at its sensor: vx - r gss_y, vy + r gss_x; then the pseudo-measurement
//   channels, each wheel's slip velocity omega_w R - v_wx (0 when it rolls freely).
#pragma once

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <algorithm>
#include <array>
#include <cmath>

#include "common/frames.hpp"
#include "common/units.hpp"
#include "common/wheel.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

inline double value_of(double v) { return v; }
template <class D>
double value_of(const Eigen::AutoDiffScalar<D>& v) { return v.value(); }

struct EstInput {
  PerWheel<double> steer0{};        // road-wheel steer from the steering wheel (ratio, Ackermann), rad
  PerWheel<double> brake_torque{};  // brake torque capacity at the constant pad friction, N m (>= 0)
  PerWheel<double> drive_torque{};  // N m
  PerWheel<double> omega_lag{};     // s: the wheel-speed reading is omega - omega_lag domega/dt
  // Added to the quasi-static pitch theta_q = pitch_gain a_x of the ax
  // measurement: the pitch dynamics' pitch less theta_q at the state the
  // update linearises about (TireForceEstimator, pitch_model.hpp), rad.
  double pitch_offset = 0.0;
  // Normal load of each wheel, N (the estimator's own estimate from the last
  // frame): the axle Fy's split between its wheels and the rolling
  // resistance. 0 on both wheels of an axle: equal split, no rolling resistance.
  PerWheel<double> fz{};
  // Longitudinal force bias, N, at the CG in the body x direction: the slowly
  // varying part of the X balance the model lacks (rolling resistance, drag
  // and grade errors, the accelerometer's bias), in m dvx/dt and so in the
  // ax measurement. A known input (TireForceEstimator's two-stage bias
  // filter, EstimatorParams::x_bias_time), so no state and no Jacobian column.
  double x_bias = 0.0;
  // Rolling radius of each wheel in its free-rolling pseudo-measurement, m
  // (EstimatorParams::free_rolling_loaded_radius); 0: wheel_radius.
  PerWheel<double> free_radius{};
  // The yaw acceleration of the ay channel's IMU lever term r-dot x_imu,
  // rad/s^2, when given (EstimatorParams::ay_lever_gyro_rdot: the measured
  // yaw rate's filtered derivative, a known input, no Jacobian column);
  // otherwise the model's r-dot from the force states.
  bool rdot_lever_given = false;
  double rdot_lever = 0.0;
};

class EstimationModel {
 public:
  static constexpr int kN = kEstimatorStates;  // 21
  static constexpr int kM = kEstMeasurements + kEstPseudo;  // 10 sensor channels + 4 pseudo
  // Rows 0..kDenseRows-1 of the Jacobian F are general; the others are the
  // integrator chains of the random walks (chain_source).
  static constexpr int kDenseRows = 9;
  static constexpr int kGroups = kEstGroups;
  using Input = EstInput;
  template <class S>
  using StateT = Eigen::Matrix<S, kN, 1>;
  template <class S>
  using MeasT = Eigen::Matrix<S, kM, 1>;

  enum : int { kVx = 0, kVy = 1, kR = 2, kP = 3, kPhi = 4, kOmega = 5, kFx = 9, kDFx = 13, kFy = 17, kDFy = 19 };

  explicit EstimationModel(const EstimatorParams& p) : p_(p) {
    const double ms = p.sprung_mass, h = p.roll_arm;
    roll_den_ = p.roll_inertia + ms * h * h - ms * ms * h * h / p.mass;
  }
  const EstimatorParams& params() const { return p_; }

  // For i >= kDenseRows: dx_i/dt = x[chain_source(i)] (or 0 when -1).
  static constexpr int chain_source(int i) {
    return (i >= kFx && i < kDFx) ? i + 4 : (i >= kFy && i < kDFy) ? i + 2 : -1;
  }
  // f and h depend on all states but the force derivatives.
  static constexpr int kActive = 15;
  static constexpr int active_state(int j) { return j < kDFx ? j : kFy + (j - kDFx); }
  static constexpr int group_of(int channel) {
    return channel <= kZAy ? kGroupAccel : channel <= kZP ? kGroupGyro : channel < kZVx ? wheel_group(channel - kZOmegaFL)
           : channel < kZFreeFL ? kGroupGroundSpeed : kGroupFreeRolling;
  }

  // The filter uses f_jacobian / h_jacobian instead of AutoDiff.
  static constexpr bool kAnalyticJacobian = true;

  // xdot = f(x, u) (bitwise what evaluate<double> gives) and the dense rows
  // of F = df/dx: rows 0..kDenseRows-1 of *F, every column written (rows
  // kDenseRows.. are the chains, left untouched). Drag has no derivative.
  void f_jacobian(const StateT<double>& x, const Input& u, StateT<double>* xdot, Eigen::Matrix<double, kN, kN>* F) const {
    Chassis c;
    chassis(x, u, &c);
    StateT<double>& d = *xdot;
    d(kVx) = c.ax_cg + x(kR) * x(kVy);
    d(kVy) = c.ay_cg - x(kR) * x(kVx);
    d(kR) = c.rdot;
    d(kP) = c.pdot;
    d(kPhi) = x(kP);
    for (int w = 0; w < kNumWheels; ++w) d(kOmega + w) = c.omega_dot[w];
    for (int i = kDenseRows; i < kN; ++i) {
      const int src = chain_source(i);
      d(i) = src >= 0 ? x(src) : 0.0;
    }
    F->template topRows<kDenseRows>().setZero();
    Eigen::Matrix<double, kN, kN>& J = *F;
    for (int k = 0; k < kG; ++k) {
      const int j = g_state(k);
      J(kVx, j) = c.ax_g[k];
      J(kVy, j) = c.ay_g[k];
      J(kR, j) = c.rdot_g[k];
      J(kP, j) = c.pdot_g[k];
    }
    J(kVx, kVy) = x(kR);
    J(kVx, kR) = x(kVy);
    J(kVy, kVx) = -x(kR);
    J(kVy, kR) = -x(kVx);
    J(kVy, kP) = c.ay_p;
    J(kP, kP) = c.pdot_p;
    J(kPhi, kP) = 1.0;
    for (int w = 0; w < kNumWheels; ++w) {
      J(kOmega + w, kFx + w) = c.omega_fx[w];
      J(kOmega + w, kOmega + w) = c.omega_om[w];
    }
  }

  // z = h(x, u) (bitwise what evaluate<double> gives) and H = dh/dx, every
  // entry written.
  void h_jacobian(const StateT<double>& x, const Input& u, MeasT<double>* z, Eigen::Matrix<double, kM, kN>* H) const {
    using std::cos;
    using std::sin;
    Chassis c;
    chassis(x, u, &c);
    MeasT<double>& y = *z;
    Eigen::Matrix<double, kM, kN>& J = *H;
    J.setZero();
    const double r = x(kR), pr = x(kP), phi = x(kPhi);
    const double theta = p_.pitch_gain * c.ax_cg + u.pitch_offset;
    const double sin_theta = sin(theta), cos_theta = cos(theta);
    y(kZAx) = c.ax_cg - c.rdot * p_.imu_y - r * r * p_.imu_x + r * pr * p_.imu_z - kGravity * sin_theta;
    const double rdot_lever = u.rdot_lever_given ? u.rdot_lever : c.rdot;
    const double A = c.ay_cg + rdot_lever * p_.imu_x - c.pdot * p_.imu_z - (r * r + pr * pr) * p_.imu_y;
    const double cos_phi = cos(phi), sin_phi = sin(phi);
    y(kZAy) = A * cos_phi + kGravity * sin_phi;
    // d ax_meas = d ax_cg (1 - g cos(theta) pitch_gain) - imu_y d rdot + lever-arm terms in r, p.
    const double ax_scale = 1.0 - kGravity * cos_theta * p_.pitch_gain;
    for (int k = 0; k < kG; ++k) {
      const int j = g_state(k);
      J(kZAx, j) = c.ax_g[k] * ax_scale - p_.imu_y * c.rdot_g[k];
      J(kZAy, j) = (c.ay_g[k] + (u.rdot_lever_given ? 0.0 : p_.imu_x * c.rdot_g[k]) - p_.imu_z * c.pdot_g[k]) * cos_phi;
    }
    J(kZAy, kPhi) += -A * sin_phi + kGravity * cos_phi;
    J(kZAx, kR) = -2.0 * r * p_.imu_x + pr * p_.imu_z;
    J(kZAx, kP) = r * p_.imu_z;
    J(kZAy, kR) = -2.0 * r * p_.imu_y * cos_phi;
    J(kZAy, kP) = (c.ay_p - p_.imu_z * c.pdot_p - 2.0 * pr * p_.imu_y) * cos_phi;
    y(kZR) = r;
    J(kZR, kR) = 1.0;
    y(kZP) = pr;
    J(kZP, kP) = 1.0;
    for (int w = 0; w < kNumWheels; ++w) {
      const double lag = u.omega_lag[w];
      y(kZOmegaFL + w) = x(kOmega + w) - lag * c.omega_dot[w];
      J(kZOmegaFL + w, kOmega + w) = 1.0 - lag * c.omega_om[w];
      J(kZOmegaFL + w, kFx + w) = -lag * c.omega_fx[w];
    }
    y(kZVx) = x(kVx) - r * p_.gss_y;
    J(kZVx, kVx) = 1.0;
    J(kZVx, kR) = -p_.gss_y;
    y(kZVy) = x(kVy) + r * p_.gss_x;
    J(kZVy, kVy) = 1.0;
    J(kZVy, kR) = p_.gss_x;
    for (int w = 0; w < kNumWheels; ++w) {
      const int a = axle_of(w);
      const double xw = a == kFront ? p_.a : -p_.b;
      const double yw = side_sign(w) * 0.5 * p_.track[a];
      const double cw = c.cos_delta[w], sw = c.sin_delta[w];
      const double ul = x(kVx) - r * yw, ut = x(kVy) + r * xw;
      const double vwx = ul * cw + ut * sw;
      const int ch = kZFreeFL + w;
      const double rw = u.free_radius[w] > 0.0 ? u.free_radius[w] : p_.wheel_radius;
      y(ch) = x(kOmega + w) * rw - vwx;
      const double dv_ddelta = -ul * sw + ut * cw;  // d vwx / d delta_w
      J(ch, kOmega + w) = rw;
      J(ch, kVx) = -cw;
      J(ch, kVy) = -sw;
      J(ch, kR) = yw * cw - xw * sw;
      J(ch, kPhi) = -dv_ddelta * p_.roll_steer[a];
      J(ch, kFy + a) = -dv_ddelta * p_.compliance_steer[a];
    }
  }

  // The lever arm of wheel w's tire force in its wheel equation, m: the
  // kinematic radius R, or with loaded_radius_lever (and a known unloaded
  // radius and input load) the loaded radius R0 - Fz_w / k_t, the plant's
  // contact depth below the wheel centre (never above R0).
  double lever(const Input& u, int w) const {
    if (!p_.loaded_radius_lever || !(p_.unloaded_radius > 0.0) || !(u.fz[w] > 0.0) || !(p_.tire_vertical_stiffness > 0.0))
      return p_.wheel_radius;
    return std::max(0.5 * p_.unloaded_radius, p_.unloaded_radius - u.fz[w] / p_.tire_vertical_stiffness);
  }

  // Road-wheel steer of each wheel from the held input and the state.
  template <class S>
  void steer(const StateT<S>& x, const Input& u, PerWheel<S>* delta) const {
    for (int w = 0; w < kNumWheels; ++w) {
      const int a = axle_of(w);
      (*delta)[w] = S(u.steer0[w]) + p_.roll_steer[a] * x(kPhi) + p_.compliance_steer[a] * x(kFy + a);
    }
  }

  // Wheel w's share of its axle's Fy: Fz_w / (Fz_l + Fz_r) of the input
  // loads, 1/2 without fy_load_split or without loads.
  double fy_share(const Input& u, int w) const {
    if (!p_.fy_load_split) return 0.5;
    const int a = axle_of(w);
    const double sum = u.fz[wheel_of(a, true)] + u.fz[wheel_of(a, false)];
    return sum > 0.0 ? u.fz[w] / sum : 0.5;
  }
  // tanh(z), constant +-1 for |z| >= kSignSat (where tanh is 1 to 5e-16):
  // the rolling resistance's sign of the wheel speed, with an exact zero
  // derivative where it is saturated (the hand-written Jacobian has the same zeros).
  static constexpr double kSignSat = 18.0;
  template <class S>
  static S smooth_sign(const S& z) {
    using std::tanh;
    const double v = value_of(z);
    if (v >= kSignSat) return S(1.0);
    if (v <= -kSignSat) return S(-1.0);
    return tanh(z);
  }
  // Rolling-resistance torque against wheel w's spin at omega, N m.
  template <class S>
  S rolling_torque(const S& omega, const Input& u, int w) const {
    const double g = rolling_gain(u, w);
    if (g == 0.0) return S(0.0);
    const S z = omega * rolling_speed_gain();
    return g * smooth_sign(z);
  }
  double rolling_gain(const Input& u, int w) const {  // c_rr Fz_w R (0 without wheel_rolling_resistance)
    return p_.wheel_rolling_resistance ? p_.rolling_resistance * u.fz[w] * p_.wheel_radius : 0.0;
  }
  double rolling_speed_gain() const { return p_.wheel_radius / p_.rolling_resistance_speed; }                    // R / v_rr

  // xdot = f(x, u); z = h(x, u) (z may be null). With cos_delta / sin_delta:
  // also the cosine and sine of each wheel's steer angle (what f uses), so
  // that a caller needing them does not compute them again.
  template <class S>
  void evaluate(const StateT<S>& x, const Input& u, StateT<S>* xdot, MeasT<S>* z, PerWheel<S>* cos_delta = nullptr,
                PerWheel<S>* sin_delta = nullptr) const {
    using std::cos;
    using std::sin;
    using std::tanh;
    using std::abs;
    PerWheel<S> delta;
    steer(x, u, &delta);
    // Drag as a known input at the current speed (no derivative): through
    // its vx-sensitivity, 2 c_d vx / m ~ 0.015 /s, the accelerometer would
    // otherwise "observe" vx, and any ax bias (sensor bias, pitch, rolling
    // resistance) would push vx by tens of m/s.
    const double vx0 = value_of(x(kVx));
    S X = S(-p_.drag * vx0 * std::abs(vx0) + u.x_bias);
    S Y(0.0), N(0.0);
    for (int w = 0; w < kNumWheels; ++w) {
      const int a = axle_of(w);
      const S c = cos(delta[w]), s = sin(delta[w]);
      if (cos_delta) (*cos_delta)[w] = c;
      if (sin_delta) (*sin_delta)[w] = s;
      const S fx = x(kFx + w), fy = fy_share(u, w) * x(kFy + a);
      const S Xw = fx * c - fy * s, Yw = fx * s + fy * c;
      const double xw = a == kFront ? p_.a : -p_.b;
      const double yw = side_sign(w) * 0.5 * p_.track[a];
      X += Xw;
      Y += Yw;
      N += xw * Yw - yw * Xw;
    }
    const double m = p_.mass, ms = p_.sprung_mass, h = p_.roll_arm;
    const S roll_moment = ms * kGravity * h * sin(x(kPhi)) - p_.roll_stiffness * x(kPhi) - p_.roll_damping * x(kP);
    const S pdot = (roll_moment + ms * h * Y / m) / roll_den_;
    const S ay_cg = (Y + ms * h * pdot) / m;  // dvy/dt + r vx
    const S ax_cg = X / m;                    // dvx/dt - r vy
    const S rdot = N / p_.yaw_inertia;
    StateT<S>& d = *xdot;
    d(kVx) = ax_cg + x(kR) * x(kVy);
    d(kVy) = ay_cg - x(kR) * x(kVx);
    d(kR) = rdot;
    d(kP) = pdot;
    d(kPhi) = x(kP);
    for (int w = 0; w < kNumWheels; ++w) {
      // Brake as dry friction (as the plant's): the torque B that would stop
      // the wheel within brake_lock_time, limited to the capacity T_b.
      const S net = -lever(u, w) * x(kFx + w) + u.drive_torque[w] - rolling_torque(x(kOmega + w), u, w);
      const double tb = u.brake_torque[w];
      S B = net + (p_.wheel_inertia / p_.brake_lock_time) * x(kOmega + w);
      if (B > tb) B = S(tb);
      else if (B < -tb) B = S(-tb);
      d(kOmega + w) = (net - B) / p_.wheel_inertia;
    }
    for (int i = kDenseRows; i < kN; ++i) {
      const int src = chain_source(i);
      d(i) = src >= 0 ? x(src) : S(0.0);
    }
    if (!z) return;
    MeasT<S>& y = *z;
    const S r = x(kR), pr = x(kP);
    const S theta = p_.pitch_gain * ax_cg + u.pitch_offset;
    y(kZAx) = ax_cg - rdot * p_.imu_y - r * r * p_.imu_x + r * pr * p_.imu_z - kGravity * sin(theta);
    y(kZAy) = (ay_cg + (u.rdot_lever_given ? S(u.rdot_lever) : rdot) * p_.imu_x - pdot * p_.imu_z - (r * r + pr * pr) * p_.imu_y) * cos(x(kPhi)) +
              kGravity * sin(x(kPhi));
    y(kZR) = r;
    y(kZP) = pr;
    for (int w = 0; w < kNumWheels; ++w) y(kZOmegaFL + w) = x(kOmega + w) - u.omega_lag[w] * d(kOmega + w);
    y(kZVx) = x(kVx) - r * p_.gss_y;
    y(kZVy) = x(kVy) + r * p_.gss_x;
    // Slip velocity of each wheel along its heading (the free-rolling
    // pseudo-measurement): omega_w R - v_wx.
    for (int w = 0; w < kNumWheels; ++w) {
      const int a = axle_of(w);
      const double xw = a == kFront ? p_.a : -p_.b;
      const double yw = side_sign(w) * 0.5 * p_.track[a];
      const S vwx = (x(kVx) - r * yw) * cos(delta[w]) + (x(kVy) + r * xw) * sin(delta[w]);
      y(kZFreeFL + w) = x(kOmega + w) * (u.free_radius[w] > 0.0 ? u.free_radius[w] : p_.wheel_radius) - vwx;
    }
  }

 private:
  // The states the chassis forces (through the steer and the tire forces)
  // depend on: phi, Fx_fl..rr, Fy_f, Fy_r (index k of the gradients below).
  static constexpr int kG = 7;
  static constexpr int g_state(int k) { return k == 0 ? kPhi : k <= kNumWheels ? kFx + k - 1 : kFy + k - 1 - kNumWheels; }
  // The chassis and wheel accelerations and their gradients (what f and h
  // share), in the operation order of evaluate<double> for the values.
  struct Chassis {
    PerWheel<double> cos_delta, sin_delta;
    double ax_cg, ay_cg, rdot, pdot;
    std::array<double, kG> ax_g, ay_g, rdot_g, pdot_g;  // d / d(phi, Fx_w, Fy_a)
    double ay_p, pdot_p;                                 // d / dp
    PerWheel<double> omega_dot, omega_fx, omega_om;      // domega_w/dt, its d / dFx_w and d / domega_w
  };
  void chassis(const StateT<double>& x, const Input& u, Chassis* out) const {
    using std::cos;
    using std::sin;
    Chassis& c = *out;
    PerWheel<double> delta;
    steer(x, u, &delta);
    const double vx0 = x(kVx);
    double X = -p_.drag * vx0 * std::abs(vx0) + u.x_bias;
    double Y = 0.0, N = 0.0;
    std::array<double, kG> Xg{}, Yg{}, Ng{};
    for (int w = 0; w < kNumWheels; ++w) {
      const int a = axle_of(w);
      const double cw = cos(delta[w]), sw = sin(delta[w]);
      c.cos_delta[w] = cw;
      c.sin_delta[w] = sw;
      const double share = fy_share(u, w);
      const double fx = x(kFx + w), fy = share * x(kFy + a);
      const double Xw = fx * cw - fy * sw, Yw = fx * sw + fy * cw;
      const double xw = a == kFront ? p_.a : -p_.b;
      const double yw = side_sign(w) * 0.5 * p_.track[a];
      X += Xw;
      Y += Yw;
      N += xw * Yw - yw * Xw;
      // dXw/d delta = -Yw, dYw/d delta = Xw; delta = delta0 + rs phi + cs Fy_a.
      const double Xphi = -Yw * p_.roll_steer[a], Yphi = Xw * p_.roll_steer[a];
      const double Xfy = -share * sw - Yw * p_.compliance_steer[a], Yfy = share * cw + Xw * p_.compliance_steer[a];
      Xg[0] += Xphi;
      Yg[0] += Yphi;
      Ng[0] += xw * Yphi - yw * Xphi;
      Xg[1 + w] = cw;
      Yg[1 + w] = sw;
      Ng[1 + w] = xw * sw - yw * cw;
      Xg[1 + kNumWheels + a] += Xfy;
      Yg[1 + kNumWheels + a] += Yfy;
      Ng[1 + kNumWheels + a] += xw * Yfy - yw * Xfy;
    }
    const double m = p_.mass, ms = p_.sprung_mass, h = p_.roll_arm;
    const double phi = x(kPhi);
    const double roll_moment = ms * kGravity * h * sin(phi) - p_.roll_stiffness * phi - p_.roll_damping * x(kP);
    c.pdot = (roll_moment + ms * h * Y / m) / roll_den_;
    c.ay_cg = (Y + ms * h * c.pdot) / m;
    c.ax_cg = X / m;
    c.rdot = N / p_.yaw_inertia;
    const double moment_phi = ms * kGravity * h * cos(phi) - p_.roll_stiffness;
    for (int k = 0; k < kG; ++k) {
      c.pdot_g[k] = ((k == 0 ? moment_phi : 0.0) + ms * h * Yg[k] / m) / roll_den_;
      c.ay_g[k] = (Yg[k] + ms * h * c.pdot_g[k]) / m;
      c.ax_g[k] = Xg[k] / m;
      c.rdot_g[k] = Ng[k] / p_.yaw_inertia;
    }
    c.pdot_p = -p_.roll_damping / roll_den_;
    c.ay_p = ms * h * c.pdot_p / m;
    for (int w = 0; w < kNumWheels; ++w) {
      // As evaluate: B = net + Iw omega / tau_lock, clamped to +-T_b.
      const double g_rr = rolling_gain(u, w), k_rr = rolling_speed_gain(), z_rr = x(kOmega + w) * k_rr;
      const double t_rr = g_rr == 0.0 ? 0.0 : smooth_sign(z_rr), mrr = g_rr == 0.0 ? 0.0 : g_rr * t_rr;  // rolling_torque()
      const double lw = lever(u, w);
      const double net = -lw * x(kFx + w) + u.drive_torque[w] - mrr;
      const double tb = u.brake_torque[w];
      double B = net + (p_.wheel_inertia / p_.brake_lock_time) * x(kOmega + w);
      bool held = true;  // B inside the capacity: the wheel is being stopped
      if (B > tb) B = tb, held = false;
      else if (B < -tb) B = -tb, held = false;
      c.omega_dot[w] = (net - B) / p_.wheel_inertia;
      c.omega_fx[w] = held ? 0.0 : -lw / p_.wheel_inertia;
      // Sliding: -dM_rr/domega / Iw, dM_rr/domega = c_rr Fz R (R / v_rr) (1 - tanh^2) (0 where saturated).
      const double d_rr = g_rr != 0.0 && std::abs(z_rr) < kSignSat ? g_rr * k_rr * (1.0 - t_rr * t_rr) : 0.0;
      c.omega_om[w] = held ? -(p_.wheel_inertia / p_.brake_lock_time) / p_.wheel_inertia : d_rr != 0.0 ? -d_rr / p_.wheel_inertia : 0.0;
    }
  }

  EstimatorParams p_;
  double roll_den_ = 1.0;  // Ixx + m_s h'^2 - m_s^2 h'^2 / m
};

}  // namespace griplab
