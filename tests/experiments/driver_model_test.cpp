// The path follower (experiments/maneuver.cpp, DriverModel::path_steer and
// its output stage) against closed forms:
// - without the driver keys it is pure pursuit, sw = i atan(2 L sin(eta) / ld);
// - the yaw-rate loop adds i g (L / v) (v kappa_aim - r), kappa_aim = 2 sin(eta) / ld,
//   with v held at 10 m/s below (the preview's 6 m floor at 0.6 s);
// - the reaction delay holds the old decision for driver_delay_s, the lag is a
//   first-order step response, the rate limit bounds every step;
// - bad keys are one-line errors naming the key.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "experiments/maneuver.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

Maneuver maneuver(const std::string& extra) {
  const Json j = parse_json_text(R"({"type": "straight_brake", "start_s": 100, "follow_lane": true)" + extra + "}",
                                 "s.json");
  JsonObject o(j, "s.json", "maneuver");
  return parse_maneuver(o);
}

TruthFrame at(double y, double psi, double vx, double r) {
  TruthFrame t;
  t.y = y;
  t.psi = psi;
  t.vx = vx;
  t.r = r;
  return t;
}

double pure_pursuit_sw(const VehicleParams& v, double y, double vx, double* kappa_aim) {
  const double ld = std::max(6.0, 0.6 * vx);
  const double eta = std::atan2(-y, ld);  // psi = 0: the target straight ahead at ld, y_ref = 0
  *kappa_aim = 2.0 * std::sin(eta) / ld;
  return v.steering_ratio * std::atan(2.0 * v.wheelbase() * std::sin(eta) / ld);
}

TEST(DriverModel, WithoutTheDriverKeysThePathFollowerIsPurePursuit) {
  const VehicleParams v = load_vehicle_file(kSedan);
  DriverModel d(maneuver(""), v, 25.0);
  double k = 0.0;
  const double expect = pure_pursuit_sw(v, 0.5, 25.0, &k);
  EXPECT_NEAR(d.command(1.0, 0.001, at(0.5, 0.0, 25.0, 0.2)).steer_sw, expect, 1e-12);  // r is not read
  EXPECT_LT(expect, 0.0);  // left of the lane: steer right
}

TEST(DriverModel, TheYawRateLoopAddsTheKinematicSteerOfTheYawRateError) {
  const VehicleParams v = load_vehicle_file(kSedan);
  const double L = v.wheelbase(), i = v.steering_ratio;
  for (const double vx : {25.0, 5.0}) {
    for (const double g : {0.5, 1.0}) {
      DriverModel d(maneuver(", \"driver_yaw_gain\": " + std::to_string(g)), v, vx);
      const double y = 0.3, r = 0.05;
      double kappa = 0.0;
      const double pp = pure_pursuit_sw(v, y, vx, &kappa);
      const double v_gain = std::max(vx, 10.0);
      // The delta added inside the atan is small: compare on road-wheel angles.
      const double expect = std::atan(2.0 * L * std::sin(std::atan2(-y, std::max(6.0, 0.6 * vx))) /
                                      std::max(6.0, 0.6 * vx)) +
                            g * (L / v_gain) * (vx * kappa - r);
      EXPECT_NEAR(d.command(1.0, 0.001, at(y, 0.0, vx, r)).steer_sw, i * expect, 1e-12) << vx << " " << g;
      // Yawing left (r > 0) while left of the lane: more right steer than pure pursuit.
      EXPECT_LT(i * expect, pp);
    }
  }
}

