// The closed-loop runner: plant, sensors, estimator, friction belief,
// controllers and driver wired on the plant's fixed-step grid, each at its
// own rate (DESIGN.md "The loop"). A run is a pure function of its scenario.
//
// Truth goes only to the metrics and, by name, to the oracle inputs of the
// controllers (when an oracle mode is selected). Logging is buffered in
// memory (preallocated) and written after the run.
#pragma once

#include <memory>
#include <string>

#include "common/csv_io.hpp"
#include "common/json_io.hpp"
#include "experiments/scenario.hpp"

namespace griplab {

struct RunResult {
  Json metrics;        // metrics.json (SPEC)
  CsvWriter signals;   // signals.csv
  CsvWriter sensors;   // sensors.csv, in the log format of `griplab estimate`
  std::string summary; // a few lines for the terminal
  bool finite = true;  // no NaN/Inf reached the plant
};

// What runs of one process can share because it depends only on files and
// parameters, not on the run: the friction estimator's hypothesis tables
// (the expensive part of setting up a run). Thread-safe.
class RunCache {
 public:
  RunCache();
  ~RunCache();
  std::shared_ptr<const HypothesisBank> bank(const std::string& tire_file, const FrictionParams& params, const std::string& key);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct RunOptions {
  bool log_signals = true;      // false: metrics only (campaigns)
  RunCache* cache = nullptr;    // share setup between runs (compare, campaign)
};

RunResult run_scenario(const Scenario& s, const RunOptions& opt = {});

// Writes scenario.json, signals.csv, sensors.csv, metrics.json into `dir`,
// through a temporary directory renamed into place (never half-written).
void write_run_outputs(const Scenario& s, const RunResult& r, const std::string& dir);

// Names of the signals.csv columns, in order.
std::vector<std::string> signal_columns();
// The estimate and friction-belief block of signals.csv (vx_est ...
// mu_confident_W), shared with `griplab estimate` so both write the same columns.
std::vector<std::string> estimate_signal_columns();
// Writes that block's values for one sample from `out` on (NaN while the
// estimate is not valid); returns the end. No allocation.
double* put_estimate_signals(const TireForceEstimate& e, const FrictionBelief& b, double* out);
// Names of the sensors.csv columns (SPEC "The sensor log").
std::vector<std::string> sensor_columns();

}  // namespace griplab
