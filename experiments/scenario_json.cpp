#include "experiments/scenario_json.hpp"

#include <filesystem>

#include "common/error.hpp"
#include "common/vehicle_params.hpp"

namespace griplab {

Override parse_override(const std::string& arg) {
  auto eq = arg.find('=');
  if (eq == std::string::npos || eq == 0) throw InputError("--set " + arg + ": expected KEY=VALUE");
  return Override{arg.substr(0, eq), arg.substr(eq + 1)};
}

void require_file(const std::string& file, const std::string& key, const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw_input_error(file, key, path + ": cannot open file");
}

Json load_vehicle_object(const std::string& vehicle_path) {
  Json v = load_json_file(vehicle_path);
  if (!v.is_object()) throw InputError(vehicle_path + ": expected a JSON object");
  if (v.contains("tire") && v["tire"].is_string()) {
    v["tire"] = resolve_path(vehicle_path, v["tire"].get<std::string>());
    require_file(vehicle_path, "tire", v["tire"].get<std::string>());
  }
  // Validate it here, while its own file name is known: once it is part of the
  // scenario, a message could only name the scenario file.
  (void)parse_vehicle(v, vehicle_path);
  return v;
}

namespace {

Json parse_value(const std::string& text) {
  try {
    return Json::parse(text);
  } catch (const Json::parse_error&) {
    return Json(text);  // a bare word: a string
  }
}

std::vector<std::string> split_dots(const std::string& key) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= key.size(); ++i)
    if (i == key.size() || key[i] == '.') {
      parts.push_back(key.substr(start, i - start));
      start = i + 1;
    }
  return parts;
}

}  // namespace

void apply_override(Json& scenario, const Override& o, const std::string& file) {
  if (!scenario.is_object()) throw InputError(file + ": expected a JSON object at the top level (for --set " + o.key + ")");
  const auto parts = split_dots(o.key);
  for (const auto& p : parts)
    if (p.empty()) throw InputError("--set " + o.key + ": empty component in the dotted key");
  Json value = parse_value(o.value);
  if (parts.size() == 1 && parts[0] == "vehicle") {
    if (!value.is_string()) throw InputError("--set vehicle: expected a vehicle file path");
    scenario["vehicle"] = load_vehicle_object(std::filesystem::absolute(value.get<std::string>()).lexically_normal().string());
    return;
  }
  if (parts[0] == "vehicle" && scenario.contains("vehicle") && scenario["vehicle"].is_string())
    scenario["vehicle"] = load_vehicle_object(resolve_path(file, scenario["vehicle"].get<std::string>()));
  Json* node = &scenario;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    Json& child = (*node)[parts[i]];
    if (child.is_null()) child = Json::object();
    if (!child.is_object()) throw InputError("--set " + o.key + ": '" + parts[i] + "' is " + json_type_name(child) + ", not an object");
    node = &child;
  }
  if (parts.back() == "tire" && parts.size() == 2 && parts[0] == "vehicle" && value.is_string())
    value = std::filesystem::absolute(value.get<std::string>()).lexically_normal().string();
  (*node)[parts.back()] = value;
}

Json load_scenario_json(const std::string& path, const std::vector<Override>& overrides) {
  Json s = load_json_file(path);
  if (!s.is_object()) throw InputError(path + ": expected a JSON object at the top level");
  if (s.contains("vehicle") && s["vehicle"].is_string()) {
    const std::string vp = resolve_path(path, s["vehicle"].get<std::string>());
    require_file(path, "vehicle", vp);
    s["vehicle"] = load_vehicle_object(vp);
  }
  else if (s.contains("vehicle") && s["vehicle"].is_object() && s["vehicle"].contains("tire") && s["vehicle"]["tire"].is_string())
    s["vehicle"]["tire"] = resolve_path(path, s["vehicle"]["tire"].get<std::string>());
  for (const auto& o : overrides) apply_override(s, o, path);
  return s;
}

}  // namespace griplab
