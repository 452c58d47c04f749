// The truth plant's step at 1 kHz with four Magic Formula tires and all
// sensors on (issue 3 target: <= 5 us per 1 ms step, 200 x real time).
// Each iteration is one plant step plus one SensorSuite::sample; the car
// drives a braking-in-a-turn manoeuvre so that every tire works in combined
// slip; after 8 s of simulated time the plant is rebuilt (outside the timing).
#include <benchmark/benchmark.h>

#include <memory>
#include <string>

#include "common/units.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

void run(benchmark::State& state, bool quick) {
  PlantConfig c;
  c.vehicle = load_vehicle_file(kSedan);
  c.initial_speed = 30.0;
  c.quick_step = quick;
  SensorConfig sc;
  sc.ground_speed.enabled = true;
  sc.tierod.enabled = true;
  auto plant = std::make_unique<VehiclePlant>(c);
  auto sensors = std::make_unique<SensorSuite>(sc, plant->vehicle(), 1);
  SensorFrame frame;
  Actuation a;
  a.steer_sw = 0.8;
  a.pressure_cmd.fill(bar_to_pa(25.0));
  for (auto _ : state) {
    if (plant->truth().t > 8.0) {
      state.PauseTiming();
      plant = std::make_unique<VehiclePlant>(c);
      sensors = std::make_unique<SensorSuite>(sc, plant->vehicle(), 1);
      state.ResumeTiming();
    }
    plant->step(a);
    benchmark::DoNotOptimize(sensors->sample(plant->truth(), &frame));
  }
  state.counters["real_time_factor"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * c.dt, benchmark::Counter::kIsRate);
}

void BM_PlantStep_WorldStep(benchmark::State& state) { run(state, false); }
void BM_PlantStep_QuickStep(benchmark::State& state) { run(state, true); }
BENCHMARK(BM_PlantStep_WorldStep);
BENCHMARK(BM_PlantStep_QuickStep);

}  // namespace
}  // namespace griplab
