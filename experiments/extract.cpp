// Force-slip extraction and Magic Formula fit (see extract.hpp, README.md ("Tire characterisation from estimates")).
#include "experiments/extract.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "common/json_io.hpp"
#include "tire/magic_formula.hpp"
#include "tire/magic_formula_impl.hpp"

#include <unsupported/Eigen/NonLinearOptimization>

namespace griplab {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const char* const kWheel[4] = {"fl", "fr", "rl", "rr"};
const char* const kAxle[2] = {"f", "r"};

std::vector<double> column_or_nan(const CsvTable& t, const std::string& name) {
  const int c = t.find(name);
  if (c < 0) return std::vector<double>(t.rows(), kNaN);
  return t.columns[static_cast<std::size_t>(c)];
}

// Rate of x at i from the means of the window halves on either side.
double window_rate(const std::vector<double>& t, const std::vector<double>& x, std::size_t i, std::size_t m) {
  if (i < m || i + m >= t.size()) return kNaN;
  double xl = 0, xr = 0, tl = 0, tr = 0;
  for (std::size_t k = 1; k <= m; ++k) {
    xl += x[i - k];
    tl += t[i - k];
    xr += x[i + k];
    tr += t[i + k];
  }
  return (xr - xl) / (tr - tl);
}

double median(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return kNaN;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

Json num_or_null(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

}  // namespace

ExtractSeries read_extract_series(const std::string& dir, bool use_truth) {
  namespace fs = std::filesystem;
  std::string file = (fs::path(dir) / "signals.csv").string();
  if (!fs::exists(file)) file = (fs::path(dir) / "estimates.csv").string();
  if (!fs::exists(file)) throw InputError(dir + ": expected signals.csv (a run) or estimates.csv (an estimate)");
  CsvReadOptions ro;
  ro.allow_empty_cells = true;
  const CsvTable t = read_csv(file, ro);
  ExtractSeries s;
  s.source = file;
  s.t = t.col("t");
  s.has_truth = t.find("fx_fl_true") >= 0;
  if (use_truth && !s.has_truth) throw InputError(file + ": --truth needs the *_true columns of a run's signals.csv");
  const std::string sfx = use_truth ? "_true" : "_est";
  s.vx = t.find("vx" + sfx) >= 0 ? t.col("vx" + sfx) : t.col("vx_est");
  s.phi = column_or_nan(t, "phi" + sfx);
  for (int w = 0; w < 4; ++w) {
    const std::string n = kWheel[w];
    ExtractSeries::Wheel& wh = s.wheel[static_cast<std::size_t>(w)];
    wh.kappa = t.col("kappa_" + n + sfx);
    wh.alpha = t.col("alpha_" + n + sfx);
    wh.fz = t.col("fz_" + n + sfx);
    wh.fx = t.col("fx_" + n + sfx);
    wh.fx_true = column_or_nan(t, "fx_" + n + "_true");
    wh.fy_true = column_or_nan(t, "fy_" + n + "_true");
    wh.mz_true = column_or_nan(t, "mz_" + n + "_true");
    wh.mz_est = column_or_nan(t, "mz_" + n + "_est");
    wh.mu_true = column_or_nan(t, "mu_" + n + "_true");
  }
  for (int a = 0; a < 2; ++a) {
    auto& ft = s.fy_axle_true[static_cast<std::size_t>(a)];
    ft.resize(t.rows());
    for (std::size_t i = 0; i < t.rows(); ++i) ft[i] = s.wheel[2 * a].fy_true[i] + s.wheel[2 * a + 1].fy_true[i];
    s.fy_axle[static_cast<std::size_t>(a)] = use_truth ? ft : t.col(std::string("fy_") + kAxle[a] + "_est");
  }
  return s;
}

std::vector<ExtractSample> select_samples(const ExtractSeries& s, MfDirection dir, const ExtractOptions& opt,
                                          const std::array<bool, 4>& mirror) {
  std::vector<ExtractSample> out;
  const std::size_t n = s.t.size();
  if (n < 3) return out;
  const double dt = (s.t.back() - s.t.front()) / static_cast<double>(n - 1);
  const std::size_t m = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(opt.rate_window_s / dt)));
  const int units = dir == MfDirection::lateral ? 2 : 4;
  for (int u = 0; u < units; ++u) {
    // The series whose rates decide: slip and F/Fz of the wheel or axle.
    std::vector<double> slip(n), mu(n), fz(n), force(n), force_true(n);
    for (std::size_t i = 0; i < n; ++i) {
      if (dir == MfDirection::lateral) {
        const auto& l = s.wheel[2 * u];
        const auto& r = s.wheel[2 * u + 1];
        slip[i] = 0.5 * (l.alpha[i] + r.alpha[i]);
        fz[i] = l.fz[i] + r.fz[i];
        force[i] = s.fy_axle[u][i];
        force_true[i] = s.fy_axle_true[u][i];
      } else {
        const auto& w = s.wheel[u];
        slip[i] = w.kappa[i];
        fz[i] = w.fz[i];
        force[i] = w.fx[i];
        force_true[i] = w.fx_true[i];
      }
      mu[i] = fz[i] > 0.0 ? force[i] / fz[i] : kNaN;
    }
    // Rates at every sample; a sample is quasi-static when the rates stay
    // below the thresholds over the whole +-window around it (a rate that is
    // zero only at the extremum of a transient does not pass).
    std::vector<double> mu_rate(n), slip_rate(n);
    for (std::size_t i = 0; i < n; ++i) {
      mu_rate[i] = std::abs(window_rate(s.t, mu, i, m));
      slip_rate[i] = std::abs(window_rate(s.t, slip, i, m));
    }
    const double max_slip_rate = dir == MfDirection::lateral ? opt.max_alpha_rate_radps : opt.max_kappa_rate_per_s;
    // Near or at wheel lock (longitudinal): no sample within +-lock_guard_s of a locked one.
    std::vector<char> near_lock(n, 0);
    if (dir == MfDirection::longitudinal) {
      const std::size_t g = static_cast<std::size_t>(std::lround(opt.lock_guard_s / dt));
      for (std::size_t i = 0; i < n; ++i) {
        if (!(std::abs(slip[i]) >= opt.lock_kappa)) continue;
        for (std::size_t k = i >= g ? i - g : 0; k <= std::min(n - 1, i + g); ++k) near_lock[k] = 1;
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (!(std::abs(s.vx[i]) >= opt.min_speed_mps) || !(fz[i] > 0.0) || !std::isfinite(force[i]) ||
          !std::isfinite(slip[i]) || near_lock[i])
        continue;
      bool steady = true;
      for (std::size_t k = i >= m ? i - m : 0; k <= std::min(n - 1, i + m) && steady; ++k)
        steady = mu_rate[k] <= opt.max_force_rate_per_s && slip_rate[k] <= max_slip_rate;
      if (!steady) continue;
      ExtractSample e;
      e.t = s.t[i];
      e.index = u;
      e.slip = slip[i];
      e.fz = fz[i];
      e.force = force[i];
      e.force_true = force_true[i];
      bool ok = true;
      const double gamma = opt.camber_from_roll && i < s.phi.size() && std::isfinite(s.phi[i]) ? s.phi[i] : 0.0;
      e.mf.gamma[0] = e.mf.gamma[1] = gamma;
      if (dir == MfDirection::lateral) {
        e.mf.wheels = 2;
        for (int k = 0; k < 2; ++k) {
          const auto& w = s.wheel[2 * u + k];
          e.mf.kappa[k] = w.kappa[i];
          e.mf.alpha[k] = w.alpha[i];
          e.mf.fz[k] = w.fz[i];
          e.mf.mirror[k] = mirror[2 * u + k];
          ok = ok && std::isfinite(w.kappa[i]) && std::isfinite(w.alpha[i]) && w.fz[i] > 0.0 &&
               std::abs(w.kappa[i]) <= opt.max_cross_kappa;
        }
      } else {
        const auto& w = s.wheel[u];
        e.mf.wheels = 1;
        e.mf.kappa[0] = w.kappa[i];
        e.mf.alpha[0] = w.alpha[i];
        e.mf.fz[0] = w.fz[i];
        e.mf.mirror[0] = mirror[u];
        ok = std::isfinite(w.alpha[i]) && std::abs(w.alpha[i]) <= opt.max_cross_alpha_rad;
      }
      e.mf.force = e.force;
      if (ok) out.push_back(e);
    }
  }
  return out;
}


double pex1_for_braking_peak(const TirFile& tir, double fz, double slip) {
  using namespace mf_detail;
  if (!(fz > 0.0) || !(slip > 0.0)) return kNaN;
  TireInput<double> in;
  in.fz = fz;
  in.kappa = -slip;
  in.vx = tir.LONGVL;
  const Common<double> c = common(tir, MfOptions{}, in, RoadScale{}, false);
  const double Cx = tir.PCX1 * tir.LCX;
  if (!(Cx > 1.0)) return kNaN;
  const double dfz = c.dfz, dpi = c.dpi;
  const double mux = (tir.PDX1 + tir.PDX2 * dfz) * (1.0 + tir.PPX3 * dpi + tir.PPX4 * dpi * dpi) * c.lmux;  // 4.E13, gamma 0
  const double Dx = mux * c.fz;
  const double Kxk = c.fz * (tir.PKX1 + tir.PKX2 * dfz) * std::exp(tir.PKX3 * dfz) *
                     (1.0 + tir.PPX1 * dpi + tir.PPX2 * dpi * dpi) * c.lkx;  // 4.E15
  const double Bx = Kxk / (Cx * Dx + kEps * sgn(Dx));                    // 4.E16
  const double kx = c.kappa + (tir.PHX1 + tir.PHX2 * dfz) * tir.LHX;    // 4.E10, 4.E17
  const double u = -Bx * kx;
  if (!(u > 0.0)) return kNaN;
  const double E = (u - std::tan(M_PI / (2.0 * Cx))) / (u - std::atan(u));
  const double efac = (1.0 - tir.PEX4 * sgn(kx)) * tir.LEX;  // 4.E14
  if (!std::isfinite(E) || efac == 0.0) return kNaN;
  return E / efac - tir.PEX2 * dfz - tir.PEX3 * dfz * dfz;
}

double pey1_for_lateral_peak(const TirFile& tir, double fz, double slip) {
  using namespace mf_detail;
  if (!(fz > 0.0) || !(slip > 0.0)) return kNaN;
  TireInput<double> in;
  in.fz = fz;
  in.alpha = slip;
  in.vx = tir.LONGVL;
  const Common<double> c = common(tir, MfOptions{}, in, RoadScale{}, false);
  const Fy0Out<double> y0 = fy0(tir, c, 0.0);  // By, Cy, SHy at zero camber (4.E19-4.E30)
  if (!(y0.Cy > 1.0)) return kNaN;
  const double ay = c.alpha_star + y0.SHy;
  const double u = -y0.By * ay;  // -Fy > 0 on this side: By ay < 0
  if (!(u > 0.0)) return kNaN;
  const double E = (u - std::tan(M_PI / (2.0 * y0.Cy))) / (u - std::atan(u));
  const double efac = (1.0 - tir.PEY3 * sgn(ay)) * tir.LEY;  // 4.E24 at gamma 0
  if (!std::isfinite(E) || efac == 0.0) return kNaN;
  return E / efac - tir.PEY2 * c.dfz;
}

double pe1_for_peak(const TirFile& tir, MfDirection dir, double fz, double slip) {
  return dir == MfDirection::lateral ? pey1_for_lateral_peak(tir, fz, slip) : pex1_for_braking_peak(tir, fz, slip);
}

namespace {

// chi2 of a curve whose peak is held at |slip| = slip (see
// profile_slip_at_peak): residuals of the samples in units of the fit's
// effective noise, the held keys' prior rows, the plausible box.
struct PeakSlipFunctor {
  using Scalar = double;
  enum { InputsAtCompileTime = Eigen::Dynamic, ValuesAtCompileTime = Eigen::Dynamic };
  using InputType = Eigen::VectorXd;
  using ValueType = Eigen::VectorXd;
  using JacobianType = Eigen::MatrixXd;
  static constexpr int kFree = 5;  // PD*1 PD*2 PK*1 PK*2 PC*1 (mf_fit_keys order; PE*1 = index 5 eliminated)

