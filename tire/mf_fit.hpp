// Magic Formula coefficient fit from force-slip-load samples: a
// Levenberg-Marquardt least-squares fit (Eigen's unsupported
// LevenbergMarquardt, More's MINPACK lmder) of a documented subset of the
// pure-slip coefficients with their load dependence, the other coefficients
// kept at a nominal .tir's values. Model: MagicFormula::eval (Pacejka, Tire
// and Vehicle Dynamics, 3rd ed., eqs. 4.E9-4.E30), combined slip as the
// samples give it, no camber.
//
//   lateral:      PDY1 PDY2 (peak mu_y = PDY1 + PDY2 dfz), PKY1 PKY2 (cornering
//                 stiffness Kya = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0)))), PCY1, PEY1
//   longitudinal: PDX1 PDX2 (mu_x = PDX1 + PDX2 dfz), PKX1 PKX2 (slip stiffness
//                 Kxk = Fz (PKX1 + PKX2 dfz) exp(PKX3 dfz)), PCX1, PEX1
//
// Covariance of the fitted coefficients: C = s^2 (J'J)^-1 with the residual
// variance s^2 = |r|^2 / (n - p). Peak friction mu_peak = max |F| / Fz at a
// reference load and the slip of that peak, with normal (delta-method)
// confidence intervals from the gradient of each with respect to the
// coefficients: var = g' C g.
//
// Units: N, rad, slip ratio; forces in the ISO-W frame of the .tir (Fy < 0
// for alpha > 0 on a tire not mirrored). See docs/extract.md.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Dense>

#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

enum class MfDirection { longitudinal, lateral };

// One force sample: the force of one wheel, or the sum over the wheels of
// one axle (wheels = 2), each wheel with its own slips, load and side.
struct MfSample {
  int wheels = 1;                     // 1 or 2
  double kappa[2] = {0.0, 0.0};       // slip ratio of each wheel
  double alpha[2] = {0.0, 0.0};       // slip angle of each wheel, rad
  double fz[2] = {0.0, 0.0};          // normal load of each wheel, N
  bool mirror[2] = {false, false};    // wheel mounted opposite to the file's TYRESIDE
  double force = 0.0;                 // Fx (longitudinal) or Fy (lateral), summed over the wheels, N
};

struct MfFitOptions {
  int max_function_evaluations = 4000;
  double xtol = 1e-12;  // LM relative tolerance on the coefficient step
  double ftol = 1e-14;  // LM relative tolerance on the sum of squares
  double ci_level_sigma = 1.6448536269514722;  // half-width of the intervals in sigma (90 % two-sided)
  RoadScale road{};     // road under the samples (the fit absorbs mu into PD*)
};

struct MfFitResult {
  bool converged = false;   // LM ended on a tolerance (not on the evaluation limit or an error)
  int lm_info = 0;          // Eigen's LevenbergMarquardtSpace::Status
  int function_evaluations = 0;
  int samples = 0;
  std::vector<std::string> keys;  // fitted coefficients, in the order of `values`
  Eigen::VectorXd values;         // fitted values
  Eigen::VectorXd start;          // starting values (the nominal file's)
  Eigen::MatrixXd covariance;     // s^2 (J'J)^-1 (pseudo-inverse if singular)
  double residual_rms_N = 0.0;    // sqrt(|r|^2 / n)
  double residual_sigma_N = 0.0;  // sqrt(|r|^2 / (n - p))
  TirFile tir;                    // the nominal file with the fitted keys replaced
};

// The keys fitted for a direction (the lists above).
const std::vector<std::string>& mf_fit_keys(MfDirection dir);

// Least-squares fit; starts from the nominal file's values. Throws
// InputError if there are fewer samples than 3 x the number of coefficients.
MfFitResult fit_magic_formula(const TirFile& nominal, MfDirection dir,
                              const std::vector<MfSample>& samples, const MfFitOptions& opt = {});

// Peak of the pure-slip curve |F|/Fz of `tir` at load fz (braking side for
// longitudinal, alpha > 0 for lateral) and its slip (|kappa| or |alpha| rad).
struct MfPeak {
  double mu = 0.0;
  double slip = 0.0;
};
MfPeak mf_pure_peak(const TirFile& tir, MfDirection dir, double fz, const RoadScale& road = {});

// The peak with delta-method intervals from the fit's covariance.
struct MfPeakEstimate {
  double mu = 0.0, mu_lo = 0.0, mu_hi = 0.0, mu_sigma = 0.0;
  double slip = 0.0, slip_lo = 0.0, slip_hi = 0.0, slip_sigma = 0.0;
};
MfPeakEstimate mf_peak_with_ci(const MfFitResult& fit, MfDirection dir, double fz,
                               const MfFitOptions& opt = {});

// The model the fit uses, for one sample (sum over its wheels), N.
double mf_sample_force(const MagicFormula& mf, MfDirection dir, const MfSample& s, const RoadScale& road);

}  // namespace griplab
