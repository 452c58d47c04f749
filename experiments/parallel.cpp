#include "experiments/parallel.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <thread>
#include <vector>

namespace griplab {

bool stderr_is_tty() { return ::isatty(STDERR_FILENO) == 1; }

void parallel_for(int n, int jobs, const std::function<void(int)>& fn, const std::string& label) {
  jobs = std::max(1, std::min(jobs, n));
  std::atomic<int> next{0}, done{0};
  std::mutex progress_mutex;
  const bool tty = stderr_is_tty();
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (int i = next++; i < n; i = next++) {
      fn(i);
      const int d = ++done;
      if (tty) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double eta = d > 0 ? el / d * (n - d) : 0.0;
        const int width = 30, filled = n ? width * d / n : width;
        std::fprintf(stderr, "\r%s [%.*s%*s] %d/%d  %.0f s elapsed, ETA %.0f s ", label.c_str(), filled, "##############################",
                     width - filled, "", d, n, el, eta);
        if (d == n) std::fprintf(stderr, "\n");
        std::fflush(stderr);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int j = 1; j < jobs; ++j) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
}

}  // namespace griplab
