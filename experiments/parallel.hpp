// A small parallel-for over independent jobs (runs are pure functions of
// their scenario, so they share nothing), with progress on stderr when it is
// a terminal.
#pragma once

#include <functional>
#include <string>

namespace griplab {

// Calls fn(i) for i in [0, n) on `jobs` threads. Exceptions inside fn are the
// caller's to catch (fn should not throw). `label` prefixes the progress line.
void parallel_for(int n, int jobs, const std::function<void(int)>& fn, const std::string& label = "");

// True when stderr is a terminal (progress is shown only then).
bool stderr_is_tty();

}  // namespace griplab
