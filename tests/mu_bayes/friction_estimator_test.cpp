// Tests of the Bayesian friction estimator (mu_bayes/friction_estimator.hpp).
//
// Closed forms (linear-Gaussian toy bank), invariants (the posterior sums to
// 1, a flat likelihood leaves it unchanged, determinism), and synthetic EKBF
// outputs generated from a DIFFERENT tire file than the nominal one, with
// correlated noise, for convergence, excitation awareness, surface jumps,
// split friction and calibration.
#include "mu_bayes/friction_estimator.hpp"

#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {
namespace {

const std::string kTires = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/";
const std::string kNominalTire = kTires + "Chrono_Sedan_Pac02Tire.tir";  // the default vehicle's tire
const std::string kTruthTire = kTires + "TNO_car205_60R15.tir";          // the "real" tire in the synthetic runs

constexpr double kDt = 0.005;  // 200 Hz, the estimator rate

double sum_posterior(const FrictionEstimator& e, int w) {
  double s = 0.0;
  for (int h = 0; h < e.bank().size(); ++h) s += e.posterior(w)[h];
  return s;
}

// ---------------------------------------------------------------------------
// Parameters

TEST(FrictionParams, ParsesKeysAndRejectsUnknownOnes) {
  FrictionParams p;
  EXPECT_TRUE(p.pool_locked_wheels);
  EXPECT_FALSE(p.slip_sign_gate);
  Json j = parse_json_text(R"({"mu_step": 0.02, "memory_s": 2.0, "use_lateral": false, "pool_locked_wheels": false, "slip_sign_gate": true})",
                           "s.json");
  JsonObject o(j, "s.json", "friction");
  parse_friction_keys(o, &p);
  EXPECT_FALSE(p.pool_locked_wheels);
  EXPECT_TRUE(p.slip_sign_gate);
  EXPECT_DOUBLE_EQ(p.mu_step, 0.02);
  EXPECT_DOUBLE_EQ(p.memory_s, 2.0);
  EXPECT_FALSE(p.use_lateral);
  EXPECT_DOUBLE_EQ(p.mu_min, FrictionParams{}.mu_min);

  FrictionParams q;
  Json bad = parse_json_text(R"({"mu_stp": 0.02})", "s.json");
  JsonObject ob(bad, "s.json", "friction");
  try {
    parse_friction_keys(ob, &q);
    FAIL() << "unknown key accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("mu_stp"), std::string::npos) << e.what();
  }
  Json many = parse_json_text(R"({"mu_step": 0.001})", "s.json");  // 1251 hypotheses
  JsonObject om(many, "s.json", "friction");
  EXPECT_THROW(parse_friction_keys(om, &q), InputError);
  // lower_bound_loss: a fraction in [0, 1).
  FrictionParams r;
  Json lb = parse_json_text(R"({"lower_bound_loss": 0.1})", "s.json");
  JsonObject olb(lb, "s.json", "friction");
  parse_friction_keys(olb, &r);
  EXPECT_DOUBLE_EQ(r.lower_bound_loss, 0.1);
  Json lb_bad = parse_json_text(R"({"lower_bound_loss": 1.0})", "s.json");
  JsonObject olb_bad(lb_bad, "s.json", "friction");
  EXPECT_THROW(parse_friction_keys(olb_bad, &r), InputError);
  // track_mismatch_prob: a probability in (0, 1].
  for (const char* text : {R"({"track_mismatch_prob": 1.0})", R"({"track_mismatch_prob": 0.25})"}) {
    FrictionParams t;
    Json jt = parse_json_text(text, "s.json");
    JsonObject ot(jt, "s.json", "friction");
    parse_friction_keys(ot, &t);
    EXPECT_GT(t.track_mismatch_prob, 0.2);
  }
  {
    FrictionParams t;
    Json jt = parse_json_text(R"({"wheelbase_m": 2.6})", "s.json");
    JsonObject ot(jt, "s.json", "friction");
    parse_friction_keys(ot, &t);
    EXPECT_DOUBLE_EQ(t.wheelbase_m, 2.6);
    EXPECT_DOUBLE_EQ(FrictionParams{}.wheelbase_m, 0.0);
    EXPECT_DOUBLE_EQ(FrictionParams{}.track_mismatch_prob, 0.1);  // on by default (since the low-speed gate)
  }
  {
    FrictionParams t;
    Json jt = parse_json_text(R"({"min_speed_mps": 0})", "s.json");
    JsonObject ot(jt, "s.json", "friction");
    parse_friction_keys(ot, &t);
    EXPECT_DOUBLE_EQ(t.min_speed_mps, 0.0);  // 0: no gate
    EXPECT_DOUBLE_EQ(FrictionParams{}.min_speed_mps, 2.0);
  }
  for (const char* text : {R"({"track_mismatch_prob": 0})", R"({"track_mismatch_prob": 1.5})", R"({"wheelbase_m": -1})",
                           R"({"min_speed_mps": -1})", R"({"min_speed_mps": 100})"}) {
    FrictionParams t;
    Json jt = parse_json_text(text, "s.json");
    JsonObject ot(jt, "s.json", "friction");
    try {
      parse_friction_keys(ot, &t);
      ADD_FAILURE() << "accepted " << text;
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("track_mismatch_prob") != std::string::npos || what.find("wheelbase_m") != std::string::npos ||
                  what.find("min_speed_mps") != std::string::npos)
          << what;
    }
  }
}

// ---------------------------------------------------------------------------
// Toy banks: plain functions instead of a tire.

// F/Fz = -c mu for kappa < 0 (a force linear in mu), and `flat_fx` (the same
// for every hypothesis) for kappa > 0.
NominalModel toy_model(double c, double flat_fx) {
  NominalModel m;
  m.fz_nominal = 4000.0;
  m.fx0 = [c, flat_fx](double mu, double fz, double kappa) { return kappa < 0.0 ? -c * mu * fz : flat_fx * fz; };
  m.fy0 = [](double, double, double, bool) { return 0.0; };
  m.peak_fx = [c](double mu, double fz) { return MagicFormula::Peak{c * mu * fz, 0.1}; };
  m.peak_fy = [c](double mu, double fz) { return MagicFormula::Peak{c * mu * fz, 0.1}; };
  return m;  // gxa, gyk left empty: weights 1
}

TireForceEstimate base_estimate() {
  TireForceEstimate e;
  e.valid = true;
  e.healthy = true;
  e.vx = 20.0;
  for (int w = 0; w < kNumWheels; ++w) {
    e.fz[w] = 4000.0;
    e.kappa[w] = -0.5;
  }
  return e;
}

// Linear-Gaussian: y_i = c mu Fz + n_i, n_i ~ N(0, s^2), flat prior, no
// forgetting, no floor, w = 1: the posterior is N(mean(y)/(c Fz),
// s^2 / (N (c Fz)^2)) restricted to the grid.
TEST(FrictionEstimator, LinearGaussianToyMatchesClosedForm) {
  FrictionParams p;
  p.mu_step = 0.01;
  p.memory_s = 0.0;
  p.transition_rate_hz = 0.0;
  p.correlation_time_s = kDt;  // w = 1: independent samples
  p.model_error_rel = 0.0;
  p.stiffness_error_rel = 0.0;
  p.force_sigma_floor_n = 1e-3;
  p.offset_error_rel = 0.0;
  p.use_lateral = false;
  const double c = 0.8, fz = 4000.0, sigma = 800.0, mu_true = 0.62;
  FrictionEstimator est(std::make_shared<const HypothesisBank>(toy_model(c, 0.1), p), p);

  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, sigma);
  TireForceEstimate e = base_estimate();
  const int n_samples = 20;
  double sum_y = 0.0;
  for (int i = 0; i < n_samples; ++i) {
    for (int w = 0; w < kNumWheels; ++w) {
      e.fx[w] = -c * mu_true * fz + noise(rng);
      e.fx_var[w] = sigma * sigma - p.force_sigma_floor_n * p.force_sigma_floor_n;
    }
    sum_y += -e.fx[0];
    est.update(e, kDt);
  }
  const double post_mean = sum_y / n_samples / (c * fz);
  const double post_sd = sigma / std::sqrt(double(n_samples)) / (c * fz);
  ASSERT_GT(post_sd, 3 * p.mu_step);  // the grid resolves the posterior
  const HypothesisBank& b = est.bank();
  double z = 0.0;
  std::vector<double> closed(b.size());
  for (int h = 0; h < b.size(); ++h) {
    closed[h] = std::exp(-0.5 * std::pow((b.mu(h) - post_mean) / post_sd, 2));
    z += closed[h];
  }
  double m = 0.0, v = 0.0;
  for (int h = 0; h < b.size(); ++h) {
    EXPECT_NEAR(est.posterior(0)[h], closed[h] / z, 2e-5) << "mu " << b.mu(h);
    m += est.posterior(0)[h] * b.mu(h);
  }
  for (int h = 0; h < b.size(); ++h) v += est.posterior(0)[h] * std::pow(b.mu(h) - m, 2);
  EXPECT_NEAR(est.belief().wheel[0].mu_mean, post_mean, 1e-4);
  EXPECT_NEAR(std::sqrt(v), post_sd, 1e-3);
  // The 90 % interval of a Gaussian: mean -+ 1.645 sd (bins of mu_step).
  EXPECT_NEAR(est.belief().wheel[0].mu_lo, post_mean - 1.645 * post_sd, 0.6 * p.mu_step);
  EXPECT_NEAR(est.belief().wheel[0].mu_hi, post_mean + 1.645 * post_sd, 0.6 * p.mu_step);
  EXPECT_NEAR(est.belief().wheel[0].mu_map, post_mean, 0.2 * p.mu_step);
}

