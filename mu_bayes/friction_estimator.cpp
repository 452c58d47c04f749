// Bayesian road-friction identification (Ray, ACC 1995; Automatica 33(10)
// 1997). See friction_estimator.hpp for the equations and README.md,
// "Bayesian road-friction identification", for the reasoning behind each term.
#include "mu_bayes/friction_estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>

#include "common/error.hpp"

// The run-time dispatched AVX2 versions of the per-step loops (x86-64 with
// GCC or Clang: function-level target attributes, no -march).
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define GRIPLAB_MU_AVX2 1
#else
#define GRIPLAB_MU_AVX2 0
#endif

namespace griplab {

namespace {

int hypothesis_count(const FrictionParams& p) {
  return static_cast<int>(std::floor((p.mu_max - p.mu_min) / p.mu_step + 1e-9)) + 1;
}

// exp(x) for x <= 0 in float, branch-free so that the loop over hypotheses
// vectorises: 2^t = 2^k 2^f, f in [0, 1), 2^f = sqrt(2) 2^(f - 1/2) by its
// Taylor series to degree 6 (relative error < 2e-7). Deterministic.
inline float exp_nonpositive(float x) {
  x = x > -87.0f ? x : -87.0f;
  const float t = x * 1.44269504f;                     // log2(e)
  const int k = static_cast<int>(t + 128.0f) - 128;   // floor(t), t > -128
  const float g = (t - static_cast<float>(k)) - 0.5f;  // in [-1/2, 1/2)
  const float y = g * 0.69314718f;
  const float e2f = 1.41421356f *
      (1.0f + y * (1.0f + y * (0.5f + y * (1.0f / 6 + y * (1.0f / 24 + y * (1.0f / 120 + y * (1.0f / 720)))))));
  const std::int32_t bits = (k + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return e2f * scale;
}

#if GRIPLAB_MU_AVX2
// exp_nonpositive in every lane of a float vector F (int vector I of the
// same length), in place: the same operations on each lane.
template <class F, class I>
__attribute__((always_inline)) inline void exp_nonpositive_lanes(F* xp) {
  F x = *xp;
  x = x > -87.0f ? x : F{} - 87.0f;
  const F t = x * 1.44269504f;
  const I k = __builtin_convertvector(t + 128.0f, I) - 128;
  const F g = (t - __builtin_convertvector(k, F)) - 0.5f;
  const F y = g * 0.69314718f;
  const F e2f = 1.41421356f *
      (1.0f + y * (1.0f + y * (0.5f + y * (1.0f / 6 + y * (1.0f / 24 + y * (1.0f / 120 + y * (1.0f / 720)))))));
  const I bits = (k + 127) << 23;
  F scale;
  std::memcpy(&scale, &bits, sizeof scale);
  *xp = e2f * scale;
}
#endif

// ln(v) for normal v > 0 in float, branch-free so that the loop over
// hypotheses vectorises: v = 2^e m, m in [1, 2), ln m = 2 atanh(s),
// s = (m - 1)/(m + 1) in [0, 1/3], to s^13 (error < 2e-8).
inline float log_positive(float v) {
  std::int32_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  const std::int32_t e = ((bits >> 23) & 0xff) - 127;
  const std::int32_t mb = (bits & 0x007fffff) | 0x3f800000;
  float m;
  std::memcpy(&m, &mb, sizeof m);
  const float s = (m - 1.0f) / (m + 1.0f), s2 = s * s;
  const float lm = 2.0f * s *
      (1.0f + s2 * (1.0f / 3 + s2 * (1.0f / 5 + s2 * (1.0f / 7 + s2 * (1.0f / 9 + s2 * (1.0f / 11 + s2 * (1.0f / 13)))))));
  return static_cast<float>(e) * 0.69314718f + lm;
}

double finite_or(double x, double def) { return std::isfinite(x) ? x : def; }

}  // namespace

// ---------------------------------------------------------------------------
// Parameters

void validate_friction_params(const FrictionParams& p) {
  auto bad = [](const char* key, const std::string& what) { throw_input_error("", std::string("friction.") + key, what); };
  if (!(p.mu_min > 0.0)) bad("mu_min", "expected a friction factor > 0");
  if (!(p.mu_max > p.mu_min)) bad("mu_max", "expected a friction factor > mu_min");
  if (!(p.mu_step > 0.0)) bad("mu_step", "expected a step > 0");
  const int n = hypothesis_count(p);
  if (n < 3 || n > kMaxFrictionHypotheses)
    bad("mu_step", "expected between 3 and " + std::to_string(kMaxFrictionHypotheses) +
                       " hypotheses from mu_min to mu_max, got " + std::to_string(n));
  if (!(p.memory_s >= 0.0)) bad("memory_s", "expected a time >= 0 (0: no forgetting)");
  if (!(p.correlation_time_s > 0.0)) bad("correlation_time_s", "expected a time > 0");
  if (!(p.transition_rate_hz >= 0.0)) bad("transition_rate_hz", "expected a rate >= 0");
  if (!(p.model_error_rel >= 0.0)) bad("model_error_rel", "expected a fraction >= 0");
  if (!(p.stiffness_error_rel >= 0.0)) bad("stiffness_error_rel", "expected a fraction >= 0");
  if (!(p.force_sigma_floor_n > 0.0)) bad("force_sigma_floor_n", "expected a force > 0");
  if (!(p.offset_error_rel >= 0.0)) bad("offset_error_rel", "expected a fraction >= 0");
  if (!(p.min_load_n >= 0.0)) bad("min_load_n", "expected a force >= 0");
  if (!(p.min_speed_mps >= 0.0 && p.min_speed_mps < 100.0)) bad("min_speed_mps", "expected a speed in [0, 100) m/s (0: no gate)");
  if (!(p.confident_width > 0.0)) bad("confident_width", "expected a width > 0");
  if (!(p.min_excitation >= 0.0)) bad("min_excitation", "expected nats >= 0");
  if (!(p.lower_bound_loss >= 0.0 && p.lower_bound_loss < 1.0)) bad("lower_bound_loss", "expected a fraction in [0, 1)");
  if (!(p.track_mismatch_prob > 0.0 && p.track_mismatch_prob <= 1.0))
    bad("track_mismatch_prob", "expected a probability in (0, 1] (1: rear wheels use only their own evidence)");
  if (!(p.wheelbase_m >= 0.0 && p.wheelbase_m < 100.0)) bad("wheelbase_m", "expected a length in [0, 100) m (0: no delay)");
}

void parse_friction_keys(JsonObject& j, FrictionParams* p) {
  p->mu_min = j.positive_or("mu_min", p->mu_min);
  p->mu_max = j.positive_or("mu_max", p->mu_max);
  p->mu_step = j.positive_or("mu_step", p->mu_step);
  p->memory_s = j.nonnegative_or("memory_s", p->memory_s);
  p->correlation_time_s = j.positive_or("correlation_time_s", p->correlation_time_s);
  p->transition_rate_hz = j.nonnegative_or("transition_rate_hz", p->transition_rate_hz);
  p->model_error_rel = j.nonnegative_or("model_error_rel", p->model_error_rel);
  p->stiffness_error_rel = j.nonnegative_or("stiffness_error_rel", p->stiffness_error_rel);
  p->force_sigma_floor_n = j.positive_or("force_sigma_floor_n", p->force_sigma_floor_n);
  p->offset_error_rel = j.nonnegative_or("offset_error_rel", p->offset_error_rel);
  p->min_load_n = j.nonnegative_or("min_load_n", p->min_load_n);
  p->min_speed_mps = j.nonnegative_or("min_speed_mps", p->min_speed_mps);
  p->use_longitudinal = j.boolean_or("use_longitudinal", p->use_longitudinal);
  p->use_lateral = j.boolean_or("use_lateral", p->use_lateral);
  p->pool_locked_wheels = j.boolean_or("pool_locked_wheels", p->pool_locked_wheels);
  p->slip_sign_gate = j.boolean_or("slip_sign_gate", p->slip_sign_gate);
  p->confident_width = j.positive_or("confident_width", p->confident_width);
  p->min_excitation = j.nonnegative_or("min_excitation", p->min_excitation);
  p->lower_bound_loss = j.nonnegative_or("lower_bound_loss", p->lower_bound_loss);
  p->track_mismatch_prob = j.positive_or("track_mismatch_prob", p->track_mismatch_prob);
  p->wheelbase_m = j.nonnegative_or("wheelbase_m", p->wheelbase_m);
  j.finish();
  try {
    validate_friction_params(*p);
  } catch (const InputError& e) {
    throw InputError(format_location(j.file(), "", e.what()));
  }
}

// ---------------------------------------------------------------------------
// Nominal model from the Magic Formula

NominalModel nominal_from_magic_formula(const MagicFormula& tire) {
  NominalModel m;
  m.fz_nominal = tire.fz_nominal();
  m.tyreside_left = tire.file().tyreside_left;
  const double vx = tire.longvl() > 1.0 ? tire.longvl() : 16.7;
  const MagicFormula* t = &tire;  // the functions are used only while the bank is built
  m.fx0 = [t, vx](double mu, double fz, double kappa) {
    return t->eval_d(fz, kappa, 0.0, 0.0, vx, road_for_mu(mu)).fx;
  };
  m.fy0 = [t, vx](double mu, double fz, double alpha, bool mirror) {
    return t->eval_d(fz, 0.0, alpha, 0.0, vx, road_for_mu(mu), mirror).fy;
  };
  // Weights at |slip| >= 0.01 so that the ratio is well defined near zero
  // slip (the weights depend weakly and evenly on the slip they divide by).
  m.gxa = [t, vx](double fz, double kappa, double alpha) {
    const double k = kappa >= 0.0 ? std::max(kappa, 0.01) : std::min(kappa, -0.01);
    const double f0 = t->eval_d(fz, k, 0.0, 0.0, vx).fx;
    const double f = t->eval_d(fz, k, alpha, 0.0, vx).fx;
    return std::abs(f0) > 1e-6 * fz ? std::clamp(f / f0, 0.0, 1.5) : 1.0;
  };
  m.gyk = [t, vx](double fz, double kappa, double alpha) {
    const double a = alpha >= 0.0 ? std::max(alpha, 0.01) : std::min(alpha, -0.01);
    const double f0 = t->eval_d(fz, 0.0, a, 0.0, vx).fy;
    const double f = t->eval_d(fz, kappa, a, 0.0, vx).fy;
    return std::abs(f0) > 1e-6 * fz ? std::clamp(f / f0, 0.0, 1.5) : 1.0;
  };
  m.peak_fx = [t](double mu, double fz) { return t->peak_fx(fz, road_for_mu(mu)); };
  m.peak_fy = [t](double mu, double fz) { return t->peak_fy(fz, road_for_mu(mu)); };
  return m;
}

// ---------------------------------------------------------------------------
// Hypothesis bank

void HypothesisBank::Axis::locate(double s, int* i, double* t) const {
  const double u = s / (std::abs(s) + s0);
  double pos = (std::clamp(u, -umax, umax) + umax) / du;
  int k = static_cast<int>(pos);
  k = std::clamp(k, 0, kSlips - 2);
  *i = k;
  *t = std::clamp(pos - k, 0.0, 1.0);
}

void HypothesisBank::locate_load(double fz, int* l, double* t) const {
  double pos = std::max(0.0, (fz - fz0_) / dfz_);
  int k = std::min(static_cast<int>(pos), kLoads - 2);
  *l = k;
  *t = std::clamp(pos - k, 0.0, 1.0);
}

HypothesisBank::HypothesisBank(const NominalModel& model, const FrictionParams& p) {
  validate_friction_params(p);
  n_ = hypothesis_count(p);
  stride_ = (n_ + 7) / 8 * 8;
  step_ = p.mu_step;
  for (int h = 0; h < n_; ++h) mu_[h] = p.mu_min + h * p.mu_step;

  const double fnom = model.fz_nominal > 0.0 ? model.fz_nominal : 4000.0;
  fz0_ = 0.1 * fnom;
  dfz_ = (2.5 * fnom - fz0_) / (kLoads - 1);

  auto make_axis = [](double smax, double s0) {
    Axis a;
    a.s0 = s0;
    a.umax = smax / (smax + s0);
    a.du = 2.0 * a.umax / (kSlips - 1);
    for (int i = 0; i < kSlips; ++i) {
      const double u = -a.umax + i * a.du;
      a.node[i] = s0 * u / (1.0 - std::abs(u));
    }
    return a;
  };
  kx_ = make_axis(kKappaMax, kKappa0);
  ay_ = make_axis(kAlphaMax, kAlpha0);

  const std::size_t plane = static_cast<std::size_t>(kSlips) * stride_;
  fx_.assign(kLoads * plane, 0.0f);
  for (auto& t : fy_) t.assign(kLoads * plane, 0.0f);
  pfx_.assign(kLoads * stride_, 0.0f);
  pkx_ = pfx_;
  pfy_ = pfx_;
  pay_ = pfx_;
  for (int l = 0; l < kLoads; ++l) {
    const double fz = fz0_ + l * dfz_;
    for (int h = 0; h < n_; ++h) {
      const double mu = mu_[h];
      for (int i = 0; i < kSlips; ++i) {
        const std::size_t at = l * plane + static_cast<std::size_t>(i) * stride_ + h;
        fx_[at] = static_cast<float>(model.fx0(mu, fz, kx_.node[i]) / fz);
        // Left wheels use the file's curve when the file is a left tire, right
        // wheels its mirror image (and the other way round).
        fy_[0][at] = static_cast<float>(model.fy0(mu, fz, ay_.node[i], !model.tyreside_left) / fz);
        fy_[1][at] = static_cast<float>(model.fy0(mu, fz, ay_.node[i], model.tyreside_left) / fz);
      }
      const auto px = model.peak_fx(mu, fz);
      const auto py = model.peak_fy(mu, fz);
      pfx_[l * stride_ + h] = static_cast<float>(px.force / fz);
      pkx_[l * stride_ + h] = static_cast<float>(px.slip);
      pfy_[l * stride_ + h] = static_cast<float>(py.force / fz);
      pay_[l * stride_ + h] = static_cast<float>(py.slip);
    }
  }
  gxa_.assign(kSlips * kSlips, 1.0f);
  gyk_.assign(kSlips * kSlips, 1.0f);
  if (model.gxa && model.gyk) {
    for (int i = 0; i < kSlips; ++i)
      for (int j = 0; j < kSlips; ++j) {
        gxa_[i * kSlips + j] = static_cast<float>(model.gxa(fnom, kx_.node[i], ay_.node[j]));
        gyk_[i * kSlips + j] = static_cast<float>(model.gyk(fnom, kx_.node[i], ay_.node[j]));
      }
  }
}

HypothesisBank::Cell HypothesisBank::load_cell(double fz) const {
  Cell c;
  locate_load(fz, &c.i, &c.t);
  return c;
}

HypothesisBank::Cell HypothesisBank::kappa_cell(double kappa) const {
  Cell c;
  kx_.locate(kappa, &c.i, &c.t);
  return c;
}

HypothesisBank::Cell HypothesisBank::alpha_cell(double alpha) const {
  Cell c;
  ay_.locate(alpha, &c.i, &c.t);
  return c;
}

HypothesisBank::Rows HypothesisBank::rows(const std::vector<float>& tab, const Axis& ax, Cell load,
                                          Cell slip) const {
  const std::size_t plane = static_cast<std::size_t>(kSlips) * stride_;
  Rows r;
  r.a0 = tab.data() + load.i * plane + static_cast<std::size_t>(slip.i) * stride_;  // load l, slip i
  r.a1 = r.a0 + stride_;                                                              // load l, slip i+1
  r.b0 = r.a0 + plane;                                                                // load l+1
  r.b1 = r.b0 + stride_;
  r.wl1 = static_cast<float>(load.t);
  r.wl0 = 1.0f - r.wl1;
  r.ws1 = static_cast<float>(slip.t);
  r.ws0 = 1.0f - r.ws1;
  r.inv_ds = static_cast<float>(1.0 / (ax.node[slip.i + 1] - ax.node[slip.i]));
  return r;
}

HypothesisBank::Rows HypothesisBank::fx_rows(Cell load, Cell kappa) const { return rows(fx_, kx_, load, kappa); }

HypothesisBank::Rows HypothesisBank::fy_rows(int side, Cell load, Cell alpha) const {
  return rows(fy_[side != 0 ? 1 : 0], ay_, load, alpha);
}

void HypothesisBank::row(const std::vector<float>& tab, const Axis& ax, double fz, double s, float* f,
                         float* dfds) const {
  Cell load, slip;
  locate_load(fz, &load.i, &load.t);
  ax.locate(s, &slip.i, &slip.t);
  const Rows r = rows(tab, ax, load, slip);
  for (int h = 0; h < stride_; ++h) {
    const float lo = r.ws0 * r.a0[h] + r.ws1 * r.a1[h];
    const float hi = r.ws0 * r.b0[h] + r.ws1 * r.b1[h];
    f[h] = r.wl0 * lo + r.wl1 * hi;
    dfds[h] = (r.wl0 * (r.a1[h] - r.a0[h]) + r.wl1 * (r.b1[h] - r.b0[h])) * r.inv_ds;
  }
}

void HypothesisBank::fx_row(double fz, double kappa, float* f, float* dfds) const {
  row(fx_, kx_, fz, kappa, f, dfds);
}

void HypothesisBank::fy_row(int side, double fz, double alpha, float* f, float* dfds) const {
  row(fy_[side != 0 ? 1 : 0], ay_, fz, alpha, f, dfds);
}

double HypothesisBank::weight(const std::vector<float>& tab, Cell kappa, Cell alpha) {
  const double ti = kappa.t, tj = alpha.t;
  const float* g = tab.data() + kappa.i * kSlips + alpha.i;
  return (1 - ti) * ((1 - tj) * g[0] + tj * g[1]) + ti * ((1 - tj) * g[kSlips] + tj * g[kSlips + 1]);
}

double HypothesisBank::gxa(Cell kappa, Cell alpha) const { return weight(gxa_, kappa, alpha); }
double HypothesisBank::gyk(Cell kappa, Cell alpha) const { return weight(gyk_, kappa, alpha); }
double HypothesisBank::gxa(double kappa, double alpha) const { return gxa(kappa_cell(kappa), alpha_cell(alpha)); }
double HypothesisBank::gyk(double kappa, double alpha) const { return gyk(kappa_cell(kappa), alpha_cell(alpha)); }

namespace {

// Bilinear in (load, hypothesis) of a [load][h] peak table.
struct PeakCell {
  std::size_t at = 0;  // l * stride + h
  double tl = 0.0, th = 0.0;
  int stride = 0;
  double operator()(const std::vector<float>& t) const {
    const float* a = t.data() + at;
    const float* b = a + stride;
    return (1 - tl) * ((1 - th) * a[0] + th * a[1]) + tl * ((1 - th) * b[0] + th * b[1]);
  }
};

}  // namespace

HypothesisBank::Peaks HypothesisBank::peaks(double mu, double fz) const {
  int l;
  double tl;
  locate_load(fz, &l, &tl);
  const double pos = std::clamp((mu - mu_[0]) / step_, 0.0, static_cast<double>(n_ - 1));
  const int h = std::min(static_cast<int>(pos), n_ - 2);
  PeakCell c;
  c.at = static_cast<std::size_t>(l) * stride_ + h;
  c.tl = tl;
  c.th = pos - h;
  c.stride = stride_;
  const double load = std::max(fz, 0.0);
  Peaks r;
  r.fx = MagicFormula::Peak{load * c(pfx_), c(pkx_)};
  r.fy = MagicFormula::Peak{load * c(pfy_), c(pay_)};
  return r;
}

MagicFormula::Peak HypothesisBank::peak_fx(double mu, double fz) const { return peaks(mu, fz).fx; }
MagicFormula::Peak HypothesisBank::peak_fy(double mu, double fz) const { return peaks(mu, fz).fy; }

// ---------------------------------------------------------------------------
// Estimator

FrictionEstimator::FrictionEstimator(const MagicFormula& nominal_tire, const FrictionParams& p)
    : FrictionEstimator(std::make_shared<const HypothesisBank>(nominal_from_magic_formula(nominal_tire), p), p) {}

FrictionEstimator::FrictionEstimator(std::shared_ptr<const HypothesisBank> bank, const FrictionParams& p)
    : bank_(std::move(bank)), params_(p) {
  validate_friction_params(p);
  if (!bank_ || bank_->size() != hypothesis_count(p) || std::abs(bank_->mu(0) - p.mu_min) > 1e-12 ||
      std::abs(bank_->mu_step() - p.mu_step) > 1e-12)
    throw InputError("friction: the hypothesis bank was built for another mu grid");
  hist_p_.assign(static_cast<std::size_t>(kTrackHistory) * 2 * kMaxFrictionHypotheses, 0.0f);
  avx2_ = avx2_available();
  reset();
}

bool FrictionEstimator::avx2_available() {
#if GRIPLAB_MU_AVX2
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
#else
  return false;
#endif
}

namespace {

// Mean, MAP (refined by a parabola through the log posterior lp[h * lp_stride],
// or log p when lp is null, at the neighbours) and the 5 % / 95 % quantiles
// of the piecewise-uniform density (each hypothesis owns a bin of width
// mu_step centred on it), in one pass. FrictionEstimator::update computes
// the same numbers for the four own posteriors at once (summary_step,
// summary_finish).
template <class Summary>
Summary summarize(const HypothesisBank& bank, const double* p, const double* lp, int lp_stride) {
  const int n = bank.size();
  const double step = bank.mu_step();
  constexpr double kLo = 0.05, kHi = 0.95;
  Summary r;
  int hmax = 0, hlo = -1, hhi = -1;
  double pmax = p[0], c = 0.0, clo = 0.0, chi = 0.0;  // c: the mass below h
  for (int h = 0; h < n; ++h) {
    const double ph = p[h];
    r.mean += ph * bank.mu(h);
    if (ph > pmax) {
      pmax = ph;
      hmax = h;
    }
    const double cn = c + ph;
    if (hlo < 0 && cn >= kLo) {
      hlo = h;
      clo = c;
    }
    if (hhi < 0 && cn >= kHi) {
      hhi = h;
      chi = c;
    }
    c = cn;
  }
  r.map = bank.mu(hmax);
  if (hmax > 0 && hmax < n - 1) {
    // lp == nullptr: the log posterior is taken here, at the three points only.
    auto lg = [&](int h) { return lp ? lp[h * lp_stride] : std::log(std::max(p[h], 1e-300)); };
    const double a = lg(hmax - 1), b = lg(hmax), cc = lg(hmax + 1);
    const double den = a - 2.0 * b + cc;
    if (den < 0.0) r.map += std::clamp(0.5 * (a - cc) / den, -0.5, 0.5) * step;
  }
  // The quantile q lies in the bin of the first h whose cumulative mass
  // reaches it (the top edge when rounding leaves the total below q).
  auto quantile = [&](int h, double below, double q) {
    return h < 0 ? bank.mu(n - 1) + 0.5 * step
                 : bank.mu(h) - 0.5 * step + step * (q - below) / std::max(p[h], 1e-300);
  };
  r.lo = quantile(hlo, clo, kLo);
  r.hi = quantile(hhi, chi, kHi);
  return r;
}

// Two wheels' doubles side by side (the GCC / Clang vector extension: the
// same IEEE operation in each lane; SSE2 on x86-64, scalar code elsewhere;
// no FMA contraction without -march, so each lane is the scalar result).
typedef double Lanes2 __attribute__((vector_size(16)));
inline Lanes2 load2(const double* p) {
  Lanes2 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store2(double* p, Lanes2 v) { std::memcpy(p, &v, sizeof v); }
inline Lanes2 splat2(double x) { return Lanes2{x, x}; }
// std::max(a, b) per lane: (a < b) ? b : a.
inline Lanes2 max2(Lanes2 a, Lanes2 b) { return a < b ? b : a; }

// summarize() of four posteriors at once, one hypothesis at a time
// (start(p[0]), then step(p[h]) for h = 0 .. n-1, then finish()): the same
// operations in the same order per wheel, with selects, so that the
// four wheels' chains run side by side. Indices are kept as doubles (exact)
// so that every lane is a double.
struct SummaryLanes {
  static constexpr double kLo = 0.05, kHi = 0.95;
  PerWheel<double> mean{}, pmax{}, hmax{}, c{}, hlo{-1.0, -1.0, -1.0, -1.0}, clo{}, hhi{-1.0, -1.0, -1.0, -1.0}, chi{};

  void start(const PerWheel<double>& p0) { pmax = p0; }
  void step(const PerWheel<double>& p, double mu_h, double hd) {
    for (int w = 0; w < kNumWheels; ++w) {
      const double ph = p[w];
      mean[w] += ph * mu_h;
      const bool up = ph > pmax[w];
      pmax[w] = up ? ph : pmax[w];
      hmax[w] = up ? hd : hmax[w];
      const double cn = c[w] + ph;
      const bool lo = hlo[w] < 0.0 && cn >= kLo;
      hlo[w] = lo ? hd : hlo[w];
      clo[w] = lo ? c[w] : clo[w];
      const bool hi = hhi[w] < 0.0 && cn >= kHi;
      hhi[w] = hi ? hd : hhi[w];
      chi[w] = hi ? c[w] : chi[w];
      c[w] = cn;
    }
  }
  template <class Summary>
  Summary finish(const HypothesisBank& bank, int w, const double* p, const double* lp, int lp_stride) const {
    const int n = bank.size();
    const double step = bank.mu_step();
    Summary r;
    r.mean = mean[w];
    const int hm = static_cast<int>(hmax[w]);
    r.map = bank.mu(hm);
    if (hm > 0 && hm < n - 1) {
      // lp == nullptr: the log posterior is taken here, at the three points only.
      auto lg = [&](int h) { return lp ? lp[h * lp_stride] : std::log(std::max(p[h], 1e-300)); };
      const double a = lg(hm - 1), b = lg(hm), cc = lg(hm + 1);
      const double den = a - 2.0 * b + cc;
      if (den < 0.0) r.map += std::clamp(0.5 * (a - cc) / den, -0.5, 0.5) * step;
    }
    auto quantile = [&](double hq, double below, double q) {
      const int h = static_cast<int>(hq);
      return h < 0 ? bank.mu(n - 1) + 0.5 * step
                   : bank.mu(h) - 0.5 * step + step * (q - below) / std::max(p[h], 1e-300);
    };
    r.lo = quantile(hlo[w], clo[w], kLo);
    r.hi = quantile(hhi[w], chi[w], kHi);
    return r;
  }
};


// FrictionEstimator::report_posterior's same-track mixture for both rear
// wheels at once (one per lane), with the running sums of their summaries
// (summarize() with lp == nullptr; SummaryLanes' entries kRL and kRR):
// per rear the same operations in the same order as report_posterior and
// then summarize. p: own posteriors, pf: the fronts' kept ones, q: out.
// (Inlined into mix_rears and, compiled for AVX2 with its one-instruction
// selects, mix_rears_avx2.)
__attribute__((always_inline)) inline SummaryLanes mix_rears_body(const HypothesisBank& bank, const double* pl,
                                                                 const double* pr, const float* fl, const float* fr,
                                                                 double e, double floor_p, double* ql, double* qr) {
  const int n = bank.size();
  if (n < 1) __builtin_unreachable();  // validate_friction_params: at least 3 hypotheses
  const Lanes2 keep = splat2(1.0 - e), u = splat2(e / n), fp = splat2(floor_p);
  alignas(16) std::array<Lanes2, kMaxFrictionHypotheses> q;
  Lanes2 s = splat2(0.0);
  for (int h = 0; h < n; ++h) {
    const Lanes2 p = {pl[h], pr[h]}, f = {static_cast<double>(fl[h]), static_cast<double>(fr[h])};
    q[h] = p * (keep * f + u);
    s += q[h];
  }
  const Lanes2 inv_s = 1.0 / s;
  Lanes2 s2 = splat2(0.0);
  for (int h = 0; h < n; ++h) {
    const Lanes2 v = q[h] * inv_s;
    q[h] = v < fp ? fp : v;  // std::max(v, floor_p)
    s2 += q[h];
  }
  const Lanes2 inv_s2 = 1.0 / s2, zero = splat2(0.0);
  Lanes2 mean = zero, pmax = q[0] * inv_s2, hmax = zero, c = zero, clo = zero, chi = zero;
  Lanes2 hlo = splat2(-1.0), hhi = hlo;
  for (int h = 0; h < n; ++h) {
    const Lanes2 ph = q[h] * inv_s2;
    ql[h] = ph[0];
    qr[h] = ph[1];
    const Lanes2 hd = splat2(h);
    mean += ph * bank.mu(h);
    const auto up = ph > pmax;
    pmax = up ? ph : pmax;
    hmax = up ? hd : hmax;
    const Lanes2 cn = c + ph;
    const auto lo = (hlo < 0.0) & (cn >= SummaryLanes::kLo);
    hlo = lo ? hd : hlo;
    clo = lo ? c : clo;
    const auto hi = (hhi < 0.0) & (cn >= SummaryLanes::kHi);
    hhi = hi ? hd : hhi;
    chi = hi ? c : chi;
    c = cn;
  }
  static_assert(kRR == kRL + 1, "the rears are adjacent entries");
  SummaryLanes sl;
  store2(&sl.mean[kRL], mean);
  store2(&sl.pmax[kRL], pmax);
  store2(&sl.hmax[kRL], hmax);
  store2(&sl.c[kRL], c);
  store2(&sl.hlo[kRL], hlo);
  store2(&sl.clo[kRL], clo);
  store2(&sl.hhi[kRL], hhi);
  store2(&sl.chi[kRL], chi);
  return sl;
}

SummaryLanes mix_rears(const HypothesisBank& bank, const double* pl, const double* pr, const float* fl,
                       const float* fr, double e, double floor_p, double* ql, double* qr) {
  return mix_rears_body(bank, pl, pr, fl, fr, e, floor_p, ql, qr);
}

#if GRIPLAB_MU_AVX2
__attribute__((target("avx2"))) SummaryLanes mix_rears_avx2(const HypothesisBank& bank, const double* pl,
                                                             const double* pr, const float* fl, const float* fr,
                                                             double e, double floor_p, double* ql, double* qr) {
  return mix_rears_body(bank, pl, pr, fl, fr, e, floor_p, ql, qr);
}
#endif

using Likelihoods = PerWheel<std::array<float, kMaxFrictionHypotheses>>;      // [wheel][h]
using LogPosterior = std::array<PerWheel<double>, kMaxFrictionHypotheses>;    // [h][wheel]
using Posteriors = PerWheel<std::array<double, kMaxFrictionHypotheses>>;      // [wheel][h]

// What the four-wheel recursion reads (FrictionEstimator::update).
struct PassInput {
  const HypothesisBank* bank = nullptr;
  const Likelihoods* ll = nullptr;
  double gamma = 1.0, w_eff = 0.0, floor_p = 0.0, log_floor = -1e300;
};

// log p <- gamma log p + w l, then normalise, floor and summarise, for the
// four wheels at once: each step below is, per wheel, the same operations
// in the same order as one loop over the hypotheses (so each wheel's sums
// keep their order), and the four wheels' chains run side by side (they
// vectorise across the wheels). Updates lp (log posterior) and p (the
// posteriors); returns the running sums of the own summaries.
SummaryLanes posterior_pass(const PassInput& in, LogPosterior* lp_io, Posteriors* p_out) {
  const HypothesisBank& bank = *in.bank;
  const int n = bank.size();
  const Likelihoods& ll = *in.ll;
  LogPosterior& lp = *lp_io;
  const double floor_p = in.floor_p, log_floor = in.log_floor;
  PerWheel<double> m, s{}, s2{}, inv_s, iv, shift, log_s2;
  {
    const Lanes2 g = splat2(in.gamma), we = splat2(in.w_eff);
    Lanes2 m01 = splat2(-1e300), m23 = m01;
    for (int h = 0; h < n; ++h) {
      const Lanes2 l01 = {static_cast<double>(ll[0][h]), static_cast<double>(ll[1][h])};
      const Lanes2 l23 = {static_cast<double>(ll[2][h]), static_cast<double>(ll[3][h])};
      const Lanes2 v01 = g * load2(&lp[h][0]) + we * l01;
      const Lanes2 v23 = g * load2(&lp[h][2]) + we * l23;
      store2(&lp[h][0], v01);
      store2(&lp[h][2], v23);
      m01 = max2(m01, v01);
      m23 = max2(m23, v23);
    }
    store2(&m[0], m01);
    store2(&m[2], m23);
  }
  alignas(16) std::array<PerWheel<double>, kMaxFrictionHypotheses> pt;  // p, [h][wheel]
  for (int h = 0; h < n; ++h)
    for (int w = 0; w < kNumWheels; ++w) {
      const double v = exp_nonpositive(static_cast<float>(lp[h][w] - m[w]));
      pt[h][w] = v;
      s[w] += v;
    }
  // Floor: every hypothesis keeps at least the probability that the surface
  // changed to it during dt, so that a new surface is picked up at once.
  for (int w = 0; w < kNumWheels; ++w) inv_s[w] = 1.0 / s[w];
  for (int h = 0; h < n; ++h)
    for (int w = 0; w < kNumWheels; ++w) {
      const double v = std::max(pt[h][w] * inv_s[w], floor_p);
      pt[h][w] = v;
      s2[w] += v;
    }
  for (int w = 0; w < kNumWheels; ++w) {
    iv[w] = 1.0 / s2[w];
    shift[w] = m[w] + std::log(s[w]);
    log_s2[w] = std::log(s2[w]);
  }
  // Normalised, with the running sums of the own summaries (summarize()).
  for (int h = 0; h < n; ++h)
    for (int w = 0; w < kNumWheels; ++w) {
      pt[h][w] *= iv[w];
      lp[h][w] = std::max(lp[h][w] - shift[w], log_floor) - log_s2[w];
    }
  SummaryLanes sl;
  sl.start(pt[0]);
  for (int h = 0; h < n; ++h) sl.step(pt[h], bank.mu(h), h);
  for (int h = 0; h < n; ++h)
    for (int w = 0; w < kNumWheels; ++w) (*p_out)[w][h] = pt[h][w];
  return sl;
}

#if GRIPLAB_MU_AVX2
// The AVX2 version of posterior_pass (run-time dispatched: avx2_available):
// one wheel per lane of a 4-double vector, the same IEEE operations in the
// same order per wheel as posterior_pass (no FMA: target "avx2" does not
// enable it, so nothing is contracted), so the same bits. The passes that
// only read what an earlier pass finished are fused (normalisation, summary
// step and the copy to p), which changes no value.
typedef double V4d __attribute__((vector_size(32)));
typedef float V4f __attribute__((vector_size(16)));
typedef std::int32_t V4i __attribute__((vector_size(16)));
typedef float V8f __attribute__((vector_size(32)));
typedef std::int32_t V8i __attribute__((vector_size(32)));
__attribute__((target("avx2"), always_inline)) inline V4d load4(const double* p) {
  V4d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
__attribute__((target("avx2"), always_inline)) inline void store4(double* p, V4d v) { std::memcpy(p, &v, sizeof v); }

__attribute__((target("avx2"))) SummaryLanes posterior_pass_avx2(const PassInput& in, LogPosterior* lp_io,
                                                                  Posteriors* p_out) {
  const HypothesisBank& bank = *in.bank;
  const int n = bank.size();
  const Likelihoods& ll = *in.ll;
  double* lp = &(*lp_io)[0][0];  // [h][wheel], 4 doubles a hypothesis
  const V4d g = V4d{} + in.gamma, we = V4d{} + in.w_eff;
  V4d m = V4d{} - 1e300;
  for (int h = 0; h < n; ++h) {
    const V4f lf = {ll[0][h], ll[1][h], ll[2][h], ll[3][h]};
    const V4d v = g * load4(lp + 4 * h) + we * __builtin_convertvector(lf, V4d);
    store4(lp + 4 * h, v);
    m = m < v ? v : m;  // std::max(m, v)
  }
  alignas(32) std::array<PerWheel<double>, kMaxFrictionHypotheses> pt;  // p, [h][wheel]
  double* ptd = &pt[0][0];
  V4d s = V4d{};
  int h2 = 0;
  for (; h2 + 2 <= n; h2 += 2) {  // two hypotheses (8 lanes) per exp
    const V4f a = __builtin_convertvector(load4(lp + 4 * h2) - m, V4f);
    const V4f b = __builtin_convertvector(load4(lp + 4 * h2 + 4) - m, V4f);
    V8f x = __builtin_shufflevector(a, b, 0, 1, 2, 3, 4, 5, 6, 7);
    exp_nonpositive_lanes<V8f, V8i>(&x);
    const V4d va = __builtin_convertvector(__builtin_shufflevector(x, x, 0, 1, 2, 3), V4d);
    const V4d vb = __builtin_convertvector(__builtin_shufflevector(x, x, 4, 5, 6, 7), V4d);
    store4(ptd + 4 * h2, va);
    store4(ptd + 4 * h2 + 4, vb);
    s += va;
    s += vb;
  }
  if (h2 < n) {
    V4f x = __builtin_convertvector(load4(lp + 4 * h2) - m, V4f);
    exp_nonpositive_lanes<V4f, V4i>(&x);
    const V4d v = __builtin_convertvector(x, V4d);
    store4(ptd + 4 * h2, v);
    s += v;
  }
  const V4d inv_s = 1.0 / s, floor_p = V4d{} + in.floor_p;
  V4d s2 = V4d{};
  for (int h = 0; h < n; ++h) {
    V4d v = load4(ptd + 4 * h) * inv_s;
    v = v < floor_p ? floor_p : v;  // std::max(v, floor_p)
    store4(ptd + 4 * h, v);
    s2 += v;
  }
  alignas(32) PerWheel<double> sa, s2a, ma, shift, log_s2;
  store4(sa.data(), s);
  store4(s2a.data(), s2);
  store4(ma.data(), m);
  for (int w = 0; w < kNumWheels; ++w) {
    shift[w] = ma[w] + std::log(sa[w]);
    log_s2[w] = std::log(s2a[w]);
  }
  const V4d iv = 1.0 / s2, sh = load4(shift.data()), ls2 = load4(log_s2.data()), lfl = V4d{} + in.log_floor;
  // Normalisation, summary step (SummaryLanes::step) and the copy to p.
  constexpr double kLo = SummaryLanes::kLo, kHi = SummaryLanes::kHi;
  const V4d zero = V4d{};
  V4d mean = zero, pmax = load4(ptd) * iv, hmax = zero, c = zero, clo = zero, chi = zero;
  V4d hlo = zero - 1.0, hhi = hlo;
  Posteriors& p = *p_out;
  for (int h = 0; h < n; ++h) {
    const V4d ph = load4(ptd + 4 * h) * iv;
    V4d l = load4(lp + 4 * h) - sh;
    l = l < lfl ? lfl : l;  // std::max(l, log_floor)
    store4(lp + 4 * h, l - ls2);
    const double hd = h;
    mean += ph * bank.mu(h);
    const auto up = ph > pmax;
    pmax = up ? ph : pmax;
    hmax = up ? zero + hd : hmax;
    const V4d cn = c + ph;
    const auto lo = (hlo < 0.0) & (cn >= kLo);
    hlo = lo ? zero + hd : hlo;
    clo = lo ? c : clo;
    const auto hi = (hhi < 0.0) & (cn >= kHi);
    hhi = hi ? zero + hd : hhi;
    chi = hi ? c : chi;
    c = cn;
    p[0][h] = ph[0];
    p[1][h] = ph[1];
    p[2][h] = ph[2];
    p[3][h] = ph[3];
  }
  SummaryLanes sl;
  store4(sl.mean.data(), mean);
  store4(sl.pmax.data(), pmax);
  store4(sl.hmax.data(), hmax);
  store4(sl.c.data(), c);
  store4(sl.hlo.data(), hlo);
  store4(sl.clo.data(), clo);
  store4(sl.hhi.data(), hhi);
  store4(sl.chi.data(), chi);
  return sl;
}
#endif

}  // namespace

void FrictionEstimator::reset() {
  const int n = bank_->size();
  const double lu = -std::log(static_cast<double>(n));
  for (auto& row : lp_) row.fill(0.0);
  for (int w = 0; w < kNumWheels; ++w) {
    p_[w].fill(0.0);
    for (int h = 0; h < n; ++h) {
      lp_[h][w] = lu;
      p_[w][h] = 1.0 / n;
    }
    excitation_[w] = 0.0;
  }
  hist_head_ = 0;
  hist_count_ = 0;
  observable_ = false;
  pooled_ = {};
  distance_ = 0.0;
  belief_ = FrictionBelief{};
  PerWheel<Summary> own;
  for (int w = 0; w < kNumWheels; ++w) own[w] = summarize<Summary>(*bank_, p_[w].data(), &lp_[0][w], kNumWheels);
  publish(PerWheel<double>{}, 0.0, own);
}

namespace {

// One direction's likelihood, per hypothesis h:
//   l_h  = -1/2 (r_h^2 / s2_h + ln q_h),          r_h = F_est - F_h
//   a_h  = var(F) + floor^2 + (F_h/Fz)^2 var(Fz)   (white noise of the estimate)
//   b_h  = S_h^2 (var(slip) + (e_stiff slip)^2),   S_h = dF_h/dslip
//   m_h  = n_mem (e_offset Fz)^2 + (e_model F_h)^2 (model error)
//   q_h  = a_h + m_h,   s2_h = (a_h + b_h) q_h / a_h.
// Two choices make the score flat where the hypotheses predict the same
// mean force (linear region, coasting), whatever their slopes:
// (1) the normaliser leaves out the slip part b_h: the slip is an estimate,
//     and at zero slip every hypothesis' residual is exactly its own input
//     noise e_F - S_h e_slip, so -1/2 ln(a + b_h) would prefer the flattest
//     curve (ice) from noise alone (this is the likelihood under a prior on
//     the operating point uniform in force rather than in slip, and stays
//     finite at the peak where S_h = 0);
// (2) the model error inflates the slip part in the same ratio as the white
//     part (s2_h = (a + b_h)(1 + m/a)), so that E[r_h^2 / s2_h] = a/q is the
//     same for every hypothesis whose mean force is right; adding m to the
//     variance alone would favour flat curves again.
// The offset error is persistent (the same tire for the whole memory), so
// tempering must not average it down: it is counted once per memory, its
// variance multiplied by n_mem = memory_s / correlation_time_s.
// Direction holds what does not depend on h (computed once per wheel and
// direction); term() is the rest, in float, with the table rows read in
// place (no intermediate arrays).
struct Direction {
  HypothesisBank::Rows rows;
  float ca = 0.0f, cz = 0.0f, cm0 = 0.0f, cm = 0.0f, cs = 0.0f, fk = 0.0f, fe = 0.0f;

  Direction() = default;
  Direction(const HypothesisBank::Rows& r, double fz, double g, double f_est, double f_var, double slip,
            double slip_var, double fz_var, const FrictionParams& prm)
      : rows(r) {
    const double k = fz * g;  // normalised curve -> force
    const double sf = prm.force_sigma_floor_n;
    const double n_mem = prm.memory_s > 0.0 ? std::max(1.0, prm.memory_s / prm.correlation_time_s) : 1.0;
    const double off = prm.offset_error_rel * fz;
    ca = static_cast<float>(f_var + sf * sf);
    cz = static_cast<float>(fz_var * g * g);
    cm0 = static_cast<float>(n_mem * off * off);
    cm = static_cast<float>(prm.model_error_rel * prm.model_error_rel * k * k);
    cs = static_cast<float>((slip_var + prm.stiffness_error_rel * prm.stiffness_error_rel * slip * slip) * k * k);
    fk = static_cast<float>(k);
    fe = static_cast<float>(f_est);
  }

  // 1/2 (r_h^2 / s2_h + ln q_h) of hypothesis h (the bilinear row
  // interpolation of HypothesisBank::fx_row / fy_row, then the terms above).
  float term(int h) const {
    const float a0 = rows.a0[h], a1 = rows.a1[h], b0 = rows.b0[h], b1 = rows.b1[h];
    const float lo = rows.ws0 * a0 + rows.ws1 * a1;
    const float hi = rows.ws0 * b0 + rows.ws1 * b1;
    const float f = rows.wl0 * lo + rows.wl1 * hi;
    const float dfds = (rows.wl0 * (a1 - a0) + rows.wl1 * (b1 - b0)) * rows.inv_ds;
    const float r = fe - fk * f;
    const float f2 = f * f;
    const float a = ca + cz * f2;
    const float q = a + cm0 + cm * f2;
    const float b = cs * dfds * dfds;
    return 0.5f * (r * r * a / ((a + b) * q) + log_positive(q));
  }
};

// ll_h = 0 - term_x(h) - term_y(h) for the directions used: one pass over
// the hypotheses, branch-free (vectorises).
template <bool kX, bool kY>
void wheel_likelihood(int n, const Direction& x, const Direction& y, float* ll) {
  for (int h = 0; h < n; ++h) {
    float l = 0.0f;
    if (kX) l -= x.term(h);
    if (kY) l -= y.term(h);
    ll[h] = l;
  }
}

#if GRIPLAB_MU_AVX2
// wheel_likelihood compiled for AVX2 (8 hypotheses a vector; no FMA): the
// same operations per hypothesis, so the same bits.
template <bool kX, bool kY>
__attribute__((target("avx2"))) void wheel_likelihood_avx2(int n, const Direction& x, const Direction& y, float* ll) {
  for (int h = 0; h < n; ++h) {
    float l = 0.0f;
    if (kX) l -= x.term(h);
    if (kY) l -= y.term(h);
    ll[h] = l;
  }
}
#endif

// std::max over v[0..n) in four interleaved lanes, each as a sequential
// std::max, then the lanes: the same value as one sequential pass (max is
// exact; a NaN is skipped unless it is the starting value, in both), but
// four independent dependency chains. Starting value `init` in every lane.
template <class T>
T max_of(const T* v, int n, T init, int h0) {
  T m[4] = {init, init, init, init};
  int h = h0;
  for (; h + 4 <= n; h += 4)
    for (int j = 0; j < 4; ++j) m[j] = std::max(m[j], v[h + j]);
  for (; h < n; ++h) m[0] = std::max(m[0], v[h]);
  return std::max(std::max(m[0], m[1]), std::max(m[2], m[3]));
}
template <class T>
T min_of(const T* v, int n, T init, int h0) {
  T m[4] = {init, init, init, init};
  int h = h0;
  for (; h + 4 <= n; h += 4)
    for (int j = 0; j < 4; ++j) m[j] = std::min(m[j], v[h + j]);
  for (; h < n; ++h) m[0] = std::min(m[0], v[h]);
  return std::min(std::min(m[0], m[1]), std::min(m[2], m[3]));
}

}  // namespace

// Fills ll[0..n) with wheel w's log-likelihood (longitudinal plus lateral);
// false (and ll = 0) when the wheel gives no evidence.
bool FrictionEstimator::likelihood(int w, const TireForceEstimate& est, bool evidence, double fx, double fx_var,
                                   float* ll) const {
  const HypothesisBank& bank = *bank_;
  const int n = bank.size();
  const double fz = finite_or(est.fz[w], 0.0);
  const double kappa = est.kappa[w], alpha = est.alpha[w];
  bool use_x = false, use_y = false;
  // A wheel whose speed the filter has just failed to predict (over the
  // innovation gate within 0.1 s) gives no evidence: its force and slip
  // are what the filter got wrong.
  if (evidence && est.wheel_consistent[w] && fz >= params_.min_load_n && std::isfinite(kappa) &&
      std::isfinite(alpha)) {
    use_x = params_.use_longitudinal && std::isfinite(fx);
    // A locked wheel's Fy neither: with wheels locked on both sides their
    // Fx difference is not observable, and the yaw balance books it as an
    // axle Fy pair (measured: +2 kN per front wheel, sd 0.3 kN, on a
    // straight stop with all four locked).
    use_y = params_.use_lateral && std::isfinite(est.fy[w]) && !pooled_[w];
  }
  if (params_.slip_sign_gate) {
    // FrictionParams::slip_sign_gate: the force's sign against the slip's
    // (Fx with kappa, Fy against alpha), each significant at 3 sd.
    const double off = params_.offset_error_rel * fz, sf = params_.force_sigma_floor_n;
    auto contradicts = [&](double slip, double slip_var, double f, double f_var) {
      return slip * f < 0.0 && slip * slip > 9.0 * std::max(finite_or(slip_var, 0.0), 0.0) &&
             f * f > 9.0 * (std::max(finite_or(f_var, 0.0), 0.0) + sf * sf + off * off);
    };
    if (use_x && contradicts(kappa, est.kappa_var[w], fx, fx_var)) use_x = false;
    if (use_y && contradicts(-alpha, est.alpha_var[w], est.fy[w], est.fy_var[w])) use_y = false;
  }
  if (!use_x && !use_y) {
    std::fill_n(ll, n, 0.0f);
    return false;
  }
  const double fz_var = std::max(finite_or(est.fz_var[w], 0.0), 0.0);
  // The load, kappa and alpha are located once for the rows, the weights
  // Gxa, Gyk and both directions.
  const HypothesisBank::Cell load = bank.load_cell(fz), kc = bank.kappa_cell(kappa), ac = bank.alpha_cell(alpha);
  Direction x, y;
  if (use_x)
    x = Direction(bank.fx_rows(load, kc), fz, bank.gxa(kc, ac), fx, std::max(finite_or(fx_var, 0.0), 0.0),
                  kappa, std::max(finite_or(est.kappa_var[w], 0.0), 0.0), fz_var, params_);
  if (use_y)
    y = Direction(bank.fy_rows(is_left(w) ? 0 : 1, load, ac), fz, bank.gyk(kc, ac), est.fy[w],
                  std::max(finite_or(est.fy_var[w], 0.0), 0.0), alpha,
                  std::max(finite_or(est.alpha_var[w], 0.0), 0.0), fz_var, params_);
  // Whole groups of 4 hypotheses (no scalar tail): the rows are padded with
  // zeros to a multiple of 8 (HypothesisBank::stride_) and ll has
  // kMaxFrictionHypotheses (a multiple of 4) entries; ll[n..n4) is not read.
#if GRIPLAB_MU_AVX2
  if (avx2_) {
    // Whole groups of 8 (the rows' padding; ll[n..n8) is not read either).
    const int n8 = (n + 7) & ~7;
    if (use_x && use_y)
      wheel_likelihood_avx2<true, true>(n8, x, y, ll);
    else if (use_x)
      wheel_likelihood_avx2<true, false>(n8, x, y, ll);
    else
      wheel_likelihood_avx2<false, true>(n8, x, y, ll);
    return true;
  }
#endif
  const int n4 = (n + 3) & ~3;
  if (use_x && use_y)
    wheel_likelihood<true, true>(n4, x, y, ll);
  else if (use_x)
    wheel_likelihood<true, false>(n4, x, y, ll);
  else
    wheel_likelihood<false, true>(n4, x, y, ll);
  return true;
}

const FrictionBelief& FrictionEstimator::update(const TireForceEstimate& est, double dt) {
  const int n = bank_->size();
  const bool step_ok = std::isfinite(dt) && dt > 0.0;
  // Functions of dt alone: computed again only when dt changes.
  if (!(step_.valid && dt == step_.dt)) {
    step_.valid = true;
    step_.dt = dt;
    step_.gamma = (step_ok && params_.memory_s > 0.0) ? std::exp(-dt / params_.memory_s) : 1.0;
    step_.w_eff = step_ok ? std::min(1.0, dt / params_.correlation_time_s) : 0.0;
    step_.floor_p = step_ok ? params_.transition_rate_hz * dt / n : 0.0;
    step_.log_floor = step_.floor_p > 0.0 ? std::log(step_.floor_p) : -1e300;
  }
  const double gamma = step_.gamma, w_eff = step_.w_eff, floor_p = step_.floor_p, log_floor = step_.log_floor;
  // Low-speed gate (FrictionParams::min_speed_mps): below it the slip is not
  // observable, so no wheel gives evidence and no belief is confident.
  observable_ = std::isfinite(est.vx) && std::abs(est.vx) >= params_.min_speed_mps;
  const bool evidence = step_ok && est.valid && est.healthy && observable_;

  // The longitudinal force each wheel is scored on: its own, or a locked
  // wheel's share of the locked wheels' observable sum (pool_locked).
  PerWheel<double> fx_in = est.fx, fx_var_in = est.fx_var;
  pool_locked(est, &fx_in, &fx_var_in);
  // Likelihoods and recent evidence, per wheel.
  alignas(32) PerWheel<std::array<float, kMaxFrictionHypotheses>> ll;
  for (int w = 0; w < kNumWheels; ++w) {
    double contrast = 0.0;
    if (likelihood(w, est, evidence, fx_in[w], fx_var_in[w], ll[w].data())) {
      const float* l = ll[w].data();
      contrast = w_eff * (static_cast<double>(max_of(l, n, l[0], 1)) - min_of(l, n, l[0], 1));
    }
    excitation_[w] = gamma * excitation_[w] + contrast;
  }

  // log p <- gamma log p + w l, then normalise (Ray 1995: recursive Bayes;
  // gamma and w as in the header), for the four wheels at once
  // (posterior_pass; its AVX2 version gives the same bits).
  const HypothesisBank& bank = *bank_;
  PassInput in;
  in.bank = &bank;
  in.ll = &ll;
  in.gamma = gamma;
  in.w_eff = w_eff;
  in.floor_p = floor_p;
  in.log_floor = log_floor;
#if GRIPLAB_MU_AVX2
  const SummaryLanes sl = avx2_ ? posterior_pass_avx2(in, &lp_, &p_) : posterior_pass(in, &lp_, &p_);
#else
  const SummaryLanes sl = posterior_pass(in, &lp_, &p_);
#endif
  PerWheel<Summary> own;
  for (int w = 0; w < kNumWheels; ++w) own[w] = sl.finish<Summary>(bank, w, p_[w].data(), &lp_[0][w], kNumWheels);
  // The fronts' own posteriors at the spot the rears roll over now.
  if (step_ok && std::isfinite(est.vx)) distance_ += std::abs(est.vx) * dt;
  PerWheel<double> fz;
  for (int w = 0; w < kNumWheels; ++w) fz[w] = finite_or(est.fz[w], 0.0);
  publish(fz, floor_p, own);
  belief_.t = est.t;
  return belief_;
}

// Locked wheels (TireForceEstimate::locked): the EKBF's own Fx of a wheel
// held by its brake is not observable (its random walk drifts until the
// brake's capacity bounds it, and its variance can collapse there at a
// wrong value), but the sum S over the locked wheels is. Each locked wheel
// w is scored on its share of S,
//   Fx_w = S F_w / sum_o F_o,   var = (F_w / sum_o F_o)^2 var(S),
// F_o = Fz_o Gxa_o f(kappa_o, Fz_o) the nominal force of locked wheel o at
// its own slip and load on one road: the hypothesis nearest the locked
// wheels' load-weighted mean belief (the ratios of the curves between loads
// at the locked slip hardly depend on mu). So the locked wheels are taken to
// be on one road, as the same-track rule takes a rear's road to be its
// front's: the sliding force mu Fz f_slide of that road is what S measures.
// A single locked wheel's share is 1: its own force as the sum gives it.
// One road only where the beliefs allow it: when a locked wheel's 90 %
// interval does not hold that reference (split friction: a low-side wheel
// would be given the high side's force), or the sum or a share is not
// usable, no locked wheel gives evidence (their forces are not observable
// one by one; the posterior only forgets).
// A locked wheel gives no lateral evidence either (likelihood()).
// Sets pooled_ (the rears' same-track mixture skips a pair that are both
// locked: both would count the same S, or neither has evidence).
void FrictionEstimator::pool_locked(const TireForceEstimate& est, PerWheel<double>* fx, PerWheel<double>* fx_var) {
  pooled_ = {};
  if (!params_.pool_locked_wheels) return;
  for (int w = 0; w < kNumWheels; ++w)
    if (est.locked[w]) {
      pooled_[w] = true;
      (*fx)[w] = std::numeric_limits<double>::quiet_NaN();  // no evidence unless shared below
    }
  if (!std::isfinite(est.fx_locked_sum) || !std::isfinite(est.fx_locked_sum_var)) return;
  const HypothesisBank& bank = *bank_;
  PerWheel<double> f{};
  double fz_sum = 0.0, mu_ref = 0.0;
  int n_locked = 0;
  for (int w = 0; w < kNumWheels; ++w)
    if (est.locked[w] && std::isfinite(est.fz[w]) && std::isfinite(est.kappa[w]) && std::isfinite(est.alpha[w])) {
      ++n_locked;
      fz_sum += std::max(est.fz[w], 0.0);
      mu_ref += std::max(est.fz[w], 0.0) * belief_.wheel[w].mu_mean;
    } else if (est.locked[w]) {
      return;  // a locked wheel without a usable load or slip: no share for any
    }
  if (n_locked == 0 || !(fz_sum > 0.0)) return;
  mu_ref /= fz_sum;
  for (int w = 0; w < kNumWheels; ++w)
    if (est.locked[w] && !(belief_.wheel[w].mu_lo <= mu_ref && mu_ref <= belief_.wheel[w].mu_hi)) return;
  const int h = std::clamp(static_cast<int>(std::lround((mu_ref - bank.mu(0)) / bank.mu_step())), 0, bank.size() - 1);
  double total = 0.0;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!est.locked[w]) continue;
    const double fz = std::max(est.fz[w], 0.0);
    const HypothesisBank::Cell load = bank.load_cell(fz), kc = bank.kappa_cell(est.kappa[w]), ac = bank.alpha_cell(est.alpha[w]);
    const HypothesisBank::Rows r = bank.fx_rows(load, kc);
    const double lo = r.ws0 * r.a0[h] + r.ws1 * r.a1[h], hi = r.ws0 * r.b0[h] + r.ws1 * r.b1[h];
    f[w] = fz * bank.gxa(kc, ac) * (r.wl0 * lo + r.wl1 * hi);
    total += f[w];
  }
  if (!(std::abs(total) > 0.0)) return;
  const double var_s = std::max(est.fx_locked_sum_var, 0.0);
  for (int w = 0; w < kNumWheels; ++w) {
    if (!est.locked[w]) continue;
    const double share = f[w] / total;
    (*fx)[w] = share * est.fx_locked_sum;
    (*fx_var)[w] = share * share * var_s;
  }
}

// The confidence rule (fill_wheel) on the wheel's own posterior.
bool FrictionEstimator::own_confident(int w, const Summary& own) const {
  const bool narrow = (own.hi - own.lo) <= params_.confident_width;
  const bool bounded = params_.lower_bound_loss > 0.0 && own.lo >= (1.0 - params_.lower_bound_loss) * own.mean;
  return observable_ && excitation_[w] >= params_.min_excitation && (narrow || bounded);
}

// The output of the posteriors p_, lp_ (own: their summaries): the fronts'
// history, the reported posteriors and the belief (loads fz).
void FrictionEstimator::publish(const PerWheel<double>& fz, double floor_p, const PerWheel<Summary>& own) {
  record_fronts(own);
  // The reported posterior is the own one (fronts; rears without their
  // front's evidence) or the same-track mixture, summarised on its own
  // (both rears' mixtures at once when both mix: mix_rears).
  PerWheel<Summary> rep = own;
  const bool both = mixes(kRL) && mixes(kRR);
  if (both) {
#if GRIPLAB_MU_AVX2
    const SummaryLanes sl = (avx2_ ? mix_rears_avx2 : mix_rears)(
        *bank_, p_[kRL].data(), p_[kRR].data(), front_history(kRL), front_history(kRR), params_.track_mismatch_prob,
        floor_p, q_[kRL].data(), q_[kRR].data());
#else
    const SummaryLanes sl = mix_rears(*bank_, p_[kRL].data(), p_[kRR].data(), front_history(kRL), front_history(kRR),
                                      params_.track_mismatch_prob, floor_p, q_[kRL].data(), q_[kRR].data());
#endif
    for (int w : {kRL, kRR}) rep[w] = sl.finish<Summary>(*bank_, w, q_[w].data(), nullptr, 1);
  }
  for (int w = 0; w < kNumWheels; ++w) {
    if (!(both && axle_of(w) == kRear) && report_posterior(w, floor_p))
      rep[w] = summarize<Summary>(*bank_, q_[w].data(), nullptr, 1);
    fill_wheel(w, fz[w], rep[w], own[w]);
  }
}

// Pushes the fronts' own posteriors with the distance travelled, and selects
// the newest kept sample at least wheelbase_m behind (the oldest kept when
// none is that far back) for the rears.
void FrictionEstimator::record_fronts(const PerWheel<Summary>& own) {
  const int n = bank_->size();
  const std::size_t slot_len = 2 * static_cast<std::size_t>(kMaxFrictionHypotheses);
  float* slot = hist_p_.data() + hist_head_ * slot_len;
  for (int side = 0; side < 2; ++side)
    for (int h = 0; h < n; ++h) slot[side * kMaxFrictionHypotheses + h] = static_cast<float>(p_[side == 0 ? kFL : kFR][h]);
  hist_s_[hist_head_] = distance_;
  for (int side = 0; side < 2; ++side) {
    const int f = side == 0 ? kFL : kFR;
    hist_conf_[hist_head_][side] = own_confident(f, own[f]);
  }
  const int newest = hist_head_;
  hist_head_ = (hist_head_ + 1) % kTrackHistory;
  hist_count_ = std::min(hist_count_ + 1, kTrackHistory);
  int pick = newest;
  for (int k = 0; k < hist_count_; ++k) {
    const int i = (newest - k + kTrackHistory) % kTrackHistory;
    pick = i;
    if (distance_ - hist_s_[i] >= params_.wheelbase_m) break;
  }
  delayed_slot_ = pick;
}

// q = p_own for a front wheel; for a rear wheel
//   q(h) ~ p_own(h) [(1 - e) p_front_own(h) + e / N]   (header, track_mismatch_prob),
// floored like the own posterior so that a change of surface is picked up.
// True when q is that mixture (false: q is a copy of p_own).
bool FrictionEstimator::mixes(int w) const {
  // Rears: only evidence the front could act on itself: an unexcited
  // front's posterior (a free-rolling wheel while the rears drive) may have
  // drifted in the linear region, and would pull the rear's with it. Nor
  // a locked rear behind a locked front: both count the same pooled sum
  // (pool_locked), or neither has evidence.
  return axle_of(w) == kRear && params_.track_mismatch_prob < 1.0 && hist_conf_[delayed_slot_][is_left(w) ? 0 : 1] &&
         !(pooled_[w] && pooled_[is_left(w) ? kFL : kFR]);
}

const float* FrictionEstimator::front_history(int w) const {
  return hist_p_.data() + static_cast<std::size_t>(delayed_slot_) * 2 * kMaxFrictionHypotheses +
         (is_left(w) ? 0 : kMaxFrictionHypotheses);
}

bool FrictionEstimator::report_posterior(int w, double floor_p) {
  const int n = bank_->size();
  const double* p = p_[w].data();
  double* q = q_[w].data();
  const double e = params_.track_mismatch_prob;
  if (!mixes(w)) {
    std::copy(p, p + n, q);
    return false;
  }
  const float* pf = front_history(w);
  const double u = e / n;
  double s = 0.0;
  for (int h = 0; h < n; ++h) {
    q[h] = p[h] * ((1.0 - e) * pf[h] + u);
    s += q[h];
  }
  double s2 = 0.0;
  const double inv_s = 1.0 / s;
  for (int h = 0; h < n; ++h) {
    q[h] = std::max(q[h] * inv_s, floor_p);
    s2 += q[h];
  }
  const double inv_s2 = 1.0 / s2;
  for (int h = 0; h < n; ++h) q[h] *= inv_s2;
  return true;
}

void FrictionEstimator::fill_wheel(int w, double fz, const Summary& rep, const Summary& own) {
  WheelFriction& o = belief_.wheel[w];
  o.mu_map = rep.map;
  o.mu_mean = rep.mean;
  o.mu_lo = rep.lo;
  o.mu_hi = rep.hi;
  // Confident: enough recent evidence, and either a narrow interval (act on
  // the mean) or an established lower bound (act on mu_lo). The second case
  // is the one-sided belief of a slip that stays below the peaks of the
  // higher hypotheses: they predict nearly the same force there, so the data
  // cannot bound mu from above, but they do rule out the lower ones; the
  // peaks of mu_lo are then the largest the evidence supports (a controller
  // regulating at them moves the operating point up, and with it the
  // evidence, as mu_lo rises).
  // Both tests are made on the wheel's OWN posterior (`own`): a rear wheel's
  // belief is never actionable on its front wheel's evidence alone (the
  // front may be on another road, or its agreement with a wrong own
  // estimate - a rear load error at the onset pitch - may look narrow); the
  // reported values and the peaks use the reported (same-track) posterior
  // `rep`.
  const bool excited = observable_ && excitation_[w] >= params_.min_excitation;
  const bool own_narrow = (own.hi - own.lo) <= params_.confident_width;
  const bool own_bounded = params_.lower_bound_loss > 0.0 && own.lo >= (1.0 - params_.lower_bound_loss) * own.mean;
  const bool narrow = (rep.hi - rep.lo) <= params_.confident_width;
  const bool bounded = params_.lower_bound_loss > 0.0 && rep.lo >= (1.0 - params_.lower_bound_loss) * rep.mean;
  const double mu_act = !narrow && bounded ? rep.lo : rep.mean;
  const HypothesisBank::Peaks pk = bank_->peaks(mu_act, fz);
  o.fx_peak = pk.fx.force;
  o.kappa_peak = pk.fx.slip;
  o.fy_peak = pk.fy.force;
  o.alpha_peak = pk.fy.slip;
  o.confident = excited && (own_narrow || own_bounded) && (narrow || bounded);
}

}  // namespace griplab
