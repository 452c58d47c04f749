// Magic Formula: the non-template parts (see magic_formula.hpp).
#include "tire/magic_formula.hpp"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <utility>

namespace griplab {

double stiffness_for_mu(double mu) { return mu > 0.0 ? std::sqrt(mu) : 0.0; }

namespace {

bool any_present(const TirFile& t, std::initializer_list<const char*> keys) {
  for (const char* k : keys)
    if (t.has(k) && t.get(k) != 0.0) return true;
  return false;
}

// Golden-section search for the maximum of f on [a, b] (f unimodal there).
template <class F>
std::pair<double, double> golden_max(F f, double a, double b) {
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = b - g * (b - a), x2 = a + g * (b - a);
  double f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < 80 && b - a > 1e-12; ++i) {
    if (f1 < f2) {
      a = x1;
      x1 = x2;
      f1 = f2;
      x2 = a + g * (b - a);
      f2 = f(x2);
    } else {
      b = x2;
      x2 = x1;
      f2 = f1;
      x1 = b - g * (b - a);
      f1 = f(x1);
    }
  }
  const double x = 0.5 * (a + b);
  return {x, f(x)};
}

// Scan [lo, hi] for the largest f, then refine between the neighbours.
template <class F>
MagicFormula::Peak scan_peak(F f, double lo, double hi) {
  constexpr int n = 400;
  int best = 0;
  double fbest = f(lo);
  for (int i = 1; i <= n; ++i) {
    const double v = f(lo + (hi - lo) * i / n);
    if (v > fbest) {
      fbest = v;
      best = i;
    }
  }
  const double a = lo + (hi - lo) * std::max(best - 1, 0) / n;
  const double b = lo + (hi - lo) * std::min(best + 1, n) / n;
  const auto [x, fx] = golden_max(f, a, b);
  MagicFormula::Peak p;
  if (fx >= fbest) {
    p.slip = x;
    p.force = fx;
  } else {
    p.slip = lo + (hi - lo) * best / n;
    p.force = fbest;
  }
  return p;
}

}  // namespace

MagicFormula::MagicFormula(TirFile tir, MfOptions opt) : tir_(std::move(tir)), opt_(opt) {
  has_mx_ = any_present(tir_, {"QSX1", "QSX2", "QSX3", "QSX4", "QSX10", "QSX12", "QSX13", "QSX14"});
  has_my_ = any_present(tir_, {"QSY1", "QSY2", "QSY3", "QSY4", "QSY5", "QSY6"});
}

TireOutput<double> MagicFormula::eval_d(double fz, double kappa, double alpha, double gamma, double vx,
                                        const RoadScale& road, bool mirror) const {
  TireInput<double> in;
  in.fz = fz;
  in.kappa = kappa;
  in.alpha = alpha;
  in.gamma = gamma;
  in.vx = vx;
  return eval(in, road, mirror);
}

MagicFormula::Characteristics MagicFormula::characteristics(double fz, double gamma, double pressure,
                                                            const RoadScale& road) const {
  Characteristics ch;
  if (fz <= 0.0) return ch;
  TireInput<double> in;
  in.fz = fz;
  in.gamma = gamma;
  in.pressure = pressure;
  in.vx = tir_.LONGVL;
  const auto c = mf_detail::common(tir_, opt_, in, road, false);
  const auto x0 = mf_detail::fx0(tir_, c);
  const auto y0 = mf_detail::fy0(tir_, c, c.gamma_star);
  ch.kxk = x0.kxk;
  ch.mux = x0.mux;
  ch.kya = y0.kya;
  ch.muy = y0.muy;
  return ch;
}

double MagicFormula::kxk(double fz, const RoadScale& road) const { return characteristics(fz, 0.0, 0.0, road).kxk; }
double MagicFormula::kya(double fz, const RoadScale& road) const { return characteristics(fz, 0.0, 0.0, road).kya; }

MagicFormula::Peak MagicFormula::peak_fx(double fz, const RoadScale& road) const {
  if (fz <= 0.0) return {};
  const double vx = tir_.LONGVL;
  // Braking side: the most negative Fx for kappa in [-1, 0]; search in s = -kappa.
  auto f = [&](double s) { return -eval_d(fz, -s, 0.0, 0.0, vx, road).fx; };
  return scan_peak(f, 0.0, 1.0);
}

