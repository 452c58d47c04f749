// Comparison suites (griplab compare): scenarios x controller configurations,
// every configuration on identical runs (same scenario, same seed).
//
// Suite file: { "name": str, "description": str, "scenarios": [paths relative
// to the suite file], "controllers": [ { "label": str (optional), controller
// keys ... } ], "set": { "dotted.key": value, ... } (optional, applied to
// every scenario) }.
#pragma once

#include <string>
#include <vector>

#include "common/json_io.hpp"
#include "experiments/scenario_json.hpp"

namespace griplab {

struct ControllerConfig {
  std::string label;                 // "abs=baseline" unless given
  std::vector<Override> overrides;   // controller.KEY=VALUE
};

struct Suite {
  std::string file, name;
  std::vector<std::string> scenarios;  // absolute paths
  std::vector<ControllerConfig> controllers;
  std::vector<Override> overrides;     // from "set"
};

Suite load_suite(const std::string& path);
// Parses a "controllers" array (also used by campaigns).
std::vector<ControllerConfig> parse_controller_configs(const Json& arr, const std::string& file, const std::string& key);
// Where the installed or source-tree scenario library is.
std::string scenario_library_dir();

}  // namespace griplab