// Where every hypothesis predicts the same force the posterior must not move,
// whatever the noise and the variances (the pooled variance makes the
// likelihood exactly flat).
TEST(FrictionEstimator, FlatLikelihoodLeavesPriorUnchanged) {
  FrictionParams p;
  p.memory_s = 0.0;
  p.transition_rate_hz = 0.0;
  p.use_lateral = false;
  FrictionEstimator est(std::make_shared<const HypothesisBank>(toy_model(0.8, 0.3), p), p);
  TireForceEstimate e = base_estimate();
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 300.0);
  for (int i = 0; i < 20; ++i) {  // informative: braking side, force of mu = 0.5
    for (int w = 0; w < kNumWheels; ++w) {
      e.fx[w] = -0.8 * 0.5 * 4000.0 + noise(rng);
      e.fx_var[w] = 300.0 * 300.0;
      e.kappa_var[w] = 1e-4;
    }
    est.update(e, kDt);
  }
  std::vector<double> before(est.posterior(0), est.posterior(0) + est.bank().size());
  const double width = est.belief().wheel[0].mu_hi - est.belief().wheel[0].mu_lo;
  ASSERT_LT(width, 0.5);  // the posterior is not uniform: the test can see a change
  for (int i = 0; i < 400; ++i) {  // flat: kappa > 0, same force under every hypothesis
    for (int w = 0; w < kNumWheels; ++w) {
      e.kappa[w] = 0.5;
      e.fx[w] = 0.3 * 4000.0 + 5.0 * noise(rng);
      e.fz_var[w] = 200.0 * 200.0;
    }
    est.update(e, kDt);
  }
  for (int h = 0; h < est.bank().size(); ++h) EXPECT_NEAR(est.posterior(0)[h], before[h], 1e-9);
  EXPECT_NEAR(sum_posterior(est, 0), 1.0, 1e-12);
}

TEST(FrictionEstimator, AWheelTheFilterFailedToPredictGivesNoEvidence) {
  FrictionParams p;
  p.memory_s = 0.0;
  p.transition_rate_hz = 0.0;
  p.use_lateral = false;
  FrictionEstimator est(std::make_shared<const HypothesisBank>(toy_model(0.8, 0.3), p), p);
  TireForceEstimate e = base_estimate();
  e.wheel_consistent[kFL] = false;  // its speed was over the innovation gate
  for (int i = 0; i < 20; ++i) {  // informative for every wheel: braking side, force of mu = 0.5
    for (int w = 0; w < kNumWheels; ++w) {
      e.fx[w] = -0.8 * 0.5 * 4000.0;
      e.fx_var[w] = 300.0 * 300.0;
      e.kappa_var[w] = 1e-4;
    }
    est.update(e, kDt);
  }
  const int n = est.bank().size();
  for (int h = 0; h < n; ++h) EXPECT_NEAR(est.posterior(kFL)[h], 1.0 / n, 1e-12);  // the uniform prior
  // The consistent wheels learnt from the same evidence.
  EXPECT_LT(est.belief().wheel[kFR].mu_hi - est.belief().wheel[kFR].mu_lo, 0.5);
  EXPECT_NEAR(est.belief().wheel[kFR].mu_mean, 0.5, 0.1);
}

// Low-speed gate (FrictionParams::min_speed_mps): below it no wheel gives
// evidence, whatever the force and slip say, so the log posterior only
// forgets (closed form: log p <- g log p, renormalised, with no floor), the
// recent evidence decays by g per update, and no belief is confident (nor
// lent to a rear wheel). |vx| counts (reversing), a non-finite vx is below.
// At and above the gate the same estimates are evidence again; with the
// gate at 0 the slow samples are evidence.
TEST(FrictionEstimator, BelowTheObservableSpeedNoEvidenceAndNoConfidence) {
  FrictionParams p;
  p.memory_s = 1.0;
  p.transition_rate_hz = 0.0;
  p.use_lateral = false;
  p.correlation_time_s = kDt;  // w = 1
  p.track_mismatch_prob = 0.1;
  p.model_error_rel = 0.0;  // the force noise alone: sharp after a few samples
  p.offset_error_rel = 0.0;
  ASSERT_GT(p.min_speed_mps, 0.0);
  auto bank = std::make_shared<const HypothesisBank>(toy_model(0.8, 0.3), p);
  const int n = bank->size();
  const double g = std::exp(-kDt / p.memory_s);
  auto braking_at = [](TireForceEstimate* e, double mu) {
    for (int w = 0; w < kNumWheels; ++w) {
      e->fx[w] = -0.8 * mu * 4000.0;
      e->fx_var[w] = 300.0 * 300.0;
      e->kappa_var[w] = 1e-4;
    }
  };
  FrictionEstimator est(bank, p);
  TireForceEstimate e = base_estimate();
  braking_at(&e, 0.5);
  for (int i = 0; i < 40; ++i) est.update(e, kDt);
  for (int w = 0; w < kNumWheels; ++w) {
    ASSERT_TRUE(est.belief().wheel[w].confident) << w;  // above the gate: sharp and confident
    ASSERT_NEAR(est.belief().wheel[w].mu_mean, 0.5, 0.05) << w;
  }
  // Strong evidence for mu 0.2, below the gate (forward, reversing, NaN).
  braking_at(&e, 0.2);
  for (double vx : {0.9 * p.min_speed_mps, -0.9 * p.min_speed_mps, std::nan("")}) {
    e.vx = vx;
    for (int i = 0; i < 10; ++i) {
      std::vector<double> before(est.own_posterior(kFL), est.own_posterior(kFL) + n);
      const double exc_before = est.excitation(kFL);
      est.update(e, kDt);
      double z = 0.0;
      for (int h = 0; h < n; ++h) z += std::pow(before[h], g);
      for (int h = 0; h < n; ++h) EXPECT_NEAR(est.own_posterior(kFL)[h], std::pow(before[h], g) / z, 1e-6 * (1.0 / n + before[h])) << vx << " " << h;
      EXPECT_NEAR(est.excitation(kFL), g * exc_before, 1e-9 * exc_before);
      for (int w = 0; w < kNumWheels; ++w) EXPECT_FALSE(est.belief().wheel[w].confident) << vx << " " << w;
      // The rears do not take their fronts' evidence (the fronts are not confident).
      for (int h = 0; h < n; ++h) EXPECT_EQ(est.posterior(kRL)[h], est.own_posterior(kRL)[h]);
      EXPECT_NEAR(sum_posterior(est, kFL), 1.0, 1e-12);
    }
    EXPECT_NEAR(est.belief().wheel[kFL].mu_mean, 0.5, 0.05) << vx;  // still where the evidence left it
  }
  // At the gate the same estimates are evidence again.
  e.vx = p.min_speed_mps;
  for (int i = 0; i < 200; ++i) est.update(e, kDt);
  EXPECT_NEAR(est.belief().wheel[kFL].mu_mean, 0.2, 0.05);
  EXPECT_TRUE(est.belief().wheel[kFL].confident);
  // Gate off: the slow samples are evidence.
  FrictionParams off = p;
  off.min_speed_mps = 0.0;
  FrictionEstimator slow(bank, off);
  e.vx = 0.9 * p.min_speed_mps;
  for (int i = 0; i < 40; ++i) slow.update(e, kDt);
  EXPECT_NEAR(slow.belief().wheel[kFL].mu_mean, 0.2, 0.05);
  EXPECT_TRUE(slow.belief().wheel[kFL].confident);
}

