// Every loader on malformed input, through the built griplab binary (SPEC
// "Conventions"): truncated and empty files, wrong types, NaN and Inf (JSON
// strings and numbers, CSV cells, .tir values), negative and absurd values,
// unknown keys, time that does not increase. Each case asserts exit code 2,
// one line on stderr that names the file, the key or line, and what was
// expected, and that nothing was written (no output directory, no temporary
// file): the folder holds exactly the input files afterwards.
//
// Each case starts from a set of good files (a vehicle, its tire, a scenario,
// a suite, a campaign, a SPEC sensor log, a noise file, a mapped CSV and VBO
// log with their mappings; GoodInputsPass runs each), and replaces one file
// by a broken version of it.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

const std::string kBinary = GRIPLAB_BINARY_DIR "/experiments/griplab";
const std::string kSrc = GRIPLAB_SOURCE_DIR;

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

// `text` with the first `from` replaced by `to`; a `from` not in the text is
// a mistake in the table, not a passing case.
std::string edit(const std::string& text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  if (at == std::string::npos) throw std::logic_error("edit: '" + from + "' not in the text");
  return text.substr(0, at) + to + text.substr(at + from.size());
}

// ------------------------------------------------------------------ good files
std::string good_tire() { return read_text(kSrc + "/data/tires/Chrono_Sedan_Pac02Tire.tir"); }

std::string good_vehicle() {
  std::string v = read_text(kSrc + "/data/vehicles/sedan.json");
  return edit(v, "\"../tires/Chrono_Sedan_Pac02Tire.tir\"", "\"tire.tir\"");
}

const char* const kScenario = R"({
  "name": "bad_input",
  "vehicle": "vehicle.json",
  "road": { "mu": 0.8 },
  "initial": { "speed_kph": 40 },
  "maneuver": { "type": "straight_brake", "start_s": 0.1, "pressure_bar": 80 },
  "sensors": { "imu": { "rate_hz": 100 } },
  "estimator": { "sigma_ax_mps2": 0.05 },
  "friction": { "mu_min": 0.05 },
  "controller": { "abs": "baseline" },
  "duration_s": 0.3,
  "seed": 1
}
)";

const char* const kSuite = R"({ "name": "s", "scenarios": ["scenario.json"], "controllers": [ { "abs": "baseline" } ] }
)";

const char* const kCampaign = R"({
  "name": "c",
  "scenario": "scenario.json",
  "samples": 2,
  "seed": 3,
  "vary": { "road.mu": { "uniform": [0.3, 1.0] }, "initial.speed_kph": { "normal": [40, 2] } },
  "controllers": [ { "abs": "baseline" } ]
}
)";

const char* const kNoise = R"({ "sigma_ax_mps2": 0.05, "q_dfx_N2_per_s3": 1e9 }
)";

// A SPEC sensor log: 0.5 s of braking at 100 Hz.
std::string good_log() {
  std::string s = "t,ax,ay,r,p,omega_fl,omega_fr,omega_rl,omega_rr,steer_sw,pbrake_fl,pbrake_fr,pbrake_rl,pbrake_rr\n";
  for (int i = 0; i <= 50; ++i) {
    const double t = 0.01 * i, om = (15.0 - 3.0 * t) / 0.337;
    char row[256];
    std::snprintf(row, sizeof row, "%.2f,-3,0,0,0,%.6f,%.6f,%.6f,%.6f,0,2e6,2e6,1e6,1e6\n", t, om, om, om, om);
    s += row;
  }
  return s;
}

// Another logger's CSV (ms, g, km/h) and its mapping.
std::string good_raw() {
  std::string s = "time_ms,AX,WS_FL,WS_FR\n";
  for (int i = 0; i <= 50; ++i) {
    char row[128];
    std::snprintf(row, sizeof row, "%d,-0.3,%.3f,%.3f\n", 10 * i, 54.0 - 0.2 * i, 54.0 - 0.2 * i);
    s += row;
  }
  return s;
}

const char* const kMap = R"({
  "wheel_radius_m": 0.337,
  "time": { "from": "time_ms", "unit": "ms" },
  "channels": [ { "from": "AX", "to": "ax", "unit": "g" },
                { "from": "WS_FL", "to": "omega_fl", "unit": "km/h" },
                { "from": "WS_FR", "to": "omega_fr", "unit": "km/h" } ]
}
)";

std::string good_vbo() {
  std::string s = "File created on 01/01/2026\n\n[header]\ntime\nX_Accel\n\n[column names]\ntime X_Accel\n\n[data]\n";
  for (int i = 0; i <= 50; ++i) {
    char row[64];
    std::snprintf(row, sizeof row, "%.2f %+.3f\n", 120000.0 + 0.01 * i, -0.3);
    s += row;
  }
  return s;
}

