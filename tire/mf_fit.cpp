// Levenberg-Marquardt fit of Magic Formula coefficients (see mf_fit.hpp).
#include "tire/mf_fit.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include <unsupported/Eigen/NonLinearOptimization>

#include "common/error.hpp"

namespace griplab {

namespace {

// Relative finite-difference step of the Jacobian (central differences).
double fd_step(double p) { return 1e-6 * std::max(std::abs(p), 1e-2); }

// y = D sin(C atan(B x - E (B x - atan(B x)))) with B = K / (C D + eps sgn D)
// (4.E9 / 4.E19 with 4.E16 / 4.E26) and its partial derivatives with respect
// to D, K, C, E and x, everything else fixed.
struct CurveGrad {
  double dD = 0.0, dK = 0.0, dC = 0.0, dE = 0.0, dx = 0.0;
};
CurveGrad curve_grad(double D, double K, double C, double E, double x) {
  using mf_detail::atan;
  const double den = C * D + mf_detail::kEps * mf_detail::sgn(D);
  const double B = K / den;
  const double bx = B * x;
  const double at_bx = atan(bx);
  const double inner = bx - E * (bx - at_bx);
  const double at_in = atan(inner);
  const double phi = C * at_in;
  const double s = std::sin(phi), c = std::cos(phi);
  const double dy_dinner = D * c * C / (1.0 + inner * inner);
  const double dinner_dbx = 1.0 - E * (bx * bx / (1.0 + bx * bx));  // d(bx - atan bx)/dbx = bx^2 / (1 + bx^2)
  const double dy_dB = dy_dinner * dinner_dbx * x;
  CurveGrad g;
  g.dD = s + dy_dB * (-K * C / (den * den));
  g.dK = dy_dB / den;
  g.dC = D * c * at_in + dy_dB * (-K * D / (den * den));
  g.dE = -dy_dinner * (bx - at_bx);
  g.dx = dy_dinner * dinner_dbx * B;
  return g;
}

// Lateral force of one wheel (eval's fy, mirrored as eval mirrors it) and,
// if grad, its derivatives w.r.t. PDY1 PDY2 PKY1 PKY2 PCY1 PEY1.
double wheel_fy(const TirFile& p, const MfOptions& o, const TireInput<double>& in, const RoadScale& road,
                bool mirror, double* grad) {
  using namespace mf_detail;
  if (grad)
    for (int i = 0; i < kMfFitKeys; ++i) grad[i] = 0.0;
  if (in.fz <= 0.0) return 0.0;
  const Common<double> c = common(p, o, in, road, mirror);
  const double gs = c.gamma_star;
  const Fy0Out<double> y0 = fy0(p, c, gs);
  double Gyk = 1.0, SVyk = 0.0;
  gyk(p, c, y0.muy, &Gyk, &SVyk);
  const double m = mirror ? -1.0 : 1.0;
  const double fy = m * (Gyk * y0.fy0 + SVyk);  // 4.E58
  if (!grad) return fy;
  const double fz = c.fz, dfz = c.dfz, dpi = c.dpi;
  // muy = (PDY1 + PDY2 dfz) mfac (4.E23), Dy = muy Fz.
  const double mfac = (1.0 + p.PPY3 * dpi + p.PPY4 * dpi * dpi) * (1.0 - p.PDY3 * gs * gs) * c.lmuy;
  // Kya = PKY1 A sin(PKY4 atan(u)), u = (Fz / Fz0') / ((PKY2 + PKY5 gs^2)(1 + PPY2 dpi)) (4.E25).
  const double A = c.fz0p * (1.0 + p.PPY1 * dpi) * (1.0 - p.PKY3 * std::abs(gs)) * c.lky;
  const double q = (p.PKY2 + p.PKY5 * gs * gs) * (1.0 + p.PPY2 * dpi);
  const double u = (fz / c.fz0p) / q;
  const double au = atan(u);
  const double dK_dPKY1 = A * std::sin(p.PKY4 * au);
  const double dK_dPKY2 = p.PKY1 * A * std::cos(p.PKY4 * au) * p.PKY4 / (1.0 + u * u) *
                          (-u / (p.PKY2 + p.PKY5 * gs * gs));
  // SHy depends on Kya through the camber term of 4.E27 (MF 6.x).
  double dSHy_dK = 0.0;
  if (!p.is_mf52()) {
    const double Kyg0 = fz * (p.PKY6 + p.PKY7 * dfz) * (1.0 + p.PPY5 * dpi) * p.LKYC;
    const double SVyg = fz * (p.PVY3 + p.PVY4 * dfz) * gs * p.LKYC * c.lmuy;
    const double den = y0.kya + kEps * sgn(y0.kya);
    dSHy_dK = -(Kyg0 * gs - SVyg) / (den * den);
  }
  const double ay = c.alpha_star + y0.SHy;
  const double e_fac = (1.0 + p.PEY5 * gs * gs - (p.PEY3 + p.PEY4 * gs) * sgn(ay)) * p.LEY;
  const double ey_raw = (p.PEY1 + p.PEY2 * dfz) * e_fac;  // 4.E24 before E <= 1
  const double Ey = min1(ey_raw);
  const CurveGrad g = curve_grad(y0.muy * fz, y0.kya, y0.Cy, Ey, ay);
  // SVyk = muy * sv (4.E66-67).
  double sv = 0.0;
  if (!(p.RVY1 == 0.0 && p.RVY2 == 0.0 && p.RVY3 == 0.0))
    sv = fz * (p.RVY1 + p.RVY2 * dfz + p.RVY3 * gs) * cos_atan(p.RVY4 * c.alpha_star) *
         std::sin(p.RVY5 * atan(p.RVY6 * c.kappa)) * p.LVYKA;
  const double d_muy = Gyk * g.dD * fz + sv;  // dfy / dmuy
  const double d_kya = Gyk * (g.dK + g.dx * dSHy_dK);
  grad[0] = m * d_muy * mfac;
  grad[1] = m * d_muy * mfac * dfz;
  grad[2] = m * d_kya * dK_dPKY1;
  grad[3] = m * d_kya * dK_dPKY2;
  grad[4] = m * Gyk * g.dC * p.LCY;
  grad[5] = ey_raw > 1.0 ? 0.0 : m * Gyk * g.dE * e_fac;
  return fy;
}

// Longitudinal force of one wheel (eval's fx) and, if grad, its derivatives
// w.r.t. PDX1 PDX2 PKX1 PKX2 PCX1 PEX1.
double wheel_fx(const TirFile& p, const MfOptions& o, const TireInput<double>& in, const RoadScale& road,
                bool mirror, double* grad) {
  using namespace mf_detail;
  if (grad)
    for (int i = 0; i < kMfFitKeys; ++i) grad[i] = 0.0;
  if (in.fz <= 0.0) return 0.0;
  const Common<double> c = common(p, o, in, road, mirror);
  const Fx0Out<double> x0 = fx0(p, c);
  const double G = gxa(p, c);
  const double fx = G * x0.fx0;  // 4.E50
  if (!grad) return fx;
  const double fz = c.fz, dfz = c.dfz, dpi = c.dpi;
  const double gx = c.gamma * p.LGAX;
  const double mfac = (1.0 + p.PPX3 * dpi + p.PPX4 * dpi * dpi) * (1.0 - p.PDX3 * gx * gx) * c.lmux;  // 4.E13
  const double kfac = fz * std::exp(p.PKX3 * dfz) * (1.0 + p.PPX1 * dpi + p.PPX2 * dpi * dpi) * c.lkx;  // 4.E15
  const double kx = c.kappa + (p.PHX1 + p.PHX2 * dfz) * p.LHX;
  const double e_fac = (1.0 - p.PEX4 * sgn(kx)) * p.LEX;
  const double ex_raw = (p.PEX1 + p.PEX2 * dfz + p.PEX3 * dfz * dfz) * e_fac;  // 4.E14
  const CurveGrad g = curve_grad(x0.mux * fz, x0.kxk, p.PCX1 * p.LCX, min1(ex_raw), kx);
  grad[0] = G * g.dD * fz * mfac;
  grad[1] = G * g.dD * fz * mfac * dfz;
  grad[2] = G * g.dK * kfac;
  grad[3] = G * g.dK * kfac * dfz;
  grad[4] = G * g.dC * p.LCX;
  grad[5] = ex_raw > 1.0 ? 0.0 : G * g.dE * e_fac;
  return fx;
}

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
  bool analytic = true;  // analytic Jacobian (else central differences)
  mutable int evaluations = 0;
  mutable int jacobians = 0;
  // Plausible box of each key (lo, hi, weight): a residual w * (distance
  // outside the box) per key keeps the LM out of degenerate curves. Empty:
  // no box rows (the Jacobian of the data alone).
  std::vector<std::array<double, 3>> box;

