// Pacejka Magic Formula tire model, steady state (Pacejka, Tire and Vehicle
// Dynamics, 3rd ed., ch. 4; MF 5.2 / PAC2002 and MF 6.1 / 6.2 .tir files).
//
// Units: N, N m, m, rad, m/s. Frame: ISO-W of the .tir convention
// (Fy < 0 for alpha > 0). kappa = -(Vx - omega Re)/|Vx|; alpha = atan(Vsy/|Vx|).
//
// The force functions are templated on the scalar so that Eigen's
// AutoDiffScalar gives exact slip stiffnesses. The road enters through
// RoadScale: `mu` multiplies LMUX and LMUY (and LMUV) as the book applies a
// road friction factor; `stiffness` multiplies LKX and LKY, the slip
// stiffnesses, so that a road family can move the slip of peak force.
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
// stiffness_for_mu(mu), so the slip of peak force falls on snow and ice
// (README "Road surfaces").
double stiffness_for_mu(double mu);
inline RoadScale road_for_mu(double mu) { return RoadScale{mu, stiffness_for_mu(mu)}; }

template <class S>
struct TireInput {
  S fz{};      // normal load, N (>= 0; 0 gives zero forces)
  S kappa{};   // longitudinal slip ratio
  S alpha{};   // slip angle, rad
  S gamma{};   // inclination (camber) angle, rad
  S vx{};      // longitudinal speed of the wheel centre, m/s (for Mz trail and LMUV)
  S pressure{};// inflation pressure, Pa (0 = the file's NOMPRES)
};

template <class S>
struct TireOutput {
  S fx{}, fy{}, fz{}, mx{}, my{}, mz{};
};

// How the evaluation treats slip angle and camber (MFeval's useMode digits).
struct MfOptions {
  bool limit_checks = true;       // clamp inputs to the file's ranges
  bool alpha_star_tan = true;     // alpha* = tan(alpha) sign(Vx) (else alpha)
  bool gamma_star_sin = true;     // gamma* = sin(gamma) (else gamma)
};

class MagicFormula {
 public:
  // `mirror`: the tire is mounted on the side opposite to the file's TYRESIDE;
  // then Fy, Mz, Mx, alpha and gamma are mirrored as MF tools do.
  explicit MagicFormula(TirFile tir, MfOptions opt = {});

  // Combined slip, steady state: Fx, Fy, Mz (and Mx, My where the file has them).
  template <class S>
  TireOutput<S> eval(const TireInput<S>& in, const RoadScale& road, bool mirror = false) const;

  // Convenience for doubles.
  TireOutput<double> eval_d(double fz, double kappa, double alpha, double gamma, double vx,
                            const RoadScale& road = {}, bool mirror = false) const;

  // Slip stiffness dFx/dkappa and cornering stiffness dFy/dalpha at zero slip.
  double kxk(double fz, const RoadScale& road = {}) const;
  double kya(double fz, const RoadScale& road = {}) const;

  // Peak of the pure-slip curves at this load and road (no camber), and where.
  struct Peak {
    double force = 0.0;  // |F| at the peak, N
    double slip = 0.0;   // |kappa| (braking side) or |alpha| (rad) of the peak
  };
  Peak peak_fx(double fz, const RoadScale& road = {}) const;
  Peak peak_fy(double fz, const RoadScale& road = {}) const;

  double fz_nominal() const;       // FNOMIN * LFZO, N
  double unloaded_radius() const;  // R0, m
  double longvl() const;           // m/s
  double vertical_stiffness() const;
  double vertical_damping() const;
  // Effective rolling radius Re at this load and spin speed (MF 6.1 eq. 4.E22-23;
  // for files without the coefficients, R0 - Fz/Cz/3).
  double effective_rolling_radius(double fz, double omega) const;
  // Relaxation lengths for the transient slip model (book 7.4; PTX*, PTY* or
  // the approximations sigma = K / C_F from the slip stiffness and the
  // carcass stiffness where the file lacks them), m.
  double relaxation_length_x(double fz) const;
  double relaxation_length_y(double fz) const;

  const TirFile& file() const { return tir_; }

 private:
  TirFile tir_;
  MfOptions opt_;
};

}  // namespace griplab