  MfDirection dir = MfDirection::longitudinal;

  const TirFile* base = nullptr;  // the fit's tire (fitted and held values)
  const std::vector<MfSample>* samples = nullptr;
  double fz = 0.0, slip = 0.0, inv_sigma = 1.0;
  struct Prior {
    int key = 0;  // index in mf_fit_keys
    double value = 0.0, inv_sigma = 0.0;
  };
  std::vector<Prior> priors;
  std::array<std::array<double, 3>, kMfFitKeys> box{};  // lo, hi, weight

  int inputs() const { return kFree; }
  int n() const { return static_cast<int>(samples->size()); }
  int values() const { return n() + static_cast<int>(priors.size()) + kMfFitKeys; }

  // The tire at q with PE*1 from the peak condition; pe1 NaN: no such curve.
  TirFile with(const Eigen::VectorXd& q, double* pe1) const {
    TirFile t = *base;
    const auto& keys = mf_fit_keys(dir);
    for (int i = 0; i < kFree; ++i) t.set(keys[static_cast<std::size_t>(i)], q[i]);
    *pe1 = pe1_for_peak(t, dir, fz, slip);
    if (std::isfinite(*pe1)) t.set(keys[kFree], *pe1);
    return t;
  }
  static double outside(double v, const std::array<double, 3>& b) { return v > b[1] ? v - b[1] : v < b[0] ? v - b[0] : 0.0; }
  static double key_value(const Eigen::VectorXd& q, double pe1, int k) { return k < kFree ? q[k] : pe1; }

