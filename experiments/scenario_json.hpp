// Scenario files as JSON, before they become typed configuration:
// loading, `--set KEY=VALUE` overrides by dotted path, and resolution of the
// vehicle reference (SPEC "The scenario file").
//
// The vehicle key is either a path (relative to the scenario file) or an
// object with the vehicle keys. Resolution turns it into an object (the file
// loaded, its tire path made absolute) so that `vehicle.KEY` overrides reach
// into it and the written scenario.json is self-contained.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "common/json_io.hpp"

namespace griplab {

struct Override {
  std::string key;    // dotted path: road.mu, controller.abs, vehicle.mass_kg, vehicle
  std::string value;  // parsed as JSON when it is valid JSON, else taken as a string
};

// Parses "KEY=VALUE" (InputError naming the argument when malformed).
Override parse_override(const std::string& arg);

// Applies one override to the scenario JSON. `file` is the scenario's path
// (relative paths in a value resolve against the current directory, as a
// shell user expects). Object levels that do not exist are created; the
// loaders then reject keys that are unknown.
void apply_override(Json& scenario, const Override& o, const std::string& file);

// Loads the scenario file, resolves the vehicle (path -> object, absolute
// tire path), applies the overrides in order.
Json load_scenario_json(const std::string& path, const std::vector<Override>& overrides);

// Turns a vehicle path into the loaded object with absolute paths (and
// validates it, so that a bad key is named in the vehicle file).
Json load_vehicle_object(const std::string& vehicle_path);

// InputError "file: key: PATH: cannot open file" when `path` does not exist: a
// file named by another is reported where it is named.
void require_file(const std::string& file, const std::string& key, const std::string& path);

}  // namespace griplab