// Same track (FrictionParams::track_mismatch_prob): a rear wheel's reported
// posterior is its own times (1 - e) p_front_own + e / N, in closed form; a
// rear wheel with no evidence of its own reports that mixture but is never
// confident on its front's evidence alone; a rear whose own evidence
// contradicts its front keeps its own; e = 1 is off; the fronts never use
// the rears.
TEST(FrictionEstimator, RearWheelUsesItsSameSideFrontsEvidence) {
  FrictionParams p;
  p.memory_s = 0.0;
  p.transition_rate_hz = 0.0;
  p.use_lateral = false;
  p.correlation_time_s = kDt;  // w = 1: the fronts become confident within the 20 samples
  p.track_mismatch_prob = 0.1;
  const double e_mis = p.track_mismatch_prob;
  ASSERT_GT(e_mis, 0.0);
  ASSERT_LT(e_mis, 1.0);
  auto bank = std::make_shared<const HypothesisBank>(toy_model(0.8, 0.3), p);
  const int n = bank->size();
  {
    // Fronts: mu 0.5 (left) and 0.3 (right); rears: below min_load_n, no
    // evidence of their own.
    FrictionEstimator est(bank, p);
    TireForceEstimate e = base_estimate();
    e.fz[kRL] = e.fz[kRR] = 0.5 * p.min_load_n;
    for (int i = 0; i < 20; ++i) {
      e.fx[kFL] = -0.8 * 0.5 * 4000.0;
      e.fx[kFR] = -0.8 * 0.3 * 4000.0;
      for (int w = 0; w < kNumWheels; ++w) e.fx_var[w] = 300.0 * 300.0;
      est.update(e, kDt);
    }
    for (int side = 0; side < 2; ++side) {
      const int f = side == 0 ? kFL : kFR, r = side == 0 ? kRL : kRR;
      double s = 0.0;
      for (int h = 0; h < n; ++h) {
        EXPECT_NEAR(est.own_posterior(r)[h], 1.0 / n, 1e-12);
        // (the fronts' history is kept in float)
        EXPECT_NEAR(est.posterior(r)[h], (1.0 - e_mis) * est.own_posterior(f)[h] + e_mis / n, 1e-7) << h;
        EXPECT_EQ(est.posterior(f)[h], est.own_posterior(f)[h]);  // fronts: own only
        s += est.posterior(r)[h];
      }
      EXPECT_NEAR(s, 1.0, 1e-12);
      EXPECT_TRUE(est.belief().wheel[f].confident);
      EXPECT_FALSE(est.belief().wheel[r].confident);  // no evidence of its own
      EXPECT_NEAR(est.belief().wheel[r].mu_mean, (1.0 - e_mis) * est.belief().wheel[f].mu_mean + e_mis * 0.5 * (p.mu_min + p.mu_max), 1e-6);
    }
  }
  {
    // Rear left's own evidence at mu 1.0 against its front's 0.3: it keeps its own.
    FrictionEstimator est(bank, p);
    TireForceEstimate e = base_estimate();
    for (int i = 0; i < 20; ++i) {
      for (int w = 0; w < kNumWheels; ++w) e.fx[w] = -0.8 * 0.3 * 4000.0;
      e.fx[kRL] = -0.8 * 1.0 * 4000.0;
      for (int w = 0; w < kNumWheels; ++w) e.fx_var[w] = 300.0 * 300.0;
      est.update(e, kDt);
    }
    EXPECT_NEAR(est.belief().wheel[kFL].mu_mean, 0.3, 0.05);
    EXPECT_NEAR(est.belief().wheel[kRL].mu_mean, 1.0, 0.05);
    EXPECT_TRUE(est.belief().wheel[kRL].confident);
    // Where they agree (right side) the rear is at least as sharp as on its own.
    const WheelFriction& rr = est.belief().wheel[kRR];
    EXPECT_NEAR(rr.mu_mean, 0.3, 0.05);
    EXPECT_LE(rr.mu_hi - rr.mu_lo, est.belief().wheel[kFR].mu_hi - est.belief().wheel[kFR].mu_lo + 1e-12);
  }
  {
    // Off: e = 1, the rears report their own posterior.
    FrictionParams off = p;
    off.track_mismatch_prob = 1.0;
    FrictionEstimator est(bank, off);
    TireForceEstimate e = base_estimate();
    e.fz[kRL] = 0.5 * p.min_load_n;
    for (int i = 0; i < 20; ++i) {
      for (int w = 0; w < kNumWheels; ++w) e.fx[w] = -0.8 * 0.5 * 4000.0;
      for (int w = 0; w < kNumWheels; ++w) e.fx_var[w] = 300.0 * 300.0;
      est.update(e, kDt);
    }
    for (int h = 0; h < n; ++h) EXPECT_NEAR(est.posterior(kRL)[h], 1.0 / n, 1e-12);
  }
}

// With wheelbase_m the rear uses its front's own posterior from when the car
// was that far back (distance from |vx| dt): exactly the one recorded
// round(L / (vx dt)) updates ago; before that much history exists, the
// oldest one.
TEST(FrictionEstimator, RearUsesItsFrontsPosteriorFromOneWheelbaseBack) {
  FrictionParams p;
  p.memory_s = 0.5;
  p.use_lateral = false;
  p.track_mismatch_prob = 0.1;
  p.wheelbase_m = 2.45;  // between 24 and 25 updates of 0.1 m: no rounding at the boundary
  p.correlation_time_s = kDt;  // w = 1: the fronts become confident (only then do they lend their evidence)
  auto bank = std::make_shared<const HypothesisBank>(toy_model(0.8, 0.3), p);
  const int n = bank->size();
  FrictionEstimator est(bank, p);
  TireForceEstimate e = base_estimate();
  e.vx = -20.0;  // |vx|: reversing counts as distance too
  e.fz[kRL] = e.fz[kRR] = 0.5 * p.min_load_n;  // rears: no evidence of their own
  const int lag = 25;                           // 2.45 m at 0.1 m per update: 25 updates back
  ASSERT_LT(lag, kTrackHistory);
  std::vector<std::vector<double>> front_hist;  // FL's own posterior after each update
  std::vector<bool> front_conf;                 // ... and whether FL was confident
  for (int i = 0; i < 120; ++i) {
    const double mu = i < 60 ? 0.3 : 1.0;  // the fronts cross onto another surface
    for (int w = 0; w < kNumWheels; ++w) {
      e.fx[w] = -0.8 * mu * 4000.0;
      e.fx_var[w] = 300.0 * 300.0;
    }
    est.update(e, i == 0 ? 0.0 : kDt);
    front_hist.emplace_back(est.own_posterior(kFL), est.own_posterior(kFL) + n);
    front_conf.push_back(est.belief().wheel[kFL].confident);
    // Distance after update i: 0.1 m per update from the second on (the first has dt = 0).
    const int back = i >= lag + 1 ? i - lag : 0;
    std::vector<double> expect(n);
    double z = 0.0;
    for (int h = 0; h < n; ++h) {
      // A front that was not confident then lends nothing: the rear's own (uniform).
      expect[h] = front_conf[back] ? static_cast<float>(front_hist[back][h]) * (1.0 - p.track_mismatch_prob) + p.track_mismatch_prob / n
                                   : 1.0 / n;
      z += expect[h];
    }
    // Floored like every posterior (the surface may change during dt), renormalised.
    const double floor_p = i == 0 ? 0.0 : p.transition_rate_hz * kDt / n;
    double zf = 0.0;
    for (int h = 0; h < n; ++h) zf += std::max(expect[h] / z, floor_p);
    for (int h = 0; h < n; ++h)
      ASSERT_NEAR(est.posterior(kRL)[h], std::max(expect[h] / z, floor_p) / zf, 1e-7) << "update " << i << " h " << h;
  }
  // Both cases occurred: the front was not confident at first, and was later.
  EXPECT_FALSE(front_conf.front());
  EXPECT_TRUE(front_conf[119 - lag]);
  // The fronts crossed at update 60; the rear's belief follows one wheelbase later.
  EXPECT_NEAR(est.belief().wheel[kFL].mu_mean, 1.0, 0.05);
  EXPECT_NEAR(est.belief().wheel[kRL].mu_mean, (1.0 - p.track_mismatch_prob) * 1.0 + p.track_mismatch_prob * 0.675, 0.05);
}

// ---------------------------------------------------------------------------
// Synthetic EKBF output from a real tire

// First-order Gauss-Markov noise of standard deviation sd and correlation
// time tau, sampled every kDt: what a filter's estimation error looks like.
struct Markov {
  double x = 0.0, a, b;
  Markov(double sd, double tau) : a(std::exp(-kDt / tau)), b(sd * std::sqrt(1.0 - a * a)) {}
  double next(std::mt19937_64& g, std::normal_distribution<double>& n) { return x = a * x + b * n(g); }
};

struct SyntheticRun {
  // Inputs per time and wheel.
  std::function<double(double t, int w)> mu;
  std::function<double(double t, int w, double kappa_peak)> kappa;  // true slip ratio
  std::function<double(double t, int w)> alpha = [](double, int) { return 0.0; };
  double duration = 4.0;
  unsigned seed = 1;
  // Error model of the "EKBF".
  double force_sd = 150.0, force_rel_sd = 0.03, kappa_sd = 0.004, alpha_sd = 0.003, fz_rel_sd = 0.04;
  double tau = 0.05;
};

struct Sample {
  double t;
  PerWheel<double> mu_true, mu_equiv;  // road factor; the nominal tire's factor with the same peak
  WheelFriction wf[kNumWheels];
};

// The friction factor under which the nominal tire has the true tire's peak
// braking force at this load: what a perfect estimator using the nominal
// model can at best report when the real tire is another one.
double mu_equivalent_uncached(const MagicFormula& nominal, const MagicFormula& truth, double mu, double fz) {
  const double target = truth.peak_fx(fz, road_for_mu(mu)).force;
  double lo = 0.01, hi = 3.0;
  for (int i = 0; i < 50; ++i) {
    const double m = 0.5 * (lo + hi);
    (nominal.peak_fx(fz, road_for_mu(m)).force < target ? lo : hi) = m;
  }
  return 0.5 * (lo + hi);
}

