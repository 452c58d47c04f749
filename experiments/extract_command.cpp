// griplab extract DIR [--out DIR] [--truth] [--vehicle V.json] [--tire T.tir] [--nominal N.tir]
//                    [--profile-lateral] [--no-profile]
//
// Force-slip data, Magic Formula fit and peak friction from a run's
// (signals.csv) or an offline estimate's (estimates.csv) output; writes
// extract.json, fitted.tir, samples.csv, rig.json into --out (default DIR).
// The nominal tire: --tire, else the vehicle's (--vehicle, else the vehicle
// named by DIR/scenario.json). See README.md ("Tire characterisation from estimates").
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "experiments/cli.hpp"
#include "experiments/extract.hpp"

namespace griplab {

int cmd_extract(int argc, char** argv) {
  CLI::App app{"Tire force-slip extraction and Magic Formula fit from a run's or an estimate's output",
               "griplab extract"};
  std::string dir, out, vehicle, tire;
  ExtractOptions opt;
  app.add_option("dir", dir, "run directory (signals.csv) or estimate directory (estimates.csv)")->required();
  app.add_option("--out", out, "output directory [DIR]");
  app.add_flag("--truth", opt.use_truth, "fit the plant's true forces, slips and loads (pipeline check)");
  app.add_option("--vehicle", vehicle, "vehicle file whose tire is the nominal [DIR/scenario.json's]");
  app.add_option("--tire", tire, "nominal .tir (overrides the vehicle's)");
  std::string nominal_path;
  app.add_option("--nominal", nominal_path,
                 "the fit's nominal .tir (start, held coefficients, fitted.tir's base) when it is not the plant's "
                 "tire; the rig stays the plant's (--tire / the vehicle's) [the plant's]");
  app.add_option("--min-speed", opt.min_speed_mps, "minimum speed, m/s [5]");
  app.add_option("--max-force-rate", opt.max_force_rate_per_s, "max |d(F/Fz)/dt|, 1/s [1]");
  app.add_option("--max-alpha-rate", opt.max_alpha_rate_radps, "max |d alpha/dt|, rad/s [0.05]");
  app.add_option("--max-kappa-rate", opt.max_kappa_rate_per_s, "max |d kappa/dt|, 1/s [0.3]");
  app.add_option("--min-excited", opt.min_excited_samples, "min excited samples for a fit [20]");
  CLI::Option* road_mu = app.add_option("--road-mu", opt.rig_road_mu,
                 "road friction of the rig sweep the fits are compared with [the run's median mu_W_true; 1 when the "
                 "series has none, e.g. an offline estimate]");
  app.add_flag("--profile-lateral", opt.profile_slip_at_peak_lateral,
               "also the lateral fits: profile-likelihood interval of the slip of the peak and the peak-reached rule "
               "on it (as longitudinal) [off]");
  bool no_profile = false;
  app.add_flag("--no-profile", no_profile,
               "longitudinal: delta-method interval of the slip of the peak and the old peak-reached rule");
  parse_args(app, argc, argv);
  if (no_profile) opt.profile_slip_at_peak = false;
  if (road_mu->count() > 0 && !(opt.rig_road_mu > 0.0 && opt.rig_road_mu <= 2.0))
    throw InputError("--road-mu: expected a road friction in (0, 2], got " + std::to_string(opt.rig_road_mu));
  namespace fs = std::filesystem;
  if (!fs::is_directory(dir)) throw InputError(dir + ": no such directory");
  if (out.empty()) out = dir;

  if (tire.empty()) {
    if (vehicle.empty()) {
      const std::string sc = (fs::path(dir) / "scenario.json").string();
      if (!fs::exists(sc)) throw InputError(dir + ": no scenario.json; give --vehicle or --tire");
      const Json j = load_json_file(sc);
      // The resolved scenario carries the vehicle inline (its tire path absolute); a hand-written one may name a file.
      if (j.is_object() && j.contains("vehicle") && j["vehicle"].is_object() && j["vehicle"].contains("tire") &&
          j["vehicle"]["tire"].is_string()) {
        tire = resolve_path(sc, j["vehicle"]["tire"].get<std::string>());
      } else if (j.is_object() && j.contains("vehicle") && j["vehicle"].is_string()) {
        vehicle = resolve_path(sc, j["vehicle"].get<std::string>());
      } else {
        throw InputError(sc + ": vehicle: expected a vehicle object with a tire, or a vehicle file name");
      }
    }
    if (tire.empty()) tire = load_vehicle_file(vehicle).tire_file;
  }
  const TirFile plant_tire = load_tir_file(tire);
  const TirFile nominal = nominal_path.empty() ? plant_tire : load_tir_file(nominal_path);
  const ExtractSeries s = read_extract_series(dir, opt.use_truth);
  const ExtractResult r = run_extract(s, nominal, plant_tire, opt);
  write_extract(out, r, nominal_path.empty() ? tire : nominal_path, opt);
  write_extract_paths(dir, out, plant_tire, r.road_mu);
  auto line = [](const char* kind, const ExtractEntry& e) {
    std::string prof;
    if (e.slip_profile.computed) {
      char b[160];
      std::snprintf(b, sizeof b, "; slip of peak 90 %% (profile) [%s, %s]%s",
                    e.slip_profile.lo_open ? "open" : std::to_string(e.slip_profile.lo).substr(0, 6).c_str(),
                    e.slip_profile.hi_open ? "open" : std::to_string(e.slip_profile.hi).substr(0, 6).c_str(),
                    e.slip_profile.fit_outside ? " (the fit's own slip is outside it: the held keys disagree with the data)" : "");
      prof = b;
    }
    std::string held;
    for (const auto& h : e.fit.held) held += (held.empty() ? "" : ",") + h.key;
    if (held.empty()) held = "none";
    if (e.fitted && e.peak_reached)
      std::printf("%s %s: mu_peak %.4f [%.4f, %.4f] at slip %.4f, %d samples, rig: peak %+.2f %%, slip %+.2f %%, RMSE %.2f %% of peak; held at nominal: %s%s\n",
                  kind, e.name.c_str(), e.peak.mu, e.peak.mu_lo, e.peak.mu_hi, e.peak.slip, e.samples,
                  e.rig[1].mu_peak_error_percent, e.rig[1].slip_at_peak_error_percent, e.rig[1].rmse_percent_of_peak,
                  held.c_str(), prof.c_str());
    else if (e.fitted)
      std::printf("%s %s: peak not reached (largest excited slip %.4f): mu_peak >= %.4f (extrapolated %.4f [%.4f, %.4f] at slip %.4f), %d samples, rig: RMSE %.2f %% of peak over the excited range; held at nominal: %s%s\n",
                  kind, e.name.c_str(), e.excited_slip_max, e.mu_peak_lower_bound, e.peak.mu, e.peak.mu_lo, e.peak.mu_hi,
                  e.peak.slip, e.samples, e.rig[1].rmse_percent_of_peak, held.c_str(), prof.c_str());
    else
      std::printf("%s %s: no fit (%s)\n", kind, e.name.c_str(), e.why_not.c_str());
  };
  std::printf("rig: the plant tire's sweep on road friction %.3f (%s)\n", r.road_mu,
              opt.rig_road_mu > 0.0 ? "--road-mu"
              : r.road_mu_assumed ? "assumed: the series has no mu_W_true; give --road-mu"
                                  : "the run's median mu_W_true");
  for (const auto& e : r.axle) line("lateral", e);
  for (const auto& e : r.wheel) line("longitudinal", e);
  for (const auto& c : r.mz) {
    if (c.available)
      std::printf("aligning moment %s: RMSE %.2f N m = %.2f %% of max |Mz| %.1f N m, correlation %.3f\n", c.name.c_str(),
                  c.rmse_Nm, c.rmse_percent_of_max, c.max_abs_true_Nm, c.correlation);
    else
      std::printf("aligning moment %s: not available (%s)\n", c.name.c_str(), c.why_not.c_str());
  }
  std::printf("wrote %s/extract.json, fitted.tir, samples.csv, rig.json, paths.csv, surface_*.csv\n", out.c_str());
  return 0;
}

}  // namespace griplab
