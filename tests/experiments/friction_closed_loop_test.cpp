// Friction identification in the loop: ODE plant -> sensors -> EKBF ->
// FrictionEstimator, straight-line braking with a pressure ramp through the
// peak (no ABS: the "before the ABS exists" case) and steady
// cruising. Compares the belief with the plant's true road friction.
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <cmath>
#include <cstdio>
#include <string>

#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "mu_bayes/friction_estimator.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"

namespace griplab {
namespace {

struct LoopResult {
  double peak_time = -1.0;     // first time a front wheel passes its peak slip
  double worst_after = 0.0;    // worst |mu_mean - mu_true| of the front wheels from peak + 0.5 s
  double coverage = 0.0;       // fraction of those samples with the truth in [lo, hi]
  double min_width_cruise = 9; // narrowest interval before braking
  long samples = 0;
};

// Cruise until t_brake, then ramp the pressure of all wheels at `rate` Pa/s.
LoopResult run_loop(double mu, double t_brake, double rate, double duration, bool ground_speed) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  pc.road.mu = mu;
  pc.initial_speed = 100.0 / 3.6;
  VehiclePlant plant(pc);
  SensorConfig sc;
  sc.ground_speed.enabled = ground_speed;  // slip is observable only with vx (seed)
  SensorSuite sensors(sc, plant.vehicle(), 7);
  TireForceEstimator ekbf(estimator_params_from_vehicle(plant.vehicle()));
  FrictionEstimator fe(plant.tire(), FrictionParams{});

  SensorFrame s{};
  double last_t = 0.0;
  bool first = true;
  LoopResult r;
  long inside = 0;
  const double front_peak = plant.tire().peak_fx(plant.static_fz()[kFL], road_for_mu(mu)).slip;
  for (double t = 0.0; t < duration; t += plant.dt()) {
    Actuation act{};
    const double p = t < t_brake ? 0.0 : rate * (t - t_brake);
    for (int w = 0; w < kNumWheels; ++w) act.pressure_cmd[w] = p;
    plant.step(act);
    const TruthFrame& tr = plant.truth();
    if (tr.vx < 5.0) break;
    if (!sensors.sample(tr, &s)) continue;
    const TireForceEstimate& e = ekbf.update(s);
    const FrictionBelief& b = fe.update(e, first ? 0.0 : s.t - last_t);
    first = false;
    last_t = s.t;
    if (t < t_brake && t > 1.0)
      for (int w = 0; w < kNumWheels; ++w) r.min_width_cruise = std::min(r.min_width_cruise, b.wheel[w].mu_hi - b.wheel[w].mu_lo);
    if (r.peak_time < 0 && -tr.kappa[kFL] > front_peak) r.peak_time = t;
    if (r.peak_time > 0 && t > r.peak_time + 0.5)
      for (int w : {kFL, kFR}) {
        r.worst_after = std::max(r.worst_after, std::abs(b.wheel[w].mu_mean - tr.mu[w]));
        inside += b.wheel[w].mu_lo <= tr.mu[w] && tr.mu[w] <= b.wheel[w].mu_hi;
        ++r.samples;
      }
  }
  r.coverage = r.samples ? double(inside) / r.samples : 0.0;
  return r;
}

TEST(FrictionClosedLoop, PressureRampThroughThePeak) {
  for (bool vx : {true, false})
  for (double mu : {1.0, 0.7, 0.3, 0.1}) {
    // Ramp so that the front wheels pass their peak about 1 s after onset.
    const LoopResult r = run_loop(mu, 2.0, 60e5 * mu + 10e5, 6.0, vx);
    printf("%s mu %.1f: peak at %.2f s, front wheels from peak + 0.5 s: worst %.3f, coverage %.3f (%ld samples); "
           "cruise narrowest interval %.3f\n",
           vx ? "with vx sensor" : "default sensors", mu, r.peak_time, r.worst_after, r.coverage, r.samples, r.min_width_cruise);
    ASSERT_GT(r.peak_time, 0.0) << mu;
    GRIPLAB_TARGET(r.worst_after <= 0.05, "mu " << mu << " vx sensor " << vx << ": worst |mu_est - mu| " << r.worst_after << " from 0.5 s after onset, target 0.05");
    GRIPLAB_TARGET(r.coverage >= 0.85, "mu " << mu << " vx sensor " << vx << ": 90 % interval coverage " << r.coverage << ", target 0.85");
    GRIPLAB_TARGET(r.min_width_cruise >= 0.5, "mu " << mu << " vx sensor " << vx << ": interval width while cruising " << r.min_width_cruise << ", target >= 0.5");
  }
  GRIPLAB_TARGETS_DONE();
}

}  // namespace
}  // namespace griplab