// Peak searches are slow (hundreds of tire evaluations): memoise per (mu, Fz).
struct PeakCache {
  const MagicFormula* nominal;
  const MagicFormula* truth;
  std::map<std::pair<double, double>, std::pair<double, double>> memo;  // -> (mu_equiv, kappa_peak)
  const std::pair<double, double>& get(double mu, double fz) {
    auto it = memo.find({mu, fz});
    if (it == memo.end())
      it = memo.emplace(std::pair{mu, fz}, std::pair{mu_equivalent_uncached(*nominal, *truth, mu, fz),
                                                     truth->peak_fx(fz, road_for_mu(mu)).slip})
               .first;
    return it->second;
  }
};

const PerWheel<double> kFz{4600.0, 4600.0, 2700.0, 2700.0};  // braking at about 0.8 g

std::vector<Sample> run(const SyntheticRun& r, FrictionEstimator* est, const MagicFormula& nominal,
                        const MagicFormula& truth) {
  std::mt19937_64 rng(r.seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<Markov> ef(4, Markov(1.0, r.tau)), ey(4, Markov(1.0, r.tau)), ek(4, Markov(r.kappa_sd, r.tau)),
      ea(4, Markov(r.alpha_sd, r.tau)), ez(4, Markov(r.fz_rel_sd, r.tau));
  std::vector<Sample> out;
  PeakCache cache{&nominal, &truth, {}};
  for (int i = 0; i * kDt < r.duration; ++i) {
    const double t = i * kDt;
    TireForceEstimate e;
    e.t = t;
    e.valid = true;
    e.vx = 25.0;
    Sample s{};
    s.t = t;
    for (int w = 0; w < kNumWheels; ++w) {
      const double mu = r.mu(t, w), fz = kFz[w];
      const auto& [mu_eq, kpk] = cache.get(mu, fz);
      const double kappa = r.kappa(t, w, kpk), alpha = r.alpha(t, w);
      const bool mirror = !is_left(w);
      const auto f = truth.eval_d(fz, kappa, alpha, 0.0, 25.0, road_for_mu(mu), mirror);
      const double sdx = std::hypot(r.force_sd, r.force_rel_sd * f.fx);
      const double sdy = std::hypot(r.force_sd, r.force_rel_sd * f.fy);
      e.fx[w] = f.fx + sdx * ef[w].next(rng, n01);
      e.fy[w] = f.fy + sdy * ey[w].next(rng, n01);
      e.kappa[w] = kappa + ek[w].next(rng, n01);
      e.alpha[w] = alpha + ea[w].next(rng, n01);
      e.fz[w] = fz * (1.0 + ez[w].next(rng, n01));
      e.fx_var[w] = sdx * sdx;
      e.fy_var[w] = sdy * sdy;
      e.kappa_var[w] = r.kappa_sd * r.kappa_sd;
      e.alpha_var[w] = r.alpha_sd * r.alpha_sd;
      e.fz_var[w] = std::pow(r.fz_rel_sd * fz, 2);
      s.mu_true[w] = mu;
      s.mu_equiv[w] = mu_eq;
    }
    const FrictionBelief& b = est->update(e, kDt);
    for (int w = 0; w < kNumWheels; ++w) s.wf[w] = b.wheel[w];
    out.push_back(s);
  }
  return out;
}

class SyntheticTire : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    nominal_ = new MagicFormula(load_tir_file(kNominalTire));
    truth_ = new MagicFormula(load_tir_file(kTruthTire));
    bank_ = new std::shared_ptr<const HypothesisBank>(
        std::make_shared<const HypothesisBank>(nominal_from_magic_formula(*nominal_), FrictionParams{}));
  }
  static void TearDownTestSuite() {
    delete bank_;
    delete truth_;
    delete nominal_;
  }
  FrictionEstimator make() const { return FrictionEstimator(*bank_, FrictionParams{}); }
  static MagicFormula* nominal_;
  static MagicFormula* truth_;
  static std::shared_ptr<const HypothesisBank>* bank_;
};
MagicFormula* SyntheticTire::nominal_ = nullptr;
MagicFormula* SyntheticTire::truth_ = nullptr;
std::shared_ptr<const HypothesisBank>* SyntheticTire::bank_ = nullptr;

// ABS-like slip: cruising until t0, then cycling about the peak slip of the
// true tire, between 0.5 and 1.6 times it, at 5 Hz.
double abs_slip(double t, double t0, double kpk) {
  if (t < t0) return 0.002;
  const double ramp = std::min(1.0, (t - t0) / 0.1);
  return -kpk * ramp * (1.05 + 0.55 * std::sin(2 * M_PI * 5.0 * (t - t0)));
}

TEST_F(SyntheticTire, BankReproducesNominalTire) {
  // The tables are an approximation of the tire: check them against direct
  // evaluations off the grid nodes (sanity of the tabulation, not a test
  // against the estimator's own output).
  const HypothesisBank& b = **bank_;
  std::array<float, kMaxFrictionHypotheses> f{}, d{};
  for (double fz : {1500.0, 3300.0, 6100.0})
    for (double kappa : {-0.6, -0.13, -0.037, 0.011, 0.21}) {
      b.fx_row(fz, kappa, f.data(), d.data());
      for (int h = 0; h < b.size(); h += 5) {
        const double ref = nominal_->eval_d(fz, kappa, 0, 0, nominal_->longvl(), road_for_mu(b.mu(h))).fx;
        EXPECT_NEAR(f[h] * fz, ref, 0.02 * fz * b.mu(h) + 5.0) << fz << " " << kappa << " " << b.mu(h);
      }
    }
  // Peak table against the tire's own peak search.
  const auto pk = b.peak_fx(0.65, 3700.0);
  const auto ref = nominal_->peak_fx(3700.0, road_for_mu(0.65));
  EXPECT_NEAR(pk.force, ref.force, 0.01 * ref.force);
  EXPECT_NEAR(pk.slip, ref.slip, 0.1 * ref.slip);
}

TEST_F(SyntheticTire, PosteriorSumsToOneAndBeliefIsOrdered) {
  FrictionEstimator est = make();
  SyntheticRun r;
  r.mu = [](double, int) { return 0.55; };
  r.kappa = [](double t, int, double kpk) { return abs_slip(t, 0.3, kpk); };
  r.alpha = [](double t, int) { return 0.03 * std::sin(3.0 * t); };
  r.duration = 1.5;
  const auto out = run(r, &est, *nominal_, *truth_);
  for (int w = 0; w < kNumWheels; ++w) {
    EXPECT_NEAR(sum_posterior(est, w), 1.0, 1e-12);
    for (int h = 0; h < est.bank().size(); ++h) EXPECT_GE(est.posterior(w)[h], 0.0);
  }
  for (const Sample& s : out)
    for (const WheelFriction& f : s.wf) {
      ASSERT_LE(f.mu_lo, f.mu_mean);
      ASSERT_LE(f.mu_mean, f.mu_hi);
      ASSERT_GE(f.fx_peak, 0.0);
      ASSERT_GT(f.kappa_peak, 0.0);
    }
}

TEST_F(SyntheticTire, IdenticalInputsGiveIdenticalBeliefs) {
  FrictionEstimator a = make(), b = make();
  SyntheticRun r;
  r.mu = [](double t, int) { return t < 1.0 ? 0.9 : 0.35; };
  r.kappa = [](double t, int, double kpk) { return abs_slip(t, 0.2, kpk); };
  r.duration = 2.0;
  const auto oa = run(r, &a, *nominal_, *truth_);
  const auto ob = run(r, &b, *nominal_, *truth_);
  ASSERT_EQ(oa.size(), ob.size());
  for (std::size_t i = 0; i < oa.size(); ++i)
    ASSERT_EQ(0, std::memcmp(oa[i].wf, ob[i].wf, sizeof oa[i].wf)) << "sample " << i;
  // reset() returns to the state of a fresh estimator.
  a.reset();
  const auto oc = run(r, &a, *nominal_, *truth_);
  for (std::size_t i = 0; i < oa.size(); ++i) ASSERT_EQ(0, std::memcmp(oa[i].wf, oc[i].wf, sizeof oa[i].wf));
}

