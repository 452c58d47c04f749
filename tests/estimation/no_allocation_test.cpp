// TireForceEstimator::update allocates nothing (counts global operator new
// calls) in both filter forms, through braking, free rolling (the pseudo-
// measurement channels), a gross accelerometer outlier held past
// max_reject_time (down-weighting and covariance inflation) and a wheel-speed
// dropout; the covariance stays exactly symmetric throughout.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "tests/allocation_counter.hpp"  // this program's global operator new counts calls

namespace griplab {
namespace {

SensorFrame frame_at(double t) {
  SensorFrame s;
  s.t = t;
  const double v = 20.0 - 2.0 * t;
  s.ax = t < 0.5 ? -5.0 : 0.0;
  if (t > 0.8 && t < 0.9) s.ax = 40.0;  // gross outlier for 0.1 s
  s.ay = 3.0;
  s.r = 3.0 / v;
  s.p = 0.001;
  for (int w = 0; w < kNumWheels; ++w) s.omega[w] = v / 0.344 * (t < 0.5 ? 0.97 : 1.0);
  s.steer_sw = 0.6;
  for (int w = 0; w < kNumWheels; ++w) s.pbrake[w] = t < 0.5 ? 40e5 : 0.0;
  s.valid = kHasAx | kHasAy | kHasR | kHasP | kHasSteer | kHasPressure;
  for (int w = 0; w < kNumWheels; ++w)
    if (!(w == 1 && t > 1.0 && t < 1.1)) s.valid |= omega_bit(w);  // fr drops out
  return s;
}

void expect_no_allocation(FilterForm form, bool pitch_dynamics = false, double x_bias_time = 0.0) {
  const VehicleParams v = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  EstimatorParams p = estimator_params_from_vehicle(v);
  p.form = form;
  p.downweight_outliers = true;  // down-weight and inflate past max_reject_time
  p.pitch_dynamics = pitch_dynamics;
  p.x_bias_time = x_bias_time;
  TireForceEstimator est(p);
  est.update(frame_at(0.0));
  est.update(frame_at(0.001));
  const long before = test::allocations();
  bool symmetric = true, finite = true;
  std::uint32_t used = 0, rejected = 0;
  for (int k = 2; k <= 1300; ++k) {
    const TireForceEstimate& e = est.update(frame_at(0.001 * k));
    symmetric = symmetric && (e.P - e.P.transpose()).cwiseAbs().maxCoeff() == 0.0;
    finite = finite && e.P.allFinite();
    used |= est.filter().last_update().used;
    rejected |= est.filter().last_update().rejected;
  }
  EXPECT_EQ(test::allocations() - before, 0);
  EXPECT_TRUE(symmetric);
  EXPECT_TRUE(finite);
  EXPECT_NE(used & (1u << kZFreeFL), 0u) << "the free-rolling channels were not exercised";
  EXPECT_NE(rejected & (1u << kZAx), 0u) << "the gate was not exercised";
  if (x_bias_time > 0.0) {
    EXPECT_NE(est.x_bias(), 0.0) << "the X-force bias was not exercised";
  }
}

TEST(TireForceEstimator, UpdateDoesNotAllocateKalmanBucy) { expect_no_allocation(FilterForm::kKalmanBucy); }
TEST(TireForceEstimator, UpdateDoesNotAllocateContinuousDiscrete) { expect_no_allocation(FilterForm::kContinuousDiscrete); }
TEST(TireForceEstimator, UpdateDoesNotAllocateWithPitchDynamics) { expect_no_allocation(FilterForm::kKalmanBucy, true); }
// The two-stage X-force bias: its shadow filter and scalar update (the brake
// is released at 0.5 s, so b adapts).
TEST(TireForceEstimator, UpdateDoesNotAllocateWithTheXForceBias) { expect_no_allocation(FilterForm::kKalmanBucy, false, 10.0); }

}  // namespace
}  // namespace griplab
