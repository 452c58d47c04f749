// Bayesian road-friction identification (Ray, ACC 1995; Automatica 33(10)
// 1997). See friction_estimator.hpp for the equations and docs/mu_bayes.md
// for the reasoning behind each term.
#include "mu_bayes/friction_estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "common/error.hpp"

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

void HypothesisBank::row(const std::vector<float>& tab, const Axis& ax, double fz, double s, float* f,
                         float* dfds) const {
  int l, i;
  double tl, ts;
  locate_load(fz, &l, &tl);
  ax.locate(s, &i, &ts);
  const std::size_t plane = static_cast<std::size_t>(kSlips) * stride_;
  const float* a0 = tab.data() + l * plane + static_cast<std::size_t>(i) * stride_;  // load l, slip i
  const float* a1 = a0 + stride_;                                                      // load l, slip i+1
  const float* b0 = a0 + plane;                                                        // load l+1
  const float* b1 = b0 + stride_;
  const float wl1 = static_cast<float>(tl), wl0 = 1.0f - wl1;
  const float ws1 = static_cast<float>(ts), ws0 = 1.0f - ws1;
  const float inv_ds = static_cast<float>(1.0 / (ax.node[i + 1] - ax.node[i]));
  for (int h = 0; h < stride_; ++h) {
    const float lo = ws0 * a0[h] + ws1 * a1[h];
    const float hi = ws0 * b0[h] + ws1 * b1[h];
    f[h] = wl0 * lo + wl1 * hi;
    dfds[h] = (wl0 * (a1[h] - a0[h]) + wl1 * (b1[h] - b0[h])) * inv_ds;
  }
}

void HypothesisBank::fx_row(double fz, double kappa, float* f, float* dfds) const {
  row(fx_, kx_, fz, kappa, f, dfds);
}

void HypothesisBank::fy_row(int side, double fz, double alpha, float* f, float* dfds) const {
  row(fy_[side != 0 ? 1 : 0], ay_, fz, alpha, f, dfds);
}

double HypothesisBank::gxa(double kappa, double alpha) const {
  int i, j;
  double ti, tj;
  kx_.locate(kappa, &i, &ti);
  ay_.locate(alpha, &j, &tj);
  const float* g = gxa_.data() + i * kSlips + j;
  return (1 - ti) * ((1 - tj) * g[0] + tj * g[1]) + ti * ((1 - tj) * g[kSlips] + tj * g[kSlips + 1]);
}

double HypothesisBank::gyk(double kappa, double alpha) const {
  int i, j;
  double ti, tj;
  kx_.locate(kappa, &i, &ti);
  ay_.locate(alpha, &j, &tj);
  const float* g = gyk_.data() + i * kSlips + j;
  return (1 - ti) * ((1 - tj) * g[0] + tj * g[1]) + ti * ((1 - tj) * g[kSlips] + tj * g[kSlips + 1]);
}

MagicFormula::Peak HypothesisBank::peak(const std::vector<float>& force, const std::vector<float>& slip,
                                        double mu, double fz) const {
  int l;
  double tl;
  locate_load(fz, &l, &tl);
  const double pos = std::clamp((mu - mu_[0]) / step_, 0.0, static_cast<double>(n_ - 1));
  const int h = std::min(static_cast<int>(pos), n_ - 2);
  const double th = pos - h;
  auto bil = [&](const std::vector<float>& t) {
    const float* a = t.data() + l * stride_ + h;
    const float* b = a + stride_;
    return (1 - tl) * ((1 - th) * a[0] + th * a[1]) + tl * ((1 - th) * b[0] + th * b[1]);
  };
  return MagicFormula::Peak{std::max(fz, 0.0) * bil(force), bil(slip)};
}

MagicFormula::Peak HypothesisBank::peak_fx(double mu, double fz) const { return peak(pfx_, pkx_, mu, fz); }
MagicFormula::Peak HypothesisBank::peak_fy(double mu, double fz) const { return peak(pfy_, pay_, mu, fz); }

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
  reset();
}

void FrictionEstimator::reset() {
  const int n = bank_->size();
  for (int w = 0; w < kNumWheels; ++w) {
    lp_[w].fill(0.0);
    p_[w].fill(0.0);
    const double lu = -std::log(static_cast<double>(n));
    for (int h = 0; h < n; ++h) {
      lp_[w][h] = lu;
      p_[w][h] = 1.0 / n;
    }
    excitation_[w] = 0.0;
  }
  hist_head_ = 0;
  hist_count_ = 0;
  observable_ = false;
  distance_ = 0.0;
  record_fronts();
  for (int w = 0; w < kNumWheels; ++w) report_posterior(w, 0.0);
  belief_ = FrictionBelief{};
  for (int w = 0; w < kNumWheels; ++w) fill_wheel(w, 0.0);
}

