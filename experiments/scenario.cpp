#include "experiments/scenario.hpp"

#include <cmath>

#include "common/error.hpp"
#include "common/units.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

namespace {

VehicleParams vehicle_from(const Json& v, const std::string& file, const std::string& key) {
  if (v.is_string()) {
    const std::string path = resolve_path(file, v.get<std::string>());
    require_file(file, key, path);
    return load_vehicle_file(path);
  }
  if (!v.is_object()) throw_input_error(file, key, "expected a vehicle file path or an object, got " + json_type_name(v));
  return parse_vehicle(v, file, key);
}

}  // namespace

Scenario parse_scenario(const Json& j, const std::string& file) {
  Scenario s;
  s.file = file;
  JsonObject o(j, file, "");
  s.name = o.string_or("name", "scenario");
  s.resolved = j;

  // Vehicle (truth).
  s.plant.vehicle = vehicle_from(o.raw("vehicle"), file, "vehicle");
  {
    TirFile tir = load_tir_file(s.plant.vehicle.tire_file);
    apply_tire_defaults(s.plant.vehicle, tir.VERTICAL_STIFFNESS, tir.VERTICAL_DAMPING);
  }

  // Road.
  if (o.has("road")) {
    JsonObject road = o.object("road");
    s.plant.road = parse_road(road);
  } else {
    o.accept("road");
  }

  // Initial state.
  if (o.has("initial")) {
    JsonObject ini = o.object("initial");
    s.plant.initial_speed = kph_to_mps(ini.nonnegative_or("speed_kph", 0.0));
    if (s.plant.initial_speed > kph_to_mps(500.0)) ini.fail("speed_kph", "expected at most 500 km/h (a road vehicle)");
    s.plant.initial_yaw = deg_to_rad(ini.number_or("yaw_deg", 0.0));
    ini.finish();
  } else {
    o.accept("initial");
  }
  s.plant.dt = o.positive_or("dt_s", 1e-3);
  if (s.plant.dt > 0.01) o.fail("dt_s", "expected a plant step of at most 0.01 s");

  JsonObject man = o.object("maneuver");
  s.maneuver = parse_maneuver(man);

  s.duration = o.positive_or("duration_s", 8.0);
  if (s.duration > 3600.0) o.fail("duration_s", "expected at most 3600 s");
  if (o.has("seed")) {
    const Json& sd = o.raw("seed");
    if (!sd.is_number_integer() && !sd.is_number_unsigned()) o.fail("seed", "expected a non-negative integer, got " + json_type_name(sd));
    if (sd.is_number_integer() && sd.get<long long>() < 0) o.fail("seed", "expected a non-negative integer");
    s.seed = sd.get<std::uint64_t>();
  } else {
    o.accept("seed");
  }
  s.control_rate_hz = o.positive_or("control_rate_hz", 200.0);
  s.log_rate_hz = o.positive_or("log_rate_hz", 200.0);
  if (s.control_rate_hz > 1.0 / s.plant.dt + 1e-9) o.fail("control_rate_hz", "expected at most the plant rate 1/dt_s");
  if (s.log_rate_hz > 1.0 / s.plant.dt + 1e-9) o.fail("log_rate_hz", "expected at most the plant rate 1/dt_s");

  // Sensors.
  if (o.has("sensors")) {
    JsonObject sen = o.object("sensors");
    s.sensors = parse_sensor_config(sen);
  } else {
    o.accept("sensors");
  }

  // Estimator: its own vehicle (default: the plant's file) and keys.
  s.est_vehicle = s.plant.vehicle;
  if (o.has("estimator")) {
    const Json& ej = o.raw("estimator");
    if (!ej.is_object()) o.fail("estimator", "expected an object, got " + json_type_name(ej));
    Json copy = ej;
    if (copy.contains("vehicle")) {
      s.est_vehicle = vehicle_from(copy["vehicle"], file, "estimator.vehicle");
      TirFile tir = load_tir_file(s.est_vehicle.tire_file);
      apply_tire_defaults(s.est_vehicle, tir.VERTICAL_STIFFNESS, tir.VERTICAL_DAMPING);
      copy.erase("vehicle");
    }
    if (copy.contains("enabled")) {
      if (!copy["enabled"].is_boolean()) throw_input_error(file, "estimator.enabled", "expected a boolean, got " + json_type_name(copy["enabled"]));
      s.estimator_enabled = copy["enabled"].get<bool>();
      copy.erase("enabled");
    }
    s.estimator = estimator_params_from_vehicle(s.est_vehicle);
    JsonObject est(copy, file, "estimator");
    parse_estimator_keys(est, &s.estimator);
  } else {
    o.accept("estimator");
    s.estimator = estimator_params_from_vehicle(s.est_vehicle);
  }

  // Friction belief: nominal tire (default the estimator vehicle's) and keys.
  s.nominal_tire_file = s.est_vehicle.tire_file;
  if (o.has("friction")) {
    const Json& fj = o.raw("friction");
    if (!fj.is_object()) o.fail("friction", "expected an object, got " + json_type_name(fj));
    Json copy = fj;
    if (copy.contains("tire")) {
      if (!copy["tire"].is_string()) throw_input_error(file, "friction.tire", "expected a .tir path, got " + json_type_name(copy["tire"]));
      s.nominal_tire_file = resolve_path(file, copy["tire"].get<std::string>());
      copy.erase("tire");
    }
    JsonObject fr(copy, file, "friction");
    parse_friction_keys(fr, &s.friction);
    // Read it now, so that a bad file is an input error before any run starts
    // (compare and campaign create their output only after loading).
    if (s.nominal_tire_file != s.est_vehicle.tire_file) {
      try {
        (void)load_tir_file(s.nominal_tire_file);
      } catch (const InputError& e) {
        throw InputError(format_location(file, "friction.tire", e.what()));
      }
    }
  } else {
    o.accept("friction");
  }

  // Controllers.
  if (o.has("controller")) {
    JsonObject c = o.object("controller");
    parse_controller_keys(c, &s.controller);
  } else {
    o.accept("controller");
  }
  o.finish();

  // The resolved scenario: fill in what the user left to defaults.
  Json& r = s.resolved;
  r["name"] = s.name;
  r["duration_s"] = s.duration;
  r["seed"] = s.seed;
  r["dt_s"] = s.plant.dt;
  r["control_rate_hz"] = s.control_rate_hz;
  r["log_rate_hz"] = s.log_rate_hz;
  if (!r.contains("initial")) r["initial"] = Json::object();
  r["initial"]["speed_kph"] = mps_to_kph(s.plant.initial_speed);
  if (!r.contains("road")) r["road"] = Json::object();
  if (!r["road"].contains("mu") && !r["road"].contains("surface")) r["road"]["mu"] = s.plant.road.mu;
  if (!r.contains("controller")) r["controller"] = Json::object();
  r["controller"]["abs"] = to_string(s.controller.abs);
  r["controller"]["tcs"] = to_string(s.controller.tcs);
  r["controller"]["esc"] = to_string(s.controller.esc);
  if (!r.contains("friction")) r["friction"] = Json::object();
  r["friction"]["tire"] = s.nominal_tire_file;
  if (r["vehicle"].is_string()) r["vehicle"] = resolve_path(file, r["vehicle"].get<std::string>());
  return s;
}

Scenario load_scenario(const std::string& path, const std::vector<Override>& overrides) {
  Json j = load_scenario_json(path, overrides);
  return parse_scenario(j, path);
}

}  // namespace griplab
