#include "experiments/suite.hpp"

#include <filesystem>

#include "common/error.hpp"

namespace griplab {

std::string scenario_library_dir() {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path installed = exe.parent_path().parent_path() / "share" / "griplab" / "experiments" / "scenarios";
    if (fs::exists(installed / "default_suite.json")) return installed.string();
  }
#ifdef GRIPLAB_SOURCE_DIR
  const fs::path src = fs::path(GRIPLAB_SOURCE_DIR) / "experiments" / "scenarios";
  if (fs::exists(src / "default_suite.json")) return src.string();
#endif
  throw InputError("cannot find the scenario library (share/griplab/experiments/scenarios next to the binary, or the source tree)");
}

std::vector<ControllerConfig> parse_controller_configs(const Json& arr, const std::string& file, const std::string& key) {
  if (!arr.is_array() || arr.empty()) throw_input_error(file, key, "expected a non-empty array of controller objects");
  std::vector<ControllerConfig> out;
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string k = key + "[" + std::to_string(i) + "]";
    if (!arr[i].is_object()) throw_input_error(file, k, "expected an object of controller keys, got " + json_type_name(arr[i]));
    ControllerConfig c;
    std::string auto_label;
    for (auto it = arr[i].begin(); it != arr[i].end(); ++it) {
      if (it.key() == "label") {
        if (!it.value().is_string()) throw_input_error(file, k + ".label", "expected a string");
        c.label = it.value().get<std::string>();
        continue;
      }
      const std::string v = it.value().is_string() ? it.value().get<std::string>() : it.value().dump();
      c.overrides.push_back(Override{"controller." + it.key(), it.value().dump()});
      if (!(it.value().is_string() && v == "off")) auto_label += (auto_label.empty() ? "" : ",") + it.key() + "=" + v;
    }
    if (c.label.empty()) c.label = auto_label.empty() ? "off" : auto_label;
    out.push_back(std::move(c));
  }
  for (std::size_t i = 0; i < out.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (out[i].label == out[j].label) throw_input_error(file, key + "[" + std::to_string(i) + "]", "duplicate controller label '" + out[i].label + "'");
  return out;
}

Suite load_suite(const std::string& path) {
  Json j = load_json_file(path);
  JsonObject o(j, path, "");
  Suite s;
  s.file = path;
  s.name = o.string_or("name", "suite");
  o.string_or("description", "");
  const Json& sc = o.raw("scenarios");
  if (!sc.is_array() || sc.empty()) o.fail("scenarios", "expected a non-empty array of scenario file paths");
  for (std::size_t i = 0; i < sc.size(); ++i) {
    if (!sc[i].is_string()) o.fail("scenarios[" + std::to_string(i) + "]", "expected a scenario file path, got " + json_type_name(sc[i]));
    s.scenarios.push_back(resolve_path(path, sc[i].get<std::string>()));
    require_file(path, "scenarios[" + std::to_string(i) + "]", s.scenarios.back());
  }
  s.controllers = parse_controller_configs(o.raw("controllers"), path, "controllers");
  if (o.has("set")) {
    const Json& set = o.raw("set");
    if (!set.is_object()) o.fail("set", "expected an object of dotted keys and values");
    for (auto it = set.begin(); it != set.end(); ++it)
      s.overrides.push_back(Override{it.key(), it.value().dump()});
  } else {
    o.accept("set");
  }
  o.finish();
  return s;
}

}  // namespace griplab