  int operator()(const Eigen::VectorXd& q, Eigen::VectorXd& r) const {
    double pe1 = kNaN;
    const TirFile t = with(q, &pe1);
    if (!std::isfinite(pe1)) return -1;
    for (int k = 0; k < n(); ++k) {
      const MfSample& s = (*samples)[static_cast<std::size_t>(k)];
      r[k] = (mf_sample_force_gradient(t, dir, s, {}, nullptr) - s.force) * inv_sigma;
    }
    int row = n();
    for (const Prior& p : priors) r[row++] = (key_value(q, pe1, p.key) - p.value) * p.inv_sigma;
    for (int k = 0; k < kMfFitKeys; ++k) r[row++] = box[k][2] * outside(key_value(q, pe1, k), box[k]);
    return r.allFinite() ? 0 : -1;
  }

  int df(const Eigen::VectorXd& q, Eigen::MatrixXd& jac) const {
    double pe1 = kNaN;
    const TirFile t = with(q, &pe1);
    if (!std::isfinite(pe1)) return -1;
    // dPE*1/dq by central differences of the closed form (cheap: one load).
    double dpe[kFree];
    for (int i = 0; i < kFree; ++i) {
      const double h = 1e-6 * std::max(std::abs(q[i]), 1e-2);
      Eigen::VectorXd qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      double ep = kNaN, em = kNaN;
      with(qp, &ep);
      with(qm, &em);
      dpe[i] = (ep - em) / (2.0 * h);
    }
    jac.setZero();
    double g[kMfFitKeys];
    for (int k = 0; k < n(); ++k) {
      mf_sample_force_gradient(t, dir, (*samples)[static_cast<std::size_t>(k)], {}, g);
      for (int i = 0; i < kFree; ++i) jac(k, i) = (g[i] + g[5] * dpe[i]) * inv_sigma;
    }
    auto key_row = [&](int row, int key, double w) {
      if (key < kFree) jac(row, key) = w;
      else
        for (int i = 0; i < kFree; ++i) jac(row, i) = w * dpe[i];
    };
    int row = n();
    for (const Prior& p : priors) key_row(row++, p.key, p.inv_sigma);
    for (int k = 0; k < kMfFitKeys; ++k, ++row)
      if (outside(key_value(q, pe1, k), box[k]) != 0.0) key_row(row, k, box[k][2]);
    return jac.allFinite() ? 0 : -1;
  }
};

}  // namespace

SlipAtPeakProfile profile_slip_at_peak(const MfFitResult& fit, MfDirection dir, const TirFile& nominal,
                                       const std::vector<MfSample>& samples, double fz, double level_sigma) {
  SlipAtPeakProfile out;
  const auto& keys = mf_fit_keys(dir);
  const int n = static_cast<int>(samples.size());
  const double sig = fit.residual_sigma_N * std::sqrt(fit.covariance_inflation);
  double force_rms = 0.0;
  for (const MfSample& sm : samples) force_rms += sm.force * sm.force;
  force_rms = std::max(std::sqrt(force_rms / std::max(n, 1)), 1.0);
  if (n < 3 * kMfFitKeys) {
    out.why_not = "too few samples";
    return out;
  }
  PeakSlipFunctor fun;
  fun.dir = dir;
  fun.base = &fit.tir;
  fun.samples = &samples;
  fun.fz = fz;
  // Noise-free samples (a --truth run of the same model): a floor keeps the
  // scale finite; the profile is then a spike at the fitted slip.
  fun.inv_sigma = 1.0 / std::max(sig, 1e-9 * force_rms);
  for (const auto& h : fit.held) {
    const int k = static_cast<int>(std::find(keys.begin(), keys.end(), h.key) - keys.begin());
    if (k < kMfFitKeys && h.prior_sigma > 0.0) fun.priors.push_back({k, h.value, 1.0 / h.prior_sigma});
  }
  for (int k = 0; k < kMfFitKeys; ++k) {
    const auto [lo, hi] = mf_plausible_range(nominal, keys[static_cast<std::size_t>(k)]);
    fun.box[static_cast<std::size_t>(k)] = {lo, hi, 10.0 * std::sqrt(static_cast<double>(n)) * force_rms * fun.inv_sigma / (hi - lo)};
  }
  const MfPeak pk = mf_pure_peak(fit.tir, dir, fz);
  if (!(pk.slip > 0.0)) {
    out.why_not = "no peak of the fitted curve";
    return out;
  }
  Eigen::VectorXd q0(PeakSlipFunctor::kFree);
  for (int i = 0; i < PeakSlipFunctor::kFree; ++i) q0[i] = fit.tir.get(keys[static_cast<std::size_t>(i)]);
  auto chi2_at = [&](double slip, Eigen::VectorXd& q) {
    fun.slip = slip;
    Eigen::LevenbergMarquardt<PeakSlipFunctor> lm(fun);
    lm.parameters.maxfev = 400;
    lm.parameters.xtol = 1e-10;
    lm.parameters.ftol = 1e-12;
    Eigen::VectorXd x = q;
    lm.minimize(x);
    Eigen::VectorXd r(fun.values());
    if (fun(x, r) != 0) return kNaN;
    q = x;
    return r.squaredNorm();
  };
  // From the fitted slip outward on a geometric grid (steps of 3 %), each
  // point started from its neighbour's coefficients, until chi2 has risen
  // well past the threshold or the grid ends.
  const double z2 = level_sigma * level_sigma, step = 1.03, s_min = 0.01, s_max = 0.6;
  std::vector<std::pair<double, double>> pts;
  Eigen::VectorXd qc = q0;
  const double c0 = chi2_at(pk.slip, qc);
  if (!std::isfinite(c0)) {
    out.why_not = "no curve through the fitted peak";
    return out;
  }
  pts.emplace_back(pk.slip, c0);
  double cmin = c0, s_best = pk.slip;
  Eigen::VectorXd q_best = qc;
  for (int side : {-1, 1}) {
    Eigen::VectorXd q = qc;
    double s = pk.slip;
    for (;;) {
      s = side > 0 ? s * step : s / step;
      if (s < s_min || s > s_max) break;
      const double c = chi2_at(s, q);
      if (!std::isfinite(c)) break;  // no curve of the box peaks here
      pts.emplace_back(s, c);
      if (c < cmin) {
        cmin = c;
        s_best = s;
        q_best = q;
      }
      if (c - cmin > 4.0 * z2 + 10.0) break;
    }
  }
  // The coefficients at the best point, against the fit's (which has the held keys at nominal).
  {
    double pe1 = kNaN;
    fun.slip = s_best;
    const TirFile tb = fun.with(q_best, &pe1);
    for (const std::string& k : keys) out.best_values.emplace_back(k, tb.get(k));
    out.chi2_at_fit_slip = c0 - cmin;
  }
  std::sort(pts.begin(), pts.end());
  std::size_t ib = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    out.slip.push_back(pts[i].first);
    out.delta_chi2.push_back(pts[i].second - cmin);
    if (pts[i].second == cmin) ib = i;
  }
  out.best_slip = pts[ib].first;
  // Walk out from the minimum to the first crossing of z2 on each side.
  const auto& d = out.delta_chi2;
  std::size_t i = ib;
  while (i > 0 && d[i - 1] <= z2) --i;
  if (i == 0) {
    out.lo = out.slip[0];
    out.lo_open = true;
  } else {
    out.lo = out.slip[i - 1] + (z2 - d[i - 1]) * (out.slip[i] - out.slip[i - 1]) / (d[i] - d[i - 1]);
  }
  std::size_t j = ib;
  while (j + 1 < d.size() && d[j + 1] <= z2) ++j;
  if (j + 1 == d.size()) {
    out.hi = out.slip[j];
    out.hi_open = true;
  } else {
    out.hi = out.slip[j] + (z2 - d[j]) * (out.slip[j + 1] - out.slip[j]) / (d[j + 1] - d[j]);
  }
  out.fit_outside = (!out.lo_open && pk.slip < out.lo) || (!out.hi_open && pk.slip > out.hi);
  out.computed = true;
  return out;
}

