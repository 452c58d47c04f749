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
//   Before the belief is confident (a launch on an unknown road: the prior
//   belief is wide and the wheels must slip before it can narrow) the same law
//   runs on a cautious peak force, F_ff,w = (mu_lo / mu_mean) F_peak,w, the
//   peak of the belief's 5 % quantile (the friction factor scales the peak
//   force), and the target slip of the belief's mean:
//   - it engages when a driven wheel spins as the baseline sees it (v_w - v_nd
//     above the baseline's dead band); until then the baseline runs (without
//     spin it passes the driver's torque). Not on the target slip: at walking
//     pace a gripping wheel's wheel-speed slip swings far beyond its target
//     while the tire's force builds up over its relaxation length, and the
//     estimated speed is off by 0.05-0.15 m/s (0.04-0.1 in slip at 1.4 m/s);
//   - on engagement J = 0 on a spinning wheel (its torque drops to the
//     cautious feed-forward at once, J then raises it at the rate normalised
//     by the belief's R F_peak / s*) and J at its maximum on a wheel that
//     does not spin (it keeps the driver's torque: on split friction the
//     gripping wheel is not the one to cut);
//   - the brake acts on the measured spin only, I K_brake (omega - omega*)
//     (the cautious peak is a lower bound, not the wheel's peak), and at most
//     cancels the wheel's share of the drive torque (at walking pace, with
//     the tire's force lagging by its relaxation length, a net braking torque
//     stopped the wheel and set up an oscillation);
//   - it hands back to the baseline when the law passes the driver's torque
//     and brakes no wheel.
//   A wheel whose belief becomes confident or loses confidence keeps its net
//   torque: J += R (F_ff,before - F_ff,after) (on snow the flag flickers near
//   the peak; falling back to the baseline there restarted at the driver's
//   full torque, and the wheels spun up to slip 2).
// Fall-back to the baseline (estimate unusable, a belief not finite): the
// baseline's engine integral starts at the aware law's last reduction, not at
// zero (full torque).
// Acceleration floor (estimator-aware; not the oracle, whose peaks are the
// truth's): the driven wheels carry at
// least the car's measured acceleration, so a belief whose peaks cannot
// explain it is too low (on wet and snow it has been confident at mu 0.05
// while the car accelerated at 3 m/s^2): the feed-forward forces of the
// driven wheels are scaled by one factor k = max(1, (1 - tcs_belief_margin)
// m a_hold / sum_w F_ff,w), keeping their ratio (split friction), with a_hold
// the largest recent a_x decaying at tcs_accel_hold_decay.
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
    PerWheel<double> ff_force{};               // estimator-aware feed-forward force of the last step, N
    PerWheel<bool> ff_confident{};             // ... and whether it was the confident belief's
    bool cautious_engaged = false;             // the law runs on an unconfident belief
    bool aware_last = false;                   // the last step ran the estimator-aware law
    double limit_last = 0.0;                   // its torque limit, N m
    double accel_hold = 0.0;                   // largest recent a_x, decaying, m/s^2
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
    PerWheel<bool> confident{true, true, true, true};  // the belief of wheel w is confident
    PerWheel<double> mu_lo_ratio{1.0, 1.0, 1.0, 1.0};  // mu_lo / mu_mean of that belief, in [0, 1] (used when not confident)
    double a_x = 0.0;                // vehicle acceleration (>= 0), m/s^2
    bool accel_floor = true;         // floor the peaks by the measured acceleration (off for the oracle, whose peaks are true)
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
  double mass_;
  double inertia_;
  PerAxle<double> gain_;
  double max_pressure_;
  bool all_wheel_;
  ControllerParams p_;
};

}  // namespace griplab
