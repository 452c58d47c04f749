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

TEST(MfFit, TooFewSamplesIsAnInputError) {
  const TirFile nominal = load_tir_file(kTire);
  std::vector<MfSample> few(5);
  EXPECT_THROW(fit_magic_formula(nominal, MfDirection::lateral, few), InputError);
}

}  // namespace
}  // namespace griplab
