// griplab replay SCENARIO --out DIR
//
// Runs a scenario whose maneuver is `replay` (a measured log's steering,
// brake pressure and speed) from the log's initial speed, writes the run as
// griplab run does, and replay.csv / replay.json: measured against simulated
// yaw rate, lateral acceleration, speed and wheel speeds (RMSE, correlation).
// See experiments/replay.hpp and README.md ("Tire characterisation from estimates").
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <string>

#include "experiments/cli.hpp"
#include "experiments/replay.hpp"

namespace griplab {

int cmd_replay(int argc, char** argv) {
  CLI::App app{"Replay a measured log's inputs through the plant and compare the responses", "griplab replay"};
  std::string scenario, out;
  app.add_option("scenario", scenario, "scenario file with maneuver.type = replay")->required();
  app.add_option("--out", out, "output directory")->required();
  parse_args(app, argc, argv);
  const ReplayComparison c = run_replay(scenario, out);
  std::printf("%-10s %-7s %8s %10s %12s %12s\n", "channel", "unit", "samples", "RMSE", "meas. RMS", "correlation");
  for (const auto& ch : c.channels)
    std::printf("%-10s %-7s %8d %10.4g %12.4g %12.4f\n", ch.name.c_str(), ch.unit.c_str(), ch.samples, ch.rmse,
                ch.measured_rms, ch.correlation);
  std::printf("wrote %s (run, replay.csv, replay.json)\n", out.c_str());
  return 0;
}

}  // namespace griplab
