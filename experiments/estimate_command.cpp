// griplab estimate LOG --vehicle V.json [--out DIR] [--mapping MAP.json]
//   [--noise NOISE.json] [--set estimator.KEY=VALUE]... [--identify-noise]
//
// Offline EKBF over a sensor log: the same TireForceEstimator::update
// sequence as the closed-loop runner, one call per log row in order, then
// the friction belief (FrictionEstimator on the vehicle's nominal tire,
// default FrictionParams) updated after each estimate with the time since the
// previous one. Writes DIR/estimates.csv (t and the estimate and
// friction-belief columns of signals.csv, same names), DIR/summary.json and,
// with --identify-noise, DIR/noise.json (estimator keys; the estimates are
// then made with the identified noise). Files are written atomically; any
// input error is raised before the first file is written.
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/noise_identification.hpp"
#include "estimation/observability.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "experiments/cli.hpp"
#include "experiments/log_io.hpp"
#include "experiments/runner.hpp"
#include "mu_bayes/friction_estimator.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

namespace {


std::vector<std::string> estimate_columns() {
  std::vector<std::string> c{"t"};
  for (auto& name : estimate_signal_columns()) c.push_back(name);
  c.push_back("nis");
  c.push_back("nis_dof");
  c.push_back("est_healthy");
  return c;
}

// The estimator keys of the noise file and --set estimator.KEY=VALUE, merged
// into one object (later ones win) and applied once.
Json estimator_keys(const std::string& noise_file, const std::vector<std::string>& sets) {
  Json keys = Json::object();
  if (!noise_file.empty()) {
    const Json j = load_json_file(noise_file);
    if (!j.is_object()) throw InputError(noise_file + ": expected a JSON object of estimator keys");
    for (auto it = j.begin(); it != j.end(); ++it) keys[it.key()] = it.value();
  }
  for (const auto& s : sets) {
    const auto eq = s.find('=');
    const std::string prefix = "estimator.";
    if (eq == std::string::npos || s.compare(0, prefix.size(), prefix) != 0 || eq <= prefix.size())
      throw InputError("--set " + s + ": expected estimator.KEY=VALUE");
    const std::string key = s.substr(prefix.size(), eq - prefix.size());
    const std::string val = s.substr(eq + 1);
    Json v;
    try {
      v = parse_json_text(val, "--set " + key);
    } catch (const InputError&) {
      v = val;  // a bare word: a string (form=continuous_discrete)
    }
    keys[key] = v;
  }
  return keys;
}

struct Pass {
  CsvWriter csv;
  double nis_sum = 0.0, dof_sum = 0.0;
  long nis_n = 0;
  std::string note;
  std::array<long, kEstGroups> rejections{};
  double diverged_at = -1.0;  // first time an estimate is non-finite or beyond physical bounds
};

Pass run_pass(const SensorLog& log, const EstimatorParams& p, const MagicFormula& tire) {
  Pass out;
  const auto cols = estimate_columns();
  out.csv = CsvWriter(cols);
  out.csv.reserve_rows(log.frames.size());
  TireForceEstimator est(p);
  FrictionEstimator friction(tire, FrictionParams{});
  double last_t = 0.0;
  bool have_t = false;
  std::vector<double> row(cols.size());
  const double nan = std::nan("");
  for (const SensorFrame& f : log.frames) {
    const TireForceEstimate& e = est.update(f);
    if (e.valid) {
      const double fdt = have_t ? f.t - last_t : 0.0;
      friction.update(e, fdt);
      last_t = f.t;
      have_t = true;
    }
    const FrictionBelief& b = friction.belief();
    std::size_t i = 0;
    auto put = [&](double v) { row[i++] = v; };
    auto ev = [&](double v) { put(e.valid ? v : nan); };
    put(f.t);
    i = static_cast<std::size_t>(put_estimate_signals(e, b, row.data() + i) - row.data());
    ev(e.nis), ev(e.nis_dof), ev(e.healthy ? 1.0 : 0.0);
    out.csv.row(row);
    if (out.diverged_at < 0.0 && e.valid) {
      // Physical bounds: no tire force beyond 3 m g, no speed beyond 150 m/s.
      const double fmax = 3.0 * p.mass * 9.81;
      bool bad = !(std::abs(e.vx) < 150.0) || !(std::abs(e.vy) < 150.0);
      for (int w = 0; w < 4; ++w) bad = bad || !(std::abs(e.fx[w]) < fmax);
      for (int a = 0; a < 2; ++a) bad = bad || !(std::abs(e.fy_axle[a]) < fmax);
      if (bad) out.diverged_at = f.t;
    }
    if (e.valid && e.nis_dof > 0) {
      out.nis_sum += e.nis;
      out.dof_sum += e.nis_dof;
      ++out.nis_n;
    }
  }
  out.note = est.observability_note();
  out.rejections = est.rejections();
  return out;
}

std::vector<std::string> split_lines(const std::string& s) {
  std::vector<std::string> out;
  std::size_t a = 0;
  while (a < s.size()) {
    std::size_t b = s.find('\n', a);
    if (b == std::string::npos) b = s.size();
    if (b > a) out.push_back(s.substr(a, b - a));
    a = b + 1;
  }
  return out;
}

// What the filter can and cannot give from the channels a log has.
void capability(std::uint32_t m, Json* can, Json* cannot) {
  auto no = [&](const std::string& what, const std::string& why) { cannot->push_back({{"quantity", what}, {"reason", why}}); };
  bool wheels = true;
  for (int w = 0; w < 4; ++w) wheels = wheels && (m & omega_bit(w));
  can->push_back("yaw-plane forces: total Fx" + std::string((m & kHasAx) ? " (from ax)" : " (only through the wheel equations)"));
  if (m & kHasAy) can->push_back("axle lateral forces fy_f, fy_r (from ay" + std::string((m & kHasR) ? " and r)" : ", weakly split without r)"));
  else no("fy_f, fy_r", "no ay: the lateral force sum is seen only through yaw/roll dynamics");
  if (wheels && (m & kHasPressure)) can->push_back("per-wheel Fx (wheel speeds and brake pressure)");
  else if (wheels) no("per-wheel Fx while braking", "no brake pressure: brake torque unknown (taken as 0), per-wheel Fx biased under braking");
  else no("per-wheel Fx", "no (or not all four) wheel speeds: only the sum of Fx through ax");
  can->push_back("normal loads fz_W (static load transfer from the measured/estimated accelerations)");
  if (!(m & kHasP)) no("roll rate p, roll angle phi (accurately)", "no roll rate: roll from the model and gravity in ay only");
  if (!(m & kHasVx) || !(m & kHasVy))
    no("vx, vy, slip ratios and slip angles (observably)",
       std::string("no ground-speed sensor") + (wheels ? ": vx only from wheel speeds at start, then integrated" : " and no wheel speeds: vx integrated from the forces"));
  if (!wheels) no("slip ratios kappa_W", "no wheel speeds");
  if (!(m & kHasSteer)) no("front slip angles, steer-dependent force resolution", "no steering angle: road-wheel steer taken as 0");
  if (!(m & kHasTierod)) no("aligning moments mz_fl, mz_fr", "no tie-rod forces");
  if (!(m & kHasDriveTorque)) no("Fx under drive", "no drive torque: taken as 0");
}

}  // namespace