// Braking with ABS-like slip on each surface. With the nominal tire as the
// truth (the closed loop's case: the plant and the estimator read the same
// .tir): within 0.05 of the true friction from 0.5 s after the brake onset
// on. With another tire as the truth: within 0.10 of the friction under which
// the nominal tire has the true tire's peak (the curves differ in shape away
// from the peak, so no friction factor fits them exactly). In both, the
// 90 % interval covers the truth in at least 85 % of those samples.
void braking_case(const MagicFormula& nominal, const MagicFormula& truth,
                  std::shared_ptr<const HypothesisBank> bank, double tol, const char* name) {
  long inside = 0, total = 0;
  for (double mu : {1.0, 0.7, 0.3, 0.1})
    for (unsigned seed : {1u, 2u, 3u}) {
      FrictionEstimator est(bank, FrictionParams{});
      SyntheticRun r;
      r.seed = seed;
      r.mu = [mu](double, int) { return mu; };
      r.kappa = [](double t, int, double kpk) { return abs_slip(t, 0.5, kpk); };
      r.duration = 3.5;
      const auto out = run(r, &est, nominal, truth);
      double worst = 0.0;
      long within = 0, n_after = 0;
      for (const Sample& s : out) {
        if (getenv("MU_DEBUG") && seed == 2 && mu < 0.2 && int(s.t / kDt) % 10 == 0)
          printf("%.2f %.3f | %.3f %.3f %.3f | %.3f %.3f %.3f %.3f\n", s.t, s.mu_equiv[0], s.wf[0].mu_lo, s.wf[0].mu_mean,
                 s.wf[0].mu_hi, s.wf[1].mu_mean, s.wf[2].mu_mean, s.wf[3].mu_mean, s.wf[2].mu_hi - s.wf[2].mu_lo);
        if (s.t < 1.0) continue;
        for (int w = 0; w < kNumWheels; ++w) {
          worst = std::max(worst, std::abs(s.wf[w].mu_mean - s.mu_equiv[w]));
          within += std::abs(s.wf[w].mu_mean - s.mu_equiv[w]) <= tol;
          ++n_after;
          inside += s.wf[w].mu_lo <= s.mu_equiv[w] && s.mu_equiv[w] <= s.wf[w].mu_hi;
          ++total;
        }
      }
      // At least 95 % of the samples within tol (the worst case is printed:
      // README.md, "Bayesian road-friction identification", reports it; it
      // exceeds tol in some seeds).
      EXPECT_GE(double(within) / n_after, 0.95) << name << " mu " << mu << " seed " << seed;
      EXPECT_LE(worst, 2.5 * tol) << name << " mu " << mu << " seed " << seed;
      EXPECT_TRUE(out.back().wf[kFL].confident) << name << " mu " << mu;
      printf("%s mu %.1f seed %u: after 0.5 s, %.1f %% of samples within %.2f, worst %.3f\n", name, mu, seed,
             100.0 * within / n_after, tol, worst);
    }
  const double coverage = double(inside) / total;
  printf("%s: coverage of the 90 %% interval %.3f over %ld samples\n", name, coverage, total);
  EXPECT_GE(coverage, 0.85) << name;
}

TEST_F(SyntheticTire, BrakingConvergesAndIsCalibratedSameTire) {
  braking_case(*nominal_, *nominal_, *bank_, 0.05, "same tire");
}

TEST_F(SyntheticTire, BrakingConvergesAndIsCalibratedOtherTire) {
  braking_case(*nominal_, *truth_, *bank_, 0.10, "other tire");
}

// Gentle braking in the linear region and coasting: the hypotheses predict
// nearly the same force, so the interval must stay wide and keep the truth.
TEST_F(SyntheticTire, LinearRegionAndCoastingDoNotSharpen) {
  for (const MagicFormula* truth : {nominal_, truth_})
    for (double amplitude : {0.0, 0.004}) {
      const char* name = truth == nominal_ ? "same tire" : "other tire";
      FrictionEstimator est = make();
      SyntheticRun r;
      r.mu = [](double, int) { return 0.7; };
      r.kappa = [amplitude](double t, int, double) { return -amplitude * (1.0 + 0.5 * std::sin(2 * M_PI * t)); };
      r.duration = 6.0;
      const auto out = run(r, &est, *nominal_, *truth);
      const double prior_width = est.bank().mu(est.bank().size() - 1) - est.bank().mu(0);
      if (getenv("MU_DEBUG"))
        for (const Sample& s : out)
          if (int(s.t / kDt) % 10 == 0)
            printf("%.2f %.3f | %.3f %.3f %.3f %.3f\n", s.t, s.mu_equiv[0], s.wf[0].mu_lo, s.wf[0].mu_mean,
                   s.wf[0].mu_hi, s.wf[0].mu_map);
      double min_width = prior_width;
      long covered = 0, n = 0;
      for (const Sample& s : out)
        for (int w = 0; w < kNumWheels; ++w) {
          min_width = std::min(min_width, s.wf[w].mu_hi - s.wf[w].mu_lo);
          covered += s.wf[w].mu_lo <= s.mu_true[w] && s.mu_true[w] <= s.wf[w].mu_hi;
          ++n;
          EXPECT_FALSE(s.wf[w].confident) << name << " kappa " << amplitude << " t " << s.t;
        }
      printf("%s, kappa amplitude %.3f: narrowest 90 %% interval %.3f (grid %.3f), covers mu_true in %.1f %%\n", name,
             amplitude, min_width, prior_width, 100.0 * covered / n);
      // Not sharpening: the interval never narrows below 40 % of the grid (a
      // braking run narrows it to < 10 % within 0.5 s) and keeps the truth.
      EXPECT_GE(min_width, 0.4 * prior_width) << name << " kappa " << amplitude;
      EXPECT_GE(double(covered) / n, 0.99) << name << " kappa " << amplitude;
    }
}

// A change of surface during ABS braking is followed within 0.5 s, both ways;
// and with split friction each side reports its own.
TEST_F(SyntheticTire, JumpIsFollowedWithinHalfASecond) {
  for (const MagicFormula* truth : {nominal_, truth_})
    for (auto [from, to] : {std::pair{1.0, 0.2}, std::pair{0.2, 1.0}, std::pair{0.8, 0.5}}) {
      const double tol = truth == nominal_ ? 0.05 : 0.10;  // as in the braking cases
      FrictionEstimator est = make();
      SyntheticRun r;
      const double tj = 2.0;
      r.mu = [from = from, to = to, tj](double t, int) { return t < tj ? from : to; };
      r.kappa = [](double t, int, double kpk) { return abs_slip(t, 0.3, kpk); };
      r.duration = 3.5;
      const auto out = run(r, &est, *nominal_, *truth);
      double first_in = -1.0;  // first time after the jump with every wheel within tol
      long within = 0, n_after = 0;
      for (const Sample& s : out) {
        if (s.t < tj) continue;
        bool ok = true;
        for (int w = 0; w < kNumWheels; ++w) ok = ok && std::abs(s.wf[w].mu_mean - s.mu_equiv[w]) <= tol;
        if (ok && first_in < 0) first_in = s.t - tj;
        if (s.t >= tj + 0.5) {
          for (int w = 0; w < kNumWheels; ++w) within += std::abs(s.wf[w].mu_mean - s.mu_equiv[w]) <= tol;
          n_after += kNumWheels;
        }
      }
      EXPECT_GE(first_in, 0.0) << from << " -> " << to;
      EXPECT_LE(first_in, 0.5) << from << " -> " << to;
      GRIPLAB_TARGET(double(within) / n_after >= 0.95, (truth == nominal_ ? "same tire " : "other tire ") << from << " -> " << to << ": "
                                                        << 100.0 * within / n_after << " % of samples within " << tol
                                                        << " from 0.5 s after the jump, target 95 %");
      printf("%s %.1f -> %.1f: all wheels within %.2f %.3f s after the jump; from +0.5 s on %.1f %% of samples\n",
             truth == nominal_ ? "same tire" : "other tire", from, to, tol, first_in, 100.0 * within / n_after);
    }
  GRIPLAB_TARGETS_DONE();
}

TEST_F(SyntheticTire, SplitFrictionSidesAreIndependent) {
  FrictionEstimator est = make();
  SyntheticRun r;
  r.mu = [](double, int w) { return is_left(w) ? 0.9 : 0.25; };
  r.kappa = [](double t, int, double kpk) { return abs_slip(t, 0.3, kpk); };
  r.duration = 2.0;
  const auto out = run(r, &est, *nominal_, *truth_);
  const Sample& s = out.back();
  for (int w = 0; w < kNumWheels; ++w) EXPECT_NEAR(s.wf[w].mu_mean, s.mu_equiv[w], 0.05) << "wheel " << w;
}

// Cornering near the limit with no braking: the lateral likelihood alone
// identifies the friction.
TEST_F(SyntheticTire, LateralExcitationIdentifiesFriction) {
  FrictionEstimator est = make();
  SyntheticRun r;
  r.mu = [](double, int) { return 0.6; };
  r.kappa = [](double, int, double) { return 0.0; };
  r.alpha = [](double t, int) { return std::min(1.0, t / 1.0) * (0.09 + 0.04 * std::sin(2 * M_PI * 2 * t)); };
  r.duration = 3.0;
  const auto out = run(r, &est, *nominal_, *truth_);
  // Lateral equivalence differs from the longitudinal one: compare with the
  // road's factor, within the two tires' difference in lateral peak.
  const double ratio = truth_->peak_fy(4600, road_for_mu(0.6)).force / nominal_->peak_fy(4600, road_for_mu(0.6)).force;
  for (int w = 0; w < kNumWheels; ++w)
    EXPECT_NEAR(out.back().wf[w].mu_mean, 0.6 * ratio, 0.08) << "wheel " << w << " ratio " << ratio;
}

