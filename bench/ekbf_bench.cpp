// One step of the 21-state tire-force EKBF: propagation over one sample
// interval (the model's analytic Jacobian, RK4 on the state, Riccati RK4 or
// Phi/Q_d), and the measurement update with 8 channels (ax, ay, r, p, four
// wheel speeds): Jacobian H, gating, LDLT, Joseph form. Target <= 4 us.
#include <benchmark/benchmark.h>

#include <cmath>

#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"

namespace griplab {
namespace {

EstimatorParams bench_params(FilterForm form) {
  const VehicleParams v = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  EstimatorParams p = estimator_params_from_vehicle(v);
  p.form = form;
  return p;
}

// A braking-in-a-turn sensor frame at time t (8 measurement channels valid).
SensorFrame frame_at(double t) {
  SensorFrame s;
  s.t = t;
  const double v = 20.0;
  s.ax = -5.0 + 0.01 * std::sin(100.0 * t);
  s.ay = 3.0;
  s.r = 3.0 / v;
  s.p = 0.001;
  for (int w = 0; w < kNumWheels; ++w) s.omega[w] = v / 0.344 * (1.0 - 0.03);
  s.steer_sw = 0.6;
  for (int w = 0; w < kNumWheels; ++w) s.pbrake[w] = 40e5;
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | kHasPressure;
  for (int w = 0; w < kNumWheels; ++w) s.valid |= omega_bit(w);
  return s;
}

void run(benchmark::State& state, FilterForm form, double dt) {
  TireForceEstimator est(bench_params(form));
  double t = 0.0;
  est.update(frame_at(t));
  SensorFrame s = frame_at(0.0);
  for (auto _ : state) {
    t += dt;
    s.t = t;
    s.ax = -5.0 + 0.01 * std::sin(100.0 * t);
    benchmark::DoNotOptimize(est.update(s));
  }
  state.counters["dof"] = est.estimate().nis_dof;
}

void BM_EkbfStep_KalmanBucy_1kHz(benchmark::State& st) { run(st, FilterForm::kKalmanBucy, 1e-3); }
void BM_EkbfStep_ContinuousDiscrete_1kHz(benchmark::State& st) { run(st, FilterForm::kContinuousDiscrete, 1e-3); }
void BM_EkbfStep_KalmanBucy_200Hz(benchmark::State& st) { run(st, FilterForm::kKalmanBucy, 5e-3); }
BENCHMARK(BM_EkbfStep_KalmanBucy_1kHz);
BENCHMARK(BM_EkbfStep_ContinuousDiscrete_1kHz);
BENCHMARK(BM_EkbfStep_KalmanBucy_200Hz);

}  // namespace
}  // namespace griplab
