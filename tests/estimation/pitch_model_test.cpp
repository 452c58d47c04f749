// The pitch and heave model behind the estimator's longitudinal load transfer
// (estimation/pitch_model.hpp): static equilibrium exactly, the steady
// transfer of the whole-car moment balance (m h a_x + sum I_w domega/dt) / L
// to first order, the weight carried in the steady state, a step that lifts
// the rear wheels, the sensitivity to each physical input, finite output.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/pitch_model.hpp"

namespace griplab {
namespace {

const std::string kVehicles = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/";

EstimatorParams params(const char* file) {
  VehicleParams v = load_vehicle_file(kVehicles + file);
  apply_tire_defaults(v, 250000.0, 1000.0);
  return estimator_params_from_vehicle(v);
}

// Braking at ax (< 0) with every wheel decelerating with the car (domega/dt = ax / R)
// and the axles' forces split by the static loads; no speed (no drag).
PitchModel::Input braking(const EstimatorParams& p, double ax) {
  PitchModel::Input in;
  in.ax = ax;
  const double L = p.a + p.b;
  in.fx = {p.mass * ax * p.b / L, p.mass * ax * p.a / L};
  in.spin_torque = {2.0 * p.wheel_inertia * ax / p.wheel_radius, 2.0 * p.wheel_inertia * ax / p.wheel_radius};
  return in;
}

TEST(PitchModel, StaticEquilibriumIsExactAndStays) {
  const EstimatorParams p = params("sedan.json");
  PitchModel m(p);
  const double L = p.a + p.b;
  for (int i = 0; i < 1000; ++i) m.advance(0.005, PitchModel::Input{});
  EXPECT_EQ(m.axle_load(kFront), p.mass * kGravity * p.b / L);
  EXPECT_EQ(m.axle_load(kRear), p.mass * kGravity * p.a / L);
  for (double x : m.state()) EXPECT_EQ(x, 0.0);
  EXPECT_EQ(m.static_wheel_load(kFront), 0.5 * p.mass * kGravity * p.b / L);
}

// The sprung CG's forward shift over the wheel centres as the body pitches,
// (h_s - R) theta, moves m_s g (h_s - R) theta / L onto the front axle.
double cg_shift_transfer(const EstimatorParams& p, double theta) {
  const double mu = 2.0 * (p.unsprung_mass[kFront] + p.unsprung_mass[kRear]);
  const double ms = p.mass - mu, hs = (p.mass * p.cg_height - mu * p.wheel_radius) / ms;
  return ms * kGravity * (hs - p.wheel_radius) * theta / (p.a + p.b);
}

// Small deceleration: the products of the pitch angle with the forces are
// second order, and the transfer is the whole-car moment balance
// (m h |a_x| + sum I_w |domega/dt| + m_s g (h_s - R) theta) / L (the last
// term the body's CG moving forward as it pitches, about 2 % of the rest), on
// three vehicles of different mass, geometry and suspension. The axle loads
// carry the weight exactly in the steady state.
TEST(PitchModel, SteadyTransferIsTheMomentBalanceToFirstOrder) {
  for (const char* file : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    SCOPED_TRACE(file);
    const EstimatorParams p = params(file);
    const double L = p.a + p.b, ax = -0.5;
    PitchModel m(p);
    m.settle(braking(p, ax));
    const double expect =
        -(p.mass * p.cg_height * ax + 4.0 * p.wheel_inertia * ax / p.wheel_radius) / L + cg_shift_transfer(p, m.pitch());
    const double transfer = m.axle_load(kFront) - p.mass * kGravity * p.b / L;
    std::printf("%s, a_x %.1f m/s^2: transfer %.2f N, moment balance %.2f N (CG shift %.2f N), pitch %.5f rad\n", file, ax,
                transfer, expect, cg_shift_transfer(p, m.pitch()), m.pitch());
    EXPECT_NEAR(transfer / expect, 1.0, 0.002);
    EXPECT_NEAR(p.mass * kGravity * p.a / L - m.axle_load(kRear), transfer, 1e-6 * p.mass * kGravity);
    EXPECT_GT(m.pitch(), 0.0);  // nose down
    EXPECT_NEAR(m.pitch_accel(), 0.0, 1e-9);
  }
}

// Drag acts at the CG: the same deceleration with part of it from drag
// moves F_d h / L less load (the moment of the CG's inertia and the drag
// about the ground), less the CG shift of the smaller pitch.
TEST(PitchModel, DragAtTheCgTransfersLessThanTireForces) {
  const EstimatorParams p = params("sedan.json");
  const double L = p.a + p.b, ax = -1.0;
  PitchModel tires(p), drag(p);
  tires.settle(braking(p, ax));
  PitchModel::Input in = braking(p, ax);
  in.vx = 30.0;  // drag 0.5 rho CdA v^2, the rest from the tires (the model scales fx to m ax - F_d)
  drag.settle(in);
  const double fd = p.drag * 30.0 * 30.0;
  const double less = tires.axle_load(kFront) - drag.axle_load(kFront);
  const double expect = fd * p.cg_height / L + cg_shift_transfer(p, tires.pitch() - drag.pitch());
  EXPECT_NEAR(less, expect, 0.002 * expect);
}

// A step to 1.15 g (the plant's brake_dry onset): the transfer overshoots
// the static value (a pitch damping ratio of about 0.4), the rear wheels
// leave the ground (the rebound stops pull them up), the loads stay finite
// and never negative, and settle back to the steady state.
TEST(PitchModel, AStepToTheLimitOvershootsAndLiftsTheRear) {
  const EstimatorParams p = params("sedan.json");
  const double L = p.a + p.b, ax = -11.3;
  PitchModel m(p);
  const double qs = -p.mass * p.cg_height * ax / L;  // static transfer
  double peak = 0.0, rear_min = 1e9;
  for (int i = 0; i < 600; ++i) {  // 3 s at 200 Hz
    m.advance(0.005, braking(p, ax));
    ASSERT_GE(m.axle_load(kRear), 0.0);
    ASSERT_TRUE(std::isfinite(m.axle_load(kFront)));
    peak = std::max(peak, m.axle_load(kFront) - p.mass * kGravity * p.b / L);
    rear_min = std::min(rear_min, m.axle_load(kRear));
  }
  std::printf("sedan, step to %.1f m/s^2: peak front transfer %.2f x static, rear min %.0f N, steady %.3f x static\n", ax,
              peak / qs, rear_min, (m.axle_load(kFront) - p.mass * kGravity * p.b / L) / qs);
  EXPECT_GT(peak, 1.3 * qs);
  EXPECT_EQ(rear_min, 0.0);
  PitchModel settled(p);
  settled.settle(braking(p, ax));
  EXPECT_NEAR(m.axle_load(kFront), settled.axle_load(kFront), 0.01 * qs);
}

// The wheels' spin deceleration is a pitch moment of its own: the same ax with
// the wheels locked (no spin deceleration) transfers sum(I_w) |ax| / (R L) less.
TEST(PitchModel, WheelSpinDecelerationAddsItsMoment) {
  const EstimatorParams p = params("sedan.json");
  const double L = p.a + p.b, ax = -0.5;
  PitchModel spin(p), locked(p);
  spin.settle(braking(p, ax));
  PitchModel::Input in = braking(p, ax);
  in.spin_torque = {0.0, 0.0};
  locked.settle(in);
  const double expect = 4.0 * p.wheel_inertia * -ax / p.wheel_radius / L + cg_shift_transfer(p, spin.pitch() - locked.pitch());
  EXPECT_NEAR(spin.axle_load(kFront) - locked.axle_load(kFront), expect, 0.002 * expect);
}

TEST(PitchModel, NonFiniteInputIsHeld) {
  const EstimatorParams p = params("sedan.json");
  PitchModel m(p);
  m.advance(0.2, braking(p, -5.0));
  const PitchModel::State before = m.state();
  PitchModel::Input bad = braking(p, -5.0);
  bad.ax = std::numeric_limits<double>::quiet_NaN();
  m.advance(0.005, bad);
  bad = braking(p, -5.0);
  bad.fx[kRear] = std::numeric_limits<double>::infinity();
  m.advance(0.005, bad);
  EXPECT_EQ(m.state(), before);
  EXPECT_TRUE(std::isfinite(m.axle_load(kFront)) && std::isfinite(m.axle_load(kRear)));
}

// Integration: a frame interval of 5 ms in one call gives the same as five
// calls of 1 ms (the sub-steps), to rounding.
TEST(PitchModel, SubStepsDoNotDependOnTheFrameRate) {
  const EstimatorParams p = params("sedan.json");
  PitchModel a(p), b(p);
  for (int i = 0; i < 100; ++i) {
    a.advance(0.005, braking(p, -8.0));
    for (int k = 0; k < 5; ++k) b.advance(0.001, braking(p, -8.0));
  }
  EXPECT_NEAR(a.axle_load(kFront), b.axle_load(kFront), 1e-6 * p.mass * kGravity);
  EXPECT_NEAR(a.axle_load(kRear), b.axle_load(kRear), 1e-6 * p.mass * kGravity);
}

TEST(PitchModel, EstimatorKeyIsOffByDefaultAndParses) {
  EstimatorParams p = params("sedan.json");
  EXPECT_FALSE(p.pitch_dynamics);
  Json j = {{"pitch_dynamics", true}};
  JsonObject o(j, "test", "estimator");
  parse_estimator_keys(o, &p);
  EXPECT_TRUE(p.pitch_dynamics);
  Json bad = {{"pitch_dynamics", 1.5}};
  JsonObject ob(bad, "test", "estimator");
  EXPECT_THROW(parse_estimator_keys(ob, &p), InputError);
}

}  // namespace
}  // namespace griplab