const char* const kVboMap = R"({ "format": "vbo", "time": { "from": "time", "unit": "hhmmss" },
  "channels": [ { "from": "X_Accel", "to": "ax", "unit": "g" } ] }
)";

std::map<std::string, std::string> good_files() {
  return {{"tire.tir", good_tire()},   {"vehicle.json", good_vehicle()}, {"scenario.json", kScenario},
          {"suite.json", kSuite},      {"campaign.json", kCampaign},     {"noise.json", kNoise},
          {"log.csv", good_log()},     {"raw.csv", good_raw()},          {"map.json", kMap},
          {"log.vbo", good_vbo()},     {"vbo_map.json", kVboMap}};
}

// ------------------------------------------------------------------ commands
const char* const kRun = "run {d}/scenario.json --out {d}/out";
const char* const kCompare = "compare {d}/suite.json --out {d}/out --jobs 1";
const char* const kCampaignCmd = "campaign {d}/campaign.json --out {d}/out --jobs 1";
const char* const kEstimate = "estimate {d}/log.csv --vehicle {d}/vehicle.json --out {d}/out";
const char* const kEstimateNoise = "estimate {d}/log.csv --vehicle {d}/vehicle.json --noise {d}/noise.json --out {d}/out";
const char* const kEstimateMapped = "estimate {d}/raw.csv --mapping {d}/map.json --vehicle {d}/vehicle.json --out {d}/out";
const char* const kEstimateVbo = "estimate {d}/log.vbo --mapping {d}/vbo_map.json --vehicle {d}/vehicle.json --out {d}/out";
const char* const kTire = "tire {d}/tire.tir --fz 4000 --kappa 0.05 --alpha 0.01";

struct Case {
  std::string name;
  std::string file;     // the file replaced (in the case's folder)
  std::string content;  // its broken content
  std::string command;  // griplab arguments, {d} = the case's folder
  std::string where;    // the key or "file:line" the message must name (after the file)
  std::string what;     // what was expected (a fragment of the message)
};

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) s.replace(at, from.size(), to);
  return s;
}

// gtest prints a failing parameter by its name, not its bytes.
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

struct Result {
  int code = -1;
  std::string err;
};

Result run_in(const fs::path& dir, const std::string& args) {
  const fs::path err = dir.parent_path() / (dir.filename().string() + ".stderr");
  const std::string cmd = "cd '" + dir.string() + "' && '" + kBinary + "' " + replace_all(args, "{d}", dir.string()) +
                          " >/dev/null 2>'" + err.string() + "' </dev/null";
  const int st = std::system(cmd.c_str());
  Result r;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
  r.err = read_text(err.string());
  fs::remove(err);
  return r;
}

std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) out.insert(fs::relative(e.path(), dir).string());
  return out;
}

fs::path case_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("griplab_bad_input_" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  for (const auto& [file, text] : good_files()) write_text(d / file, text);
  return d;
}

