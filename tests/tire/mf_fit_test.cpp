// Tests of the Magic Formula fit: exact recovery from noise-free samples,
// peak recovery under plant-like noise, .tir write/read round trip.
#include "tire/mf_fit.hpp"

#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "common/error.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {
namespace {

const std::string kTire = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/Chrono_Sedan_Pac02Tire.tir";

// Samples of a known tire over loads 2-6 kN and slips to past the peak.
std::vector<MfSample> draw(const TirFile& truth, MfDirection dir, double noise_N, unsigned seed) {
  MagicFormula mf(truth);
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<MfSample> out;
  for (double fz = 2000.0; fz <= 6000.0; fz += 1000.0) {
    for (int i = 1; i <= 60; ++i) {
      MfSample s;
      if (dir == MfDirection::lateral) {
        s.alpha[0] = 0.25 * i / 60.0;
      } else {
        s.kappa[0] = -0.3 * i / 60.0;
      }
      s.fz[0] = fz;
      s.force = mf_sample_force(mf, dir, s, {}) + noise_N * nd(rng);
      out.push_back(s);
    }
  }
  return out;
}

// A tire whose fitted keys differ from the nominal start, so the fit must move.
TirFile perturbed(const TirFile& nominal, MfDirection dir) {
  TirFile t = nominal;
  for (const std::string& k : mf_fit_keys(dir)) t.set(k, nominal.get(k) * 1.15 + 0.01);
  return t;
}

TEST(MfFit, NoiseFreeLateralRecoversCoefficients) {
  const TirFile nominal = load_tir_file(kTire);
  const TirFile truth = perturbed(nominal, MfDirection::lateral);
  const auto fit = fit_magic_formula(nominal, MfDirection::lateral, draw(truth, MfDirection::lateral, 0.0, 1));
  EXPECT_TRUE(fit.converged) << fit.lm_info;
  for (std::size_t i = 0; i < fit.keys.size(); ++i) {
    const double want = truth.get(fit.keys[i]);
    EXPECT_NEAR(fit.values[static_cast<Eigen::Index>(i)], want, 1e-6 * std::max(1.0, std::abs(want))) << fit.keys[i];
  }
  EXPECT_LT(fit.residual_rms_N, 1e-6);
}

TEST(MfFit, NoiseFreeLongitudinalRecoversCoefficients) {
  const TirFile nominal = load_tir_file(kTire);
  const TirFile truth = perturbed(nominal, MfDirection::longitudinal);
  const auto fit =
      fit_magic_formula(nominal, MfDirection::longitudinal, draw(truth, MfDirection::longitudinal, 0.0, 2));
  EXPECT_TRUE(fit.converged) << fit.lm_info;
  for (std::size_t i = 0; i < fit.keys.size(); ++i) {
    const double want = truth.get(fit.keys[i]);
    EXPECT_NEAR(fit.values[static_cast<Eigen::Index>(i)], want, 1e-6 * std::max(1.0, std::abs(want))) << fit.keys[i];
  }
}

// Noise of the plant's force-estimate size (the EKBF's force sigma is a few
// hundred N on a 4 kN wheel): the peak within 2 %, and inside its interval
// about as often as the level says (checked loosely: 90 % level, 20 seeds).
TEST(MfFit, NoisyFitRecoversPeakWithin2Percent) {
  const TirFile nominal = load_tir_file(kTire);
  for (MfDirection dir : {MfDirection::lateral, MfDirection::longitudinal}) {
    const TirFile truth = perturbed(nominal, dir);
    const MfPeak want = mf_pure_peak(truth, dir, 4000.0);
    int inside = 0;
    const int seeds = 20;
    for (int seed = 0; seed < seeds; ++seed) {
      const auto fit = fit_magic_formula(nominal, dir, draw(truth, dir, 150.0, 100 + seed));
      const MfPeakEstimate pk = mf_peak_with_ci(fit, dir, 4000.0);
      EXPECT_NEAR(pk.mu, want.mu, 0.02 * want.mu) << "seed " << seed;
      EXPECT_GT(pk.mu_sigma, 0.0);
      if (want.mu >= pk.mu_lo && want.mu <= pk.mu_hi) ++inside;
    }
    EXPECT_GE(inside, 13) << "90 % intervals covered the truth " << inside << " of " << seeds;
  }
}

TEST(MfFit, WrittenTirReadsBackToTheSameCurve) {
  const TirFile nominal = load_tir_file(kTire);
  const TirFile truth = perturbed(nominal, MfDirection::lateral);
  const auto fit = fit_magic_formula(nominal, MfDirection::lateral, draw(truth, MfDirection::lateral, 50.0, 7));
  std::vector<std::pair<std::string, double>> kv;
  for (std::size_t i = 0; i < fit.keys.size(); ++i) kv.emplace_back(fit.keys[i], fit.values[static_cast<Eigen::Index>(i)]);
  // The .tir text of the nominal file with the fitted keys replaced.
  std::string text;
  {
    std::FILE* f = std::fopen(kTire.c_str(), "rb");
    ASSERT_NE(f, nullptr);
    char buf[4096];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) text.append(buf, n);
    std::fclose(f);
  }
  const TirFile back = parse_tir_text(replace_tir_values(text, kv), "fitted.tir");
  MagicFormula a(fit.tir), b(back);
  for (double fz : {2500.0, 4000.0, 5500.0}) {
    for (double al = -0.3; al <= 0.3; al += 0.01) {
      const double fa = a.eval_d(fz, 0.0, al, 0.0, 20.0).fy;
      const double fb = b.eval_d(fz, 0.0, al, 0.0, 20.0).fy;
      EXPECT_NEAR(fa, fb, 1e-9 * std::max(1.0, std::abs(fa)));
    }
  }
}