// With the car's understeer gradient K_us set, the driver with the yaw-rate
// loop steers the arc and the yaw-rate error with L_eff = L + K_us v^2 (v held
// at 10 m/s or more) in place of L; pure pursuit alone (no yaw gain) ignores it;
// an oversteering car's L_eff is held at L / 4.
TEST(DriverModel, TheDriverWithTheYawLoopUsesTheCarsSteadyStateSteer) {
  const VehicleParams v = load_vehicle_file(kSedan);
  const double L = v.wheelbase(), i = v.steering_ratio;
  const double y = 0.3, r = 0.05;
  for (const double k_us : {0.001, -0.01}) {
    for (const double vx : {25.0, 5.0}) {
      DriverModel d(maneuver(", \"driver_yaw_gain\": 1"), v, vx);
      d.set_understeer_gradient(k_us);
      const double ld = std::max(6.0, 0.6 * vx);
      const double kappa = 2.0 * std::sin(std::atan2(-y, ld)) / ld;
      const double v_gain = std::max(vx, 10.0);
      const double L_eff = std::max(0.25 * L, L + k_us * v_gain * v_gain);
      const double expect = std::atan(L_eff * kappa) + (L_eff / v_gain) * (vx * kappa - r);
      EXPECT_NEAR(d.command(1.0, 0.001, at(y, 0.0, vx, r)).steer_sw, i * expect, 1e-12) << k_us << " " << vx;
    }
  }
  // -0.01 at 25 m/s: L + K_us v^2 < 0, held at L / 4.
  EXPECT_LT(L - 0.01 * 625.0, 0.25 * L);
  // An understeering car (K_us > 0) gets more counter-steer than the kinematic driver.
  DriverModel kin(maneuver(", \"driver_yaw_gain\": 1"), v, 25.0);
  DriverModel us(maneuver(", \"driver_yaw_gain\": 1"), v, 25.0);
  us.set_understeer_gradient(0.001);
  EXPECT_LT(us.command(1.0, 0.001, at(y, 0.0, 25.0, r)).steer_sw, kin.command(1.0, 0.001, at(y, 0.0, 25.0, r)).steer_sw);
  // Pure pursuit alone does not use it.
  DriverModel pp(maneuver(""), v, 25.0);
  pp.set_understeer_gradient(0.001);
  double k = 0.0;
  EXPECT_NEAR(pp.command(1.0, 0.001, at(0.5, 0.0, 25.0, 0.2)).steer_sw, pure_pursuit_sw(v, 0.5, 25.0, &k), 1e-12);
}

TEST(DriverModel, ReactionDelayLagAndSteeringRateShapeTheAppliedSteer) {
  const VehicleParams v = load_vehicle_file(kSedan);
  const double dt = 0.001, delay = 0.12, lag = 0.11;
  double k = 0.0;
  const double target = pure_pursuit_sw(v, 0.5, 25.0, &k);  // the decision after the step in y
  // Delay only: the old decision (0) until delay after the step, then the new one.
  {
    DriverModel d(maneuver(", \"driver_delay_s\": 0.12"), v, 25.0);
    double t = 0.0;
    for (; t < 1.0 - 1e-9; t += dt) EXPECT_EQ(d.command(t, dt, at(0.0, 0.0, 25.0, 0.0)).steer_sw, 0.0);
    double first_new = -1.0;
    for (; t < 1.5; t += dt) {
      const double sw = d.command(t, dt, at(0.5, 0.0, 25.0, 0.0)).steer_sw;
      if (first_new < 0.0 && sw != 0.0) {
        first_new = t;
        EXPECT_NEAR(sw, target, 1e-12);
      }
    }
    EXPECT_NEAR(first_new - 1.0, delay, 1.5 * dt);
  }
  // Delay and lag: 1 - 1/e of the step one lag after the delay (discrete first order, 1 ms steps).
  {
    DriverModel d(maneuver(", \"driver_delay_s\": 0.12, \"driver_lag_s\": 0.11"), v, 25.0);
    double t = 0.0;
    for (; t < 1.0 - 1e-9; t += dt) d.command(t, dt, at(0.0, 0.0, 25.0, 0.0));
    double sw = 0.0;
    for (; t < 1.0 + delay + lag - 1e-9; t += dt) sw = d.command(t, dt, at(0.5, 0.0, 25.0, 0.0)).steer_sw;
    EXPECT_NEAR(sw / target, 1.0 - std::exp(-1.0), 0.02);
  }
  // Rate limit: no step larger than rate * dt; the target is reached.
  {
    DriverModel d(maneuver(", \"driver_steer_rate_deg_per_s\": 700"), v, 25.0);
    const double step_max = 700.0 * M_PI / 180.0 * dt;
    double prev = d.command(0.0, dt, at(0.0, 0.0, 25.0, 0.0)).steer_sw;
    double sw = prev;
    for (double t = dt; t < 0.5; t += dt) {
      sw = d.command(t, dt, at(3.0, 0.0, 25.0, 0.0)).steer_sw;
      EXPECT_LE(std::abs(sw - prev), step_max * (1.0 + 1e-12));
      prev = sw;
    }
    EXPECT_NEAR(sw, pure_pursuit_sw(v, 3.0, 25.0, &k), 1e-12);
  }
}