// ------------------------------------------------------------------ the cases
std::vector<Case> cases() {
  const std::string sc = kScenario, veh = good_vehicle(), tir = good_tire(), suite = kSuite, camp = kCampaign, noise = kNoise,
                    log = good_log(), raw = good_raw(), map = kMap, vbo = good_vbo();
  const std::string truncated_log = log.substr(0, log.find("\n0.21,") + 8);  // last row cut inside a cell list
  std::vector<Case> c = {
      // Scenario: file level.
      {"ScenarioEmpty", "scenario.json", "", kRun, "", "empty file"},
      {"ScenarioBlank", "scenario.json", " \n\t\n", kRun, "", "empty file"},
      {"ScenarioTruncated", "scenario.json", sc.substr(0, sc.find("\"controller\"")), kRun, ":10:", "invalid JSON"},
      {"ScenarioNotAnObject", "scenario.json", "[1, 2, 3]\n", kRun, "", "object"},
      {"ScenarioBinaryGarbage", "scenario.json", std::string("\x89PNG\r\n\x1a\n\0\0", 10), kRun, ":1:", "invalid JSON"},
      {"ScenarioTrailingGarbage", "scenario.json", sc + "}\n", kRun, ":14:", "invalid JSON"},
      // Scenario: keys, types, numbers.
      {"ScenarioUnknownKey", "scenario.json", edit(sc, "\"seed\"", "\"sead\""), kRun, "sead", "unknown key"},
      {"ScenarioUnknownNestedKey", "scenario.json", edit(sc, "\"mu\": 0.8", "\"muu\": 0.8"), kRun, "road.muu", "unknown key"},
      {"ScenarioMissingManeuver", "scenario.json", edit(sc, "\"maneuver\"", "\"_maneuver\""), kRun, "maneuver", "missing required key"},
      {"ScenarioDurationString", "scenario.json", edit(sc, "0.3,", "\"0.3\","), kRun, "duration_s", "expected a number, got a string"},
      {"ScenarioDurationNaNString", "scenario.json", edit(sc, "0.3,", "\"NaN\","), kRun, "duration_s", "expected a number"},
      {"ScenarioDurationNaNLiteral", "scenario.json", edit(sc, "0.3,", "NaN,"), kRun, ":11:", "invalid JSON"},
      {"ScenarioDurationInfinityLiteral", "scenario.json", edit(sc, "0.3,", "Infinity,"), kRun, ":11:", "invalid JSON"},
      {"ScenarioDurationOverflow", "scenario.json", edit(sc, "0.3,", "1e999,"), kRun, ":11:", "finite number"},
      {"ScenarioDurationNegative", "scenario.json", edit(sc, "0.3,", "-1,"), kRun, "duration_s", "expected a positive number"},
      {"ScenarioDurationAbsurd", "scenario.json", edit(sc, "0.3,", "1e9,"), kRun, "duration_s", "expected at most"},
      {"ScenarioDurationNull", "scenario.json", edit(sc, "0.3,", "null,"), kRun, "duration_s", "expected a number, got null"},
      {"ScenarioSpeedNegative", "scenario.json", edit(sc, "\"speed_kph\": 40", "\"speed_kph\": -40"), kRun, "initial.speed_kph", "expected a number >= 0"},
      {"ScenarioSpeedAbsurd", "scenario.json", edit(sc, "\"speed_kph\": 40", "\"speed_kph\": 1e6"), kRun, "initial.speed_kph", "expected"},
      {"ScenarioSpeedInfString", "scenario.json", edit(sc, "\"speed_kph\": 40", "\"speed_kph\": \"inf\""), kRun, "initial.speed_kph", "expected a number"},
      {"ScenarioInitialWrongType", "scenario.json", edit(sc, "{ \"speed_kph\": 40 }", "40"), kRun, "initial", "expected an object"},
      {"ScenarioSeedNegative", "scenario.json", edit(sc, "\"seed\": 1", "\"seed\": -1"), kRun, "seed", "non-negative integer"},
      {"ScenarioSeedFraction", "scenario.json", edit(sc, "\"seed\": 1", "\"seed\": 1.5"), kRun, "seed", "non-negative integer"},
      {"ScenarioDtZero", "scenario.json", edit(sc, "\"seed\": 1", "\"seed\": 1, \"dt_s\": 0"), kRun, "dt_s", "expected a positive number"},
      {"ScenarioDtAbsurd", "scenario.json", edit(sc, "\"seed\": 1", "\"seed\": 1, \"dt_s\": 5"), kRun, "dt_s", "at most 0.01"},
      {"ScenarioVehicleMissingFile", "scenario.json", edit(sc, "\"vehicle.json\"", "\"no_such_vehicle.json\""), kRun, "scenario.json: vehicle: ", "no_such_vehicle.json: cannot open file"},
      {"ScenarioVehicleWrongType", "scenario.json", edit(sc, "\"vehicle.json\"", "42"), kRun, "vehicle", "expected a vehicle file path or an object"},
      // Road keys.
      {"RoadMuNegative", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": -0.8"), kRun, "road.mu", "expected a friction factor"},
      {"RoadMuAbsurd", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 80"), kRun, "road.mu", "expected a friction factor"},
      {"RoadMuZero", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 0"), kRun, "road.mu", "expected a friction factor"},
      {"RoadSurfaceUnknown", "scenario.json", edit(sc, "\"mu\": 0.8", "\"surface\": \"lava\""), kRun, "road.surface", "expected one of"},
      {"RoadPatchesNotArray", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 0.8, \"patches\": {}"), kRun, "road.patches", "expected an array"},
      {"RoadPatchEmptyRange", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 0.8, \"patches\": [ { \"mu\": 0.2, \"x_from_m\": 10, \"x_to_m\": 5 } ]"), kRun,
       "road.patches[0].x_to_m", "expected x_to_m > x_from_m"},
      {"RoadPatchMuNaN", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 0.8, \"patches\": [ { \"mu\": \"nan\" } ]"), kRun, "road.patches[0].mu", "expected a number"},
      {"RoadPatchUnknownKey", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": 0.8, \"patches\": [ { \"mu\": 0.2, \"sid\": \"left\" } ]"), kRun,
       "road.patches[0].sid", "unknown key"},
      // Maneuver keys.
      {"ManeuverUnknownType", "scenario.json", edit(sc, "\"straight_brake\"", "\"straight_brak\""), kRun, "maneuver.type", "expected"},
      {"ManeuverPressureNegative", "scenario.json", edit(sc, "\"pressure_bar\": 80", "\"pressure_bar\": -80"), kRun, "maneuver.pressure_bar", "expected"},
      {"ManeuverPressureAbsurd", "scenario.json", edit(sc, "\"pressure_bar\": 80", "\"pressure_bar\": 1e9"), kRun, "maneuver.pressure_bar", "expected"},
      {"ManeuverUnknownKey", "scenario.json", edit(sc, "\"pressure_bar\": 80", "\"pressure_bar\": 80, \"ramp\": 1"), kRun, "maneuver.ramp", "unknown key"},
      // Sensor keys.
      {"SensorRateNegative", "scenario.json", edit(sc, "\"rate_hz\": 100", "\"rate_hz\": -100"), kRun, "sensors.imu.rate_hz", "expected a positive number"},
      {"SensorRateString", "scenario.json", edit(sc, "\"rate_hz\": 100", "\"rate_hz\": \"100\""), kRun, "sensors.imu.rate_hz", "expected a number"},
      {"SensorUnknownGroup", "scenario.json", edit(sc, "\"imu\":", "\"imus\":"), kRun, "sensors.imus", "unknown key"},
      {"SensorTeethZero", "scenario.json", edit(sc, "\"imu\": { \"rate_hz\": 100 }", "\"wheel_speed\": { \"teeth\": 0 }"), kRun, "sensors.wheel_speed.teeth",
       "expected an integer"},
      {"SensorNoiseNegative", "scenario.json", edit(sc, "\"imu\": { \"rate_hz\": 100 }", "\"imu\": { \"ax\": { \"noise_sd_mps2\": -1 } }"), kRun,
       "sensors.imu.ax.noise_sd_mps2", "expected"},
      // Estimator and friction keys.
      {"EstimatorSigmaNegative", "scenario.json", edit(sc, "\"sigma_ax_mps2\": 0.05", "\"sigma_ax_mps2\": -0.05"), kRun, "estimator.sigma_ax_mps2",
       "expected a positive number"},
      {"EstimatorUnknownKey", "scenario.json", edit(sc, "\"sigma_ax_mps2\"", "\"sigma_ax\""), kRun, "estimator.sigma_ax", "unknown key"},
      {"EstimatorEnabledString", "scenario.json", edit(sc, "\"sigma_ax_mps2\": 0.05", "\"enabled\": \"yes\""), kRun, "estimator.enabled", "expected a boolean"},
      {"FrictionMuMinNegative", "scenario.json", edit(sc, "\"mu_min\": 0.05", "\"mu_min\": -0.05"), kRun, "friction.mu_min", "expected a positive number"},
      {"FrictionUnknownKey", "scenario.json", edit(sc, "\"mu_min\"", "\"mu_minimum\""), kRun, "friction.mu_minimum", "unknown key"},
      {"FrictionTireMissing", "scenario.json", edit(sc, "\"mu_min\": 0.05", "\"tire\": \"no_such.tir\""), kRun, "friction.tire", "no_such.tir: cannot open"},
      {"ControllerUnknownLaw", "scenario.json", edit(sc, "\"baseline\"", "\"basline\""), kRun, "controller.abs", "expected"},
      {"ControllerUnknownKey", "scenario.json", edit(sc, "\"abs\": \"baseline\"", "\"abs\": \"baseline\", \"absx\": 1"), kRun, "controller.absx", "unknown key"},
      // --set overrides.
      {"SetNotKeyValue", "scenario.json", sc, kRun + std::string(" --set road.mu"), "--set road.mu", "expected KEY=VALUE"},
      {"SetBadValue", "scenario.json", sc, kRun + std::string(" --set road.mu=abc"), "road.mu", "expected a number, got a string"},
      {"SetUnknownKey", "scenario.json", sc, kRun + std::string(" --set road.muu=0.3"), "road.muu", "unknown key"},

      // Vehicle.
      {"VehicleEmpty", "vehicle.json", "", kRun, "", "empty file"},
      {"VehicleTruncated", "vehicle.json", veh.substr(0, veh.find("\"spring_front_N_per_m\"")), kRun, ":18:", "invalid JSON"},
      {"VehicleMissingMass", "vehicle.json", edit(veh, "\"mass_kg\": 1093.3,", ""), kRun, "mass_kg", "missing required key"},
      {"VehicleMassString", "vehicle.json", edit(veh, "1093.3", "\"1093.3\""), kRun, "mass_kg", "expected a number, got a string"},
      {"VehicleMassNaNString", "vehicle.json", edit(veh, "1093.3", "\"NaN\""), kRun, "mass_kg", "expected a number"},
      {"VehicleMassNegative", "vehicle.json", edit(veh, "1093.3", "-1093.3"), kRun, "mass_kg", "expected a positive number"},
      {"VehicleMassAbsurd", "vehicle.json", edit(veh, "1093.3", "1093300"), kRun, "mass_kg", "between 50 and 60000 kg"},
      {"VehicleMassOverflow", "vehicle.json", edit(veh, "1093.3", "1e400"), kRun, ":4:", "finite number"},
      {"VehicleUnknownKey", "vehicle.json", edit(veh, "\"driven_axle\"", "\"driven_axel\""), kRun, "driven_axel", "unknown key"},
      {"VehicleCgHeightZero", "vehicle.json", edit(veh, "0.574869", "0"), kRun, "cg_height_m", "expected a positive number"},
      {"VehicleWheelRadiusAbsurd", "vehicle.json", edit(veh, "\"wheel_radius_m\": 0.337", "\"wheel_radius_m\": 33.7"), kRun, "wheel_radius_m", "below 1.5 m"},
      {"VehicleBrakeSplitAbsurd", "vehicle.json", edit(veh, "0.66", "1.66"), kRun, "brake_split_front", "between 0 and 1"},
      {"VehicleDrivenAxleUnknown", "vehicle.json", edit(veh, "\"rear\"", "\"middle\""), kRun, "driven_axle", "expected one of"},
      {"VehicleTireMissing", "vehicle.json", edit(veh, "\"tire.tir\"", "\"no_such.tir\""), kRun, "vehicle.json: tire: ", "no_such.tir: cannot open file"},
      {"VehicleTireWrongType", "vehicle.json", edit(veh, "\"tire.tir\"", "7"), kRun, "tire", "expected a string"},
      {"VehicleNotAnObject", "vehicle.json", "\"sedan\"\n", kRun, "vehicle.json", "object"},
      {"VehicleBadForEstimate", "vehicle.json", edit(veh, "1093.3", "-1"), kEstimate, "mass_kg", "expected a positive number"},

      // .tir, through griplab tire and through a run.
      {"TirEmpty", "tire.tir", "", kTire, "tire.tir:", "expected"},
      {"TirTruncated", "tire.tir", tir.substr(0, tir.find("[LONGITUDINAL_COEFFICIENTS]")), kTire, "tire.tir:", "missing required key"},
      {"TirValueNotANumber", "tire.tir", edit(tir, "PDX1                     = 1.1739", "PDX1                     = 1.1739x"), kTire, "PDX1", "expected a number"},
      {"TirValueNaN", "tire.tir", edit(tir, "PDX1                     = 1.1739", "PDX1                     = nan"), kTire, "PDX1", "expected a finite number"},
      {"TirValueInf", "tire.tir", edit(tir, "PDX1                     = 1.1739", "PDX1                     = inf"), kTire, "PDX1", "expected a finite number"},
      {"TirValueOverflow", "tire.tir", edit(tir, "PDX1                     = 1.1739", "PDX1                     = 1e999"), kTire, "PDX1",
       "expected a finite number"},
      {"TirNegativeLoad", "tire.tir", edit(tir, "FNOMIN                   = 4850", "FNOMIN                   = -4850"), kTire, "FNOMIN",
       "expected a positive number"},
      {"TirUnitNotSI", "tire.tir", edit(tir, "'meter'", "'mm'"), kTire, "LENGTH", "unsupported unit"},
      {"TirMalformedLine", "tire.tir", edit(tir, "[MODEL]", "[MODEL]\nthis is not a key"), kTire, "tire.tir:", "expected KEY = VALUE"},
      {"TirDuplicateKey", "tire.tir", edit(tir, "[MODEL]", "[MODEL]\nLONGVL = 16.7"), kTire, "LONGVL", "given twice"},
      {"TirUnterminatedQuote", "tire.tir", edit(tir, "'meter'", "'meter"), kTire, "tire.tir:", "quoted string"},
      {"TirFittypUnknown", "tire.tir", edit(tir, "[MODEL]", "[MODEL]\nFITTYP = 99"), kTire, "FITTYP", "expected 6, 21, 61 or 62"},
      {"TirBinaryGarbage", "tire.tir", std::string("\x7f" "ELF\x02\x01\x01\0\0\0=\xff\xfe", 14), kTire, "tire.tir:1: column 1: control byte 0x7f", "expected a text .tir file"},
      {"TirBadThroughRun", "tire.tir", edit(tir, "PDX1                     = 1.1739", "PDX1                     = nan"), kRun, "PDX1", "expected a finite number"},

      // SPEC sensor log.
      {"LogEmpty", "log.csv", "", kEstimate, "log.csv", "empty file"},
      {"LogHeaderOnly", "log.csv", log.substr(0, log.find('\n') + 1), kEstimate, "log.csv", "no data rows"},
      {"LogTruncatedRow", "log.csv", truncated_log, kEstimate, "log.csv:23", "expected 14 fields"},
      {"LogNotANumber", "log.csv", edit(log, "\n0.10,-3,", "\n0.10,abc,"), kEstimate, "log.csv:12", "expected a number in column 'ax'"},
      {"LogInfCell", "log.csv", edit(log, "\n0.10,-3,", "\n0.10,inf,"), kEstimate, "log.csv:12", "column 'ax'"},
      {"LogNegativeInfCell", "log.csv", edit(log, "\n0.10,-3,", "\n0.10,-inf,"), kEstimate, "log.csv:12", "column 'ax'"},
      {"LogOverflowCell", "log.csv", edit(log, "\n0.10,-3,", "\n0.10,1e999,"), kEstimate, "log.csv:12", "column 'ax'"},
      {"LogTimeNaN", "log.csv", edit(log, "\n0.10,", "\nnan,"), kEstimate, "log.csv:12", "time 't'"},
      {"LogTimeEmpty", "log.csv", edit(log, "\n0.10,", "\n,"), kEstimate, "log.csv:12", "time 't'"},
      {"LogTimeRepeats", "log.csv", edit(log, "\n0.10,", "\n0.09,"), kEstimate, "log.csv:12", "does not increase"},
      {"LogTimeGoesBack", "log.csv", edit(log, "\n0.10,", "\n0.01,"), kEstimate, "log.csv:12", "does not increase"},
      {"LogMissingSteer", "log.csv", replace_all(log, ",steer_sw,", ",rackk,"), kEstimate, "log.csv:1", "missing required column 'steer_sw'"},
      {"LogUnknownColumn", "log.csv", replace_all(log, "\n", ",1\n"), kEstimate, "log.csv:1", "unknown column '1'"},
      {"LogMissingRequired", "log.csv", edit(log, "t,ax,", "t,axx,"), kEstimate, "log.csv:1", "'ax'"},
      {"LogTimeNotFirst", "log.csv", edit(log, "t,ax,", "time,ax,"), kEstimate, "log.csv:1", "time 't' as the first column"},
      {"LogDuplicateColumn", "log.csv", edit(log, "t,ax,ay,", "t,ax,ax,"), kEstimate, "log.csv:1", "duplicate column 'ax'"},
      {"LogOneRow", "log.csv", log.substr(0, log.find("\n0.01,") + 1), kEstimate, "log.csv", "fewer than two samples"},

      // Mapping file and mapped CSV / VBO logs.
      {"MapEmpty", "map.json", "", kEstimateMapped, "map.json", "empty file"},
      {"MapUnknownKey", "map.json", edit(map, "\"wheel_radius_m\"", "\"wheel_radius\": 0.3, \"wheel_radius_m\""), kEstimateMapped, "wheel_radius", "unknown key"},
      {"MapUnitMismatch", "map.json", edit(map, "\"unit\": \"g\"", "\"unit\": \"bar\""), kEstimateMapped, "channels[0].unit", "does not fit"},
      {"MapUnknownChannel", "map.json", edit(map, "\"to\": \"ax\"", "\"to\": \"accel\""), kEstimateMapped, "channels[0].to", "unknown SPEC channel"},
      {"MapScaleNaN", "map.json", edit(map, "\"unit\": \"g\"", "\"unit\": \"g\", \"scale\": \"NaN\""), kEstimateMapped, "channels[0].scale", "expected a number"},
      {"MapChannelsNotArray", "map.json", edit(map, "\"channels\": [", "\"channels\": 3, \"x\": ["), kEstimateMapped, "channels", "expected an array"},
      {"MapNoWheelRadius", "map.json", edit(map, "\"wheel_radius_m\": 0.337,", ""), kEstimateMapped, "wheel_radius_m", "needed"},
      {"MapTimeUnit", "map.json", edit(map, "\"unit\": \"ms\"", "\"unit\": \"h\""), kEstimateMapped, "time.unit", "expected"},
      {"MappedColumnMissing", "raw.csv", edit(raw, "WS_FL", "WS_XX"), kEstimateMapped, "raw.csv", "no column 'WS_FL'"},
      {"MappedCellNotANumber", "raw.csv", edit(raw, "\n100,-0.3,", "\n100,x,"), kEstimateMapped, "raw.csv:12", "column 'AX'"},
      {"MappedInfCell", "raw.csv", edit(raw, "\n100,-0.3,", "\n100,inf,"), kEstimateMapped, "raw.csv:12", "column 'AX'"},
      {"MappedTimeGoesBack", "raw.csv", edit(raw, "\n100,", "\n10,"), kEstimateMapped, "raw.csv:12", "does not increase"},
      {"MappedEmpty", "raw.csv", "", kEstimateMapped, "raw.csv", "empty file"},
      {"VboNoColumnNames", "log.vbo", edit(vbo, "[column names]", "[columns]"), kEstimateVbo, "log.vbo", "[column names]"},
      {"VboCellNotANumber", "log.vbo", edit(vbo, "120000.10 -0.300", "120000.10 -0.3o0"), kEstimateVbo, "log.vbo:21", "column 'X_Accel'"},
      {"VboShortRow", "log.vbo", edit(vbo, "120000.10 -0.300", "120000.10"), kEstimateVbo, "log.vbo:21", "expected 2 fields"},
      {"VboNoData", "log.vbo", vbo.substr(0, vbo.find("[data]")), kEstimateVbo, "log.vbo", "no [data] rows"},
      {"VboInfCell", "log.vbo", edit(vbo, "120000.10 -0.300", "120000.10 inf"), kEstimateVbo, "log.vbo:21", "column 'X_Accel'"},
      {"VboWithoutMapping", "log.vbo", vbo, "estimate {d}/log.vbo --vehicle {d}/vehicle.json --out {d}/out", "log.vbo", "needs --mapping"},

      // Noise file.
      {"NoiseEmpty", "noise.json", "", kEstimateNoise, "noise.json", "empty file"},
      {"NoiseTruncated", "noise.json", noise.substr(0, 25), kEstimateNoise, "noise.json:", "invalid JSON"},
      {"NoiseUnknownKey", "noise.json", edit(noise, "\"sigma_ax_mps2\"", "\"sigma_ax\""), kEstimateNoise, "sigma_ax", "unknown key"},
      {"NoiseNegative", "noise.json", edit(noise, "0.05", "-0.05"), kEstimateNoise, "sigma_ax_mps2", "expected a positive number"},
      {"NoiseNaNString", "noise.json", edit(noise, "0.05", "\"nan\""), kEstimateNoise, "sigma_ax_mps2", "expected a number"},
      {"NoiseWrongType", "noise.json", edit(noise, "0.05", "[0.05]"), kEstimateNoise, "sigma_ax_mps2", "expected a number, got an array"},
      {"NoiseNotAnObject", "noise.json", "[]\n", kEstimateNoise, "noise.json", "object"},
      {"NoiseOverflow", "noise.json", edit(noise, "1e9", "1e999"), kEstimateNoise, "noise.json:1:", "finite number"},

      // Suite.
      {"SuiteEmpty", "suite.json", "", kCompare, "suite.json", "empty file"},
      {"SuiteTruncated", "suite.json", suite.substr(0, 40), kCompare, "suite.json:1:", "invalid JSON"},
      {"SuiteUnknownKey", "suite.json", edit(suite, "\"scenarios\"", "\"scenario\": 1, \"scenarios\""), kCompare, "scenario", "unknown key"},
      {"SuiteScenariosEmpty", "suite.json", edit(suite, "[\"scenario.json\"]", "[]"), kCompare, "scenarios", "non-empty array"},
      {"SuiteScenarioWrongType", "suite.json", edit(suite, "[\"scenario.json\"]", "[1]"), kCompare, "scenarios[0]", "expected a scenario file path"},
      {"SuiteScenarioMissing", "suite.json", edit(suite, "\"scenario.json\"", "\"nope.json\""), kCompare, "suite.json: scenarios[0]: ", "nope.json: cannot open file"},
      {"SuiteControllersEmpty", "suite.json", edit(suite, "[ { \"abs\": \"baseline\" } ]", "[]"), kCompare, "controllers", "non-empty array"},
      {"SuiteControllerUnknownLaw", "suite.json", edit(suite, "\"baseline\"", "\"fast\""), kCompare, "controllers[0]: ", "controller.abs"},
      {"SuiteBadScenario", "scenario.json", edit(sc, "0.3,", "-1,"), kCompare, "scenarios[0]: ", "duration_s: expected a positive number"},
      {"SuiteBadFrictionTire", "scenario.json", edit(sc, "\"mu_min\": 0.05", "\"tire\": \"no_such.tir\""), kCompare, "no_such.tir", "cannot open"},

      // Campaign.
      {"CampaignEmpty", "campaign.json", "", kCampaignCmd, "campaign.json", "empty file"},
      {"CampaignTruncated", "campaign.json", camp.substr(0, camp.find("\"controllers\"")), kCampaignCmd, "campaign.json:7:", "invalid JSON"},
      {"CampaignUnknownKey", "campaign.json", edit(camp, "\"samples\"", "\"sample\": 2, \"samples\""), kCampaignCmd, "sample", "unknown key"},
      {"CampaignSamplesZero", "campaign.json", edit(camp, "\"samples\": 2", "\"samples\": 0"), kCampaignCmd, "samples", "expected"},
      {"CampaignSamplesNegative", "campaign.json", edit(camp, "\"samples\": 2", "\"samples\": -2"), kCampaignCmd, "samples", "expected"},
      {"CampaignSamplesString", "campaign.json", edit(camp, "\"samples\": 2", "\"samples\": \"2\""), kCampaignCmd, "samples", "expected"},
      {"CampaignSamplesAbsurd", "campaign.json", edit(camp, "\"samples\": 2", "\"samples\": 1e12"), kCampaignCmd, "samples", "expected"},
      {"CampaignUniformReversed", "campaign.json", edit(camp, "[0.3, 1.0]", "[1.0, 0.3]"), kCampaignCmd, "vary.road.mu.uniform", "lo <= hi"},
      {"CampaignUniformNaN", "campaign.json", edit(camp, "[0.3, 1.0]", "[\"NaN\", 1.0]"), kCampaignCmd, "vary.road.mu.uniform", "expected"},
      {"CampaignNormalSdNegative", "campaign.json", edit(camp, "[40, 2]", "[40, -2]"), kCampaignCmd, "vary.initial.speed_kph.normal", "sd >= 0"},
      {"CampaignUnknownDistribution", "campaign.json", edit(camp, "\"uniform\"", "\"uniformly\""), kCampaignCmd, "vary.road.mu", "unknown distribution"},
      {"CampaignVaryOutOfRange", "campaign.json", edit(camp, "[0.3, 1.0]", "[0.3, 5.0]"), kCampaignCmd, "road.mu", "expected a friction factor"},
      {"CampaignVaryUnknownKey", "campaign.json", edit(camp, "\"road.mu\"", "\"road.muu\""), kCampaignCmd, "road.muu", "unknown key"},
      {"CampaignScenarioMissing", "campaign.json", edit(camp, "\"scenario.json\"", "\"nope.json\""), kCampaignCmd, "nope.json", "cannot open"},
      {"CampaignControllersEmpty", "campaign.json", edit(camp, "[ { \"abs\": \"baseline\" } ]", "[]"), kCampaignCmd, "controllers", "non-empty array"},
      {"CampaignBadScenario", "scenario.json", edit(sc, "\"mu\": 0.8", "\"mu\": \"high\""), kCampaignCmd, "road.mu", "expected a number"},
      {"CampaignBadFrictionTire", "scenario.json", edit(sc, "\"mu_min\": 0.05", "\"tire\": \"no_such.tir\""), kCampaignCmd, "no_such.tir", "cannot open"},
      {"CampaignBadShard", "campaign.json", camp, kCampaignCmd + std::string(" --shard 3/2"), "--shard", "expected"},
  };
  return c;
}

