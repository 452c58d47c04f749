// Shared check for the estimator object's bad-key tests: each value in `bad`,
// parsed from the file "s.json" onto a copy of `base`, must throw InputError
// whose one-line message names the file and the key ("estimator.").
#pragma once

#include <gtest/gtest.h>

#include <initializer_list>
#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

inline void expect_estimator_key_errors(const EstimatorParams& base, std::initializer_list<Json> bad) {
  for (const Json& j : bad) {
    EstimatorParams q = base;
    JsonObject ob(j, "s.json", "estimator");
    try {
      parse_estimator_keys(ob, &q);
      ADD_FAILURE() << "accepted: " << j.dump();
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("s.json"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("estimator."), std::string::npos) << e.what();
    }
  }
}

}  // namespace griplab
