// Pacejka Magic Formula tire model, steady state (Pacejka, Tire and Vehicle
// Dynamics, 3rd ed., ch. 4 and App. 3, eqs. 4.E1-4.E78; MF 5.2 / PAC2002 and
// MF 6.1 / 6.2 .tir files). Pure and combined slip Fx, Fy, Mz; Mx, My where
// the file has their coefficients; load, camber and (6.1/6.2) pressure
// dependence. No turn slip (phi = 0), no low-speed blending (the plant's
// transient slip model handles standstill). See README.md, "Tire model".
//
// Units: N, N m, m, rad, m/s, Pa. Frame: ISO-W of the .tir convention
// (Fy < 0 for alpha > 0). kappa = -(Vx - omega Re)/|Vx|; alpha = atan(Vsy/|Vx|).
// Slip is defined with |Vx|, so the same formulas hold when rolling backwards.
//
// The force functions are templated on the scalar so that Eigen's
// AutoDiffScalar gives exact slip stiffnesses. The road enters through
// RoadScale: `mu` multiplies LMUX and LMUY as the book applies a road
// friction factor (the peak scales with mu); `stiffness` multiplies LKX and
// LKY, the slip stiffnesses, so that a road family can move the slip of peak
// force.
#pragma once

#include <string>
#include <vector>

#include "tire/tir_file.hpp"

namespace griplab {

// Friction of the road under a tire: peak-friction factor and slip-stiffness factor.
struct RoadScale {
  double mu = 1.0;
  double stiffness = 1.0;
};

// The road family shared by the plant (truth) and mu_bayes (nominal model):
// a road of friction factor mu also scales the slip stiffness by
// stiffness_for_mu(mu) = sqrt(mu) (mu > 0; 0 for mu <= 0), so the slip of
// peak force falls on snow and ice roughly as sqrt(mu) (README.md, "Tire model").
double stiffness_for_mu(double mu);
inline RoadScale road_for_mu(double mu) { return RoadScale{mu, stiffness_for_mu(mu)}; }

// Defaults are S(0) (not S{}: Eigen's AutoDiffScalar leaves S{} uninitialised).
// With dynamic-size derivatives (AutoDiffScalar<VectorXd>) give every input
// the same derivative size (zero vectors for the constant ones); fixed-size
// derivative types (Vector2d, ...) need nothing.
template <class S>
struct TireInput {
  S fz = S(0.0);        // normal load, N (<= 0 gives zero forces)
  S kappa = S(0.0);     // longitudinal slip ratio
  S alpha = S(0.0);     // slip angle, rad
  S gamma = S(0.0);     // inclination (camber) angle, rad
  S vx = S(0.0);        // longitudinal speed of the wheel centre, m/s (for My and LMUV)
  S pressure = S(0.0);  // inflation pressure, Pa (<= 0: the file's INFLPRES, or NOMPRES if absent)
};

template <class S>
struct TireOutput {
  S fx = S(0.0), fy = S(0.0), fz = S(0.0), mx = S(0.0), my = S(0.0), mz = S(0.0);  // N, N m
};

// How the evaluation treats slip angle and camber (MFeval's useMode digits).
struct MfOptions {
  bool limit_checks = true;       // clamp kappa, alpha, gamma, Fz, pressure to the file's ranges
  bool alpha_star_tan = true;     // alpha* = tan(alpha) (else alpha)
  bool gamma_star_sin = true;     // gamma* = sin(gamma) (else gamma)
  // The residual aligning moment's peak Dr (4.E47) carries cos(alpha) in the
  // book; MFeval writes cos(alpha*) = cos(tan alpha), which turns negative
  // past 0.9 rad. true reproduces MFeval (reference tests only).
  bool dr_cos_alpha_star = false;
  // Compute Mx and My (where the file has QSX*, QSY*); false leaves them 0
  // and saves about a sixth of the evaluation.
  bool moments_xy = true;
};

class MagicFormula {
 public:
  // `mirror`: the tire is mounted on the side opposite to the file's TYRESIDE;
  // then alpha and gamma are mirrored on input and Fy, Mz, Mx on output, as
  // MF tools do, so conicity and ply-steer act mirror-symmetrically.
  explicit MagicFormula(TirFile tir, MfOptions opt = {});

  // Combined slip, steady state: Fx, Fy, Mz (and Mx, My where the file has them).
  // No allocation, no I/O: safe per step.
  template <class S>
  TireOutput<S> eval(const TireInput<S>& in, const RoadScale& road, bool mirror = false) const;

  // Convenience for doubles (pressure: the file's).
  TireOutput<double> eval_d(double fz, double kappa, double alpha, double gamma, double vx,
                            const RoadScale& road = {}, bool mirror = false) const;

  // Whether a tire mounted on the left (true) or right side must be mirrored.
  bool needs_mirror(bool mounted_left) const { return mounted_left != tir_.tyreside_left; }

  // Slip stiffness dFx/dkappa and cornering stiffness dFy/dalpha at zero slip
  // (the BCD products Kxk, Kya of eqs. 4.E15 and 4.E25; Kya < 0 in ISO-W).
  double kxk(double fz, const RoadScale& road = {}) const;
  double kya(double fz, const RoadScale& road = {}) const;

  // Kxk, Kya and the friction coefficients mux, muy (eqs. 4.E13, 4.E23) at a
  // load, camber and pressure (<= 0: the file's).
  struct Characteristics {
    double kxk = 0.0, kya = 0.0, mux = 0.0, muy = 0.0;
  };
  Characteristics characteristics(double fz, double gamma = 0.0, double pressure = 0.0,
                                  const RoadScale& road = {}) const;

  // Peak of the pure-slip curves at this load and road (no camber), and where:
  // Fx on the braking side (kappa in [-1, 0]), Fy for alpha in [0, 1] rad.
  // A scan then golden section; meant for set-up, not per step.
  struct Peak {
    double force = 0.0;  // |F| at the peak, N
    double slip = 0.0;   // |kappa| (braking side) or |alpha| (rad) of the peak
  };
  Peak peak_fx(double fz, const RoadScale& road = {}) const;
  Peak peak_fy(double fz, const RoadScale& road = {}) const;

  double fz_nominal() const;       // FNOMIN * LFZO, N
  double unloaded_radius() const;  // R0, m
  double longvl() const;           // m/s
  double vertical_stiffness() const;  // N/m
  double vertical_damping() const;    // N s/m
  // Effective rolling radius Re at this load and spin speed (MF 6.1 eq. 4.E22-23;
  // for files without BREFF/DREFF/FREFF, R0 - Fz/Cz/3).
  double effective_rolling_radius(double fz, double omega) const;
  // Relaxation lengths for the transient slip model (book 7.4; PTX*, PTY* or
  // the approximations sigma = K / C_F from the slip stiffness and the
  // carcass stiffness where the file lacks them; R0/2 if it has neither), m.
  double relaxation_length_x(double fz) const;
  double relaxation_length_y(double fz) const;

  const TirFile& file() const { return tir_; }
  const MfOptions& options() const { return opt_; }

 private:
  TirFile tir_;
  MfOptions opt_;
  bool has_mx_ = false;  // the file gives QSX*
  bool has_my_ = false;  // the file gives QSY*
};

}  // namespace griplab

#include "tire/magic_formula_impl.hpp"