namespace {

std::vector<MfSample> thin(const std::vector<const ExtractSample*>& v, int max_n) {
  std::vector<MfSample> out;
  const std::size_t n = v.size();
  const std::size_t stride = n > static_cast<std::size_t>(max_n) ? (n + max_n - 1) / max_n : 1;
  for (std::size_t i = 0; i < n; i += stride) out.push_back(v[i]->mf);
  return out;
}

void fit_entry(ExtractEntry& e, const std::vector<const ExtractSample*>& v, MfDirection dir, const TirFile& nominal,
               const TirFile& rig, const ExtractOptions& opt, const RoadScale& rig_road) {
  e.samples = static_cast<int>(v.size());
  double fz_sum = 0.0;
  int fz_n = 0;
  for (const ExtractSample* p : v) {
    if (std::abs(p->force) >= opt.excited_mu * p->fz) {
      ++e.excited;
      e.excited_slip_max = std::max(e.excited_slip_max, std::abs(p->slip));
    }
    for (int k = 0; k < p->mf.wheels; ++k) {
      fz_sum += p->mf.fz[k];
      ++fz_n;
    }
  }
  if (e.excited < opt.min_excited_samples) {
    e.why_not = std::to_string(e.excited) + " excited samples (|F|/Fz >= " + std::to_string(opt.excited_mu) +
                "), need " + std::to_string(opt.min_excited_samples);
    return;
  }
  e.fz_ref_N = fz_sum / fz_n;
  MfFitOptions fo;
  const std::vector<MfSample> samples = thin(v, opt.max_samples);
  e.fit = fit_magic_formula(nominal, dir, samples, fo);
  e.fitted = true;
  e.peak = mf_peak_with_ci(e.fit, dir, e.fz_ref_N, fo);
  e.peak_reached = e.excited_slip_max >= e.peak.slip;
  if (dir == MfDirection::longitudinal ? opt.profile_slip_at_peak : opt.profile_slip_at_peak_lateral) {
    e.slip_profile = profile_slip_at_peak(e.fit, dir, nominal, samples, e.fz_ref_N, fo.ci_level_sigma);
    // Reached only when the data also rule out a peak beyond the excited range.
    if (e.slip_profile.computed)
      e.peak_reached = e.peak_reached && !e.slip_profile.hi_open && e.slip_profile.hi <= e.excited_slip_max;
  }
  e.mu_at_slip_max = mf_curve_with_sigma(e.fit, dir, e.fz_ref_N, e.excited_slip_max, fo);
  e.mu_peak_lower_bound = e.mu_at_slip_max.mu - fo.ci_level_sigma * e.mu_at_slip_max.sigma;
  // The rig: the plant's tire on the run's road, swept at three loads.
  MagicFormula fit_mf(e.fit.tir), true_mf(rig);
  for (double scale : {0.7, 1.0, 1.3}) {
    RigComparison rc;
    rc.fz_N = scale * e.fz_ref_N;
    const MfPeak pt = mf_pure_peak(rig, dir, rc.fz_N, rig_road);
    // The fit absorbs the road into PD*: its curve is compared at road mu 1.
    const MfPeak pf = mf_pure_peak(e.fit.tir, dir, rc.fz_N, {});
    rc.mu_peak_true = pt.mu;
    rc.mu_peak_fit = pf.mu;
    rc.mu_peak_error_percent = 100.0 * (pf.mu - pt.mu) / pt.mu;
    rc.slip_at_peak_true = pt.slip;
    rc.slip_at_peak_fit = pf.slip;
    rc.slip_at_peak_error_percent = 100.0 * (pf.slip - pt.slip) / pt.slip;
    const int np = 200;
    double ss = 0.0;
    for (int i = 1; i <= np; ++i) {
      const double sl = e.excited_slip_max * i / np;
      const double k = dir == MfDirection::lateral ? 0.0 : -sl;
      const double a = dir == MfDirection::lateral ? sl : 0.0;
      const auto ot = true_mf.eval_d(rc.fz_N, k, a, 0.0, true_mf.longvl(), rig_road);
      const auto of = fit_mf.eval_d(rc.fz_N, k, a, 0.0, fit_mf.longvl(), {});
      const double d = dir == MfDirection::lateral ? of.fy - ot.fy : of.fx - ot.fx;
      ss += d * d;
    }
    rc.rmse_percent_of_peak = 100.0 * std::sqrt(ss / np) / (pt.mu * rc.fz_N);
    e.rig.push_back(rc);
  }
}

}  // namespace