int cmd_estimate(int argc, char** argv) {
  CLI::App app{"Offline EKBF over a sensor log: writes estimates.csv and summary.json (and noise.json with --identify-noise)",
               "griplab estimate"};
  std::string log_path, vehicle_path, out = "out/estimate", mapping, noise;
  std::vector<std::string> sets;
  bool identify = false;
  double window = 1.0;
  app.add_option("log", log_path, "sensor log: SPEC CSV, or a CSV/VBO with --mapping")->required();
  app.add_option("--vehicle", vehicle_path, "vehicle file (JSON)")->required();
  app.add_option("--out", out, "output directory [out/estimate]");
  app.add_option("--mapping", mapping, "mapping file: source columns to SPEC channels, units (JSON)");
  app.add_option("--noise", noise, "noise file of estimator keys (sigma_ax_mps2, q_dfx_N2_per_s3, ...)");
  app.add_option("--set", sets, "estimator.KEY=VALUE (repeatable; after --noise)");
  app.add_flag("--identify-noise", identify, "identify sensor and process noise, write noise.json, filter with it");
  app.add_option("--window", window, "length of the steady segment for --identify-noise, s [1]");
  parse_args(app, argc, argv);

  // Everything that can fail on input happens before anything is written.
  VehicleParams veh = load_vehicle_file(vehicle_path);
  const TirFile tir = load_tir_file(veh.tire_file);
  apply_tire_defaults(veh, tir.VERTICAL_STIFFNESS, tir.VERTICAL_DAMPING);
  const MagicFormula tire(tir);
  EstimatorParams p = estimator_params_from_vehicle(veh);
  const Json keys = estimator_keys(noise, sets);
  if (!keys.empty()) {
    JsonObject o(keys, noise.empty() ? "--set" : noise, "");
    parse_estimator_keys(o, &p);
  }
  const SensorLog log = read_sensor_log(log_path, mapping);
  if (log.frames.size() < 2) throw InputError(log_path + ": fewer than two samples");

  NoiseIdentResult ident;
  if (identify) {
    NoiseIdentOptions opt;
    opt.window_s = window;
    ident = identify_noise(log.frames, p, opt);
    Json merged = keys;
    for (const auto& [k, v] : ident.keys) merged[k] = v;
    p = estimator_params_from_vehicle(veh);
    JsonObject o(merged, "identified noise", "");
    parse_estimator_keys(o, &p);
  }

  Pass pass = run_pass(log, p, tire);

  Json summary = Json::object();
  summary["log"] = std::filesystem::absolute(log_path).string();
  summary["vehicle"] = std::filesystem::absolute(vehicle_path).string();
  if (!mapping.empty()) summary["mapping"] = std::filesystem::absolute(mapping).string();
  summary["samples"] = log.frames.size();
  summary["duration_s"] = log.frames.back().t - log.frames.front().t;
  summary["t0_s"] = log.t0;
  summary["channels_present"] = describe_channels(log.present);
  summary["channels_missing"] = log.missing;
  if (log.rejected_spikes) summary["spikes_rejected"] = log.rejected_spikes;
  Json can = Json::array(), cannot = Json::array();
  capability(log.present, &can, &cannot);
  summary["estimated"] = can;
  summary["not_estimated"] = cannot;
  summary["observability_note"] = split_lines(pass.note);
  // Local observability of the log's measurement set at the standard points.
  std::uint32_t zset = 0;
  const std::uint32_t bits[kEstMeasurements] = {kHasAx, kHasAy, kHasR, kHasP, omega_bit(0), omega_bit(1), omega_bit(2), omega_bit(3), kHasVx, kHasVy};
  for (int c = 0; c < kEstMeasurements; ++c)
    if (log.present & bits[c]) zset |= 1u << c;
  std::vector<ObservabilityReport> reps;
  for (const auto& op : standard_operating_points(p)) reps.push_back(analyse_observability(p, op, zset));
  summary["observability"] = observability_json(reps);
  summary["diverged_at_s"] = pass.diverged_at >= 0.0 ? Json(pass.diverged_at) : Json(nullptr);
  summary["nis_mean"] = pass.nis_n ? Json(pass.nis_sum / pass.nis_n) : Json(nullptr);
  summary["nis_dof_mean"] = pass.nis_n ? Json(pass.dof_sum / pass.nis_n) : Json(nullptr);
  summary["gate_rejections"] = {{"accel", pass.rejections[kGroupAccel]}, {"gyro", pass.rejections[kGroupGyro]},
                                {"wheels", pass.rejections[wheel_group(kFL)] + pass.rejections[wheel_group(kFR)] + pass.rejections[wheel_group(kRL)] + pass.rejections[wheel_group(kRR)]},
                                {"ground_speed", pass.rejections[kGroupGroundSpeed]}};
  if (identify) {
    summary["noise_identification"] = {{"segment_s", {ident.sensor.t_from, ident.sensor.t_to}},
                                       {"keys", ident.noise_file()},
                                       {"log_likelihood", ident.log_likelihood},
                                       {"notes", ident.notes}};
  }

  namespace fs = std::filesystem;
  fs::create_directories(out);
  if (identify) write_file_atomic(out + "/noise.json", ident.noise_file().dump(2) + "\n");
  pass.csv.write(out + "/estimates.csv");
  write_file_atomic(out + "/summary.json", summary.dump(2) + "\n");

  std::printf("%zu samples, %.3f s; channels: %s\n", log.frames.size(), log.frames.back().t - log.frames.front().t,
              describe_channels(log.present).c_str());
  if (!log.missing.empty()) {
    std::string m;
    for (const auto& s : log.missing) m += (m.empty() ? "" : ", ") + s;
    std::printf("missing: %s\n", m.c_str());
  }
  for (const auto& l : split_lines(pass.note)) std::printf("  %s\n", l.c_str());
  if (pass.diverged_at >= 0.0)
    std::printf("WARNING: the filter diverged at t = %.3f s (an estimate beyond 3 m g or 150 m/s, or not finite); later rows are not usable\n",
                pass.diverged_at);
  if (pass.nis_n) std::printf("NIS mean %.3f (mean dof %.2f)\n", pass.nis_sum / pass.nis_n, pass.dof_sum / pass.nis_n);
  if (identify) std::printf("noise identified on [%.2f, %.2f] s -> %s/noise.json\n", ident.sensor.t_from, ident.sensor.t_to, out.c_str());
  std::printf("written to %s\n", out.c_str());
  return 0;
}

}  // namespace griplab
