// griplab run SCENARIO.json [--out DIR] [--set KEY=VALUE]...
#include <CLI/CLI.hpp>

#include <cstdio>

#include "experiments/cli.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"

namespace griplab {

int cmd_run(int argc, char** argv) {
  CLI::App app{"One closed-loop run of a scenario: writes scenario.json, signals.csv, sensors.csv, metrics.json", "griplab run"};
  std::string scenario_path, out;
  std::vector<std::string> sets;
  app.add_option("scenario", scenario_path, "scenario file (JSON)")->required();
  app.add_option("--out", out, "output directory [out/<scenario name>]");
  app.add_option("--set", sets, "override a scenario key by its dotted path, KEY=VALUE (repeatable)");
  parse_args(app, argc, argv);

  std::vector<Override> overrides;
  for (const auto& a : sets) overrides.push_back(parse_override(a));
  Scenario s = load_scenario(scenario_path, overrides);
  if (out.empty()) out = "out/" + s.name;
  RunResult r = run_scenario(s);
  write_run_outputs(s, r, out);
  std::printf("%s\nwritten to %s\n", r.summary.c_str(), out.c_str());
  return r.finite ? 0 : 1;
}

}  // namespace griplab