  int inputs() const { return static_cast<int>(keys->size()); }
  int data_values() const { return static_cast<int>(samples->size()); }
  int values() const { return data_values() + static_cast<int>(box.size()); }

  TirFile with(const Eigen::VectorXd& p) const {
    TirFile t = *nominal;
    for (int i = 0; i < p.size(); ++i) t.set((*keys)[i], p[i]);
    return t;
  }

  void residuals(const Eigen::VectorXd& p, Eigen::VectorXd& r) const {
    ++evaluations;
    const TirFile t = with(p);
    for (std::size_t k = 0; k < samples->size(); ++k) {
      const MfSample& s = (*samples)[k];
      r[static_cast<Eigen::Index>(k)] = mf_sample_force_gradient(t, dir, s, road, nullptr) - s.force;
    }
  }

  int operator()(const Eigen::VectorXd& p, Eigen::VectorXd& r) const {
    residuals(p, r);
    const int n = data_values();
    for (std::size_t i = 0; i < box.size(); ++i) {
      const double v = p[static_cast<Eigen::Index>(i)];
      const auto& b = box[i];
      r[n + static_cast<Eigen::Index>(i)] = b[2] * (v > b[1] ? v - b[1] : v < b[0] ? v - b[0] : 0.0);
    }
    return r.allFinite() ? 0 : -1;
  }