TEST_F(SyntheticTire, InvalidEstimateGivesNoEvidence) {
  FrictionEstimator est = make();
  TireForceEstimate e;
  e.valid = false;
  e.vx = 25.0;  // above the low-speed gate: only `valid` withholds the evidence
  for (int w = 0; w < kNumWheels; ++w) {
    e.fz[w] = 4000;
    e.fx[w] = -3000;
    e.kappa[w] = -0.1;
  }
  for (int i = 0; i < 100; ++i) est.update(e, kDt);
  for (int h = 1; h < est.bank().size(); ++h) EXPECT_DOUBLE_EQ(est.posterior(0)[h], est.posterior(0)[0]);
  EXPECT_FALSE(est.belief().wheel[0].confident);
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// Braking that stays below the peak slip of the higher hypotheses (as the
// baseline ABS does on a dry road): they predict nearly the same force, so
// the upper side of the posterior stays open, but the lower hypotheses are
// ruled out. The belief is then confident through its lower bound: its peaks
// are exactly the bank's peaks at mu_lo (not at the mean), and mu_lo is
// below the truth (a bound a controller can act on without overbraking).
TEST_F(SyntheticTire, OneSidedBeliefActsOnItsLowerBound) {
  const FrictionParams prm;
  for (double mu : {1.2, 1.0}) {
    FrictionEstimator est = make();
    SyntheticRun r;
    r.mu = [mu](double, int) { return mu; };
    // Cycling between 0.3 and 0.7 of the true peak slip.
    r.kappa = [](double t, int, double kpk) {
      return t < 0.5 ? 0.002 : -kpk * (0.5 + 0.2 * std::sin(2 * M_PI * 5.0 * (t - 0.5)));
    };
    r.duration = 3.0;
    const auto out = run(r, &est, *nominal_, *nominal_);
    long one_sided = 0, below = 0, n = 0;
    for (const Sample& s : out) {
      if (s.t < 1.0) continue;
      for (int w = 0; w < kNumWheels; ++w) {
        const WheelFriction& f = s.wf[w];
        ++n;
        below += f.mu_lo <= mu;
        if (!f.confident || f.mu_hi - f.mu_lo <= prm.confident_width) continue;
        ++one_sided;
        EXPECT_GE(f.mu_lo, (1.0 - prm.lower_bound_loss) * f.mu_mean);
      }
    }
    // One more step without evidence at a known load (dt ~ 0: the posterior
    // stays): the peaks are the bank's at mu_lo and that load, exactly.
    TireForceEstimate e;
    e.valid = false;
    e.vx = 20.0;  // above the low-speed gate (a standing car is never confident)
    for (int w = 0; w < kNumWheels; ++w) e.fz[w] = kFz[w];
    est.update(e, 1e-12);
    const WheelFriction& f = est.belief().wheel[kFL];
    printf("mu %.1f: %.0f %% of the samples one-sided and confident, mu_lo below the truth in %.1f %%; last: %.3f / %.3f / %.3f\n",
           mu, 100.0 * one_sided / n, 100.0 * below / n, f.mu_lo, f.mu_mean, f.mu_hi);
    EXPECT_GT(one_sided, n / 2) << mu;
    EXPECT_GE(double(below) / n, 0.95) << mu;
    ASSERT_TRUE(f.confident);
    ASSERT_GT(f.mu_hi - f.mu_lo, prm.confident_width);
    EXPECT_EQ(f.fx_peak, est.bank().peak_fx(f.mu_lo, kFz[kFL]).force);
    EXPECT_EQ(f.kappa_peak, est.bank().peak_fx(f.mu_lo, kFz[kFL]).slip);
    EXPECT_LT(f.fx_peak, est.bank().peak_fx(f.mu_mean, kFz[kFL]).force);
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// The per-step path reads the tables through cells located once per wheel
// (HypothesisBank::Cell, Rows, peaks()); interpolating the rows by the
// documented formula gives exactly the point lookups fx_row / fy_row, and
// the cell weights and peaks are the point ones.
TEST(HypothesisBank, CellLookupsAreThePointLookups) {
  const MagicFormula tire(load_tir_file(kNominalTire));
  const HypothesisBank b(nominal_from_magic_formula(tire), FrictionParams{});
  std::vector<float> f(kMaxFrictionHypotheses), d(kMaxFrictionHypotheses);
  for (double fz : {250.0, 1500.0, 4321.0, 9000.0, 20000.0})
    for (double s : {-2.0, -0.3, -0.041, -0.002, 0.0, 0.013, 0.2, 0.7}) {
      const HypothesisBank::Cell load = b.load_cell(fz), kc = b.kappa_cell(s), ac = b.alpha_cell(0.5 * s);
      for (int dir = 0; dir < 3; ++dir) {
        HypothesisBank::Rows r;
        if (dir == 0) {
          b.fx_row(fz, s, f.data(), d.data());
          r = b.fx_rows(load, kc);
        } else {
          b.fy_row(dir - 1, fz, 0.5 * s, f.data(), d.data());
          r = b.fy_rows(dir - 1, load, ac);
        }
        for (int h = 0; h < b.size(); ++h) {
          const float fh = r.wl0 * (r.ws0 * r.a0[h] + r.ws1 * r.a1[h]) + r.wl1 * (r.ws0 * r.b0[h] + r.ws1 * r.b1[h]);
          const float dh = (r.wl0 * (r.a1[h] - r.a0[h]) + r.wl1 * (r.b1[h] - r.b0[h])) * r.inv_ds;
          ASSERT_EQ(fh, f[h]) << fz << " " << s << " " << dir << " " << h;
          ASSERT_EQ(dh, d[h]) << fz << " " << s << " " << dir << " " << h;
        }
      }
      EXPECT_EQ(b.gxa(kc, ac), b.gxa(s, 0.5 * s));
      EXPECT_EQ(b.gyk(kc, ac), b.gyk(s, 0.5 * s));
      for (double mu : {0.01, 0.3, 0.77, 2.0}) {
        const HypothesisBank::Peaks pk = b.peaks(mu, fz);
        EXPECT_EQ(pk.fx.force, b.peak_fx(mu, fz).force);
        EXPECT_EQ(pk.fx.slip, b.peak_fx(mu, fz).slip);
        EXPECT_EQ(pk.fy.force, b.peak_fy(mu, fz).force);
        EXPECT_EQ(pk.fy.slip, b.peak_fy(mu, fz).slip);
      }
    }
}

// The update (four wheels at once, float likelihoods with polynomial exp and
// log) against a plain double-precision implementation of the header's
// equations, one wheel at a time, on braking and cornering estimates with
// gated samples (low speed, an inconsistent wheel, a low load, a NaN force)
// and dt changes: every posterior probability within 1e-4, the belief's
// mean within 1e-4 and its interval within 2e-3 (the float rounding of the
// likelihood is the difference). Rears on their own evidence
// (track_mismatch_prob = 1) so that the belief is the own posterior's.
TEST(FrictionEstimator, UpdateMatchesAPlainReferenceOfTheEquations) {
  const MagicFormula tire(load_tir_file(kNominalTire));
  FrictionParams p;
  p.track_mismatch_prob = 1.0;
  auto bank = std::make_shared<const HypothesisBank>(nominal_from_magic_formula(tire), p);
  FrictionEstimator est(bank, p);
  const int n = bank->size();
  std::vector<std::vector<double>> lp(kNumWheels, std::vector<double>(n, -std::log(double(n))));
  std::mt19937_64 rng(5);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::vector<float> f(kMaxFrictionHypotheses), d(kMaxFrictionHypotheses);
  const double n_mem = std::max(1.0, p.memory_s / p.correlation_time_s);
  for (int i = 0; i < 800; ++i) {
    const double t = i * kDt, dt = (i % 200 == 150) ? 2 * kDt : kDt;
    TireForceEstimate e;
    e.valid = true;
    e.vx = (i > 300 && i < 340) ? 1.0 : 25.0;  // a low-speed gap
    for (int w = 0; w < kNumWheels; ++w) {
      const double mu = w == kFR ? 0.3 : (i < 400 ? 0.9 : 0.5);
      const double fz = (w < 2 ? 4500.0 : 2800.0) * (1.0 + 0.1 * std::sin(0.02 * i + w));
      const double kappa = -0.08 * std::sqrt(mu) * (1.0 + 0.7 * std::sin(2 * M_PI * 5 * t + w));
      const double alpha = 0.04 * std::sin(1.3 * t + w);
      const auto fr = tire.eval_d(fz, kappa, alpha, 0.0, 25.0, road_for_mu(mu), !is_left(w));
      e.fz[w] = fz;
      e.kappa[w] = kappa;
      e.alpha[w] = alpha;
      e.fx[w] = fr.fx + 150.0 * N01(rng);
      e.fy[w] = fr.fy + 150.0 * N01(rng);
      e.fx_var[w] = e.fy_var[w] = 150.0 * 150.0;
      e.kappa_var[w] = 1.6e-5;
      e.alpha_var[w] = 1e-5;
      e.fz_var[w] = 200.0 * 200.0;
    }
    e.wheel_consistent[kRL] = !(i > 500 && i < 520);
    if (i > 600 && i < 620) e.fz[kRR] = 0.5 * p.min_load_n;
    if (i == 700) e.fx[kFL] = std::nan("");
    const FrictionBelief& b = est.update(e, dt);

    // Reference.
    const double g = std::exp(-dt / p.memory_s), we = std::min(1.0, dt / p.correlation_time_s);
    const double floor_p = p.transition_rate_hz * dt / n;
    const bool evidence = std::abs(e.vx) >= p.min_speed_mps;
    for (int w = 0; w < kNumWheels; ++w) {
      std::vector<double> ll(n, 0.0);
      if (evidence && e.wheel_consistent[w] && e.fz[w] >= p.min_load_n) {
        for (int dir = 0; dir < 2; ++dir) {
          const double force = dir == 0 ? e.fx[w] : e.fy[w];
          if (!std::isfinite(force)) continue;
          const double slip = dir == 0 ? e.kappa[w] : e.alpha[w];
          const double slip_var = dir == 0 ? e.kappa_var[w] : e.alpha_var[w];
          double gw;
          if (dir == 0) {
            bank->fx_row(e.fz[w], slip, f.data(), d.data());
            gw = bank->gxa(e.kappa[w], e.alpha[w]);
          } else {
            bank->fy_row(is_left(w) ? 0 : 1, e.fz[w], slip, f.data(), d.data());
            gw = bank->gyk(e.kappa[w], e.alpha[w]);
          }
          const double k = e.fz[w] * gw;
          for (int h = 0; h < n; ++h) {
            const double fh = k * f[h], sh = k * d[h];
            const double r = force - fh;
            const double a = 150.0 * 150.0 + p.force_sigma_floor_n * p.force_sigma_floor_n +
                             std::pow(fh / e.fz[w], 2) * e.fz_var[w];
            const double bb = sh * sh * (slip_var + std::pow(p.stiffness_error_rel * slip, 2));
            const double m = n_mem * std::pow(p.offset_error_rel * e.fz[w], 2) + std::pow(p.model_error_rel * fh, 2);
            const double q = a + m, s2 = (a + bb) * q / a;
            ll[h] += -0.5 * (r * r / s2 + std::log(q));
          }
        }
      }
      double mx = -1e300;
      for (int h = 0; h < n; ++h) {
        lp[w][h] = g * lp[w][h] + we * ll[h];
        mx = std::max(mx, lp[w][h]);
      }
      std::vector<double> pr(n);
      double s = 0.0;
      for (int h = 0; h < n; ++h) s += pr[h] = std::exp(lp[w][h] - mx);
      double s2 = 0.0;
      for (int h = 0; h < n; ++h) s2 += pr[h] = std::max(pr[h] / s, floor_p);
      double mean = 0.0, c = 0.0, lo = std::nan(""), hi = std::nan("");
      for (int h = 0; h < n; ++h) {
        pr[h] /= s2;
        lp[w][h] = std::log(pr[h]);
        mean += pr[h] * bank->mu(h);
        const double step = bank->mu_step(), left = bank->mu(h) - 0.5 * step;
        if (std::isnan(lo) && c + pr[h] >= 0.05) lo = left + step * (0.05 - c) / pr[h];
        if (std::isnan(hi) && c + pr[h] >= 0.95) hi = left + step * (0.95 - c) / pr[h];
        c += pr[h];
      }
      for (int h = 0; h < n; ++h) ASSERT_NEAR(est.own_posterior(w)[h], pr[h], 1e-4) << "update " << i << " wheel " << w << " h " << h;
      ASSERT_NEAR(b.wheel[w].mu_mean, mean, 1e-4) << "update " << i << " wheel " << w;
      ASSERT_NEAR(b.wheel[w].mu_lo, lo, 2e-3) << "update " << i << " wheel " << w;
      ASSERT_NEAR(b.wheel[w].mu_hi, hi, 2e-3) << "update " << i << " wheel " << w;
      ASSERT_NEAR(sum_posterior(est, w), 1.0, 1e-12);
    }
  }
  // The run was informative: the fronts found their roads.
  EXPECT_NEAR(est.belief().wheel[kFR].mu_mean, 0.3, 0.1);
  EXPECT_NEAR(est.belief().wheel[kFL].mu_mean, 0.5, 0.1);
}

// The AVX2 loops (chosen at run time) against the generic ones: the same
// bits in every output after every update, over grids of several sizes
// (not multiples of 4 or 8, and 126 hypotheses), both directions, one
// direction, no memory, no floor, the same-track rule with and without a
// delay, and the inputs that change the code path (surface jumps, low-speed
// gaps, invalid / unhealthy estimates, inconsistent wheels, locked wheels
// (pooled), low and huge loads, NaN forces, slips, variances and loads, dt
// of 0, NaN, < 0, 0.02).
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(FrictionEstimator, Avx2LoopsGiveTheSameBitsAsTheGenericOnes) {
  if (!FrictionEstimator::avx2_available()) GTEST_SKIP() << "no AVX2 on this CPU";
  const MagicFormula nominal(load_tir_file(kNominalTire)), truth(load_tir_file(kTruthTire));
  for (int cfg = 0; cfg < 9; ++cfg) {
    FrictionParams p;
    if (cfg == 1) p.mu_step = 0.01;                          // 126 hypotheses
    if (cfg == 2) p.mu_step = 0.1;                           // 13
    if (cfg == 3) p.mu_max = 1.35;                           // 27
    if (cfg == 4) p.track_mismatch_prob = 1.0;               // rears on their own evidence
    if (cfg == 5) p.wheelbase_m = 2.7;                       // delayed same-track evidence
    if (cfg == 6) p.use_lateral = false, p.memory_s = 0.0;   // x only, no forgetting
    if (cfg == 7) p.use_longitudinal = false, p.transition_rate_hz = 0.0;  // y only, no floor
    if (cfg == 8) p.mu_step = 0.07, p.min_speed_mps = 0.0;   // 18
    auto bank = std::make_shared<const HypothesisBank>(nominal_from_magic_formula(nominal), p);
    FrictionEstimator gen(bank, p), vec(bank, p);
    gen.use_avx2(false);
    ASSERT_FALSE(gen.uses_avx2());
    ASSERT_TRUE(vec.uses_avx2());
    const int n = bank->size();
    std::mt19937_64 rng(100 + cfg);
    std::normal_distribution<double> N(0.0, 1.0);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    double mu_side[2] = {0.9, 0.4};
    long mixed = 0;
    for (int i = 0; i < 1500; ++i) {
      const double t = i * kDt;
      if (i % 500 == 250) mu_side[0] = 0.1 + 1.1 * U(rng), mu_side[1] = 0.1 + 1.1 * U(rng);
      TireForceEstimate e;
      e.t = t;
      e.valid = !(i > 100 && i < 110);
      e.healthy = !(i > 1200 && i < 1230);
      e.vx = (i % 700 > 600 && i % 700 < 640) ? 1.0 + 0.5 * U(rng) : 25.0 - 0.01 * i;
      for (int w = 0; w < kNumWheels; ++w) {
        const double mu = mu_side[is_left(w) ? 0 : 1];
        const double fz = (w < 2 ? 4500.0 : 2800.0) * (1.0 + 0.3 * std::sin(0.01 * i + w));
        const double phase = std::fmod(t, 3.0);
        double kappa = phase < 0.5 ? 0.002 * N(rng) : -0.1 * std::sqrt(mu) * (1.0 + 0.8 * std::sin(2 * M_PI * 5 * t + w));
        if (i % 900 > 850) kappa = -0.6 - 0.3 * U(rng);  // locked
        const double alpha = (phase > 2.0 ? 0.08 : 0.02) * std::sin(1.3 * t + w) + 0.003 * N(rng);
        const auto fr = truth.eval_d(fz, kappa, alpha, 0.0, 25.0, road_for_mu(mu), !is_left(w));
        e.fz[w] = fz * (1.0 + 0.05 * N(rng));
        e.kappa[w] = kappa + 0.004 * N(rng);
        e.alpha[w] = alpha + 0.003 * N(rng);
        e.fx[w] = fr.fx + 150.0 * N(rng);
        e.fy[w] = fr.fy + 150.0 * N(rng);
        e.fx_var[w] = e.fy_var[w] = 150.0 * 150.0 * (1.0 + U(rng));
        e.kappa_var[w] = 1.6e-5 * (1.0 + U(rng));
        e.alpha_var[w] = 1e-5;
        e.fz_var[w] = 200.0 * 200.0;
        e.wheel_consistent[w] = (i + 97 * w) % 600 >= 15;
        e.locked[w] = i % 900 > 850 && (i / 900 + w) % 3 != 0;  // pooled locked-wheel evidence
        if (e.locked[w]) e.fx_locked_sum += e.fx[w];
      }
      e.fx_locked_sum_var = 4.0 * 150.0 * 150.0;
      if (i % 500 == 20) e.fz[i % 4] = 100.0;
      if (i % 433 == 7) e.fx[i % 4] = std::nan("");
      if (i % 437 == 9) e.fy[(i + 1) % 4] = std::nan("");
      if (i % 311 == 3) e.kappa[(i + 2) % 4] = std::nan("");
      if (i % 313 == 5) e.alpha[(i + 3) % 4] = std::nan("");
      if (i % 317 == 11) e.fx_var[i % 4] = std::nan("");
      if (i % 319 == 13) e.fz[(i + 1) % 4] = std::nan("");
      if (i % 331 == 17) e.fz_var[(i + 2) % 4] = std::nan("");
      if (i % 341 == 19) e.kappa_var[(i + 3) % 4] = -1.0;
      if (i % 347 == 21) e.fz[i % 4] = 30000.0;
      if (i % 353 == 23) e.vx = std::nan("");
      double dt = kDt;
      if (i % 400 == 123) dt = 0.0;
      if (i % 401 == 124) dt = std::nan("");
      if (i % 402 == 125) dt = -kDt;
      if (i % 300 > 280) dt = 4 * kDt;
      const FrictionBelief& a = gen.update(e, dt);
      const FrictionBelief& b = vec.update(e, dt);
      for (int w = 0; w < kNumWheels; ++w) {
        const WheelFriction &x = a.wheel[w], &y = b.wheel[w];
        const double fa[] = {x.mu_map, x.mu_mean, x.mu_lo, x.mu_hi, x.fx_peak, x.fy_peak, x.kappa_peak, x.alpha_peak,
                             gen.excitation(w)};
        const double fb[] = {y.mu_map, y.mu_mean, y.mu_lo, y.mu_hi, y.fx_peak, y.fy_peak, y.kappa_peak, y.alpha_peak,
                             vec.excitation(w)};
        for (int k = 0; k < 9; ++k) ASSERT_TRUE(same_bits(fa[k], fb[k])) << "cfg " << cfg << " update " << i << " wheel " << w << " field " << k;
        ASSERT_EQ(x.confident, y.confident) << "cfg " << cfg << " update " << i << " wheel " << w;
        for (int h = 0; h < n; ++h) {
          ASSERT_TRUE(same_bits(gen.posterior(w)[h], vec.posterior(w)[h])) << "cfg " << cfg << " update " << i << " wheel " << w << " h " << h;
          ASSERT_TRUE(same_bits(gen.own_posterior(w)[h], vec.own_posterior(w)[h])) << "cfg " << cfg << " update " << i << " wheel " << w << " h " << h;
        }
        if (w >= 2 && !same_bits(gen.posterior(w)[0], gen.own_posterior(w)[0])) ++mixed;
      }
    }
    // The run reached the paths it is meant to: evidence and the same-track mixture.
    EXPECT_GT(gen.excitation(kFL) + gen.excitation(kRR), 0.0) << "cfg " << cfg;
    if (cfg != 4) {
      EXPECT_GT(mixed, 100) << "cfg " << cfg;
    }
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// The slip-sign gate (FrictionParams::slip_sign_gate): a braking force at a
// positive kinematic slip (a wheel spinning up after a dump while its carcass
// still brakes: brake_in_turn, kappa +0.18 at Fx -4 kN) is explained by no
// hypothesis of the Magic Formula bank, but without the gate the normalised
// likelihood still sharpens the posterior on it; with the gate the sample
// gives no evidence (the posterior stays the uniform prior, exactly), while
// the same force at a negative slip still does.
TEST_F(SyntheticTire, ABrakingForceAtAPositiveSlipGivesNoEvidenceWithTheSlipSignGate) {
  FrictionParams p;
  p.memory_s = 0.0;
  p.transition_rate_hz = 0.0;
  p.use_lateral = false;
  p.track_mismatch_prob = 1.0;  // each wheel on its own evidence
  FrictionParams gated = p;
  gated.slip_sign_gate = true;
  FrictionEstimator off(*bank_, p), on(*bank_, gated), on_consistent(*bank_, gated);
  TireForceEstimate e = base_estimate();
  for (int w = 0; w < kNumWheels; ++w) {
    e.fx[w] = -4000.0;
    e.fx_var[w] = 150.0 * 150.0;
    e.kappa[w] = 0.18;
    e.kappa_var[w] = 1e-5;
  }
  TireForceEstimate c = e;
  for (int w = 0; w < kNumWheels; ++w) c.kappa[w] = -0.18;
  for (int i = 0; i < 20; ++i) {
    off.update(e, kDt);
    on.update(e, kDt);
    on_consistent.update(c, kDt);
  }
  const int n = on.bank().size();
  for (int h = 0; h < n; ++h) EXPECT_NEAR(on.posterior(kFL)[h], 1.0 / n, 1e-12);
  EXPECT_EQ(on.excitation(kFL), 0.0);
  // Without the gate the same samples sharpen the posterior (here upwards:
  // the model-error variance grows with the predicted force, so the large
  // residual is least unlikely under the largest forces).
  const WheelFriction& b = off.belief().wheel[kFL];
  EXPECT_LT(b.mu_hi - b.mu_lo, 0.3);
  EXPECT_GT(on_consistent.belief().wheel[kFL].mu_mean, 0.8);  // -4 kN at -0.18 on 4 kN: about mu 1
  EXPECT_LT(on_consistent.belief().wheel[kFL].mu_hi - on_consistent.belief().wheel[kFL].mu_lo, 0.3);
}

// Locked wheels (TireForceEstimate::locked): their own fx and fy are not
// observable (here set to the kind of values the EKBF drifts to: +9 kN on a
// braked wheel, an axle Fy pair of 2 kN, with collapsed variances), only
// the sum of their Fx is. Each is scored on its share of that sum by the
// nominal sliding forces: on one road of mu 0.4 every wheel's belief goes to
// 0.4 (the shares are the bank's own curves, so the fixed point is exact up
// to the grid). Without pooling the drifted forces drive the belief away
// (the test can fail). On split friction (beliefs confident at 0.9 and 0.2
// before the lock) the one-road share is refused and the locked wheels give
// no evidence: their own posteriors follow pure forgetting, exactly those of
// an estimator given no evidence at all.
TEST_F(SyntheticTire, LockedWheelsAreScoredOnTheirShareOfTheObservableSum) {
  const HypothesisBank& bank = **bank_;
  const PerWheel<double> fz = {4000.0, 4000.0, 1500.0, 1500.0};
  auto sliding = [&](double mu, double load) {  // nominal F at kappa = -1, N
    std::array<float, kMaxFrictionHypotheses> f{}, d{};
    bank.fx_row(load, -1.0, f.data(), d.data());
    const int h = static_cast<int>(std::lround((mu - bank.mu(0)) / bank.mu_step()));
    return load * f[h];
  };
  auto locked_estimate = [&](const PerWheel<double>& mu) {
    TireForceEstimate e = base_estimate();
    const PerWheel<double> drift = {9000.0, -6000.0, -5000.0, 3000.0};
    e.fx_locked_sum = 0.0;
    for (int w = 0; w < kNumWheels; ++w) {
      e.fz[w] = fz[w];
      e.kappa[w] = -1.0;
      e.locked[w] = true;
      e.fx[w] = drift[w];
      e.fx_var[w] = 300.0 * 300.0;
      e.fy[w] = 2000.0;
      e.fy_var[w] = 300.0 * 300.0;
      e.fx_locked_sum += sliding(mu[w], fz[w]);
    }
    e.fx_locked_sum_var = 50.0 * 50.0;
    return e;
  };
  {
    FrictionEstimator est = make();
    const TireForceEstimate e = locked_estimate({0.4, 0.4, 0.4, 0.4});
    for (int i = 0; i < 400; ++i) est.update(e, kDt);
    for (int w = 0; w < kNumWheels; ++w) {
      const WheelFriction& b = est.belief().wheel[w];
      EXPECT_NEAR(b.mu_mean, 0.4, 0.03) << w;
      EXPECT_LE(b.mu_lo, 0.4) << w;
      EXPECT_GE(b.mu_hi, 0.4) << w;
    }
    FrictionParams off;
    off.pool_locked_wheels = false;
    FrictionEstimator raw(*bank_, off);
    for (int i = 0; i < 400; ++i) raw.update(e, kDt);
    double worst = 0.0;
    for (int w = 0; w < kNumWheels; ++w) worst = std::max(worst, std::abs(raw.belief().wheel[w].mu_mean - 0.4));
    EXPECT_GT(worst, 0.2);
  }
  {
    // Split: rolling evidence at kappa = -1 first (not locked: own forces).
    const PerWheel<double> mu = {0.9, 0.2, 0.9, 0.2};
    FrictionEstimator est = make(), none = make();
    TireForceEstimate e = locked_estimate(mu);
    for (int w = 0; w < kNumWheels; ++w) {
      e.locked[w] = false;
      e.fx[w] = sliding(mu[w], fz[w]);
      e.fx_var[w] = 100.0 * 100.0;
      e.fy[w] = 0.0;
    }
    for (int i = 0; i < 400; ++i) {
      est.update(e, kDt);
      none.update(e, kDt);
    }
    for (int w = 0; w < kNumWheels; ++w) ASSERT_NEAR(est.belief().wheel[w].mu_mean, mu[w], 0.03) << w;
    const TireForceEstimate locked = locked_estimate(mu);
    TireForceEstimate invalid = locked;
    invalid.valid = false;
    for (int i = 0; i < 100; ++i) {
      est.update(locked, kDt);
      none.update(invalid, kDt);
    }
    for (int w = 0; w < kNumWheels; ++w)
      for (int h = 0; h < bank.size(); ++h) ASSERT_EQ(est.own_posterior(w)[h], none.own_posterior(w)[h]) << w << " " << h;
  }
}

}  // namespace
}  // namespace griplab
