// griplab compare [SUITE.json] [--out DIR] [--jobs N]
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <thread>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "experiments/cli.hpp"
#include "experiments/parallel.hpp"
#include "experiments/runner.hpp"
#include "experiments/suite.hpp"

namespace griplab {

namespace {

double get(const Json& m, const char* k) {
  const Json* v = &m;
  std::string key(k);
  std::size_t pos = 0;
  while (true) {
    auto dot = key.find('.', pos);
    const std::string part = key.substr(pos, dot == std::string::npos ? std::string::npos : dot - pos);
    if (!v->is_object() || !v->contains(part)) return std::nan("");
    v = &(*v)[part];
    if (dot == std::string::npos) break;
    pos = dot + 1;
  }
  return v->is_number() ? v->get<double>() : std::nan("");
}

std::string safe(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-') ? c : '_';
  return o;
}

}  // namespace

int cmd_compare(int argc, char** argv) {
  CLI::App app{"Runs scenarios x controller configurations on identical runs and prints a comparison table; without a suite, the default suite "
               "(straight-line braking from 100 km/h on dry, wet, snow, ice, split friction and a friction jump; baseline, peak-aware and oracle ABS)",
               "griplab compare"};
  std::string suite_path, out = "out/compare";
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool keep_runs = true;
  app.add_option("suite", suite_path, "suite file (JSON) [the default suite]");
  app.add_option("--out", out, "output directory [out/compare]");
  app.add_option("--jobs", jobs, "parallel runs [number of cores]")->check(CLI::PositiveNumber);
  app.add_flag("!--no-runs", keep_runs, "do not write each run's directory under DIR/runs");
  parse_args(app, argc, argv);

  if (suite_path.empty()) suite_path = scenario_library_dir() + "/default_suite.json";
  Suite suite = load_suite(suite_path);

  // Load (and so validate) every scenario before running anything.
  struct Job {
    Scenario scenario;
    std::string scenario_name, controller;
  };
  std::vector<Job> jobs_list;
  for (std::size_t i = 0; i < suite.scenarios.size(); ++i) {
    const std::string& sp = suite.scenarios[i];
    // A bad scenario (or suite "set") is named as the suite's scenarios[i], a
    // controller configuration that does not fit it as controllers[k].
    try {
      (void)load_scenario(sp, suite.overrides);
    } catch (const InputError& e) {
      throw InputError(format_location(suite.file, "scenarios[" + std::to_string(i) + "]", e.what()));
    }
    for (std::size_t k = 0; k < suite.controllers.size(); ++k) {
      const auto& c = suite.controllers[k];
      std::vector<Override> ov = suite.overrides;
      ov.insert(ov.end(), c.overrides.begin(), c.overrides.end());
      try {
        Scenario s = load_scenario(sp, ov);
        jobs_list.push_back(Job{s, s.name, c.label});
      } catch (const InputError& e) {
        throw InputError(format_location(suite.file, "controllers[" + std::to_string(k) + "]", e.what()));
      }
    }
  }

  namespace fs = std::filesystem;
  std::vector<RunResult> results(jobs_list.size());
  std::vector<std::string> errors(jobs_list.size());
  fs::create_directories(out);
  RunCache cache;
  parallel_for(
      static_cast<int>(jobs_list.size()), jobs,
      [&](int i) {
        try {
          results[i] = run_scenario(jobs_list[i].scenario, RunOptions{keep_runs, &cache});
          if (keep_runs)
            write_run_outputs(jobs_list[i].scenario, results[i],
                              out + "/runs/" + safe(jobs_list[i].scenario_name) + "__" + safe(jobs_list[i].controller));
          results[i].signals = CsvWriter();
          results[i].sensors = CsvWriter();
        } catch (const std::exception& e) {
          errors[i] = e.what();
        }
      },
      "compare");

  // Table, compare.csv, compare.json.
  const char* metric_keys[] = {"stopping_distance_m", "ideal_stopping_distance_m", "stopping_distance_ratio", "stop_time_s", "mean_decel_mps2",
                               "wheel_lock_time_s", "wheel_lock_longest_s", "lateral_deviation_m", "max_abs_sideslip_deg",
                               "max_abs_yaw_rate_error_dps", "estimation.fx_rmse_rel_max", "estimation.vx_rmse_mps", "friction.mu_est_final",
                               "friction.mu_true_final", "friction.convergence_time_s", "runtime.real_time_factor"};
  std::string csv = "scenario,controller";
  for (const char* k : metric_keys) csv += std::string(",") + k;
  csv += ",error\n";
  Json cj = Json::array();
  std::printf("%-22s %-22s %10s %7s %8s %8s %9s %9s\n", "scenario", "controller", "stop [m]", "/ideal", "lock [s]", "lat [m]", "mu err", "Fx rmse");
  for (std::size_t i = 0; i < jobs_list.size(); ++i) {
    const Json& m = results[i].metrics;
    csv += jobs_list[i].scenario_name + "," + jobs_list[i].controller;
    Json row{{"scenario", jobs_list[i].scenario_name}, {"controller", jobs_list[i].controller}};
    for (const char* k : metric_keys) {
      const double v = get(m, k);
      csv += ",";
      if (std::isfinite(v)) append_number(csv, v);
      row[k] = std::isfinite(v) ? Json(v) : Json(nullptr);
    }
    std::string err = errors[i];
    for (char& ch : err)
      if (ch == ',' || ch == '\n') ch = ';';
    csv += "," + err + "\n";
    if (!errors[i].empty()) row["error"] = errors[i];
    cj.push_back(row);
    const double mu_err = get(m, "friction.mu_est_final") - get(m, "friction.mu_true_final");
    if (!errors[i].empty())
      std::printf("%-22s %-22s error: %s\n", jobs_list[i].scenario_name.c_str(), jobs_list[i].controller.c_str(), errors[i].c_str());
    else
      std::printf("%-22s %-22s %10.2f %7.3f %8.3f %8.2f %9.3f %8.1f%%\n", jobs_list[i].scenario_name.c_str(), jobs_list[i].controller.c_str(),
                  get(m, "stopping_distance_m"), get(m, "stopping_distance_ratio"), get(m, "wheel_lock_time_s"), get(m, "lateral_deviation_m"),
                  mu_err, 100.0 * get(m, "estimation.fx_rmse_rel_max"));
  }
  write_file_atomic(out + "/compare.csv", csv);
  write_file_atomic(out + "/compare.json", Json{{"suite", suite.name}, {"rows", cj}}.dump(2) + "\n");
  std::printf("written to %s (compare.csv, compare.json%s)\n", out.c_str(), keep_runs ? ", runs/" : "");
  for (const auto& e : errors)
    if (!e.empty()) return 1;
  return 0;
}

}  // namespace griplab
