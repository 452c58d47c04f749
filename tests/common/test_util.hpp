// Helpers shared by the common/ tests.
#pragma once

#include <string>

#include "common/error.hpp"

namespace griplab::test {

// The message of the InputError that `f` throws ("" if it throws none).
template <class F>
std::string input_error(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace griplab::test
