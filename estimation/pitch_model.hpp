// Pitch and heave of the sprung mass, for the longitudinal load transfer of
// the tire-force estimator's normal loads (TireForceEstimator::fill_estimate).
//
// The static transfer m a_x h / L is what the axle loads settle to; at a
// brake onset they do not follow it. The body first lags (the loads move
// only as fast as the body pitches), then overshoots: on the sedan, a pedal
// step to 1.2 g takes the front transfer to 1.66 x the static value 0.3 s
// later and the rear wheels off the ground (the rebound stops lift them) for
// 0.1 s, where the static transfer leaves 1100 N on them (plant, 2026-12-17).
// This model follows that, driven by the measured longitudinal acceleration,
// the axles' longitudinal forces and the wheels' spin accelerations; it is
// deterministic (no filter states), integrated beside the filter.
//
// Model (planar half car, SI, x forward, z up, pitch theta > 0 nose down;
// per axle a, both corners lumped): sprung mass m_s, its CG at x_s, h_s
// (from the total CG and the ground), pitch inertia I_s about it; unsprung
// mass M_a = 2 m_u,a below the axle at the wheel centre height R; a corner's
// spring k_a, damper c_a and bump / rebound stops k_bs beyond the travel;
// the tires' k_t, c_t to the road (a tire leaves the road at zero load).
// States: heave z and pitch theta of the sprung CG, heave z_a of the
// unsprung masses (all from static), and their rates.
//   travel   s_a = z_a - z + x_a theta          (wheel up relative to the body, x_a the anchor's x from the sprung CG)
//   spring   S_a = S0_a + 2 (k_a s_a + c_a ds_a/dt + stop(s_a))   (along the body's vertical)
//   tire     N_a = max(0, N0_a - 2 (k_t z_a + c_t dz_a/dt))        (the axle's normal load)
//   joint    H_a = X_a - M_a a_x               (horizontal force from the axle into the body)
//            J_a = H_a - S_a theta,  V_a = S_a - J_a theta   (its body-x component; the vertical force on the body)
//   m_s z''     = sum_a (V_a - S0_a)
//   I_s theta'' = sum_a (d_a J_a - x_a S_a) - sum_a (T_a + R X_a) + (h - h_s) F_d
//   M_a z_a''   = (N_a - N0_a) - (V_a - S0_a)
// with X_a the axle's longitudinal tire force (their sum m a_x - F_d, F_d the
// drag at the CG), T_a = sum I_w domega_w/dt of its wheels (the brake and
// drive torques react on the body: -(I_w domega/dt + R X_w) per wheel), and
// d_a = R - h_s the height of the joint's anchor from the sprung CG. The
// anchor is fixed in the body (the longitudinal force enters the body at the
// static wheel centre; no anti-dive): it is the plant's hinge-2, whose joint
// rows act at the chassis anchor. Small-angle, with the products of theta
// and the large forces kept (the tilt of the suspension axis: J_a and V_a).
// In the steady state the transfer is (m h a_x + sum I_w domega/dt) / L plus
// the pitch's second-order terms (on the sedan at 1.15 g about 1.10 x the
// static m a_x h / L, as the plant).
#pragma once

#include <array>

#include "common/wheel.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

class PitchModel {
 public:
  static constexpr int kStates = 8;  // z, theta, z_f, z_r, and their rates
  using State = std::array<double, kStates>;
  struct Input {
    double ax = 0.0;                 // longitudinal acceleration of the CG (horizontal, gravity removed), m/s^2
    double vx = 0.0;                 // speed, for the drag, m/s
    PerAxle<double> fx{};            // longitudinal tire force of each axle (sum of its wheels); scaled by the model so that the sum is m a_x - F_d, N
    PerAxle<double> spin_torque{};   // sum over the axle's wheels of I_w domega_w/dt, N m
  };
  // Sub-step of the integration (RK4), s: the fastest mode, the wheel hop on
  // the tire with the rebound stop, is about 130 rad/s on the sedan.
  static constexpr double kMaxSubstep = 1e-3;

  explicit PitchModel(const EstimatorParams& p);
  // At static equilibrium (no input).
  void reset();
  // Integrates for dt with the input held. dt longer than kMaxLead is
  // integrated over its last kMaxLead only (the modes have settled by then).
  void advance(double dt, const Input& in);
  // The steady state for the input held (integrated until settled): the start
  // of a log taken while braking.
  void settle(const Input& in);

  double axle_load(int axle) const { return load_[axle]; }  // normal load of the axle's two tires, N (>= 0)
  double pitch() const { return x_[1]; }                    // rad, nose down positive
  double pitch_accel() const { return pitch_accel_; }       // rad/s^2, at the last sub-step's end
  const State& state() const { return x_; }
  // The static normal load of one of the axle's wheels, N.
  double static_wheel_load(int axle) const { return 0.5 * n0_[axle]; }
  // Derivative of the state for the input; also the axle loads.
  void derivative(const State& x, const Input& in, State* xdot, PerAxle<double>* load) const;

  static constexpr double kMaxLead = 2.0;  // s

 private:
  Input scaled(const Input& in) const;
  void substep(double h, const Input& in);

  // Parameters (see the header comment).
  double m_ = 0.0, ms_ = 0.0, h_ = 0.0, hs_ = 0.0, is_ = 0.0, radius_ = 0.0, drag_ = 0.0;
  PerAxle<double> x_anchor_{}, mu_{}, k_{}, c_{}, s0_{}, n0_{}, static_share_{};
  double kt_ = 0.0, ct_ = 0.0, travel_ = 0.0, k_stop_ = 0.0;

  State x_{};
  PerAxle<double> load_{};
  double pitch_accel_ = 0.0;
};

}  // namespace griplab
