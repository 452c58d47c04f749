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
  };
  struct Input {
    double vx = 0.0;      // m/s
    double r = 0.0;       // measured yaw rate, rad/s
    double delta = 0.0;   // front road-wheel angle, rad
    double mu = 1.0;      // friction assumed
    bool has_beta = false;
    double beta = 0.0;    // sideslip, rad
    double dt = 0.0;
  };
  struct Output {
    double r_ref = 0.0;
    double moment = 0.0;          // N m
    int wheel = -1;               // braked wheel, -1: none
    PerWheel<double> pressure{};  // Pa
    bool active = false;
  };
  Esc(const VehicleParams& v, const ControllerParams& p);

  double understeer_gradient() const { return k_us_; }
  // Bicycle-model steady state, bounded by factor * mu g / vx; 0 at vx <= 0.
  double reference_yaw_rate(double delta, double vx, double mu) const;
  double sideslip_limit(double mu) const;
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