ExtractResult run_extract(const ExtractSeries& s, const TirFile& nominal, const ExtractOptions& opt) {
  return run_extract(s, nominal, nominal, opt);
}

ExtractResult run_extract(const ExtractSeries& s, const TirFile& nominal, const TirFile& rig,
                          const ExtractOptions& opt) {
  ExtractResult r;
  MagicFormula mf(nominal);
  const std::array<bool, 4> mirror = {mf.needs_mirror(true), mf.needs_mirror(false), mf.needs_mirror(true),
                                      mf.needs_mirror(false)};
  std::vector<double> mus;
  for (const auto& w : s.wheel) mus.insert(mus.end(), w.mu_true.begin(), w.mu_true.end());
  const double mu_med = median(mus);
  if (opt.rig_road_mu > 0.0) {
    r.road_mu = opt.rig_road_mu;
  } else if (std::isfinite(mu_med) && mu_med > 0.0) {
    r.road_mu = mu_med;
  } else {
    r.road_mu = 1.0;
    r.road_mu_assumed = true;
  }
  const RoadScale rig_road = road_for_mu(r.road_mu);

  r.lateral = select_samples(s, MfDirection::lateral, opt, mirror);
  r.longitudinal = select_samples(s, MfDirection::longitudinal, opt, mirror);
  std::vector<const ExtractSample*> all_lat, all_lon;
  for (int a = 0; a < 2; ++a) {
    std::vector<const ExtractSample*> v;
    for (const auto& e : r.lateral)
      if (e.index == a) v.push_back(&e);
    r.axle[a].name = kAxle[a];
    fit_entry(r.axle[a], v, MfDirection::lateral, nominal, rig, opt, rig_road);
    if (r.axle[a].fitted) all_lat.insert(all_lat.end(), v.begin(), v.end());
  }
  for (int w = 0; w < 4; ++w) {
    std::vector<const ExtractSample*> v;
    for (const auto& e : r.longitudinal)
      if (e.index == w) v.push_back(&e);
    r.wheel[w].name = kWheel[w];
    fit_entry(r.wheel[w], v, MfDirection::longitudinal, nominal, rig, opt, rig_road);
    if (r.wheel[w].fitted) all_lon.insert(all_lon.end(), v.begin(), v.end());
  }
  // fitted.tir: one fit per direction over every axle / wheel that had one.
  r.fitted = nominal;
  for (auto [dir, v] : {std::pair{MfDirection::lateral, &all_lat}, std::pair{MfDirection::longitudinal, &all_lon}}) {
    if (v->empty()) continue;
    const MfFitResult f = fit_magic_formula(nominal, dir, thin(*v, 2 * opt.max_samples));
    for (std::size_t i = 0; i < f.keys.size(); ++i) {
      r.fitted.set(f.keys[i], f.values[static_cast<Eigen::Index>(i)]);
      r.fitted_values.emplace_back(f.keys[i], f.values[static_cast<Eigen::Index>(i)]);
    }
  }
  // Aligning moment of the front wheels, estimate against truth.
  for (int w = 0; w < 2; ++w) {
    AligningMomentCheck& c = r.mz[w];
    c.name = kWheel[w];
    double ss = 0, se = 0, st = 0, see = 0, stt = 0, set = 0, mx = 0;
    int n = 0;
    for (const auto& ww : {s.wheel[0], s.wheel[1]})
      for (std::size_t i = 0; i < s.t.size(); ++i)
        if (std::isfinite(ww.mz_true[i]) && std::abs(s.vx[i]) >= opt.min_speed_mps)
          mx = std::max(mx, std::abs(ww.mz_true[i]));
    const auto& wh = s.wheel[w];
    for (std::size_t i = 0; i < s.t.size(); ++i) {
      const double e = wh.mz_est[i], t = wh.mz_true[i];
      if (!std::isfinite(e) || !std::isfinite(t) || std::abs(s.vx[i]) < opt.min_speed_mps) continue;
      ++n;
      ss += (e - t) * (e - t);
      se += e;
      st += t;
      see += e * e;
      stt += t * t;
      set += e * t;
    }
    c.samples = n;
    if (n < 2) {
      c.why_not = "mz_" + c.name + "_est or mz_" + c.name + "_true missing or all NaN (tie-rod sensors off?)";
      continue;
    }
    c.available = true;
    c.rmse_Nm = std::sqrt(ss / n);
    c.max_abs_true_Nm = mx;
    c.rmse_percent_of_max = mx > 0 ? 100.0 * c.rmse_Nm / mx : kNaN;
    const double ce = see - se * se / n, ct = stt - st * st / n, cet = set - se * st / n;
    c.correlation = ce > 0 && ct > 0 ? cet / std::sqrt(ce * ct) : kNaN;
  }
  (void)s;
  return r;
}

