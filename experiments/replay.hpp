// Replay of a measured log through the plant (the seed compares field data
// with simulated maneuvers for identical inputs): the log's steering-wheel
// angle, brake pressures and speed become the `replay` maneuver's profiles
// (the driver's PI speed loop follows the log's speed; the run starts at the
// log's initial speed), and the simulated yaw rate, lateral acceleration and
// wheel speeds are compared with the measured ones (RMSE, correlation).
//
// Steering spikes (the KTH VBO logs have single-sample jumps of tens of
// degrees): the mapping's max_step marks them absent (log_io), the profile
// bridges the gaps linearly, samples beyond two turns (720 deg) are dropped, then a 21-sample (0.2 s at 100 Hz) running median removes what is
// left. Units: SI; the maneuver keys as SPEC (log and mapping paths relative
// to the scenario file). See README.md, "Replay" (under "Tire characterisation from estimates").
#pragma once

#include <string>
#include <vector>

#include "experiments/maneuver.hpp"
#include "experiments/scenario.hpp"

namespace griplab {

// The log as profiles over [t_from, t_to] (time made relative to t_from).
struct ReplayProfiles {
  Profile steer_sw, pressure, speed;  // rad, Pa (mean of the wheel pressures; 0 if absent), m/s
  double initial_speed = 0.0;         // m/s
  double duration = 0.0;              // s
  bool has_pressure = false;
  long rejected_spikes = 0;
};

// Reads the log (with a mapping for VBO / non-SPEC CSV) over [t_from, t_to]
// (t_to < 0: to the end). InputError when the log lacks steer_sw or vx.
ReplayProfiles load_replay_profiles(const std::string& log, const std::string& mapping, double t_from, double t_to);

struct ReplayChannel {
  std::string name, unit;
  int samples = 0;
  double rmse = 0.0, correlation = 0.0, measured_rms = 0.0;
};

struct ReplayComparison {
  std::vector<ReplayChannel> channels;  // r (deg/s), ay (m/s^2), vx (m/s), omega_W (rad/s) where the log has them
};

// Runs the scenario (its maneuver must be `replay`) from the log's initial
// speed and compares; writes the run (as griplab run) and replay.csv,
// replay.json into out.
ReplayComparison run_replay(const std::string& scenario_path, const std::string& out);

}  // namespace griplab