  int df(const Eigen::VectorXd& p, Eigen::MatrixXd& jac) const {
    ++jacobians;
    const int n = data_values();
    jac.setZero();
    if (analytic) {
      // Column of each fitted key among the direction's candidates.
      const std::vector<std::string>& all = mf_fit_keys(dir);
      int col[kMfFitKeys];
      for (int i = 0; i < p.size(); ++i)
        col[i] = static_cast<int>(std::find(all.begin(), all.end(), (*keys)[static_cast<std::size_t>(i)]) - all.begin());
      const TirFile t = with(p);
      double g[kMfFitKeys];
      for (int k = 0; k < n; ++k) {
        mf_sample_force_gradient(t, dir, (*samples)[static_cast<std::size_t>(k)], road, g);
        for (int i = 0; i < p.size(); ++i) jac(k, i) = g[col[i]];
      }
    } else {
      Eigen::VectorXd rp(n), rm(n);
      Eigen::VectorXd q = p;
      for (int i = 0; i < p.size(); ++i) {
        const double h = fd_step(p[i]);
        q[i] = p[i] + h;
        residuals(q, rp);
        q[i] = p[i] - h;
        residuals(q, rm);
        q[i] = p[i];
        jac.col(i).head(n) = (rp - rm) / (2.0 * h);
      }
    }
    for (int i = 0; i < p.size(); ++i) {
      if (static_cast<std::size_t>(i) < box.size()) {
        const auto& b = box[static_cast<std::size_t>(i)];
        jac(n + i, i) = (p[i] > b[1] || p[i] < b[0]) ? b[2] : 0.0;
      }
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
    const TireOutput<double> o = mf.eval_d(s.fz[w], s.kappa[w], s.alpha[w], s.gamma[w], vx, road, s.mirror[w]);
    f += dir == MfDirection::lateral ? o.fy : o.fx;
  }
  return f;
}

double mf_sample_force_gradient(const TirFile& tir, MfDirection dir, const MfSample& s, const RoadScale& road,
                                double* grad) {
  const MfOptions o{};  // as MagicFormula's default, which mf_sample_force uses
  double f = 0.0;
  double gw[kMfFitKeys];
  if (grad)
    for (int i = 0; i < kMfFitKeys; ++i) grad[i] = 0.0;
  for (int w = 0; w < s.wheels; ++w) {
    TireInput<double> in;
    in.fz = s.fz[w];
    in.kappa = s.kappa[w];
    in.alpha = s.alpha[w];
    in.gamma = s.gamma[w];
    in.vx = tir.LONGVL;
    f += dir == MfDirection::lateral ? wheel_fy(tir, o, in, road, s.mirror[w], grad ? gw : nullptr)
                                     : wheel_fx(tir, o, in, road, s.mirror[w], grad ? gw : nullptr);
    if (grad)
      for (int i = 0; i < kMfFitKeys; ++i) grad[i] += gw[i];
  }
  return f;
}

double mf_prior_sigma(const TirFile& nominal, const std::string& key) {
  auto rel = [&](const std::string& k, double floor) { return std::max(0.3 * std::abs(nominal.get(k)), floor); };
  if (key == "PDY1" || key == "PDX1") return rel(key, 0.1);
  if (key == "PKY1" || key == "PKX1") return rel(key, 3.0);
  if (key == "PKY2") return rel(key, 0.3);
  if (key == "PKX2") return std::max(0.3 * std::abs(nominal.get("PKX1")), 3.0);
  if (key == "PDY2" || key == "PDX2") return 0.1;
  if (key == "PCY1" || key == "PCX1") return 0.1;
  if (key == "PEY1" || key == "PEX1") return 0.3;
  throw InputError("mf_prior_sigma: no prior for " + key);
}

std::pair<double, double> mf_plausible_range(const TirFile& nominal, const std::string& key) {
  const double v = nominal.get(key);
  auto signed_range = [](double nom, double lo, double hi) {
    return nom < 0.0 ? std::pair{-hi, -lo} : std::pair{lo, hi};
  };
  if (key == "PDY1" || key == "PDX1") return signed_range(v, 0.02, 3.0);
  if (key == "PKY1" || key == "PKX1" || key == "PKY2") return signed_range(v, 0.2 * std::abs(v), 5.0 * std::abs(v));
  if (key == "PKX2") return {-3.0 * std::abs(nominal.get("PKX1")), 3.0 * std::abs(nominal.get("PKX1"))};
  if (key == "PDY2" || key == "PDX2") return {-0.6, 0.3};
  if (key == "PCY1") return {1.05, 2.0};
  if (key == "PCX1") return {1.05, 2.2};
  if (key == "PEY1" || key == "PEX1") return {-3.0, 0.95};
  throw InputError("mf_plausible_range: no range for " + key);
}

namespace {

bool is_level_key(const std::string& k) { return k == "PDY1" || k == "PDX1"; }
bool is_load_key(const std::string& k) { return k == "PDY2" || k == "PDX2" || k == "PKY2" || k == "PKX2"; }

// The nominal file with a zero start of a shape or level factor replaced by
// the book's typical value (a zero would stall the LM's scaling, and a held
// zero PCY1 or PKY2 would be a degenerate curve).
TirFile fit_base(const TirFile& nominal, const std::vector<std::string>& keys) {
  TirFile t = nominal;
  for (const std::string& k : keys) {
    if (t.get(k) != 0.0) continue;
    if (k == "PCY1") t.set(k, 1.3);
    if (k == "PCX1") t.set(k, 1.65);
    if (k == "PDY1" || k == "PDX1") t.set(k, 1.0);
    if (k == "PKY1") t.set(k, -15.0);
    if (k == "PKY2") t.set(k, 1.7);
    if (k == "PKX1") t.set(k, 20.0);
  }
  return t;
}

bool lm_converged(Eigen::LevenbergMarquardtSpace::Status st) {
  using namespace Eigen::LevenbergMarquardtSpace;
  return st == RelativeReductionTooSmall || st == RelativeErrorTooSmall || st == RelativeErrorAndReductionTooSmall ||
         st == CosinusTooSmall || st == FtolTooSmall || st == XtolTooSmall || st == GtolTooSmall;
}

// |corr(Fz, |slip|)| over the samples' wheels (why a load key is not identified).
double load_slip_correlation(const std::vector<MfSample>& samples, MfDirection dir) {
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  int n = 0;
  for (const MfSample& s : samples)
    for (int w = 0; w < s.wheels; ++w) {
      const double x = s.fz[w];
      const double y = std::abs(dir == MfDirection::lateral ? s.alpha[w] : s.kappa[w]);
      sx += x, sy += y, sxx += x * x, syy += y * y, sxy += x * y;
      ++n;
    }
  if (n < 2) return 0.0;
  const double cx = sxx - sx * sx / n, cy = syy - sy * sy / n, cxy = sxy - sx * sy / n;
  return cx > 0 && cy > 0 ? std::abs(cxy) / std::sqrt(cx * cy) : 1.0;
}

}  // namespace

MfFitResult fit_magic_formula(const TirFile& nominal, MfDirection dir, const std::vector<MfSample>& samples,
                              const MfFitOptions& opt) {
  const std::vector<std::string>& all = mf_fit_keys(dir);
  const int pall = static_cast<int>(all.size());
  const int n = static_cast<int>(samples.size());
  if (n < 3 * pall) {
    throw InputError("Magic Formula fit: " + std::to_string(n) + " samples, expected at least " +
                     std::to_string(3 * pall) + " for " + std::to_string(pall) + " coefficients");
  }
  const TirFile base = fit_base(nominal, all);
  Eigen::VectorXd prior(pall);
  for (int i = 0; i < pall; ++i) prior[i] = mf_prior_sigma(base, all[i]);

  double force_rms = 0.0;
  for (const MfSample& sm : samples) force_rms += sm.force * sm.force;
  force_rms = std::max(std::sqrt(force_rms / n), 1.0);

  MfFitResult res;
  res.samples = n;
  std::vector<int> active(static_cast<std::size_t>(pall));
  for (int i = 0; i < pall; ++i) active[static_cast<std::size_t>(i)] = i;
  Eigen::VectorXd r(n);
  for (;;) {
    std::vector<std::string> keys;
    for (int i : active) keys.push_back(all[static_cast<std::size_t>(i)]);
    const int p = static_cast<int>(keys.size());
    FitFunctor fun;
    fun.nominal = &base;
    fun.dir = dir;
    fun.samples = &samples;
    fun.keys = &keys;
    fun.road = opt.road;
    fun.analytic = opt.analytic_jacobian;
    // Continuation: the level and stiffness first (a well-posed 2-coefficient
    // fit that moves the curve onto the data from a nominal that may be on
    // another road), then the shape and curvature, then the load dependence,
    // each stage from the last one's values: a 6-coefficient step from a far
    // start wanders into degenerate curves (C < 0) on noisy samples.
    TirFile cur = base;
    Eigen::LevenbergMarquardtSpace::Status st = Eigen::LevenbergMarquardtSpace::ImproperInputParameters;
    std::size_t last_stage_size = 0;
    for (int stage = 0; stage < 3; ++stage) {
      std::vector<std::string> sk;
      for (const std::string& k : keys) {
        const int level = (k == "PDY1" || k == "PDX1" || k == "PKY1" || k == "PKX1") ? 0 : is_load_key(k) ? 2 : 1;
        if (level <= stage) sk.push_back(k);
      }
      if (sk.empty() || sk.size() == last_stage_size) continue;  // nothing new in this stage
      last_stage_size = sk.size();
      FitFunctor sf = fun;
      sf.nominal = &cur;
      sf.keys = &sk;
      sf.evaluations = 0;
      sf.jacobians = 0;
      for (const std::string& k : sk) {
        const auto [lo, hi] = mf_plausible_range(base, k);
        sf.box.push_back({lo, hi, 10.0 * std::sqrt(static_cast<double>(n)) * force_rms / (hi - lo)});
      }
      Eigen::VectorXd xs(static_cast<Eigen::Index>(sk.size()));
      for (std::size_t i = 0; i < sk.size(); ++i) xs[static_cast<Eigen::Index>(i)] = cur.get(sk[i]);
      Eigen::LevenbergMarquardt<FitFunctor> lm(sf);
      lm.parameters.maxfev = opt.max_function_evaluations;
      lm.parameters.xtol = opt.xtol;
      lm.parameters.ftol = opt.ftol;
      st = lm.minimize(xs);
      res.function_evaluations += sf.evaluations;
      res.jacobian_evaluations += sf.jacobians;
      cur = sf.with(xs);
    }
    Eigen::VectorXd x(p);
    for (int i = 0; i < p; ++i) x[i] = cur.get(keys[static_cast<std::size_t>(i)]);
    res.lm_info = static_cast<int>(st);
    res.converged = lm_converged(st);
    res.keys = keys;
    res.values = x;
    res.start.resize(p);
    for (int i = 0; i < p; ++i) res.start[i] = nominal.get(keys[static_cast<std::size_t>(i)]);
    res.tir = fun.with(x);

    // Residuals and the Jacobian of every candidate at the fit.
    fun.residuals(x, r);
    const double ss = r.squaredNorm();
    res.residual_rms_N = std::sqrt(ss / n);
    res.residual_sigma_N = std::sqrt(ss / std::max(n - p, 1));
    double r01 = 0.0;
    for (int k = 0; k + 1 < n; ++k) r01 += r[k] * r[k + 1];
    const double rho = ss > 0.0 ? std::clamp(r01 / ss, 0.0, 0.98) : 0.0;
    res.residual_lag1_correlation = rho;
    res.covariance_inflation = opt.autocorrelation_correction ? (1.0 + rho) / (1.0 - rho) : 1.0;
    FitFunctor whole = fun;
    whole.nominal = &res.tir;
    whole.keys = &all;
    Eigen::VectorXd xa(pall);
    for (int i = 0; i < pall; ++i) xa[i] = res.tir.get(all[static_cast<std::size_t>(i)]);
    Eigen::MatrixXd jall(n, pall);
    whole.df(xa, jall);
    Eigen::MatrixXd ja(n, p);
    for (int i = 0; i < p; ++i) ja.col(i) = jall.col(active[static_cast<std::size_t>(i)]);
    const Eigen::MatrixXd jtj = ja.transpose() * ja;
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(jtj);
    const Eigen::MatrixXd jtj_pinv = cod.pseudoInverse();
    res.covariance = res.covariance_inflation * res.residual_sigma_N * res.residual_sigma_N * jtj_pinv;
    const int h = static_cast<int>(res.held.size());
    res.held_sensitivity.resize(p, h);
    for (int j = 0; j < h; ++j) {
      const int col = static_cast<int>(std::find(all.begin(), all.end(), res.held[static_cast<std::size_t>(j)].key) - all.begin());
      res.held_sensitivity.col(j) = -jtj_pinv * (ja.transpose() * jall.col(col));
    }
    Eigen::MatrixXd js = jall * prior.asDiagonal();
    res.scaled_singular_values = Eigen::JacobiSVD<Eigen::MatrixXd>(js).singularValues();

    if (!opt.select_identifiable) break;
    int worst = -1;
    bool worst_edge = false;
    int worst_class = 3;
    double worst_ratio = opt.max_sigma_over_prior;
    for (int i = 0; i < p; ++i) {
      const int k = active[static_cast<std::size_t>(i)];
      if (is_level_key(all[static_cast<std::size_t>(k)])) continue;
      double ratio = std::sqrt(std::max(0.0, res.covariance(i, i))) / prior[k];
      const auto [lo, hi] = mf_plausible_range(base, all[static_cast<std::size_t>(k)]);
      const bool edge = !(x[i] > lo + 1e-3 * (hi - lo) && x[i] < hi - 1e-3 * (hi - lo));
      if (edge) ratio = std::numeric_limits<double>::infinity();
      // Held first: the load dependence (the direction vehicle data excite
      // least), then the shape and curvature, the stiffness PK*1 last; the
      // worst ratio within a class.
      const std::string& key = all[static_cast<std::size_t>(k)];
      const int cls = is_load_key(key) ? 0 : (key == "PKY1" || key == "PKX1") ? 2 : 1;
      if (!(ratio <= opt.max_sigma_over_prior) && (cls < worst_class || (cls == worst_class && !(ratio <= worst_ratio)))) {
        worst = i;
        worst_ratio = ratio;
        worst_edge = edge;
        worst_class = cls;
      }
    }
    if (worst < 0) break;
    const int k = active[static_cast<std::size_t>(worst)];
    MfFitResult::Held hd;
    hd.key = all[static_cast<std::size_t>(k)];
    hd.value = base.get(hd.key);
    hd.prior_sigma = prior[k];
    hd.sigma_over_prior = worst_ratio;
    char buf[200];
    if (worst_edge)
      std::snprintf(buf, sizeof buf, "the fit ran to the edge of its plausible range (%.4g): not identified by these samples",
                    x[worst]);
    else
      std::snprintf(buf, sizeof buf, "sigma from the data %.3g x its prior sigma %.3g (> %.2f): not identified by these samples",
                    worst_ratio, prior[k], opt.max_sigma_over_prior);
    hd.why = buf;
    if (is_load_key(hd.key)) {
      std::snprintf(buf, sizeof buf, "; load dependence, |corr(Fz, |slip|)| of the samples %.2f",
                    load_slip_correlation(samples, dir));
      hd.why += buf;
    }
    res.held.push_back(hd);
    active.erase(active.begin() + worst);
  }
  return res;
}

MfPeak mf_pure_peak(const TirFile& tir, MfDirection dir, double fz, const RoadScale& road) {
  if (fz <= 0.0) return {};
  MagicFormula mf(tir);
  const MagicFormula::Peak pk = dir == MfDirection::lateral ? mf.peak_fy(fz, road) : mf.peak_fx(fz, road);
  return MfPeak{pk.force / fz, pk.slip};
}

namespace {

// Variance of a functional q(tir) of the fit: g' C g over the fitted keys plus
// the held keys' priors through the refit (mf_fit.hpp).
template <class Q>
double functional_variance(const MfFitResult& fit, Q q) {
  const int p = static_cast<int>(fit.values.size());
  auto grad = [&](const std::string& key, double v) {
    // The slip of the peak is found by a search; a step of 1e-4 of the value
    // keeps the search's resolution (~1e-8) small against the change.
    const double h = 1e-4 * std::max(std::abs(v), 1e-2);
    TirFile tp = fit.tir, tm = fit.tir;
    tp.set(key, v + h);
    tm.set(key, v - h);
    return (q(tp) - q(tm)) / (2.0 * h);
  };
  Eigen::VectorXd g(p);
  for (int i = 0; i < p; ++i) g[i] = grad(fit.keys[static_cast<std::size_t>(i)], fit.values[i]);
  double var = g.dot(fit.covariance * g);
  for (std::size_t j = 0; j < fit.held.size(); ++j) {
    double gt = grad(fit.held[j].key, fit.held[j].value);
    if (fit.held_sensitivity.cols() > static_cast<Eigen::Index>(j) && fit.held_sensitivity.rows() == p)
      gt += g.dot(fit.held_sensitivity.col(static_cast<Eigen::Index>(j)));
    var += gt * gt * fit.held[j].prior_sigma * fit.held[j].prior_sigma;
  }
  return std::max(0.0, var);
}

}  // namespace

MfPeakEstimate mf_peak_with_ci(const MfFitResult& fit, MfDirection dir, double fz, const MfFitOptions& opt) {
  MfPeakEstimate e;
  const MfPeak pk = mf_pure_peak(fit.tir, dir, fz, opt.road);
  e.mu = pk.mu;
  e.slip = pk.slip;
  e.mu_sigma = std::sqrt(functional_variance(fit, [&](const TirFile& t) { return mf_pure_peak(t, dir, fz, opt.road).mu; }));
  e.slip_sigma =
      std::sqrt(functional_variance(fit, [&](const TirFile& t) { return mf_pure_peak(t, dir, fz, opt.road).slip; }));
  e.mu_lo = e.mu - opt.ci_level_sigma * e.mu_sigma;
  e.mu_hi = e.mu + opt.ci_level_sigma * e.mu_sigma;
  e.slip_lo = e.slip - opt.ci_level_sigma * e.slip_sigma;
  e.slip_hi = e.slip + opt.ci_level_sigma * e.slip_sigma;
  return e;
}

MfCurvePoint mf_curve_with_sigma(const MfFitResult& fit, MfDirection dir, double fz, double slip,
                                 const MfFitOptions& opt) {
  auto q = [&](const TirFile& t) {
    if (fz <= 0.0) return 0.0;
    MagicFormula mf(t);
    const double k = dir == MfDirection::lateral ? 0.0 : -std::abs(slip);
    const double a = dir == MfDirection::lateral ? std::abs(slip) : 0.0;
    const auto o = mf.eval_d(fz, k, a, 0.0, mf.longvl(), opt.road);
    return std::abs(dir == MfDirection::lateral ? o.fy : o.fx) / fz;
  };
  return MfCurvePoint{q(fit.tir), std::sqrt(functional_variance(fit, q))};
}

}  // namespace griplab