void write_extract(const std::string& out, const ExtractResult& r, const std::string& nominal_tir_path,
                   const ExtractOptions& opt) {
  namespace fs = std::filesystem;
  fs::create_directories(out);
  auto entry_json = [](const ExtractEntry& e, MfDirection dir) {
    Json j;
    if (!e.fitted) {
      j["mu_peak"] = nullptr;
      j["mu_peak_ci"] = nullptr;
      j["slip_at_peak"] = nullptr;
      j["samples"] = 0;
      return j;
    }
    j["peak_reached"] = e.peak_reached;
    const SlipAtPeakProfile& pr = e.slip_profile;
    if (e.peak_reached) {
      j["mu_peak"] = e.peak.mu;
      j["mu_peak_ci"] = {e.peak.mu_lo, e.peak.mu_hi};
      j["slip_at_peak"] = e.peak.slip;
      // The profile interval when there is one (closed when reached).
      if (pr.computed)
        j["slip_at_peak_ci"] = {pr.lo_open ? Json(nullptr) : Json(pr.lo), Json(pr.hi)};
      else
        j["slip_at_peak_ci"] = {e.peak.slip_lo, e.peak.slip_hi};
    } else if (pr.computed) {
      // Not reached, with the profile: what the data say about the slip of
      // the peak ([lo, null] when they give no upper bound).
      j["mu_peak"] = nullptr;
      j["mu_peak_ci"] = {e.mu_peak_lower_bound, nullptr};
      j["slip_at_peak"] = nullptr;
      j["slip_at_peak_ci"] = {pr.lo_open ? Json(nullptr) : Json(pr.lo), pr.hi_open ? Json(nullptr) : Json(pr.hi)};
    } else {
      // An extrapolation is not a measurement: the peak is at least the
      // fitted curve at the largest excited slip (its lower 90 % bound), at a
      // slip beyond that; the extrapolated figures go to rig.json.
      j["mu_peak"] = nullptr;
      j["mu_peak_ci"] = {e.mu_peak_lower_bound, nullptr};
      j["slip_at_peak"] = nullptr;
      j["slip_at_peak_ci"] = {e.excited_slip_max, nullptr};
    }
    j["samples"] = e.samples;
    MagicFormula mf(e.fit.tir);
    Json sl = Json::array(), mu = Json::array();
    const double smax = dir == MfDirection::lateral ? 0.25 : 1.0;
    for (int i = 0; i <= 150; ++i) {
      const double s = smax * i / 150;
      const auto o = dir == MfDirection::lateral ? mf.eval_d(e.fz_ref_N, 0.0, s, 0.0, mf.longvl())
                                                 : mf.eval_d(e.fz_ref_N, -s, 0.0, 0.0, mf.longvl());
      sl.push_back(s);
      mu.push_back(std::abs(dir == MfDirection::lateral ? o.fy : o.fx) / e.fz_ref_N);
    }
    j["curve"] = {{"slip", sl}, {"mu", mu}};
    return j;
  };
  Json ex;
  for (const auto& e : r.axle) ex["lateral"][e.name] = entry_json(e, MfDirection::lateral);
  for (const auto& e : r.wheel) ex["longitudinal"][e.name] = entry_json(e, MfDirection::longitudinal);
  write_file_atomic((fs::path(out) / "extract.json").string(), ex.dump(2) + "\n");

  // rig.json: the fits, the rig comparison, the aligning moment.
  Json rig;
  rig["use_truth"] = opt.use_truth;
  rig["road_mu"] = r.road_mu;
  rig["road_mu_assumed"] = r.road_mu_assumed;
  auto fit_json = [](const ExtractEntry& e) {
    Json j;
    j["samples"] = e.samples;
    j["excited"] = e.excited;
    if (!e.fitted) {
      j["fitted"] = false;
      j["why_not"] = e.why_not;
      return j;
    }
    j["fitted"] = true;
    j["fz_ref_N"] = e.fz_ref_N;
    j["excited_slip_max"] = e.excited_slip_max;
    j["converged"] = e.fit.converged;
    j["residual_rms_N"] = e.fit.residual_rms_N;
    j["residual_lag1_correlation"] = e.fit.residual_lag1_correlation;
    j["covariance_inflation"] = e.fit.covariance_inflation;
    j["peak_reached"] = e.peak_reached;
    j["mu_peak_extrapolated"] = e.peak.mu;
    j["mu_peak_extrapolated_ci"] = {e.peak.mu_lo, e.peak.mu_hi};
    j["slip_at_peak_extrapolated"] = e.peak.slip;
    j["mu_at_excited_slip_max"] = e.mu_at_slip_max.mu;
    j["mu_at_excited_slip_max_sigma"] = e.mu_at_slip_max.sigma;
    j["mu_peak_lower_bound"] = e.mu_peak_lower_bound;
    Json held = Json::array();
    for (const auto& h : e.fit.held)
      held.push_back({{"key", h.key}, {"value", h.value}, {"prior_sigma", h.prior_sigma},
                      {"sigma_over_prior", h.sigma_over_prior}, {"why", h.why}});
    j["held_at_nominal"] = held;
    Json sv = Json::array();
    for (Eigen::Index i = 0; i < e.fit.scaled_singular_values.size(); ++i) sv.push_back(e.fit.scaled_singular_values[i]);
    j["prior_scaled_singular_values"] = sv;
    for (std::size_t i = 0; i < e.fit.keys.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      j["coefficients"][e.fit.keys[i]] = {{"value", e.fit.values[k]},
                                          {"sigma", std::sqrt(std::max(0.0, e.fit.covariance(k, k)))},
                                          {"nominal", e.fit.start[k]}};
    }
    j["mu_peak_sigma"] = e.peak.mu_sigma;
    j["slip_at_peak_sigma"] = e.peak.slip_sigma;  // delta method
    j["slip_at_peak_delta_method_ci"] = {e.peak.slip_lo, e.peak.slip_hi};
    if (e.slip_profile.computed) {
      const SlipAtPeakProfile& pr = e.slip_profile;
      j["slip_at_peak_profile"] = {{"best_slip", pr.best_slip}, {"lo", pr.lo}, {"hi", pr.hi}, {"lo_open", pr.lo_open},
                                   {"hi_open", pr.hi_open}, {"fit_outside", pr.fit_outside},
                                   {"delta_chi2_at_fit_slip", pr.chi2_at_fit_slip}, {"slip", pr.slip}, {"delta_chi2", pr.delta_chi2}};
      for (const auto& [k, v] : pr.best_values) j["slip_at_peak_profile"]["best_values"][k] = v;
    } else if (!e.slip_profile.why_not.empty()) {
      j["slip_at_peak_profile"] = {{"why_not", e.slip_profile.why_not}};
    }
    for (const auto& c : e.rig)
      j["rig"].push_back({{"fz_N", c.fz_N},
                          {"rmse_percent_of_peak", c.rmse_percent_of_peak},
                          {"mu_peak_true", c.mu_peak_true},
                          {"mu_peak_fit", c.mu_peak_fit},
                          {"mu_peak_error_percent", c.mu_peak_error_percent},
                          {"slip_at_peak_true", c.slip_at_peak_true},
                          {"slip_at_peak_fit", c.slip_at_peak_fit},
                          {"slip_at_peak_error_percent", c.slip_at_peak_error_percent}});
    return j;
  };
  for (const auto& e : r.axle) rig["lateral"][e.name] = fit_json(e);
  for (const auto& e : r.wheel) rig["longitudinal"][e.name] = fit_json(e);
  for (const auto& c : r.mz) {
    Json j;
    j["samples"] = c.samples;
    if (!c.available) {
      j["available"] = false;
      j["why_not"] = c.why_not;
    } else {
      j["available"] = true;
      j["rmse_Nm"] = c.rmse_Nm;
      j["max_abs_mz_true_Nm"] = c.max_abs_true_Nm;
      j["rmse_percent_of_max"] = num_or_null(c.rmse_percent_of_max);
      j["correlation"] = num_or_null(c.correlation);
    }
    rig["aligning_moment"][c.name] = j;
  }
  write_file_atomic((fs::path(out) / "rig.json").string(), rig.dump(2) + "\n");

  // fitted.tir
  std::ifstream in(nominal_tir_path, std::ios::binary);
  if (!in) throw InputError(nominal_tir_path + ": cannot read the nominal .tir");
  std::stringstream buf;
  buf << in.rdbuf();
  write_file_atomic((fs::path(out) / "fitted.tir").string(), replace_tir_values(buf.str(), r.fitted_values));

  // samples.csv: text columns wheel and kind, so written by hand.
  std::string csv = "t,wheel,kind,slip,fz,force,force_true\n";
  auto add = [&](const ExtractSample& e, const char* wheel, const char* kind) {
    append_number(csv, e.t);
    csv += ',';
    csv += wheel;
    csv += ',';
    csv += kind;
    for (double v : {e.slip, e.fz, e.force, e.force_true}) {
      csv += ',';
      append_number(csv, v);
    }
    csv += '\n';
  };
  for (const auto& e : r.lateral) add(e, kAxle[e.index], "lateral");
  for (const auto& e : r.longitudinal) add(e, kWheel[e.index], "longitudinal");
  write_file_atomic((fs::path(out) / "samples.csv").string(), csv);
}