// The lane-offset integral of the driver with the yaw-rate loop
// (driver_lane_integral_preview_times c, off by default): with the offset e held,
// its curvature grows at -2 e v / (c ld^3) per second (the pure-pursuit
// arc's gain 2 / ld^2 over T_i = c ld / v), it enters the aim of the next
// command, it does not run at rest, with c = 0 or without the yaw-rate loop.
TEST(DriverModel, TheLaneOffsetIntegralGrowsAtItsClosedFormRate) {
  const VehicleParams v = load_vehicle_file(kSedan);
  const double L = v.wheelbase(), i = v.steering_ratio, dt = 0.001, y = 0.3;
  for (const double c : {2.0, 4.0}) {
    for (const double vx : {25.0, 5.0}) {
      DriverModel d(maneuver(", \"driver_yaw_gain\": 1, \"driver_lane_integral_preview_times\": " + std::to_string(c)), v, vx);
      const double ld = std::max(6.0, 0.6 * vx);
      const int n = 500;
      for (int k = 0; k < n; ++k) d.command(k * dt, dt, at(y, 0.0, vx, 0.0));
      const double expect_ki = -2.0 * y * vx / (c * ld * ld * ld) * n * dt;
      EXPECT_NEAR(d.lane_integral_curvature(), expect_ki, 1e-12 * std::abs(expect_ki) + 1e-15) << c << " " << vx;
      EXPECT_LT(d.lane_integral_curvature(), 0.0);  // left of the lane: aim further right
      // The next command aims at the pure-pursuit arc plus the integral.
      const double kappa = 2.0 * std::sin(std::atan2(-y, ld)) / ld + expect_ki;
      const double v_gain = std::max(vx, 10.0);
      const double expect = std::atan(L * kappa) + (L / v_gain) * (vx * kappa - 0.0);
      EXPECT_NEAR(d.command(n * dt, dt, at(y, 0.0, vx, 0.0)).steer_sw, i * expect, 1e-9) << c << " " << vx;
    }
  }
  // At rest it does not run.
  DriverModel rest(maneuver(", \"driver_yaw_gain\": 1, \"driver_lane_integral_preview_times\": 2"), v, 0.0);
  for (int k = 0; k < 100; ++k) rest.command(k * dt, dt, at(y, 0.0, 0.0, 0.0));
  EXPECT_EQ(rest.lane_integral_curvature(), 0.0);
  // Off: by default, with c = 0, or with pure pursuit (no yaw-rate loop).
  for (const char* keys : {", \"driver_yaw_gain\": 1", ", \"driver_yaw_gain\": 1, \"driver_lane_integral_preview_times\": 0",
                           ", \"driver_lane_integral_preview_times\": 2"}) {
    DriverModel d(maneuver(keys), v, 25.0);
    for (int k = 0; k < 100; ++k) d.command(k * dt, dt, at(y, 0.0, 25.0, 0.0));
    EXPECT_EQ(d.lane_integral_curvature(), 0.0) << keys;
  }
}

// A kinematic car (r tends to v tan(delta) / L with a 0.1 s lag; the
// driver's own model with K_us 0)
// under a constant steer disturbance d (what a steady yaw moment asks of the
// driver): the proportional follower settles at the offset where its steer
// cancels d, y = d ld^2 / (4 L) for g = 1 (pure-pursuit arc plus the yaw
// loop, each L kappa_aim at r = 0); with the lane-offset integral the offset
// vanishes.
TEST(DriverModel, TheLaneOffsetIntegralRemovesTheSteadyOffsetOfAConstantDisturbance) {
  const VehicleParams v = load_vehicle_file(kSedan);
  const double L = v.wheelbase(), i = v.steering_ratio, dt = 0.001, vx = 25.0, dist = 0.005, tau = 0.1;
  const double ld = 0.6 * vx;
  auto settle = [&](const std::string& keys) {
    DriverModel d(maneuver(", \"driver_yaw_gain\": 1" + keys), v, vx);
    double x = 0.0, y = 0.0, psi = 0.0, r = 0.0;
    for (double t = 0.0; t < 40.0; t += dt) {
      TruthFrame tr = at(y, psi, vx, r);
      tr.x = x;
      const double delta = d.command(t, dt, tr).steer_sw / i + dist;
      r += (vx * std::tan(delta) / L - r) * dt / tau;  // the yaw rate follows the steer with a lag
      psi += r * dt;
      x += vx * std::cos(psi) * dt;
      y += vx * std::sin(psi) * dt;
    }
    return y;
  };
  const double y_p = settle("");
  EXPECT_NEAR(y_p, dist * ld * ld / (4.0 * L), 0.03 * dist * ld * ld / (4.0 * L));
  EXPECT_LT(std::abs(settle(", \"driver_lane_integral_preview_times\": 2")), 0.01 * std::abs(y_p));
}

TEST(DriverModel, BadDriverKeysAreErrorsNamingTheKey) {
  for (const char* bad : {", \"driver_yaw_gain\": -1", ", \"driver_delay_s\": 2", ", \"driver_lag_s\": -0.1",
                          ", \"driver_steer_rate_deg_per_s\": -5", ", \"driver_lane_integral_preview_times\": 0.3",
                          ", \"driver_lane_integral_preview_times\": -1"}) {
    try {
      maneuver(bad);
      ADD_FAILURE() << bad << ": accepted";
    } catch (const InputError& e) {
      const std::string key = std::string(bad).substr(3, std::string(bad).find('"', 3) - 3);
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace griplab