// Samples whose load rises with the slip (a ramp steer: load and slip
// together): the load dependence is not identified and is held at nominal,
// with the reason; the peak at the samples' mean load is still recovered
// within 2 % under noise, and its interval covers the truth.
TEST(MfFit, LoadRisingWithSlipHoldsTheLoadDependence) {
  const TirFile nominal = load_tir_file(kTire);
  TirFile truth = nominal;
  truth.set("PDY1", nominal.get("PDY1") * 0.9);
  truth.set("PKY1", nominal.get("PKY1") * 1.1);
  MagicFormula mf(truth);
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<MfSample> v;
  double fz_sum = 0.0;
  for (int i = 1; i <= 300; ++i) {
    MfSample s;
    s.alpha[0] = 0.25 * i / 300.0;
    s.fz[0] = 3500.0 + 4000.0 * s.alpha[0];  // load follows slip exactly
    s.force = mf_sample_force(mf, MfDirection::lateral, s, {}) + 100.0 * nd(rng);
    fz_sum += s.fz[0];
    v.push_back(s);
  }
  const auto fit = fit_magic_formula(nominal, MfDirection::lateral, v);
  bool load_key_held = false;
  for (const auto& h : fit.held) {
    EXPECT_NE(h.key, "PDY1");  // the level is never held
    EXPECT_FALSE(h.why.empty());
    if (h.key == "PDY2" || h.key == "PKY2") load_key_held = true;
  }
  EXPECT_TRUE(load_key_held);
  const double fz = fz_sum / v.size();
  const MfPeak want = mf_pure_peak(truth, MfDirection::lateral, fz);
  const MfPeakEstimate pk = mf_peak_with_ci(fit, MfDirection::lateral, fz);
  EXPECT_NEAR(pk.mu, want.mu, 0.02 * want.mu);
  EXPECT_LE(pk.mu_lo, want.mu);
  EXPECT_GE(pk.mu_hi, want.mu);
}

// Samples of the linear range only: the curvature is not identified
// (held), and the fit stays in its plausible box (no C -> 0 degenerate line).
TEST(MfFit, LinearRangeOnlyStaysInThePlausibleBox) {
  const TirFile nominal = load_tir_file(kTire);
  MagicFormula mf(nominal);
  std::mt19937 rng(9);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<MfSample> v;
  for (double fz = 3000.0; fz <= 5000.0; fz += 1000.0)
    for (int i = 1; i <= 100; ++i) {
      MfSample s;
      s.alpha[0] = 0.03 * i / 100.0;
      s.fz[0] = fz;
      s.force = mf_sample_force(mf, MfDirection::lateral, s, {}) + 100.0 * nd(rng);
      v.push_back(s);
    }
  const auto fit = fit_magic_formula(nominal, MfDirection::lateral, v);
  EXPECT_FALSE(fit.held.empty());
  for (std::size_t i = 0; i < fit.keys.size(); ++i) {
    const auto [lo, hi] = mf_plausible_range(nominal, fit.keys[i]);
    EXPECT_GE(fit.values[static_cast<Eigen::Index>(i)], lo - 1e-6 * std::abs(lo)) << fit.keys[i];
    EXPECT_LE(fit.values[static_cast<Eigen::Index>(i)], hi + 1e-6 * std::abs(hi)) << fit.keys[i];
  }
}

