// Traction control: drive-torque reduction and brake intervention on a
// spinning driven wheel (Bosch Automotive Handbook, "Traction control system";
// Kiencke & Nielsen, "Automotive Control Systems", ch. 8).
//
// Driven wheels and the share of the drive torque each receives: an open
// differential splits the axle torque equally (front- or rear-drive: 1/2 per
// wheel; all-wheel drive is taken as a 50/50 centre split: 1/4 per wheel).
//
// Baseline (wheel speeds only): spin of a driven wheel s_w = v_w - v_nd, v_nd
// the mean speed of the non-driven wheels (all-wheel drive: the slowest
// wheel); dead band th = tcs_slip_threshold * v_nd + tcs_slip_offset.
//   engine: reduction = clamp(Kp e + Ki int(e), 0, T_driver), e = mean_w s_w - th
//   brake:  on the faster wheel of an axle, P = Kb e_b + Kbi int(e_b),
//           e_b = |s_l - s_r| - tcs_brake_threshold (split friction: the brake
//           makes the open differential pass torque to the gripping wheel)
// Estimator-aware / oracle (the belief's peak per driven wheel, EKBF speeds):
//   target omega*_w = (v_wx + s* max(v_wx, tcs_min_speed)) / R, s* = fraction * kappa_peak
//   net wheel torque wanted  N_w = R F_peak,w + I (1 + s*) a_x / R - I K (omega_w - omega*_w) + J_w
//   J_w >= 0: integral of the slip error, normalised by the belief's curve so
//        that its rate does not depend on the road or the speed:
//        dJ_w/dt = -K_i (R F_peak,w / s*) clamp(s_w - s*, -s*, s*),
//        s_w = (omega_w R - v_wx) / max(v_wx, tcs_min_speed), J_w in
//        [0, max(0, share_w T_driver - R F_peak,w)]. It only raises the torque:
//        a belief whose peak force is too low (confident at half the road's
//        friction on ice, issue 7 accel_ice) would otherwise hold the wheels
//        far below their peak slip; a peak force that is too high shows as
//        spin, which the wheel-speed terms already take out. Not negative
//        because the slip is measured with the nominal radius: a 1 % radius
//        error is half the target slip on ice and, with a correct peak force,
//        would wind the torque down (seen on the front-drive volvo_v40).
// T_actual is the drive torque at the wheels (sensor when valid, else a
// first-order model of the engine lag on the command). Units SI.
#pragma once

#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"
#include "controllers/controller.hpp"

namespace griplab {

class Tcs {
 public:
  struct State {
    double engine_integral = 0.0;              // m (integral of m/s)
    PerWheel<double> brake_integral{};         // m
    PerWheel<double> slip_integral{};          // estimator-aware J_w, N m
  };
  struct Input {
    PerWheel<double> v_wheel{};      // R omega, m/s
    PerWheel<double> omega{};        // rad/s
    double torque_driver = 0.0;      // N m
    double torque_actual = 0.0;      // N m at the driven wheels in total
    double dt = 0.0;
    // Estimator-aware only:
    bool aware = false;
    PerWheel<double> v_wx{};         // wheel centre speed along the heading, m/s
    PerWheel<double> fx_peak{};      // N
    PerWheel<double> kappa_peak{};
    double a_x = 0.0;                // vehicle acceleration (>= 0), m/s^2
  };
  struct Output {
    double torque_limit = 0.0;       // N m
    PerWheel<double> pressure{};     // Pa
    bool active = false;
  };
  Tcs(const VehicleParams& v, const ControllerParams& p);

  Output step(const Input& in, State* st) const;
  bool driven(int w) const { return share_[w] > 0.0; }
  double share(int w) const { return share_[w]; }
  // Baseline: reference speed from the non-driven wheels.
  double reference_speed(const PerWheel<double>& v_wheel) const;

 private:
  Output step_baseline(const Input& in, State* st) const;
  Output step_aware(const Input& in, State* st) const;
  PerWheel<double> share_{};
  double radius_;
  double inertia_;
  PerAxle<double> gain_;
  double max_pressure_;
  bool all_wheel_;
  ControllerParams p_;
};

}  // namespace griplab
