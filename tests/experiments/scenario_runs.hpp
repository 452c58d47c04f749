// Shared by the closed-loop tests of griplab_experiments_tests: where the
// scenario library is, and a metric of a run as a number (NaN when the
// metric is null, e.g. the car did not stop).
#pragma once

#include <cmath>
#include <string>

#include "experiments/runner.hpp"

namespace griplab::test {

inline const std::string kScenarios = std::string(GRIPLAB_SOURCE_DIR) + "/experiments/scenarios/";

inline double metric(const RunResult& r, const char* key) {
  const Json& v = r.metrics[key];
  return v.is_number() ? v.get<double>() : std::nan("");
}

}  // namespace griplab::test