MagicFormula::Peak MagicFormula::peak_fy(double fz, const RoadScale& road) const {
  if (fz <= 0.0) return {};
  const double vx = tir_.LONGVL;
  // alpha > 0 gives Fy < 0 (ISO-W): the largest -Fy for alpha in [0, 1] rad.
  auto f = [&](double a) { return -eval_d(fz, 0.0, a, 0.0, vx, road).fy; };
  return scan_peak(f, 0.0, 1.0);
}

double MagicFormula::fz_nominal() const { return tir_.FNOMIN * tir_.LFZO; }
double MagicFormula::unloaded_radius() const { return tir_.UNLOADED_RADIUS; }
double MagicFormula::longvl() const { return tir_.LONGVL; }
double MagicFormula::vertical_stiffness() const { return tir_.VERTICAL_STIFFNESS; }
double MagicFormula::vertical_damping() const { return tir_.VERTICAL_DAMPING; }

double MagicFormula::effective_rolling_radius(double fz, double omega) const {
  const TirFile& p = tir_;
  const double R0 = p.UNLOADED_RADIUS;
  fz = std::max(fz, 0.0);
  const double pr = p.INFLPRES > 0.0 ? p.INFLPRES : p.NOMPRES;
  const double dpi = p.NOMPRES > 0.0 ? (pr - p.NOMPRES) / p.NOMPRES : 0.0;
  const double Cz = p.VERTICAL_STIFFNESS * (1.0 + p.PFZ1 * dpi);
  if (!(Cz > 0.0)) return R0;
  if (p.has("BREFF") || p.has("DREFF") || p.has("FREFF")) {
    const double w = omega * R0 / p.LONGVL;
    const double Romega = R0 * (p.Q_RE0 + p.Q_V1 * w * w);  // free radius growing with speed
    const double Fz0 = p.FNOMIN;
    return Romega - (Fz0 / Cz) * (p.DREFF * std::atan(p.BREFF * fz / Fz0) + p.FREFF * fz / Fz0);
  }
  return R0 - fz / Cz / 3.0;
}

double MagicFormula::relaxation_length_x(double fz) const {
  const TirFile& p = tir_;
  if (fz <= 0.0) return 0.0;
  const double fz0p = p.FNOMIN * p.LFZO;
  const double dfz = (fz - fz0p) / fz0p;
  if (p.PTX1 != 0.0)  // MF-Tyre 5.2 manual
    return (p.PTX1 + p.PTX2 * dfz) * std::exp(-p.PTX3 * dfz) * p.LSGKP * p.UNLOADED_RADIUS * fz / p.FNOMIN;
  if (p.LONGITUDINAL_STIFFNESS > 0.0) {  // sigma = Kxk / Cx (Besselink et al. 2010, 17-19)
    const double Cx = p.LONGITUDINAL_STIFFNESS * (1.0 + p.PCFX1 * dfz + p.PCFX2 * dfz * dfz);
    return std::abs(kxk(fz) / Cx);
  }
  return 0.5 * p.UNLOADED_RADIUS;
}

double MagicFormula::relaxation_length_y(double fz) const {
  const TirFile& p = tir_;
  if (fz <= 0.0) return 0.0;
  const double fz0p = p.FNOMIN * p.LFZO;
  const double dfz = (fz - fz0p) / fz0p;
  if (p.PTY1 != 0.0 && p.PTY2 != 0.0)  // MF-Tyre 5.2 manual
    return p.PTY1 * std::sin(2.0 * std::atan(fz / (p.PTY2 * fz0p))) * p.UNLOADED_RADIUS * p.LFZO * p.LSGAL;
  if (p.LATERAL_STIFFNESS > 0.0) {
    const double Cy = p.LATERAL_STIFFNESS * (1.0 + p.PCFY1 * dfz + p.PCFY2 * dfz * dfz);
    return std::abs(kya(fz) / Cy);
  }
  return 0.5 * p.UNLOADED_RADIUS;
}

}  // namespace griplab
