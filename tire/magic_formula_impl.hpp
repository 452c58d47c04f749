// Templates of magic_formula.hpp (included from it): the Magic Formula
// equations on a generic scalar S (double or Eigen::AutoDiffScalar<Plain>).
// Equation numbers: Pacejka, Tire and Vehicle Dynamics, 3rd ed., sec. 4.3.2
// (4.E*). Where the book and MFeval (the reference implementation the tests
// compare with) differ, the choice is noted.
#pragma once

#include <cmath>
#include <type_traits>

#include <Eigen/Core>  // before <unsupported/Eigen/AutoDiff>, which needs it

namespace Eigen {
template <typename DerType>
class AutoDiffScalar;
}  // namespace Eigen

namespace griplab {
namespace mf_detail {

using std::abs;
using std::cos;
using std::exp;
using std::log;
using std::sin;
using std::sqrt;
using std::tan;

// atan for doubles, to full double precision (relative error < 4e-16,
// tests/tire/mf_math_test.cpp) at about half the cost of glibc's: the
// Cephes algorithm (S. L. Moshier, atan.c): reduce to |x| <= 0.66, then a
// rational (4,5) function of x^2. The force functions call it ~25 times.
inline double atan(double x) {
  constexpr double P0 = -8.750608600031904122785e-1, P1 = -1.615753718733365076637e1,
                   P2 = -7.500855792314704667340e1, P3 = -1.228866684490136173410e2,
                   P4 = -6.485021904942025371773e1;
  constexpr double Q0 = 2.485846490142306297962e1, Q1 = 1.650270098316988542046e2,
                   Q2 = 4.328810604912902668951e2, Q3 = 4.853903996359136964868e2,
                   Q4 = 1.945506571482613964425e2;
  constexpr double kMoreBits = 6.123233995736765886130e-17;  // pi/2 - double(pi/2)
  constexpr double kT3P8 = 2.41421356237309504880;           // tan(3 pi / 8)
  const bool neg = x < 0.0;
  double a = neg ? -x : x;
  double y = 0.0, extra = 0.0;
  if (a > kT3P8) {
    y = 1.57079632679489661923;  // pi/2
    extra = kMoreBits;
    a = -1.0 / a;
  } else if (a > 0.66) {
    y = 0.78539816339744830962;  // pi/4
    extra = 0.5 * kMoreBits;
    a = (a - 1.0) / (a + 1.0);
  }
  const double z = a * a;
  const double p = (((P0 * z + P1) * z + P2) * z + P3) * z + P4;
  const double q = ((((z + Q0) * z + Q1) * z + Q2) * z + Q3) * z + Q4;
  const double r = y + (a * (z * p / q) + a + extra);
  return neg ? -r : r;
}

// Eigen's AutoDiffScalar has no atan; d atan(x) = dx / (1 + x^2).
template <typename D>
Eigen::AutoDiffScalar<typename Eigen::internal::remove_all<D>::type::PlainObject> atan(const Eigen::AutoDiffScalar<D>& x) {
  using Plain = typename Eigen::internal::remove_all<D>::type::PlainObject;
  const double v = x.value();
  return Eigen::AutoDiffScalar<Plain>(std::atan(v), Plain(x.derivatives() * (1.0 / (1.0 + v * v))));
}

inline double value_of(double x) { return x; }
template <typename D>
double value_of(const Eigen::AutoDiffScalar<D>& x) {
  return x.value();
}

template <class S>
double sgn(const S& x) {
  return value_of(x) >= 0.0 ? 1.0 : -1.0;
}
template <class S>
S min1(const S& x) {  // curvature factors E <= 1 (4.E14, 4.E24, ...)
  return value_of(x) > 1.0 ? S(1.0) : x;
}
template <class S>
S clamp(const S& x, double lo, double hi) {
  if (!(hi > lo)) return x;  // no range in the file
  if (value_of(x) < lo) return S(lo);
  if (value_of(x) > hi) return S(hi);
  return x;
}
// cos(atan(x)) = 1 / sqrt(1 + x^2), exactly, without two transcendental calls.
template <class S>
S cos_atan(const S& x) {
  return 1.0 / sqrt(1.0 + x * x);
}
// The Magic Formula sine/cosine argument C atan(B x - E (B x - atan(B x))).
template <class S>
S mf_arg(double c, const S& b, const S& e, const S& x) {
  const S bx = b * x;
  return c * atan(S(bx - e * (bx - atan(bx))));
}

constexpr double kEps = 1e-6;  // 4.E6a, MFeval's epsilonx/y/k

// Quantities every force shares (4.E1-4.E8).
template <class S>
struct Common {
  S fz, dfz, dpi, kappa, alpha, gamma, alpha_star, gamma_star, tan_alpha;
  S lmux, lmuy;   // LMUX*, LMUY* (4.E7); LMUX' = LMUX* (MFeval's Amu = 1)
  double lkx, lky, fz0p;
};

template <class S>
struct Fx0Out {
  S fx0, mux, kxk;
};

// Pure longitudinal slip (4.E9-4.E18).
template <class S>
Fx0Out<S> fx0(const TirFile& p, const Common<S>& c) {
  const S& dfz = c.dfz;
  const S& dpi = c.dpi;
  const double Cx = p.PCX1 * p.LCX;                                                        // 4.E11
  const S gx = c.gamma * p.LGAX;
  const S mux = (p.PDX1 + p.PDX2 * dfz) * (1.0 + p.PPX3 * dpi + p.PPX4 * dpi * dpi) *
                (1.0 - p.PDX3 * gx * gx) * c.lmux;                                        // 4.E13
  const S Dx = mux * c.fz;                                                                 // 4.E12
  const S Kxk = c.fz * (p.PKX1 + p.PKX2 * dfz) * exp(S(p.PKX3 * dfz)) *
                (1.0 + p.PPX1 * dpi + p.PPX2 * dpi * dpi) * c.lkx;                        // 4.E15
  const S Bx = Kxk / (Cx * Dx + kEps * sgn(Dx));                                           // 4.E16
  const S SHx = (p.PHX1 + p.PHX2 * dfz) * p.LHX;                                           // 4.E17
  const S SVx = c.fz * (p.PVX1 + p.PVX2 * dfz) * p.LVX * c.lmux;                          // 4.E18
  const S kx = c.kappa + SHx;                                                              // 4.E10
  const S Ex = min1(S((p.PEX1 + p.PEX2 * dfz + p.PEX3 * dfz * dfz) * (1.0 - p.PEX4 * sgn(kx)) * p.LEX));  // 4.E14
  const S fx = Dx * sin(mf_arg(Cx, Bx, Ex, kx)) + SVx;                                     // 4.E9
  return {fx, mux, Kxk};
}

template <class S>
struct Fy0Out {
  S fy0, muy, kya, SHy, SVy, By;
  double Cy;
};

// Pure lateral slip (4.E19-4.E30) at camber measure gs (gamma* or 0).
// MF 5.2 differs in the horizontal shift: PHY3 gamma* instead of the camber
// stiffness term of 4.E27 (MF-Tyre 5.2 equation manual, as MFeval).
template <class S>
Fy0Out<S> fy0(const TirFile& p, const Common<S>& c, const S& gs) {
  const S& dfz = c.dfz;
  const S& dpi = c.dpi;
  const S& fz = c.fz;
  const S Kya = p.PKY1 * c.fz0p * (1.0 + p.PPY1 * dpi) * (1.0 - p.PKY3 * abs(gs)) *
                sin(S(p.PKY4 * atan(S((fz / c.fz0p) / ((p.PKY2 + p.PKY5 * gs * gs) * (1.0 + p.PPY2 * dpi)))))) *
                c.lky;                                                                     // 4.E25
  const S SVyg = fz * (p.PVY3 + p.PVY4 * dfz) * gs * p.LKYC * c.lmuy;                      // 4.E28
  S SHy;
  if (p.is_mf52()) {
    SHy = (p.PHY1 + p.PHY2 * dfz) * p.LHY + p.PHY3 * gs * p.LKYC;
  } else {
    const S Kyg0 = fz * (p.PKY6 + p.PKY7 * dfz) * (1.0 + p.PPY5 * dpi) * p.LKYC;           // 4.E30
    SHy = (p.PHY1 + p.PHY2 * dfz) * p.LHY + (Kyg0 * gs - SVyg) / (Kya + kEps * sgn(Kya));   // 4.E27
  }
  const S SVy = fz * (p.PVY1 + p.PVY2 * dfz) * p.LVY * c.lmuy + SVyg;                      // 4.E29
  const S ay = c.alpha_star + SHy;                                                         // 4.E20
  const double Cy = p.PCY1 * p.LCY;                                                        // 4.E21
  const S muy = (p.PDY1 + p.PDY2 * dfz) * (1.0 + p.PPY3 * dpi + p.PPY4 * dpi * dpi) *
                (1.0 - p.PDY3 * gs * gs) * c.lmuy;                                        // 4.E23
  const S Dy = muy * fz;                                                                   // 4.E22
  const S Ey = min1(S((p.PEY1 + p.PEY2 * dfz) * (1.0 + p.PEY5 * gs * gs - (p.PEY3 + p.PEY4 * gs) * sgn(ay)) * p.LEY));  // 4.E24
  const S By = Kya / (Cy * Dy + kEps * sgn(Dy));                                           // 4.E26
  const S fy = Dy * sin(mf_arg(Cy, By, Ey, ay)) + SVy;                                     // 4.E19
  return {fy, muy, Kya, SHy, SVy, By, Cy};
}

// Gxa (4.E51-4.E57): the reduction of Fx by slip angle.
template <class S>
S gxa(const TirFile& p, const Common<S>& c) {
  if (p.RBX1 == 0.0 && p.RBX3 == 0.0) return S(1.0);  // Bxa = 0: no reduction (exactly 1)
  const double Cxa = p.RCX1;                                                               // 4.E55
  const S Exa = min1(S(p.REX1 + p.REX2 * c.dfz));                                          // 4.E56
  const double SHxa = p.RHX1;                                                              // 4.E57
  const S Bxa = (p.RBX1 + p.RBX3 * c.gamma_star * c.gamma_star) * cos_atan(S(p.RBX2 * c.kappa)) * p.LXAL;  // 4.E54
  const S as = c.alpha_star + SHxa;                                                        // 4.E53
  const S g0 = cos(mf_arg(Cxa, Bxa, Exa, S(SHxa)));                                        // 4.E52
  return cos(mf_arg(Cxa, Bxa, Exa, as)) / g0;                                              // 4.E51
}

// Gyk and SVyk (4.E59-4.E67): the reduction of Fy by slip ratio and the
// kappa-induced side force.
template <class S>
void gyk(const TirFile& p, const Common<S>& c, const S& muy, S* Gyk, S* SVyk) {
  const S& gs = c.gamma_star;
  const S DVyk = muy * c.fz * (p.RVY1 + p.RVY2 * c.dfz + p.RVY3 * gs) * cos_atan(S(p.RVY4 * c.alpha_star));  // 4.E67
  *SVyk = (p.RVY1 == 0.0 && p.RVY2 == 0.0 && p.RVY3 == 0.0)
              ? S(0.0)
              : S(DVyk * sin(S(p.RVY5 * atan(S(p.RVY6 * c.kappa)))) * p.LVYKA);             // 4.E66
  if (p.RBY1 == 0.0 && p.RBY4 == 0.0) {
    *Gyk = S(1.0);  // Byk = 0
    return;
  }
  const S SHyk = p.RHY1 + p.RHY2 * c.dfz;                                                  // 4.E65
  const S Eyk = min1(S(p.REY1 + p.REY2 * c.dfz));                                          // 4.E64
  const double Cyk = p.RCY1;                                                               // 4.E63
  const S Byk = (p.RBY1 + p.RBY4 * gs * gs) * cos_atan(S(p.RBY2 * (c.alpha_star - p.RBY3))) * p.LYKA;  // 4.E62
  const S ks = c.kappa + SHyk;                                                             // 4.E61
  const S g0 = cos(mf_arg(Cyk, Byk, Eyk, SHyk));                                           // 4.E60
  *Gyk = cos(mf_arg(Cyk, Byk, Eyk, ks)) / g0;                                              // 4.E59
}

template <class S>
Common<S> common(const TirFile& p, const MfOptions& opt, const TireInput<S>& in, const RoadScale& road, bool mirror) {
  Common<S> c;
  c.fz = in.fz;
  c.kappa = in.kappa;
  c.alpha = mirror ? S(-in.alpha) : in.alpha;
  c.gamma = mirror ? S(-in.gamma) : in.gamma;
  // Constants made from inputs (x * 0 + v) keep the inputs' derivative size,
  // which Eigen's dynamic-size AutoDiff needs in mixed expressions.
  S pr = in.pressure;
  if (value_of(pr) <= 0.0) pr = S(in.fz * 0.0 + (p.INFLPRES > 0.0 ? p.INFLPRES : p.NOMPRES));
  if (opt.limit_checks) {
    c.kappa = clamp(c.kappa, p.KPUMIN, p.KPUMAX);
    c.alpha = clamp(c.alpha, p.ALPMIN, p.ALPMAX);
    c.gamma = clamp(c.gamma, p.CAMMIN, p.CAMMAX);
    c.fz = clamp(c.fz, 0.0, p.FZMAX);
    pr = clamp(pr, p.PRESMIN, p.PRESMAX);
  }
  c.fz0p = p.FNOMIN * p.LFZO;                                                              // 4.E1
  c.dfz = (c.fz - c.fz0p) / c.fz0p;                                                        // 4.E2a
  c.dpi = p.NOMPRES > 0.0 ? S((pr - p.NOMPRES) / p.NOMPRES) : S(c.fz * 0.0);              // 4.E2b
  c.tan_alpha = tan(c.alpha);
  c.alpha_star = opt.alpha_star_tan ? c.tan_alpha : c.alpha;                               // 4.E3
  c.gamma_star = opt.gamma_star_sin ? S(sin(c.gamma)) : c.gamma;                           // 4.E4
  c.lmux = S(p.LMUX * road.mu);
  c.lmuy = S(p.LMUY * road.mu);
  if (p.LMUV != 0.0) {  // 4.E7: friction decaying with slip speed
    const S vs = abs(in.vx) * sqrt(S(c.kappa * c.kappa + c.tan_alpha * c.tan_alpha));
    const S denom = 1.0 + p.LMUV * vs / p.LONGVL;
    c.lmux = c.lmux / denom;
    c.lmuy = c.lmuy / denom;
  }
  c.lkx = p.LKX * road.stiffness;
  c.lky = p.LKY * road.stiffness;
  return c;
}

}  // namespace mf_detail

template <class S>
TireOutput<S> MagicFormula::eval(const TireInput<S>& in, const RoadScale& road, bool mirror) const {
  using namespace mf_detail;
  const TirFile& p = tir_;
  TireOutput<S> out;
  out.fz = in.fz;
  if (value_of(in.fz) <= 0.0) return out;  // no load, no force

  const Common<S> c = common(p, opt_, in, road, mirror);
  const S& dfz = c.dfz;
  const S& gamma = c.gamma;
  const S& gs = c.gamma_star;

  const Fx0Out<S> x0 = fx0(p, c);
  const Fy0Out<S> y0 = fy0(p, c, gs);
  const S fx = gxa(p, c) * x0.fx0;                                                         // 4.E50
  S Gyk, SVyk;
  gyk(p, c, y0.muy, &Gyk, &SVyk);
  const S fy = Gyk * y0.fy0 + SVyk;                                                        // 4.E58

  // Aligning moment (4.E31-4.E49 pure, 4.E71-4.E78 combined).
  const double R0 = p.UNLOADED_RADIUS;
  const S Kyap = y0.kya + kEps * sgn(y0.kya);                                              // 4.E39
  const S SHf = y0.SHy + y0.SVy / Kyap;                                                    // 4.E38
  const S ar = c.alpha_star + SHf;                                                         // 4.E37
  const S SHt = p.QHZ1 + p.QHZ2 * dfz + (p.QHZ3 + p.QHZ4 * dfz) * gs;                     // 4.E35
  const S at = c.alpha_star + SHt;                                                         // 4.E34
  // Bt and Dt with the camber terms of the MF-Tyre manual (QBZ4 gamma +
  // QBZ5 |gamma|, QDZ3 gamma), as MFeval (Besselink et al. 2010, A58, A60).
  const S Bt = (p.QBZ1 + p.QBZ2 * dfz + p.QBZ3 * dfz * dfz) *
               (1.0 + p.QBZ4 * gamma + p.QBZ5 * abs(gamma) + p.QBZ6 * gamma * gamma) * c.lky / c.lmuy;  // 4.E40
  const double Ct = p.QCZ1;                                                                // 4.E41
  const S Dt = (p.QDZ1 + p.QDZ2 * dfz) * (1.0 - p.PPZ1 * c.dpi) * (1.0 + p.QDZ3 * gamma + p.QDZ4 * gamma * gamma) *
               c.fz * (R0 / p.FNOMIN) * p.LTR;  // 4.E42-43 with Fz0, not Fz0' (TNO, MFeval.jl)
  const S Et = min1(S((p.QEZ1 + p.QEZ2 * dfz + p.QEZ3 * dfz * dfz) *
                      (1.0 + (p.QEZ4 + p.QEZ5 * gs) * (2.0 / 3.14159265358979323846) * atan(S(Bt * Ct * at)))));  // 4.E44
  const S Br = p.QBZ9 * c.lky / c.lmuy + p.QBZ10 * y0.By * y0.Cy;                          // 4.E45
  const S cos_alpha = cos_atan(c.tan_alpha);  // cos(alpha'), |alpha| < pi/2 (4.E6)
  const S Dr = c.fz * R0 *
               ((p.QDZ6 + p.QDZ7 * dfz) * p.LRES +
                ((p.QDZ8 + p.QDZ9 * dfz) * (1.0 + p.PPZ2 * c.dpi) + (p.QDZ10 + p.QDZ11 * dfz) * abs(gs)) * gs * p.LKZC) *
               c.lmuy * (opt_.dr_cos_alpha_star ? S(cos(c.alpha_star)) : cos_alpha);      // 4.E47
  const S k_ratio = x0.kxk / Kyap;
  const S k2 = k_ratio * k_ratio * c.kappa * c.kappa;
  const double tiny = 1e-30;  // keeps d sqrt finite at zero combined slip
  const S tan_ar = tan(ar);
  const S tan_at = tan(at);
  const S ar_eq = atan(sqrt(S(tan_ar * tan_ar + k2 + tiny))) * sgn(ar);                    // 4.E78
  const S at_eq = atan(sqrt(S(tan_at * tan_at + k2 + tiny))) * sgn(at);                    // 4.E77
  const S s = R0 * (p.SSZ1 + p.SSZ2 * (fy / c.fz0p) + (p.SSZ3 + p.SSZ4 * dfz) * gamma) * p.LS;  // 4.E76
  const S Mzr = Dr * cos_atan(S(Br * ar_eq));                                              // 4.E75 (Cr = 1)
  const S t = Dt * cos(mf_arg(Ct, Bt, Et, at_eq)) * cos_alpha;                             // 4.E73
  S mz;
  if (p.is_mf52()) {
    mz = -t * (fy - SVyk) + Mzr + s * fx;  // MF-Tyre 5.2 manual
  } else {
    // Fy' = Gyk Fy0(gamma = 0) (4.E74); at zero camber Fy0(0) is y0 itself
    // (for doubles; AutoDiff needs d/dgamma of the camber-free curve = 0).
    S fy0_g0;
    if (std::is_same<S, double>::value && value_of(gs) == 0.0) {
      fy0_g0 = y0.fy0;
    } else {
      fy0_g0 = fy0(p, c, S(gs * 0.0)).fy0;
    }
    mz = -t * (Gyk * fy0_g0) + Mzr + s * fx;                                              // 4.E71-72
  }

  S mx = S(0.0), my = S(0.0);
  const double Fz0 = p.FNOMIN;
  if (has_mx_ && opt_.moments_xy) {  // TNO MF-Tyre manual / Besselink et al. (49), as MFeval
    const S& fz = c.fz;
    mx = R0 * fz * p.LMX *
             (p.QSX1 * p.LVMX - p.QSX2 * gamma * (1.0 + p.PPMX1 * c.dpi) + p.QSX3 * (fy / Fz0) +
              p.QSX4 * cos(S(p.QSX5 * atan(S((p.QSX6 * fz / Fz0) * (p.QSX6 * fz / Fz0))))) *
                  sin(S(p.QSX7 * gamma + p.QSX8 * atan(S(p.QSX9 * fy / Fz0)))) +
              p.QSX10 * atan(S(p.QSX11 * fz / Fz0)) * gamma) +
         R0 * p.LMX * (fy * (p.QSX13 + p.QSX14 * abs(gamma)) - fz * p.QSX12 * gamma * abs(gamma));
  }
  if (has_my_ && opt_.moments_xy) {
    const S& fz = c.fz;
    const S vr = in.vx / p.LONGVL;
    const S vr2 = vr * vr;
    const S poly = p.QSY1 + p.QSY2 * (fx / Fz0) + p.QSY3 * abs(vr) + p.QSY4 * vr2 * vr2;
    if (p.is_mf52()) {
      my = -R0 * fz * p.LMY * poly;  // MF-Tyre 5.2 manual
    } else {
      const S fzr = fz / Fz0;
      S scale = (p.QSY7 != 0.0) ? S(exp(S(p.QSY7 * log(fzr)))) : S(1.0);
      if (p.QSY8 != 0.0 && p.NOMPRES > 0.0) scale = scale * exp(S(p.QSY8 * log(S(1.0 + c.dpi))));
      my = -R0 * Fz0 * p.LMY * (poly + (p.QSY5 + p.QSY6 * fzr) * gamma * gamma) * scale;  // Besselink (A48)
    }
    // Rolling resistance opposes the rolling direction and vanishes at standstill:
    // linear in vx below VXLOW (MF tools blend it there too).
    const double vxlow = p.VXLOW > 0.0 ? p.VXLOW : 1.0;
    if (abs(value_of(in.vx)) < vxlow) my = my * (in.vx / vxlow);
    else if (value_of(in.vx) < 0.0) my = -my;
  }

  const double m = mirror ? -1.0 : 1.0;
  out.fx = fx;
  out.fy = m * fy;
  out.mz = m * mz;
  out.mx = m * mx;
  out.my = my;
  return out;
}

}  // namespace griplab
