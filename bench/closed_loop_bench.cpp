// The whole closed loop at default rates (plant 1 kHz; sensors, EKBF,
// friction belief and controllers 200 Hz): simulated seconds per wall second.
#include <benchmark/benchmark.h>

#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"

namespace {

void run(benchmark::State& state, const char* abs, bool log) {
  const std::string path = std::string(GRIPLAB_SOURCE_DIR) + "/experiments/scenarios/brake_dry.json";
  griplab::Scenario s = griplab::load_scenario(path, {{"controller.abs", std::string("\"") + abs + "\""}, {"duration_s", "2.0"}});
  // The friction tables are shared between runs, as compare and campaign do;
  // what is timed is a run's setup of plant, estimator and controllers plus its loop.
  griplab::RunCache cache;
  griplab::run_scenario(s, griplab::RunOptions{false, &cache});
  double sim = 0.0;
  for (auto _ : state) {
    griplab::RunResult r = griplab::run_scenario(s, griplab::RunOptions{log, &cache});
    sim += r.metrics["runtime"]["sim_s"].get<double>();
    benchmark::DoNotOptimize(r.metrics);
  }
  state.counters["sim_s_per_s"] = benchmark::Counter(sim, benchmark::Counter::kIsRate);
  state.counters["us_per_plant_step"] = benchmark::Counter(sim * 1000.0 / 1e6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void BM_ClosedLoopPeakAware(benchmark::State& s) { run(s, "peak_aware", false); }
void BM_ClosedLoopBaseline(benchmark::State& s) { run(s, "baseline", false); }
void BM_ClosedLoopPeakAwareLogged(benchmark::State& s) { run(s, "peak_aware", true); }

}  // namespace

BENCHMARK(BM_ClosedLoopPeakAware)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_ClosedLoopBaseline)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_ClosedLoopPeakAwareLogged)->Unit(benchmark::kMillisecond)->MinTime(2.0);
