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
// Which of these the samples identify (`select_identifiable`, on by
// default): each coefficient has a documented prior scale sigma_prior
// (mf_prior_sigma: how far a tire of the same family may plausibly lie from
// the nominal). After a fit, the data's own standard deviation of each
// coefficient, sigma_data = sqrt(C_ii), is compared with it; the coefficient
// with the largest sigma_data / sigma_prior above `max_sigma_over_prior`
// (0.5: the data must carry at least 4x the prior's information) is held at
// its nominal value and the rest refitted from the nominal start, until
// every coefficient left passes. The peak level PD*1 is never held (it is
// what the fit is for; when it is poorly determined its interval says so).
// Typical: PDY2 / PKY2 held when the loads of the samples rise with the slip
// (a ramp steer), the shape and curvature when the samples stay in the
// linear range. The result lists the held keys with the reason.
//
// Covariance of the fitted coefficients: C = f s^2 (J'J)^-1 with the residual
// variance s^2 = |r|^2 / (n - p) and f = (1 + rho) / (1 - rho) >= 1 from the
// lag-1 autocorrelation rho of the residuals in sample order (a time series
// of estimates is not white noise: n / f is the effective sample count).
// Peak friction mu_peak = max |F| / Fz at a reference load and the slip of
// that peak, with normal (delta-method) confidence intervals from the
// gradient of each with respect to the coefficients: var = g' C g, plus, for
// every held coefficient h, (dpeak/dp_h)^2 sigma_prior_h^2 with the total
// derivative through the refit of the others (dp_a/dp_h = -(J_a'J_a)^-1 J_a'
// J_h): holding a coefficient does not make the peak more certain than the
// prior allows.
//
// Units: N, rad, slip ratio; forces in the ISO-W frame of the .tir (Fy < 0
// for alpha > 0 on a tire not mirrored). See README.md, "Tire characterisation from estimates".
#pragma once

#include <string>
#include <utility>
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
  double gamma[2] = {0.0, 0.0};       // inclination (camber) of each wheel, rad, as the plant gives the tire
  bool mirror[2] = {false, false};    // wheel mounted opposite to the file's TYRESIDE
  double force = 0.0;                 // Fx (longitudinal) or Fy (lateral), summed over the wheels, N
};

struct MfFitOptions {
  int max_function_evaluations = 4000;
  double xtol = 1e-12;  // LM relative tolerance on the coefficient step
  double ftol = 1e-14;  // LM relative tolerance on the sum of squares
  double ci_level_sigma = 1.6448536269514722;  // half-width of the intervals in sigma (90 % two-sided)
  RoadScale road{};     // road under the samples (the fit absorbs mu into PD*)
  bool select_identifiable = true;  // hold at nominal what the samples do not identify (above)
  double max_sigma_over_prior = 0.5;
  bool autocorrelation_correction = true;  // covariance x (1 + rho) / (1 - rho)
  // Jacobian of the residuals: analytic (mf_sample_force_gradient), else
  // central differences of the residuals (2 evaluations per coefficient).
  bool analytic_jacobian = true;
};

// Prior scale of a fitted coefficient around the nominal file's value:
// PD*1, PKY1, PKX1, PKY2: 30 % of the nominal value; PDY2, PDX2: 0.1
// (friction per unit dfz); PKX2: 30 % of |PKX1|; PCY1, PCX1: 0.1; PEY1,
// PEX1: 0.3. (Book tires: PD*2 -0.03..-0.2, PC* 1.2..1.7, PE* -1..1.)
double mf_prior_sigma(const TirFile& nominal, const std::string& key);

// Plausible range of a fitted coefficient (the fit's box: a residual grows
// with the distance outside it, so the LM cannot run into a degenerate curve,
// e.g. C -> 0 with D -> infinity on samples of the linear range only):
// |PD*1| 0.02 .. 3 with the nominal's sign; PK*1, PKY2 0.2 .. 5 x nominal;
// |PKX2| <= 3 |PKX1|; PD*2 -0.6 .. 0.3; PCY1 1.05 .. 2, PCX1 1.05 .. 2.2 (a
// peak needs C > 1); PE*1 -3 .. 0.95 (E < 1). A coefficient the fit leaves
// at the edge of its range is held at nominal (not identified).
std::pair<double, double> mf_plausible_range(const TirFile& nominal, const std::string& key);

