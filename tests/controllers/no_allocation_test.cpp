// ControlStack::step allocates nothing: counts global operator new calls
// around a long run of steps in every mode.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "common/units.hpp"
#include "controller_fixtures.hpp"
#include "controllers/controller.hpp"

#include "tests/allocation_counter.hpp"  // this program's global operator new counts calls

namespace griplab {
namespace {

TEST(ControlStack, StepDoesNotAllocate) {
  const VehicleParams v = test::sedan();
  TireForceEstimate est;
  est.valid = est.healthy = true;
  est.vx = 25.0;
  FrictionBelief bel;
  for (int w = 0; w < kNumWheels; ++w) {
    bel.wheel[w].confident = true;
    bel.wheel[w].fx_peak = 3000.0;
    bel.wheel[w].kappa_peak = 0.1;
    bel.wheel[w].mu_mean = 0.8;
  }
  ControlStack stack(v, ControllerParams{}, AbsMode::kPeakAware, TcsMode::kEstimatorAware, EscMode::kEstimatorAware);
  ControlStack base(v, ControllerParams{}, AbsMode::kBaseline, TcsMode::kBaseline, EscMode::kBaseline);
  const long before = test::allocations();
  double sum = 0.0;
  for (int k = 0; k < 10000; ++k) {
    const double t = 1e-3 * k;
    const double vk = 25.0 - 5e-3 * (k % 2000);
    SensorFrame s = test::frame(v, t, {vk, vk * 0.97, vk * 0.9, vk * 1.05}, -3.0, 0.1, 0.2);
    // Part of the run with wheel messages 50 ms old (the delay predictor).
    if (k % 3000 >= 1000 && k % 3000 < 2000)
      for (int w = 0; w < kNumWheels; ++w) s.sample_t[4 + w] = t - 0.05;
    ControlInputs in = test::inputs(&s, t, 1e-3, k % 4000 < 2000 ? bar_to_pa(120.0) : 0.0, 0.7, 0.2);
    in.estimate = &est;
    in.belief = &bel;
    sum += stack.step(in).pressure_cmd[0] + base.step(in).drive_torque_cmd;
  }
  EXPECT_EQ(test::allocations() - before, 0);
  EXPECT_TRUE(std::isfinite(sum));
}

}  // namespace
}  // namespace griplab