namespace {

// Adds one direction's log-likelihood to ll (size stride):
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
void add_direction(int n, const float* f, const float* dfds, double fz, double g, double f_est,
                   double f_var, double slip, double slip_var, double fz_var, const FrictionParams& prm,
                   float* ll) {
  const double k = fz * g;  // normalised curve -> force
  const double sf = prm.force_sigma_floor_n;
  const double n_mem = prm.memory_s > 0.0 ? std::max(1.0, prm.memory_s / prm.correlation_time_s) : 1.0;
  const double off = prm.offset_error_rel * fz;
  const float ca = static_cast<float>(f_var + sf * sf), cz = static_cast<float>(fz_var * g * g);
  const float cm0 = static_cast<float>(n_mem * off * off);
  const float cm = static_cast<float>(prm.model_error_rel * prm.model_error_rel * k * k);
  const float cs = static_cast<float>(
      (slip_var + prm.stiffness_error_rel * prm.stiffness_error_rel * slip * slip) * k * k);
  const float fk = static_cast<float>(k), fe = static_cast<float>(f_est);
  for (int h = 0; h < n; ++h) {
    const float r = fe - fk * f[h];
    const float f2 = f[h] * f[h];
    const float a = ca + cz * f2;
    const float q = a + cm0 + cm * f2;
    const float b = cs * dfds[h] * dfds[h];
    ll[h] -= 0.5f * (r * r * a / ((a + b) * q) + log_positive(q));
  }
}

}  // namespace

const FrictionBelief& FrictionEstimator::update(const TireForceEstimate& est, double dt) {
  const HypothesisBank& bank = *bank_;
  const int n = bank.size();
  const bool step_ok = std::isfinite(dt) && dt > 0.0;
  const double gamma = (step_ok && params_.memory_s > 0.0) ? std::exp(-dt / params_.memory_s) : 1.0;
  const double w_eff = step_ok ? std::min(1.0, dt / params_.correlation_time_s) : 0.0;
  const double floor_p = step_ok ? params_.transition_rate_hz * dt / n : 0.0;
  const double log_floor = floor_p > 0.0 ? std::log(floor_p) : -1e300;
  // Low-speed gate (FrictionParams::min_speed_mps): below it the slip is not
  // observable, so no wheel gives evidence and no belief is confident.
  observable_ = std::isfinite(est.vx) && std::abs(est.vx) >= params_.min_speed_mps;
  const bool evidence = step_ok && est.valid && est.healthy && observable_;

  alignas(32) std::array<float, kMaxFrictionHypotheses> f, dfds, ll;
  for (int w = 0; w < kNumWheels; ++w) {
    std::fill(ll.begin(), ll.end(), 0.0f);
    double* lp = lp_[w].data();
    double* p = p_[w].data();
    const double fz = finite_or(est.fz[w], 0.0);
    bool used = false;
    // A wheel whose speed the filter has just failed to predict (over the
    // innovation gate within 0.1 s) gives no evidence: its force and slip
    // are what the filter got wrong.
    if (evidence && est.wheel_consistent[w] && fz >= params_.min_load_n) {
      const double kappa = est.kappa[w], alpha = est.alpha[w];
      const double fz_var = std::max(finite_or(est.fz_var[w], 0.0), 0.0);
      if (std::isfinite(kappa) && std::isfinite(alpha)) {
        if (params_.use_longitudinal && std::isfinite(est.fx[w])) {
          bank.fx_row(fz, kappa, f.data(), dfds.data());
          add_direction(n, f.data(), dfds.data(), fz, bank.gxa(kappa, alpha), est.fx[w],
                        std::max(finite_or(est.fx_var[w], 0.0), 0.0), kappa,
                        std::max(finite_or(est.kappa_var[w], 0.0), 0.0), fz_var, params_, ll.data());
          used = true;
        }
        if (params_.use_lateral && std::isfinite(est.fy[w])) {
          bank.fy_row(is_left(w) ? 0 : 1, fz, alpha, f.data(), dfds.data());
          add_direction(n, f.data(), dfds.data(), fz, bank.gyk(kappa, alpha), est.fy[w],
                        std::max(finite_or(est.fy_var[w], 0.0), 0.0), alpha,
                        std::max(finite_or(est.alpha_var[w], 0.0), 0.0), fz_var, params_, ll.data());
          used = true;
        }
      }
    }
    double contrast = 0.0;
    if (used) {
      float lmax = ll[0], lmin = ll[0];
      for (int h = 1; h < n; ++h) {
        lmax = std::max(lmax, ll[h]);
        lmin = std::min(lmin, ll[h]);
      }
      contrast = w_eff * (static_cast<double>(lmax) - lmin);
    }
    excitation_[w] = gamma * excitation_[w] + contrast;

    // log p <- gamma log p + w l, then normalise (Ray 1995: recursive Bayes;
    // gamma and w as in the header).
    double m = -1e300;
    for (int h = 0; h < n; ++h) {
      lp[h] = gamma * lp[h] + w_eff * ll[h];
      m = std::max(m, lp[h]);
    }
    alignas(32) std::array<float, kMaxFrictionHypotheses> x;
    for (int h = 0; h < n; ++h) x[h] = static_cast<float>(lp[h] - m);
    for (int h = 0; h < n; ++h) x[h] = exp_nonpositive(x[h]);
    double s = 0.0;
    for (int h = 0; h < n; ++h) {
      p[h] = x[h];
      s += p[h];
    }
    // Floor: every hypothesis keeps at least the probability that the surface
    // changed to it during dt, so that a new surface is picked up at once.
    double s2 = 0.0;
    const double inv_s = 1.0 / s;
    for (int h = 0; h < n; ++h) {
      p[h] = std::max(p[h] * inv_s, floor_p);
      s2 += p[h];
    }
    const double inv_s2 = 1.0 / s2, shift = m + std::log(s), log_s2 = std::log(s2);
    for (int h = 0; h < n; ++h) {
      p[h] *= inv_s2;
      lp[h] = std::max(lp[h] - shift, log_floor) - log_s2;
    }
  }
  // The fronts' own posteriors at the spot the rears roll over now.
  if (step_ok && std::isfinite(est.vx)) distance_ += std::abs(est.vx) * dt;
  record_fronts();
  for (int w = 0; w < kNumWheels; ++w) {
    report_posterior(w, floor_p);
    fill_wheel(w, finite_or(est.fz[w], 0.0));
  }
  belief_.t = est.t;
  return belief_;
}