struct MfFitResult {
  bool converged = false;   // LM ended on a tolerance (not on the evaluation limit or an error)
  int lm_info = 0;          // Eigen's LevenbergMarquardtSpace::Status
  int function_evaluations = 0;  // residual vector evaluations (the finite-difference Jacobian's included)
  int jacobian_evaluations = 0;  // Jacobian evaluations
  int samples = 0;
  std::vector<std::string> keys;  // fitted coefficients, in the order of `values`
  Eigen::VectorXd values;         // fitted values
  Eigen::VectorXd start;          // starting values (the nominal file's)
  Eigen::MatrixXd covariance;     // f s^2 (J'J)^-1 (pseudo-inverse if singular)
  double residual_rms_N = 0.0;    // sqrt(|r|^2 / n)
  double residual_sigma_N = 0.0;  // sqrt(|r|^2 / (n - p))
  double residual_lag1_correlation = 0.0;  // rho
  double covariance_inflation = 1.0;       // f
  // Held at nominal (not identified by the samples), in the order they were held.
  struct Held {
    std::string key;
    double value = 0.0;        // the nominal value it keeps
    double prior_sigma = 0.0;  // mf_prior_sigma
    double sigma_over_prior = 0.0;  // sigma_data / sigma_prior when it was held
    std::string why;
  };
  std::vector<Held> held;
  // d(fitted values)/d(held value): how the fitted coefficients follow a held one (p x held).
  Eigen::MatrixXd held_sensitivity;
  // Singular values of the Jacobian of all candidate coefficients scaled by
  // their prior sigmas, at the final fit, largest first (the conditioning).
  Eigen::VectorXd scaled_singular_values;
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

// The peak with delta-method intervals from the fit's covariance and the
// held coefficients' priors.
struct MfPeakEstimate {
  double mu = 0.0, mu_lo = 0.0, mu_hi = 0.0, mu_sigma = 0.0;
  double slip = 0.0, slip_lo = 0.0, slip_hi = 0.0, slip_sigma = 0.0;
};
MfPeakEstimate mf_peak_with_ci(const MfFitResult& fit, MfDirection dir, double fz,
                               const MfFitOptions& opt = {});

// |F|/Fz of the fitted pure-slip curve at load fz and |slip| (braking side /
// alpha > 0) with its sigma (same method as the peak's).
struct MfCurvePoint {
  double mu = 0.0, sigma = 0.0;
};
MfCurvePoint mf_curve_with_sigma(const MfFitResult& fit, MfDirection dir, double fz, double slip,
                                 const MfFitOptions& opt = {});

// The model the fit uses, for one sample (sum over its wheels), N.
double mf_sample_force(const MagicFormula& mf, MfDirection dir, const MfSample& s, const RoadScale& road);

// Number of candidate coefficients of a direction (mf_fit_keys(dir).size()).
constexpr int kMfFitKeys = 6;

// The same force from the coefficients of `tir` (MagicFormula's default
// options, the file's LONGVL as the speed) and, when grad is not null, its
// partial derivatives with respect to the candidates of `dir` in
// mf_fit_keys(dir) order, grad[kMfFitKeys]: the chain rule through
// 4.E9-4.E18 / 4.E19-4.E30 (with the Kya term of SHy, 4.E27) and the
// combined-slip factors Gxa, Gyk, SVyk (4.E50-4.E67, of which only SVyk
// depends on a fitted key, through muy). At a kink of the model (E at its
// limit 1, a clamp) the derivative of the active side. Only Fx or Fy is
// computed (not Mz, Mx, My): the fit's residuals use it. No allocation.
double mf_sample_force_gradient(const TirFile& tir, MfDirection dir, const MfSample& s, const RoadScale& road,
                                double* grad);

}  // namespace griplab
