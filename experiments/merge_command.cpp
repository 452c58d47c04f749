// Placeholder until the command lands (not a finished command).
#include <cstdio>

#include "experiments/cli.hpp"

namespace griplab {

int cmd_merge(int, char**) {
  std::fprintf(stderr, "griplab merge: not implemented yet\n");
  return 1;
}

}  // namespace griplab