namespace {

struct Summary {
  double mean = 0.0, map = 0.0, lo = 0.0, hi = 0.0;
};

// Mean, MAP (refined by a parabola through the log posterior lp, or log p
// when lp is null, at the neighbours) and the 5 % / 95 % quantiles of the piecewise-uniform density
// (each hypothesis owns a bin of width mu_step centred on it).
Summary summarize(const HypothesisBank& bank, const double* p, const double* lp) {
  const int n = bank.size();
  const double step = bank.mu_step();
  Summary r;
  int hmax = 0;
  for (int h = 0; h < n; ++h) {
    r.mean += p[h] * bank.mu(h);
    if (p[h] > p[hmax]) hmax = h;
  }
  r.map = bank.mu(hmax);
  if (hmax > 0 && hmax < n - 1) {
    // lp == nullptr: the log posterior is taken here, at the three points only.
    auto lg = [&](int h) { return lp ? lp[h] : std::log(std::max(p[h], 1e-300)); };
    const double a = lg(hmax - 1), b = lg(hmax), c = lg(hmax + 1);
    const double den = a - 2.0 * b + c;
    if (den < 0.0) r.map += std::clamp(0.5 * (a - c) / den, -0.5, 0.5) * step;
  }
  auto quantile = [&](double q) {
    double c = 0.0;
    for (int h = 0; h < n; ++h) {
      if (c + p[h] >= q) return bank.mu(h) - 0.5 * step + step * (q - c) / std::max(p[h], 1e-300);
      c += p[h];
    }
    return bank.mu(n - 1) + 0.5 * step;
  };
  r.lo = quantile(0.05);
  r.hi = quantile(0.95);
  return r;
}

}  // namespace

// The confidence rule (fill_wheel) on the wheel's own posterior.
bool FrictionEstimator::own_confident(int w) const {
  const Summary own = summarize(*bank_, p_[w].data(), lp_[w].data());
  const bool narrow = (own.hi - own.lo) <= params_.confident_width;
  const bool bounded = params_.lower_bound_loss > 0.0 && own.lo >= (1.0 - params_.lower_bound_loss) * own.mean;
  return observable_ && excitation_[w] >= params_.min_excitation && (narrow || bounded);
}