// The analytic Jacobian (mf_sample_force_gradient) against central
// differences of the MagicFormula force (mf_sample_force), on four files
// (PAC2002 / MF 5.2, MF 6.1, MF 6.2, the book's 6.1 tire), at coefficients
// moved off the file's, load-dependent ones included (PD*2, PK*2 nonzero
// and changed), at loads 1.5-7 kN, slips from the linear range to past the
// peak on both sides, with camber, combined slip, a mirrored wheel and
// two-wheel (axle) samples. The force itself equals the full model's.
TEST(MfFit, AnalyticGradientMatchesCentralDifferences) {
  const std::string dir = std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/";
  int checked = 0;
  for (const char* file : {"Chrono_Sedan_Pac02Tire.tir", "MFevaljl_MagicFormula61_Parameters.tir",
                           "TNO_car205_60R15.tir", "PacejkaBook_Defaults.tir", "reference_tire_tvd3.tir"}) {
    const TirFile nominal = load_tir_file(dir + file);
    for (MfDirection d : {MfDirection::lateral, MfDirection::longitudinal}) {
      const std::vector<std::string>& keys = mf_fit_keys(d);
      ASSERT_EQ(static_cast<int>(keys.size()), kMfFitKeys);
      for (int variant = 0; variant < 2; ++variant) {
        TirFile t = nominal;
        if (variant == 1) {  // off the file, the load terms included
          for (const std::string& k : keys) t.set(k, nominal.get(k) * 1.1 + 0.02);
          t.set(d == MfDirection::lateral ? "PDY2" : "PDX2", -0.12);
          t.set(d == MfDirection::lateral ? "PKY2" : "PKX2", d == MfDirection::lateral ? 1.6 : 3.0);
        }
        MagicFormula mf(t);
        for (double fz : {1500.0, 4000.0, 7000.0})
          for (double slip : {-0.2, -0.03, 0.01, 0.08, 0.15, 0.3})
            for (double gamma : {0.0, 0.05})
              for (int kind = 0; kind < 3; ++kind) {  // one wheel, one wheel mirrored with cross slip, an axle
                MfSample s;
                s.wheels = kind == 2 ? 2 : 1;
                for (int w = 0; w < s.wheels; ++w) {
                  const double sl = slip * (w == 0 ? 1.0 : 0.8);
                  s.fz[w] = fz * (w == 0 ? 1.0 : 0.6);
                  s.gamma[w] = gamma;
                  s.mirror[w] = kind == 1 || w == 1;
                  const double cross = kind == 0 ? 0.0 : 0.02;
                  s.alpha[w] = d == MfDirection::lateral ? sl : cross;
                  s.kappa[w] = d == MfDirection::lateral ? -cross : sl;
                }
                double g[kMfFitKeys];
                const double f = mf_sample_force_gradient(t, d, s, {}, g);
                const double f_model = mf_sample_force(mf, d, s, {});
                ASSERT_NEAR(f, f_model, 1e-12 * std::max(1.0, std::abs(f_model))) << file;
                double gnorm = 0.0;
                double fd[kMfFitKeys];
                for (int i = 0; i < kMfFitKeys; ++i) {
                  const double p = t.get(keys[static_cast<std::size_t>(i)]);
                  const double h = 1e-5 * std::max(std::abs(p), 1e-2);
                  TirFile tp = t, tm = t;
                  tp.set(keys[static_cast<std::size_t>(i)], p + h);
                  tm.set(keys[static_cast<std::size_t>(i)], p - h);
                  fd[i] = (mf_sample_force(MagicFormula(tp), d, s, {}) - mf_sample_force(MagicFormula(tm), d, s, {})) /
                          (2.0 * h);
                  gnorm = std::max(gnorm, std::abs(fd[i]) * std::max(std::abs(p), 1e-2));
                }
                for (int i = 0; i < kMfFitKeys; ++i) {
                  const double p = t.get(keys[static_cast<std::size_t>(i)]);
                  // Both sides scaled by the coefficient (dF/dln p): a relative 1e-6 of the largest.
                  EXPECT_NEAR(g[i] * std::max(std::abs(p), 1e-2), fd[i] * std::max(std::abs(p), 1e-2),
                              1e-6 * gnorm + 1e-7)
                      << file << " " << keys[static_cast<std::size_t>(i)] << " fz " << fz << " slip " << slip
                      << " gamma " << gamma << " kind " << kind << " variant " << variant;
                }
                ++checked;
              }
      }
    }
  }
  EXPECT_EQ(checked, 5 * 2 * 2 * 3 * 6 * 2 * 3);
}

// The analytic and the central-difference Jacobian give the same fit (to the
// LM's tolerance), the analytic one with far fewer residual evaluations.
TEST(MfFit, AnalyticAndFiniteDifferenceJacobiansGiveTheSameFit) {
  const TirFile nominal = load_tir_file(kTire);
  for (MfDirection dir : {MfDirection::lateral, MfDirection::longitudinal}) {
    const TirFile truth = perturbed(nominal, dir);
    const auto samples = draw(truth, dir, 150.0, 41);
    MfFitOptions fd;
    fd.analytic_jacobian = false;
    const auto a = fit_magic_formula(nominal, dir, samples);
    const auto b = fit_magic_formula(nominal, dir, samples, fd);
    ASSERT_EQ(a.keys, b.keys);
    for (Eigen::Index i = 0; i < a.values.size(); ++i)
      EXPECT_NEAR(a.values[i], b.values[i], 1e-5 * std::max(1.0, std::abs(b.values[i]))) << a.keys[static_cast<std::size_t>(i)];
    EXPECT_NEAR(a.residual_rms_N, b.residual_rms_N, 1e-6 * b.residual_rms_N);
    EXPECT_GT(a.jacobian_evaluations, 0);
    EXPECT_LT(a.function_evaluations, b.function_evaluations / 3);
  }
}

TEST(MfFit, TooFewSamplesIsAnInputError) {
  const TirFile nominal = load_tir_file(kTire);
  std::vector<MfSample> few(5);
  EXPECT_THROW(fit_magic_formula(nominal, MfDirection::lateral, few), InputError);
}

}  // namespace
}  // namespace griplab
