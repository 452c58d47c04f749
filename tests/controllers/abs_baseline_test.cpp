// Baseline ABS pieces on synthetic inputs: a dump pulse releases at most
// abs_dump_fraction of its level; the yaw-moment build-up delay leaves two
// front wheels that are limited at similar levels (a uniform road) alone.
#include <gtest/gtest.h>

#include "common/units.hpp"
#include "controllers/abs_baseline.hpp"
#include "controllers/controller.hpp"

namespace griplab {
namespace {

TEST(BaselineAbsLaw, OneDumpPulseReleasesAtMostTheDumpFraction) {
  ControllerParams p;
  const BaselineAbs law(p);
  BaselineAbs::State st;
  BaselineAbs::Input in;
  in.dt = 0.005;
  in.v_ref = 25.0;
  const double demand = bar_to_pa(120.0);
  for (int w = 0; w < kNumWheels; ++w) {
    in.demand[w] = demand;
    in.p_actual[w] = demand;
    in.v_wheel[w] = 25.0;
  }
  // The left front wheel collapses and keeps decelerating hard.
  in.v_wheel[kFL] = 15.0;
  in.accel[kFL] = -100.0;
  law.step(in, &st);
  ASSERT_EQ(st.wheel[kFL].phase, kAbsDump);
  const double start = demand;
  int steps = 0;
  while (st.wheel[kFL].phase == kAbsDump && steps < 100) {
    law.step(in, &st);
    ++steps;
  }
  // The pulse ended although the wheel still decelerates: on the fraction.
  EXPECT_EQ(st.wheel[kFL].phase, kAbsHoldAfterDump);
  EXPECT_LE(start - st.wheel[kFL].p_cmd, (p.abs_dump_fraction + p.abs_dump_rate * in.dt / start) * start + 1.0);
  EXPECT_GE(start - st.wheel[kFL].p_cmd, p.abs_dump_fraction * start - 1.0);
  // After the hold, a wheel that still decelerates gets the next pulse.
  for (int k = 0; k * in.dt < p.abs_hold_time + in.dt; ++k) law.step(in, &st);
  EXPECT_EQ(st.wheel[kFL].phase, kAbsDump);
  // The other wheels were not touched.
  EXPECT_EQ(st.wheel[kFR].phase, kAbsInactive);
}

TEST(AxleLogic, LeavesTwoFrontsLimitedAtSimilarLevelsAlone) {
  ControllerParams p;
  const AxleLogic axle(p);
  AxleLogic::State st;
  PerWheel<bool> limited{true, true, false, false};
  PerWheel<double> limit{bar_to_pa(90.0), bar_to_pa(60.0), 0.0, 0.0};
  PerWheel<double> pressure = limit;
  axle.apply(limited, limit, 0.005, &pressure, &st);
  EXPECT_EQ(pressure[kFL], bar_to_pa(90.0));  // 60 > split_ratio * 90: a uniform road
  EXPECT_FALSE(st.front_split);
  // Split: the right front is held far below the left's pressure.
  limit[kFR] = bar_to_pa(10.0);
  pressure = {bar_to_pa(150.0), bar_to_pa(10.0), 0.0, 0.0};
  limited = {false, true, false, false};
  axle.apply(limited, limit, 0.005, &pressure, &st);
  EXPECT_TRUE(st.front_split);
  EXPECT_DOUBLE_EQ(pressure[kFL], bar_to_pa(10.0) + p.yaw_moment_delay_initial);
}

}  // namespace
}  // namespace griplab