// Pushes the fronts' own posteriors with the distance travelled, and selects
// the newest kept sample at least wheelbase_m behind (the oldest kept when
// none is that far back) for the rears.
void FrictionEstimator::record_fronts() {
  const int n = bank_->size();
  const std::size_t slot_len = 2 * static_cast<std::size_t>(kMaxFrictionHypotheses);
  float* slot = hist_p_.data() + hist_head_ * slot_len;
  for (int side = 0; side < 2; ++side)
    for (int h = 0; h < n; ++h) slot[side * kMaxFrictionHypotheses + h] = static_cast<float>(p_[side == 0 ? kFL : kFR][h]);
  hist_s_[hist_head_] = distance_;
  for (int side = 0; side < 2; ++side) hist_conf_[hist_head_][side] = own_confident(side == 0 ? kFL : kFR);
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
void FrictionEstimator::report_posterior(int w, double floor_p) {
  const int n = bank_->size();
  const double* p = p_[w].data();
  double* q = q_[w].data();
  double* lq = lq_[w].data();
  const double e = params_.track_mismatch_prob;
  if (axle_of(w) == kFront || e >= 1.0) {
    for (int h = 0; h < n; ++h) q[h] = p[h];
    for (int h = 0; h < n; ++h) lq[h] = lp_[w][h];
    lq_valid_[w] = true;
    return;
  }
  // Only evidence the front could act on itself: an unexcited front's
  // posterior (a free-rolling wheel while the rears drive) may have drifted
  // in the linear region, and would pull the rear's with it.
  if (!hist_conf_[delayed_slot_][is_left(w) ? 0 : 1]) {
    for (int h = 0; h < n; ++h) q[h] = p[h];
    for (int h = 0; h < n; ++h) lq[h] = lp_[w][h];
    lq_valid_[w] = true;
    return;
  }
  const float* pf = hist_p_.data() + static_cast<std::size_t>(delayed_slot_) * 2 * kMaxFrictionHypotheses +
                    (is_left(w) ? 0 : kMaxFrictionHypotheses);
  const double u = e / n;
  double s = 0.0;
  for (int h = 0; h < n; ++h) {
    q[h] = p[h] * ((1.0 - e) * pf[h] + u);
    s += q[h];
  }
  double s2 = 0.0;
  for (int h = 0; h < n; ++h) {
    q[h] = std::max(q[h] / s, floor_p);
    s2 += q[h];
  }
  for (int h = 0; h < n; ++h) q[h] /= s2;
  lq_valid_[w] = false;  // summarize() takes the log where it needs it
}

void FrictionEstimator::fill_wheel(int w, double fz) {
  const HypothesisBank& bank = *bank_;
  WheelFriction& o = belief_.wheel[w];
  const Summary rep = summarize(bank, q_[w].data(), lq_valid_[w] ? lq_[w].data() : nullptr);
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
  // Both tests are made on the wheel's OWN posterior: a rear wheel's belief
  // is never actionable on its front wheel's evidence alone (the front may
  // be on another road, or its agreement with a wrong own estimate - a rear
  // load error at the onset pitch - may look narrow); the reported values
  // and the peaks use the same-track posterior.
  const bool same = axle_of(w) == kFront || params_.track_mismatch_prob >= 1.0;
  const Summary own = same ? rep : summarize(bank, p_[w].data(), lp_[w].data());
  const bool excited = observable_ && excitation_[w] >= params_.min_excitation;
  const bool own_narrow = (own.hi - own.lo) <= params_.confident_width;
  const bool own_bounded = params_.lower_bound_loss > 0.0 && own.lo >= (1.0 - params_.lower_bound_loss) * own.mean;
  const bool narrow = (rep.hi - rep.lo) <= params_.confident_width;
  const bool bounded = params_.lower_bound_loss > 0.0 && rep.lo >= (1.0 - params_.lower_bound_loss) * rep.mean;
  const double mu_act = !narrow && bounded ? rep.lo : rep.mean;
  const auto px = bank.peak_fx(mu_act, fz);
  const auto py = bank.peak_fy(mu_act, fz);
  o.fx_peak = px.force;
  o.kappa_peak = px.slip;
  o.fy_peak = py.force;
  o.alpha_peak = py.slip;
  o.confident = excited && (own_narrow || own_bounded) && (narrow || bounded);
}

}  // namespace griplab
