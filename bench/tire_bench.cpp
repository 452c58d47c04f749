// One combined-slip evaluation of Fx, Fy, Mz (Magic Formula, double), the
// per-wheel per-step cost of the plant's tire forces. Target: <= 0.3 us.
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <string>

#include "tire/magic_formula.hpp"

namespace {

using griplab::MagicFormula;

MagicFormula load(const char* name) {
  return MagicFormula(griplab::load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/" + name));
}

// Slips vary per iteration so that nothing is constant-folded.
void bench_combined(benchmark::State& state, const char* name, bool moments_xy) {
  griplab::MfOptions opt;
  opt.moments_xy = moments_xy;
  const MagicFormula mf(griplab::load_tir_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/tires/" + name), opt);
  const griplab::RoadScale road = griplab::road_for_mu(0.8);
  griplab::TireInput<double> in;
  in.fz = mf.fz_nominal();
  in.gamma = 0.01;
  in.vx = 20.0;
  double k = -0.1, a = 0.05, sum = 0.0;
  for (auto _ : state) {
    in.kappa = k;
    in.alpha = a;
    const auto out = mf.eval(in, road);
    sum += out.fx + out.fy + out.mz;
    k = k < 0.1 ? k + 1e-4 : -0.1;
    a = -a;
    benchmark::DoNotOptimize(sum);
  }
}
// Fx, Fy, Mz (the target) and, for files with QSX*/QSY*, with Mx, My too.
BENCHMARK_CAPTURE(bench_combined, chrono_pac2002, "Chrono_Sedan_Pac02Tire.tir", false);
BENCHMARK_CAPTURE(bench_combined, tno_mf62, "TNO_car205_60R15.tir", false);
BENCHMARK_CAPTURE(bench_combined, tno_mf62_with_mx_my, "TNO_car205_60R15.tir", true);
BENCHMARK_CAPTURE(bench_combined, mf61_combined, "MFevaljl_MagicFormula61_Parameters.tir", false);
BENCHMARK_CAPTURE(bench_combined, mf61_combined_with_mx_my, "MFevaljl_MagicFormula61_Parameters.tir", true);

// The same with exact derivatives w.r.t. (kappa, alpha), as the estimator's
// nominal model may use it.
void bench_autodiff(benchmark::State& state) {
  using AD = Eigen::AutoDiffScalar<Eigen::Vector2d>;
  const MagicFormula mf = load("Chrono_Sedan_Pac02Tire.tir");
  griplab::TireInput<AD> in;
  in.fz = AD(mf.fz_nominal());
  in.vx = AD(20.0);
  double k = -0.1, sum = 0.0;
  for (auto _ : state) {
    in.kappa = AD(k, 2, 0);
    in.alpha = AD(0.05, 2, 1);
    const auto out = mf.eval(in, griplab::RoadScale{});
    sum += out.fx.derivatives()[0] + out.fy.derivatives()[1];
    k = k < 0.1 ? k + 1e-4 : -0.1;
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(bench_autodiff);

}  // namespace
