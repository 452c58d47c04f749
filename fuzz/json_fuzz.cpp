// libFuzzer target: the JSON loaders (common/json_io, the vehicle file, the
// scenario with its road, maneuver, sensor, estimator, friction and
// controller keys, --set overrides, the suite's controller list and the
// campaign file).
//
// Input: an optional first line `KEY=VALUE` (a --set override), then a JSON
// text. The text is parsed once and given to each loader. File references are
// pinned to the repository's sedan and its tire (GRIPLAB_SOURCE_DIR), so that
// the fuzzer never makes the loaders open a path it invented (/dev/zero).
// Contract: each loader returns or throws InputError; anything else (another
// exception, a crash, a sanitizer report) is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "experiments/campaign.hpp"
#include "experiments/scenario.hpp"
#include "experiments/scenario_json.hpp"
#include "experiments/suite.hpp"

namespace {

using griplab::Json;

const std::string kSrc = GRIPLAB_SOURCE_DIR;
const std::string kTire = kSrc + "/data/tires/Chrono_Sedan_Pac02Tire.tir";
const std::string kScenarioFile = kSrc + "/experiments/scenarios/fuzz.json";  // a name only: never opened

const Json& sedan() {
  static const Json v = griplab::load_vehicle_object(kSrc + "/data/vehicles/sedan.json");
  return v;
}

// Vehicle: an object keeps its keys with the tire pinned; anything else
// becomes the sedan. friction.tire is pinned the same way.
void pin_files(Json& j) {
  if (!j.is_object()) return;
  auto pin_vehicle = [](Json& v) {
    if (v.is_object()) {
      if (v.contains("tire")) v["tire"] = kTire;
    } else {
      v = sedan();
    }
  };
  if (j.contains("vehicle")) pin_vehicle(j["vehicle"]);
  if (j.contains("estimator") && j["estimator"].is_object() && j["estimator"].contains("vehicle")) pin_vehicle(j["estimator"]["vehicle"]);
  if (j.contains("friction") && j["friction"].is_object() && j["friction"].contains("tire")) j["friction"]["tire"] = kTire;
}

template <class F>
void expect_input_error_only(F&& f) {
  try {
    f();
  } catch (const griplab::InputError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string text(reinterpret_cast<const char*>(data), size);
  std::string set;
  const auto nl = text.find('\n');
  if (nl != std::string::npos && text.compare(0, 1, "{") != 0 && text.find('=') < nl) {
    set = text.substr(0, nl);
    text = text.substr(nl + 1);
  }
  Json j;
  try {
    j = griplab::parse_json_text(text, "fuzz.json");
  } catch (const griplab::InputError&) {
    return 0;
  }
  // The vehicle file on its own (its tire pinned).
  expect_input_error_only([&] {
    Json v = j;
    if (v.is_object() && v.contains("tire")) v["tire"] = kTire;
    (void)griplab::parse_vehicle(v, "fuzz_vehicle.json");
  });
  // A scenario: the override (not one that names a file), then the loaders.
  expect_input_error_only([&] {
    Json s = j;
    if (!set.empty()) {
      const griplab::Override o = griplab::parse_override(set);
      if (o.key.rfind("vehicle", 0) != 0 && o.key.find("tire") == std::string::npos && o.key.find("vehicle") == std::string::npos)
        griplab::apply_override(s, o, kScenarioFile);
    }
    pin_files(s);
    (void)griplab::parse_scenario(s, kScenarioFile);
  });
  // A suite's or campaign's controller list, and a campaign (not its scenario file).
  expect_input_error_only([&] { (void)griplab::parse_controller_configs(j, "fuzz.json", "controllers"); });
  expect_input_error_only([&] { (void)griplab::parse_campaign(j, "fuzz_campaign.json"); });
  return 0;
}