class BadInput : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built yet";
  }
};

TEST_P(BadInput, ExitCode2OneLineNamingFileAndKeyNothingWritten) {
  const Case& c = GetParam();
  const fs::path dir = case_dir(c.name);
  write_text(dir / c.file, c.content);
  const auto before = listing(dir);
  const Result r = run_in(dir, c.command);
  EXPECT_EQ(r.code, 2) << r.err;
  // One line, ending in a newline.
  EXPECT_TRUE(!r.err.empty() && r.err.find('\n') == r.err.size() - 1) << r.err;
  // It names the file (the broken one, or for a bad --set the option) ...
  const bool names_option = c.where.rfind("--", 0) == 0;
  if (!names_option) {
    EXPECT_NE(r.err.find((dir / c.file).string()), std::string::npos) << "file not named: " << r.err;
  }
  // ... the key or line, and what was expected.
  EXPECT_NE(r.err.find(c.where), std::string::npos) << "key/line '" << c.where << "' not named: " << r.err;
  EXPECT_NE(r.err.find(c.what), std::string::npos) << "'" << c.what << "' not said: " << r.err;
  EXPECT_EQ(listing(dir), before) << "output left behind";
  if (!HasFailure()) {
    fs::remove_all(dir);
    std::error_code ec;
    fs::remove(dir.parent_path(), ec);  // only when empty (other cases may still run)
  }
}

INSTANTIATE_TEST_SUITE_P(Loaders, BadInput, ::testing::ValuesIn(cases()),
                         [](const ::testing::TestParamInfo<Case>& i) { return i.param.name; });

// The good files pass, so that each failing case fails for its one change.
TEST(BadInputBaseline, GoodInputsPass) {
  if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built yet";
  fs::path dir;
  for (const char* cmd : {kTire, kRun, kEstimateNoise, kEstimateMapped, kEstimateVbo, kCompare, kCampaignCmd}) {
    dir = case_dir("good");
    const Result r = run_in(dir, cmd);
    EXPECT_EQ(r.code, 0) << cmd << ": " << r.err;
    if (std::string(cmd) != kTire) {
      EXPECT_TRUE(fs::is_directory(dir / "out")) << cmd;
    }
  }
  fs::remove_all(dir);
  std::error_code ec;
  fs::remove(dir.parent_path(), ec);
}

}  // namespace
