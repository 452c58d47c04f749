// Levenberg-Marquardt fit of Magic Formula coefficients (see mf_fit.hpp).
#include "tire/mf_fit.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <unsupported/Eigen/NonLinearOptimization>

#include "common/error.hpp"

namespace griplab {

namespace {

// Relative finite-difference step of the Jacobian (central differences).
double fd_step(double p) { return 1e-6 * std::max(std::abs(p), 1e-2); }

struct FitFunctor {
  using Scalar = double;
  enum { InputsAtCompileTime = Eigen::Dynamic, ValuesAtCompileTime = Eigen::Dynamic };
  using InputType = Eigen::VectorXd;
  using ValueType = Eigen::VectorXd;
  using JacobianType = Eigen::MatrixXd;

  const TirFile* nominal = nullptr;
  MfDirection dir = MfDirection::lateral;
  const std::vector<MfSample>* samples = nullptr;
  const std::vector<std::string>* keys = nullptr;
  RoadScale road;
  mutable int evaluations = 0;

  int inputs() const { return static_cast<int>(keys->size()); }
  int values() const { return static_cast<int>(samples->size()); }

  TirFile with(const Eigen::VectorXd& p) const {
    TirFile t = *nominal;
    for (int i = 0; i < p.size(); ++i) t.set((*keys)[i], p[i]);
    return t;
  }

  void residuals(const Eigen::VectorXd& p, Eigen::VectorXd& r) const {
    ++evaluations;
    MagicFormula mf(with(p));
    for (std::size_t k = 0; k < samples->size(); ++k) {
      const MfSample& s = (*samples)[k];
      r[static_cast<Eigen::Index>(k)] = mf_sample_force(mf, dir, s, road) - s.force;
    }
  }

  int operator()(const Eigen::VectorXd& p, Eigen::VectorXd& r) const {
    residuals(p, r);
    return r.allFinite() ? 0 : -1;
  }

