// A scenario file turned into typed configuration of every piece of the loop
// (SPEC "The scenario file"; every key and default is in the README).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "controllers/controller.hpp"
#include "estimation/estimator_params.hpp"
#include "experiments/maneuver.hpp"
#include "experiments/scenario_json.hpp"
#include "mu_bayes/friction_estimator.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"

namespace griplab {

struct Scenario {
  std::string file;   // the scenario file it came from
  std::string name;
  Json resolved;      // defaults filled in, overrides applied, paths absolute

  PlantConfig plant;             // vehicle (truth), road, dt, initial speed
  SensorConfig sensors;
  Maneuver maneuver;
  VehicleParams est_vehicle;     // the estimator's own vehicle (may differ from the plant's)
  EstimatorParams estimator;
  bool estimator_enabled = true;
  std::string nominal_tire_file; // the friction estimator's nominal tire (default: the vehicle's)
  FrictionParams friction;
  ControllerParams controller;
  double duration = 8.0;         // s
  std::uint64_t seed = 1;
  double control_rate_hz = 200.0;
  double log_rate_hz = 200.0;
  double stop_speed = 0.1;       // m/s: the run ends this long after the car stops
};

// Loads, applies overrides, validates. InputError on any bad key or value.
Scenario load_scenario(const std::string& path, const std::vector<Override>& overrides = {});
// The same from JSON already loaded (paths inside must be absolute or relative to `file`).
Scenario parse_scenario(const Json& j, const std::string& file);

}  // namespace griplab
