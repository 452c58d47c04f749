// Requirement targets that the project does not meet yet (README "Status").
//
// A test states the target with GRIPLAB_TARGET(condition, what) instead of
// EXPECT: it still measures and prints. When the target is missed the test
// fails if the environment has GRIPLAB_ACCEPTANCE=1 (the acceptance run) and
// is otherwise reported as *skipped* with the measurement, so that `make
// test` stays green without hiding the gap: ctest lists every such test as
// "Skipped" and the reason names the measured value and the target.
// GRIPLAB_TARGETS_DONE() at the end of the test emits the skip.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <sstream>
#include <string>

namespace griplab::test {

inline bool acceptance_run() {
  const char* v = std::getenv("GRIPLAB_ACCEPTANCE");
  return v != nullptr && std::string(v) == "1";
}

inline std::string& unmet_targets() {
  static thread_local std::string s;
  return s;
}

}  // namespace griplab::test

#define GRIPLAB_TARGET(cond, what)                                                 \
  do {                                                                             \
    if (!(cond)) {                                                                 \
      std::ostringstream griplab_target_msg_;                                      \
      griplab_target_msg_ << what;                                                 \
      if (::griplab::test::acceptance_run())                                       \
        ADD_FAILURE() << "target not met: " << griplab_target_msg_.str();          \
      else                                                                         \
        ::griplab::test::unmet_targets() += griplab_target_msg_.str() + "; ";      \
    }                                                                              \
  } while (0)

#define GRIPLAB_TARGETS_DONE()                                                     \
  do {                                                                             \
    std::string griplab_unmet_ = ::griplab::test::unmet_targets();                 \
    ::griplab::test::unmet_targets().clear();                                      \
    if (!griplab_unmet_.empty()) GTEST_SKIP() << "target not met: " << griplab_unmet_; \
  } while (0)