  int df(const Eigen::VectorXd& p, Eigen::MatrixXd& jac) const {
    Eigen::VectorXd rp(values()), rm(values());
    Eigen::VectorXd q = p;
    for (int i = 0; i < p.size(); ++i) {
      const double h = fd_step(p[i]);
      q[i] = p[i] + h;
      residuals(q, rp);
      q[i] = p[i] - h;
      residuals(q, rm);
      q[i] = p[i];
      jac.col(i) = (rp - rm) / (2.0 * h);
    }
    return jac.allFinite() ? 0 : -1;
  }
};

}  // namespace

const std::vector<std::string>& mf_fit_keys(MfDirection dir) {
  static const std::vector<std::string> lat = {"PDY1", "PDY2", "PKY1", "PKY2", "PCY1", "PEY1"};
  static const std::vector<std::string> lon = {"PDX1", "PDX2", "PKX1", "PKX2", "PCX1", "PEX1"};
  return dir == MfDirection::lateral ? lat : lon;
}

double mf_sample_force(const MagicFormula& mf, MfDirection dir, const MfSample& s, const RoadScale& road) {
  const double vx = mf.longvl();
  double f = 0.0;
  for (int w = 0; w < s.wheels; ++w) {
    const TireOutput<double> o = mf.eval_d(s.fz[w], s.kappa[w], s.alpha[w], 0.0, vx, road, s.mirror[w]);
    f += dir == MfDirection::lateral ? o.fy : o.fx;
  }
  return f;
}

MfFitResult fit_magic_formula(const TirFile& nominal, MfDirection dir, const std::vector<MfSample>& samples,
                              const MfFitOptions& opt) {
  const std::vector<std::string>& keys = mf_fit_keys(dir);
  const int p = static_cast<int>(keys.size());
  const int n = static_cast<int>(samples.size());
  if (n < 3 * p) {
    throw InputError("Magic Formula fit: " + std::to_string(n) + " samples, expected at least " +
                     std::to_string(3 * p) + " for " + std::to_string(p) + " coefficients");
  }
  FitFunctor fun;
  fun.nominal = &nominal;
  fun.dir = dir;
  fun.samples = &samples;
  fun.keys = &keys;
  fun.road = opt.road;

  MfFitResult res;
  res.keys = keys;
  res.samples = n;
  res.start.resize(p);
  for (int i = 0; i < p; ++i) res.start[i] = nominal.get(keys[i]);
  // A zero start (a file without the key) would stall the LM's scaling: the
  // shape and curvature factors need a value, give them the book's typical ones.
  Eigen::VectorXd x = res.start;
  for (int i = 0; i < p; ++i) {
    if (x[i] != 0.0) continue;
    if (keys[i] == "PCY1") x[i] = 1.3;
    if (keys[i] == "PCX1") x[i] = 1.65;
    if (keys[i] == "PDY1" || keys[i] == "PDX1") x[i] = 1.0;
    if (keys[i] == "PKY1") x[i] = -15.0;
    if (keys[i] == "PKY2") x[i] = 1.7;
    if (keys[i] == "PKX1") x[i] = 20.0;
  }

  Eigen::LevenbergMarquardt<FitFunctor> lm(fun);
  lm.parameters.maxfev = opt.max_function_evaluations;
  lm.parameters.xtol = opt.xtol;
  lm.parameters.ftol = opt.ftol;
  const Eigen::LevenbergMarquardtSpace::Status st = lm.minimize(x);
  res.lm_info = static_cast<int>(st);
  res.converged = st == Eigen::LevenbergMarquardtSpace::RelativeReductionTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::RelativeErrorTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::RelativeErrorAndReductionTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::CosinusTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::FtolTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::XtolTooSmall ||
                  st == Eigen::LevenbergMarquardtSpace::GtolTooSmall;
  res.values = x;
  res.function_evaluations = fun.evaluations;

  Eigen::VectorXd r(n);
  fun.residuals(x, r);
  Eigen::MatrixXd jac(n, p);
  fun.df(x, jac);
  const double ss = r.squaredNorm();
  res.residual_rms_N = std::sqrt(ss / n);
  res.residual_sigma_N = std::sqrt(ss / std::max(n - p, 1));
  const Eigen::MatrixXd jtj = jac.transpose() * jac;
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(jtj);
  res.covariance = res.residual_sigma_N * res.residual_sigma_N * cod.pseudoInverse();
  res.tir = fun.with(x);
  return res;
}

MfPeak mf_pure_peak(const TirFile& tir, MfDirection dir, double fz, const RoadScale& road) {
  if (fz <= 0.0) return {};
  MagicFormula mf(tir);
  const MagicFormula::Peak pk = dir == MfDirection::lateral ? mf.peak_fy(fz, road) : mf.peak_fx(fz, road);
  return MfPeak{pk.force / fz, pk.slip};
}

MfPeakEstimate mf_peak_with_ci(const MfFitResult& fit, MfDirection dir, double fz, const MfFitOptions& opt) {
  MfPeakEstimate e;
  const MfPeak pk = mf_pure_peak(fit.tir, dir, fz, opt.road);
  e.mu = pk.mu;
  e.slip = pk.slip;
  const int p = static_cast<int>(fit.values.size());
  Eigen::VectorXd gmu(p), gslip(p);
  for (int i = 0; i < p; ++i) {
    // The slip of the peak is found by a search; a step of 1e-4 of the value
    // keeps the search's resolution (~1e-8) small against the change.
    const double h = 1e-4 * std::max(std::abs(fit.values[i]), 1e-2);
    TirFile tp = fit.tir, tm = fit.tir;
    tp.set(fit.keys[i], fit.values[i] + h);
    tm.set(fit.keys[i], fit.values[i] - h);
    const MfPeak a = mf_pure_peak(tp, dir, fz, opt.road);
    const MfPeak b = mf_pure_peak(tm, dir, fz, opt.road);
    gmu[i] = (a.mu - b.mu) / (2.0 * h);
    gslip[i] = (a.slip - b.slip) / (2.0 * h);
  }
  e.mu_sigma = std::sqrt(std::max(0.0, gmu.dot(fit.covariance * gmu)));
  e.slip_sigma = std::sqrt(std::max(0.0, gslip.dot(fit.covariance * gslip)));
  e.mu_lo = e.mu - opt.ci_level_sigma * e.mu_sigma;
  e.mu_hi = e.mu + opt.ci_level_sigma * e.mu_sigma;
  e.slip_lo = e.slip - opt.ci_level_sigma * e.slip_sigma;
  e.slip_hi = e.slip + opt.ci_level_sigma * e.slip_sigma;
  return e;
}

}  // namespace griplab
