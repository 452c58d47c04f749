// Transient slip of one tire: first-order carcass-deflection (relaxation
// length) model, well posed down to standstill (Pacejka, Tire and Vehicle
// Dynamics, 3rd ed., sec. 7.2.1 and 8.7; a Dahl-type saturation at standstill).
//
//   du/dt = s_x - lambda_x u,  s_x = Omega R_e - V_x         (longitudinal)
//   dv/dt = V_y - lambda_y v                                  (lateral)
//   lambda_x = |V_x| / sigma_x + w(V) |s_x| / (sigma_x kappa_sat)
//   lambda_y = |V_x| / sigma_y + w(V) |V_y| / (sigma_y alpha_sat)
//   kappa' = (u + tau w(V) du/dt) / sigma_x,  alpha' = atan((v + tau w(V) dv/dt) / sigma_y)
//   w(V) = max(0, 1 - |V_x| / v_low)
//
// At speed the steady state is the kinematic slip kappa = s_x / |V_x|,
// tan(alpha) = V_y / |V_x|, reached over a rolled distance sigma. Towards
// standstill the |V_x| / sigma term vanishes: the deflection becomes a spring
// (force ~ K u / sigma) that holds a stopped car; the w(V) terms add the
// damping tau and let the deflection slide (Dahl) once it implies more than
// kappa_sat (the slip where the linear spring reaches the friction limit), so
// a car that stops with locked wheels does not keep a full sliding deflection.
// Below v_low the deflections are also bounded, |u| <= sigma_x (kappa_sat +
// (1 - kappa_sat)(1 - w)), likewise v: a carcass cannot hold more deflection
// than friction sustains at rest. No division by |V_x|: no 0/0. The update is the exact solution over dt for
// inputs held constant over the step. Units m, m/s, s, rad.
#pragma once

namespace griplab {

struct TireTransientParams {
  double sigma_x = 0.3;     // m
  double sigma_y = 0.5;     // m
  double kappa_sat = 0.1;   // slip where K kappa = mu Fz
  double alpha_sat = 0.1;   // rad
  double v_low = 1.0;       // m/s
  double tau = 0.005;       // s, low-speed damping time constant
};

struct TireTransientState {
  double u = 0.0;  // longitudinal deflection, m
  double v = 0.0;  // lateral deflection, m
};

struct TireSlip {
  double kappa = 0.0;
  double alpha = 0.0;
};

// Advances the state by dt for contact-patch speeds vx, vy and slip speed
// sx = Omega R_e - vx; returns the slips the force model uses.
TireSlip tire_transient_step(const TireTransientParams& p, double vx, double vy, double sx, double dt,
                             TireTransientState* state);

}  // namespace griplab