void write_extract_paths(const std::string& dir, const std::string& out, const TirFile& tire, double road_mu) {
  namespace fs = std::filesystem;
  std::string file = (fs::path(dir) / "signals.csv").string();
  if (!fs::exists(file)) file = (fs::path(dir) / "estimates.csv").string();
  CsvReadOptions ro;
  ro.allow_empty_cells = true;
  const CsvTable t = read_csv(file, ro);
  std::vector<std::string> names = {"t", "vx_true", "vx_est"};
  for (const char* w : kWheel)
    for (const char* q : {"alpha", "kappa", "fz", "fx", "fy", "mz"})
      for (const char* k : {"_true", "_est"}) names.push_back(std::string(q) + "_" + w + k);
  std::vector<std::vector<double>> cols;
  for (const auto& n : names) cols.push_back(column_or_nan(t, n));
  CsvWriter wr(names);
  wr.reserve_rows(t.rows());
  std::vector<double> row(names.size());
  for (std::size_t i = 0; i < t.rows(); ++i) {
    for (std::size_t c = 0; c < names.size(); ++c) row[c] = cols[c][i];
    wr.row(row);
  }
  wr.write((fs::path(out) / "paths.csv").string());

  // Load range of the surface: the loads of the run, padded.
  double fz_lo = 1e300, fz_hi = 0.0;
  for (const char* w : kWheel)
    for (const char* k : {"_true", "_est"})
      for (double v : column_or_nan(t, std::string("fz_") + w + k))
        if (std::isfinite(v) && v > 0.0) {
          fz_lo = std::min(fz_lo, v);
          fz_hi = std::max(fz_hi, v);
        }
  if (!(fz_hi > 0.0)) return;
  fz_lo = std::max(0.8 * fz_lo, 200.0);
  fz_hi = 1.1 * fz_hi;
  MagicFormula mf(tire);
  const RoadScale road = road_for_mu(road_mu);
  for (MfDirection dir : {MfDirection::lateral, MfDirection::longitudinal}) {
    CsvWriter sw({"slip", "fz", "force"});
    const double smax = dir == MfDirection::lateral ? 0.21 : 1.0;
    for (int j = 0; j <= 20; ++j) {
      const double fz = fz_lo + (fz_hi - fz_lo) * j / 20.0;
      for (int i = 0; i <= 60; ++i) {
        const double sl = smax * i / 60.0;
        const auto o = dir == MfDirection::lateral ? mf.eval_d(fz, 0.0, sl, 0.0, mf.longvl(), road)
                                                   : mf.eval_d(fz, -sl, 0.0, 0.0, mf.longvl(), road);
        sw.row({sl, fz, std::abs(dir == MfDirection::lateral ? o.fy : o.fx)});
      }
    }
    sw.write((fs::path(out) / (dir == MfDirection::lateral ? "surface_lateral.csv" : "surface_longitudinal.csv")).string());
  }
}

}  // namespace griplab
