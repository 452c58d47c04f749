// Electronic stability control by differential braking (van Zanten, "Bosch
// ESP systems: 5 years of experience", SAE 2000-01-1633; Rajamani, "Vehicle
// Dynamics and Control", 2nd ed. 2012, ch. 8).
//
// Reference yaw rate: the linear bicycle model's steady state
//   r_ss = vx delta / (L + K_us vx^2),
//   K_us = m / L (b / C_f' - a / C_r')        (understeer gradient, rad s^2/m)
// with the nominal axle cornering stiffnesses C_f, C_r (parameters) made
// effective by the vehicle's compliance steer c_f, c_r (rad/N of axle lateral
// force): C' = C / (1 - C c). Bounded by |r_ref| <= esc_yaw_bound_factor mu g / vx
// (the yaw rate a steady turn at friction mu sustains). Baseline: mu =
// esc_mu_nominal (1) and vx from the wheel-speed reference; estimator-aware
// and oracle: mu from the belief (mean of the confident wheels' mu_mean,
// esc_mu_nominal if none is confident) and vx, sideslip beta = atan(vy / vx)
// from the EKBF (the oracle: from truth).
//
// Corrective yaw moment (positive left, N m):
//   M = -K_r dz(r - r_ref)                               (dz: dead band esc_yaw_deadband)
//       + K_beta (beta - sat(beta)) + K_dbeta dbeta/dt    (only beyond |beta| > beta_max, the
//                                                         rate term only while |beta| grows;
//                                                         estimator-aware and oracle)
//   beta_max = atan(esc_sideslip_limit_coeff mu g)          (Rajamani eq. 8.70)
// One wheel is braked: M opposite to the yaw rate (oversteer) -> the outer
// front wheel; M along the yaw rate (understeer) -> the inner rear wheel; the
// side is that of sign(M) (a braked left wheel turns the car left). Pressure
// from the force that yields M over half the track: P = R (|M| / (t/2)) / gain.
//
// Guards of the estimator-aware and oracle forms (Input::guards; the baseline
// keeps mu = esc_mu_nominal and has no sideslip term):
// (1) Friction floor from the measured acceleration. The IMU's specific force
//     is the non-gravitational force per mass, i.e. the tires' (and the
//     air's) force: a road on which the car just produced |a| has at least
//     |a| / g of friction. a_f = first-order low pass (esc_accel_filter_s)
//     of (ax, ay);
//       u = max(0, |a_f| (1 - esc_mu_floor_rel_margin) - esc_mu_floor_margin_mps2) / g
//     is held as a peak for esc_mu_floor_hold_s and then decays linearly at
//     esc_mu_floor_decay_per_s (a newer sample at or above the decayed value
//     replaces it): mu_floor. The relative margin covers the body's roll
//     relative to the road (a body-fixed accelerometer reads
//     ay cos(phi) + g sin(phi), about 5 % high at the limit for a roll gradient
//     of 3 deg/g) and road bank/grade; the absolute margin covers the sensor's
//     noise and bias after the filter and aerodynamic drag (a coasting car's
//     drag is specific force the tires do not make). The ESC uses
//     mu = max(mu_belief, mu_floor) in its yaw-rate bound and sideslip limit.
// (2) Sideslip gate: the sideslip term acts only while the car is near its
//     friction limit, |a_f| >= esc_sideslip_gate_fraction mu g + esc_mu_floor_margin_mps2
//     (the margin keeps noise, bias and a coasting car's drag out, as in (1)), or while the
//     yaw-rate error is outside the dead band (the car does not follow the
//     reference: it slides). A sideslip estimate alone (a drifting vy) does
//     not brake a wheel on a straight.
#pragma once

#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"
#include "controllers/controller.hpp"

namespace griplab {

class Esc {
 public:
  struct State {
    double beta_prev = 0.0;
    double beta_rate = 0.0;  // filtered, rad/s
    bool beta_seen = false;
    // Guards: filtered specific force, m/s^2, and the held friction peak.
    double ax_f = 0.0, ay_f = 0.0;
    bool accel_seen = false;
    double floor_peak = 0.0;  // held u, at its sample
    double floor_age = 0.0;   // s since floor_peak was sampled
  };
  struct Input {
    double vx = 0.0;      // m/s
    double r = 0.0;       // measured yaw rate, rad/s
    double delta = 0.0;   // front road-wheel angle, rad
    double mu = 1.0;      // friction assumed
    bool has_beta = false;
    double beta = 0.0;    // sideslip, rad
    double dt = 0.0;
    bool guards = false;  // friction floor and sideslip gate (estimator-aware, oracle)
    bool has_accel = false;
    double ax = 0.0, ay = 0.0;  // IMU specific force, m/s^2
  };
  struct Output {
    double r_ref = 0.0;
    double moment = 0.0;          // N m
    int wheel = -1;               // braked wheel, -1: none
    PerWheel<double> pressure{};  // Pa
    bool active = false;
    double mu = 0.0;        // friction used (max of Input::mu and the floor)
    double mu_floor = 0.0;  // friction floor from the acceleration (guards)
    bool beta_gate = false; // the sideslip term may act (guards; always without)
  };
  Esc(const VehicleParams& v, const ControllerParams& p);

  double understeer_gradient() const { return k_us_; }
  // Bicycle-model steady state, bounded by factor * mu g / vx; 0 at vx <= 0.
  double reference_yaw_rate(double delta, double vx, double mu) const;
  double sideslip_limit(double mu) const;
  // Guard (1) alone: updates the filter and the held peak in *st with one
  // acceleration sample (dt since the previous) and returns mu_floor.
  double update_friction_floor(bool has_accel, double ax, double ay, double dt, State* st) const;
  Output step(const Input& in, State* st) const;

 private:
  double mass_, a_, b_;
  PerAxle<double> track_;
  double radius_;
  PerAxle<double> gain_;
  double k_us_;
  ControllerParams p_;
};

}  // namespace griplab
