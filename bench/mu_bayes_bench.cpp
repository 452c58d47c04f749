// One FrictionEstimator::update of all four wheels (longitudinal and lateral
// likelihoods, posterior, belief with peaks), on synthetic braking estimates
// cycling through a table of slips. Target: <= 2 us (issue 6).
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <string>

#include "mu_bayes/friction_estimator.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace {

using namespace griplab;

// range(0): mu_step in thousandths; range(1): 1 = the run-time choice (AVX2
// where the CPU has it), 0 = the generic (SSE2) loops.
void BM_FrictionUpdate(benchmark::State& state) {
  const MagicFormula tire(load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/Chrono_Sedan_Pac02Tire.tir"));
  FrictionParams p;
  p.mu_step = state.range(0) / 1000.0;
  FrictionEstimator est(tire, p);
  if (state.range(1) == 0) est.use_avx2(false);
  constexpr int kFrames = 256;
  std::array<TireForceEstimate, kFrames> frames{};
  for (int i = 0; i < kFrames; ++i) {
    TireForceEstimate& e = frames[i];
    e.valid = true;
    e.t = i * 0.005;
    e.vx = 25.0;  // the speed of the tire evaluation below (above friction.min_speed_mps: evidence)
    for (int w = 0; w < kNumWheels; ++w) {
      const double fz = w < 2 ? 4600.0 : 2700.0;
      const double kappa = -0.08 * (1.0 + 0.5 * std::sin(0.3 * i + w));
      const double alpha = 0.02 * std::sin(0.1 * i);
      const auto f = tire.eval_d(fz, kappa, alpha, 0.0, 25.0, road_for_mu(0.7));
      e.fz[w] = fz;
      e.kappa[w] = kappa;
      e.alpha[w] = alpha;
      e.fx[w] = f.fx + 100.0 * std::sin(1.7 * i);
      e.fy[w] = f.fy;
      e.fx_var[w] = e.fy_var[w] = 150.0 * 150.0;
      e.kappa_var[w] = 1.6e-5;
      e.alpha_var[w] = 1e-5;
      e.fz_var[w] = 200.0 * 200.0;
    }
  }
  int i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(est.update(frames[i], 0.005));
    i = (i + 1) % kFrames;
  }
  state.counters["hypotheses"] = est.bank().size();
  state.counters["avx2"] = est.uses_avx2();
}
BENCHMARK(BM_FrictionUpdate)->Args({25, 1})->Args({50, 1})->Args({10, 1})->Args({50, 0});

void BM_FrictionBankBuild(benchmark::State& state) {
  const MagicFormula tire(load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/Chrono_Sedan_Pac02Tire.tir"));
  for (auto _ : state) benchmark::DoNotOptimize(HypothesisBank(nominal_from_magic_formula(tire), FrictionParams{}));
}
BENCHMARK(BM_FrictionBankBuild)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
