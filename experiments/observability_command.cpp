// griplab observability [--vehicle V] [--sensors a,b,...] [--window S] [--json]
//
// Local observability of the estimator's 21 states (estimation/observability.hpp)
// at the standard operating points (straight braking, steady cornering). With
// --sensors, that set; without, the seed's set (ax, ay, r, p, four wheel
// speeds) beside seed + vx, vy, seed without wheel speeds and seed without ax.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>
#include <vector>

#include "common/vehicle_params.hpp"
#include "estimation/observability.hpp"
#include "experiments/cli.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

int cmd_observability(int argc, char** argv) {
  CLI::App app{"Local observability (Gramian along the linearised model trajectory) of the estimator's states for a sensor set",
               "griplab observability"};
  std::string vehicle = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json", sensors;
  double window = 1.0;
  bool json = false;
  app.add_option("--vehicle", vehicle, "vehicle file [the repository's data/vehicles/sedan.json]");
  app.add_option("--sensors", sensors, "comma list of ax, ay, r, p, omega, omega_fl..omega_rr, vx, vy [compare standard sets]");
  app.add_option("--window", window, "observation window, s [1]");
  app.add_flag("--json", json, "print JSON instead of the table");
  parse_args(app, argc, argv);

  VehicleParams veh = load_vehicle_file(vehicle);
  const TirFile tir = load_tir_file(veh.tire_file);
  apply_tire_defaults(veh, tir.VERTICAL_STIFFNESS, tir.VERTICAL_DAMPING);
  const EstimatorParams p = estimator_params_from_vehicle(veh);
  std::vector<std::uint32_t> sets;
  if (!sensors.empty()) {
    sets.push_back(parse_sensor_set(sensors));
  } else {
    const std::uint32_t seed = kSeedSensorSet;
    sets = {seed, seed | (1u << kZVx) | (1u << kZVy), seed & ~(0xFu << kZOmegaFL), seed & ~(1u << kZAx)};
  }
  ObservabilityOptions opt;
  opt.window = window;
  std::vector<ObservabilityReport> reps;
  for (const auto& op : standard_operating_points(p))
    for (std::uint32_t s : sets) reps.push_back(analyse_observability(p, op, s, opt));
  if (json) {
    std::printf("%s\n", observability_json(reps).dump(2).c_str());
    return 0;
  }
  std::printf("rank = directions resolved better than the scale (0.1 m/s, 2 mrad/s, 2 mrad, 0.1 rad/s, 50 N; slip 0.01, 5 mrad)\n");
  std::printf("from %.2g s of samples at %.0f Hz with the estimator's sensor noise; cond = sqrt(lambda_max/lambda_min)\n\n", window,
              1.0 / opt.dt);
  std::string point;
  for (const auto& r : reps) {
    if (r.point != point) {
      point = r.point;
      std::printf("== %s\n", point.c_str());
    }
    std::printf("  sensors %-28s all states rank %2d/21\n", sensor_set_name(r.sensors).c_str(), r.rank);
    for (const auto& g : r.groups)
      std::printf("    %-26s rank %d/%d  cond %9.3g  worst %-9s sd %.3g\n", g.name.c_str(), g.rank, g.size, g.condition,
                  g.worst.c_str(), g.worst_std);
  }
  return 0;
}

}  // namespace griplab
