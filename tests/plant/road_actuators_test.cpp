// Road friction field and its parser; actuator models (brake hydraulics,
// pad friction, Ackermann steering, engine lag, differential); the transient
// tire slip model.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "common/error.hpp"
#include "common/units.hpp"
#include "plant/actuators.hpp"
#include "plant/road.hpp"
#include "plant/tire_transient.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

RoadConfig parse(const char* text) {
  Json j = Json::parse(text);
  JsonObject o(j, "scenario.json", "road");
  return parse_road(o);
}

TEST(Road, UniformPatchesSidesAndOverrideOrder) {
  const Road road(parse(R"({"mu": 0.9, "patches": [
      {"mu": 0.3, "x_from_m": 40, "side": "left"},
      {"surface": "ice", "x_from_m": 60, "x_to_m": 70},
      {"surface": "wet_asphalt", "x_from_m": 65, "x_to_m": 66, "side": "right"}]})"));
  EXPECT_EQ(road.mu_at(0.0, 1.0), 0.9);
  EXPECT_EQ(road.mu_at(39.999, 1.0), 0.9);
  EXPECT_EQ(road.mu_at(40.0, 0.7), 0.3);   // left side
  EXPECT_EQ(road.mu_at(40.0, -0.7), 0.9);  // right side untouched
  EXPECT_EQ(road.mu_at(61.0, 0.7), 0.1);   // a later patch overrides
  EXPECT_EQ(road.mu_at(65.5, -0.7), 0.7);
  EXPECT_EQ(road.mu_at(65.5, 0.7), 0.1);
  EXPECT_EQ(road.mu_at(70.0, 0.7), 0.3);   // x_to is exclusive
  // The curve's shape follows friction through the tire's road family.
  const RoadScale s = road.at(61.0, 0.7);
  EXPECT_EQ(s.mu, 0.1);
  EXPECT_EQ(s.stiffness, stiffness_for_mu(0.1));
  EXPECT_LT(s.stiffness, 1.0);
}

TEST(Road, NamedSurfaces) {
  EXPECT_EQ(parse(R"({"surface": "snow"})").mu, 0.3);
  EXPECT_EQ(parse(R"({"surface": "dry_asphalt", "mu": 1.0})").mu, 1.0);
  EXPECT_EQ(parse(R"({})").mu, 1.0);
  EXPECT_EQ(*named_surface_mu("wet_asphalt"), 0.7);
  EXPECT_FALSE(named_surface_mu("gravel").has_value());
}

TEST(Road, BadInputIsAnInputErrorNamingTheKey) {
  for (const char* bad : {R"({"mu": 0.5, "muu": 1})", R"({"mu": -0.1})", R"({"mu": 0.5, "surface": "ice"})",
                          R"({"surface": "gravel"})", R"({"patches": [{"x_from_m": 3}]})",
                          R"({"patches": [{"mu": 0.2, "side": "middle"}]})", R"({"patches": [{"mu": 0.2, "x_from_m": 5, "x_to_m": 5}]})",
                          R"({"patches": [{"mu": 0.2, "x_from": 5}]})", R"({"patches": {"mu": 0.2}})"}) {
    EXPECT_THROW(parse(bad), InputError) << bad;
  }
  try {
    parse(R"({"patches": [{"mu": 0.2}, {"mu": 0.3, "sid": "left"}]})");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("road.patches[1].sid"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("scenario.json"), std::string::npos) << e.what();
  }
}

TEST(Actuators, BrakeHydraulicsLagAndRateLimits) {
  VehicleParams v = load_vehicle_file(kSedan);
  const BrakeHydraulics b(v);
  const double dt = 1e-4;
  // Small step (no rate limit): first-order lag, 63 % after brake_lag.
  double p = 0.0;
  const double target = bar_to_pa(5.0);
  for (double t = 0; t < v.brake_lag - 0.5 * dt; t += dt) p = b.step(p, target, dt);
  EXPECT_NEAR(p / target, 1.0 - std::exp(-1.0), 1e-3);
  // Large step: the build rate limit.
  p = 0.0;
  for (int i = 0; i < 100; ++i) p = b.step(p, v.max_pressure, dt);
  EXPECT_NEAR(p, v.brake_build_rate * 100 * dt, 1e-6 * v.max_pressure);
  // Dump from full: the dump rate limit.
  p = v.max_pressure;
  for (int i = 0; i < 100; ++i) p = b.step(p, 0.0, dt);
  EXPECT_NEAR(p, v.max_pressure - v.brake_dump_rate * 100 * dt, 1e-6 * v.max_pressure);
  // Commands beyond the range are clamped.
  p = 0.0;
  for (int i = 0; i < 100000; ++i) p = b.step(p, 2.0 * v.max_pressure, dt);
  EXPECT_NEAR(p, v.max_pressure, 1.0);  // Pa: approached exponentially, never beyond
  EXPECT_LE(p, v.max_pressure);
  for (int i = 0; i < 100000; ++i) p = b.step(p, -1e7, dt);
  EXPECT_NEAR(p, 0.0, 1.0);
  EXPECT_GE(p, 0.0);
  // Pad friction: constant below 10 m/s, then the slope.
  EXPECT_EQ(b.pad_friction(5.0), 1.0);
  EXPECT_NEAR(b.pad_friction(30.0), 1.0 + v.pad_friction_speed_slope * 20.0, 1e-12);
  EXPECT_NEAR(b.torque(kFL, bar_to_pa(10.0), 0.0), v.brake_gain[kFront] * bar_to_pa(10.0), 1e-9);
}

TEST(Actuators, AckermannGeometryAndSteerTerms) {
  VehicleParams v = load_vehicle_file(kSedan);
  const double L = v.wheelbase(), t = v.track[kFront];
  const auto d = ackermann_angles(0.2, 1.0, t, L);
  // Full Ackermann: cot(outer) - cot(inner) = t / L.
  EXPECT_NEAR(1.0 / std::tan(d[1]) - 1.0 / std::tan(d[0]), t / L, 1e-12);
  EXPECT_GT(d[0], 0.2);
  EXPECT_LT(d[1], 0.2);
  const auto p = ackermann_angles(0.2, 0.0, t, L);
  EXPECT_NEAR(p[0], 0.2, 1e-15);
  EXPECT_NEAR(p[1], 0.2, 1e-15);
  // Roll and compliance steer add per axle.
  v.ackermann = 0.0;
  const auto w = road_wheel_angles(v, 1.6, 0.02, {1000.0, 800.0});
  EXPECT_NEAR(w[kFL], 0.1 + v.roll_steer[kFront] * 0.02 + v.compliance_steer[kFront] * 1000.0, 1e-14);
  EXPECT_NEAR(w[kRR], v.roll_steer[kRear] * 0.02 + v.compliance_steer[kRear] * 800.0, 1e-14);
}

TEST(Actuators, EngineLagAndOpenDifferential) {
  VehicleParams v = load_vehicle_file(kSedan);
  double T = 0.0;
  const double dt = 1e-3;
  for (double t = 0; t < v.engine_lag - 0.5 * dt; t += dt) T = engine_step(v, T, 500.0, dt);
  EXPECT_NEAR(T / 500.0, 1.0 - std::exp(-1.0), 1e-9);
  for (int i = 0; i < 10000; ++i) T = engine_step(v, T, 1e9, dt);
  EXPECT_NEAR(T, v.max_drive_torque, 1e-6);
  auto s = differential_split(v, 800.0);
  EXPECT_EQ(s[kRL], 400.0);
  EXPECT_EQ(s[kRR], 400.0);
  EXPECT_EQ(s[kFL], 0.0);
  v.driven = DrivenAxle::kAll;
  s = differential_split(v, 800.0);
  EXPECT_EQ(s[kFL], 200.0);
}

TEST(TireTransient, SteadyStateIsTheKinematicSlipAfterARelaxationLength) {
  TireTransientParams p;
  p.sigma_x = 0.3;
  p.sigma_y = 0.5;
  TireTransientState s;
  const double vx = 20.0, vy = -0.5, sx = -2.0, dt = 1e-3;
  TireSlip out;
  // After rolling one sigma_x the longitudinal slip is 1 - 1/e of the way.
  const int n_sigma = static_cast<int>(std::lround(p.sigma_x / vx / dt));
  for (int i = 0; i < n_sigma; ++i) out = tire_transient_step(p, vx, vy, sx, dt, &s);
  EXPECT_NEAR(out.kappa / (sx / vx), 1.0 - std::exp(-1.0), 1e-9);
  for (int i = 0; i < 2000; ++i) out = tire_transient_step(p, vx, vy, sx, dt, &s);
  EXPECT_NEAR(out.kappa, sx / vx, 1e-12);
  EXPECT_NEAR(out.alpha, std::atan(vy / vx), 1e-12);
  // Backwards rolling: the same definition with |vx|.
  for (int i = 0; i < 4000; ++i) out = tire_transient_step(p, -vx, vy, sx, dt, &s);
  EXPECT_NEAR(out.kappa, sx / vx, 1e-12);
}

TEST(TireTransient, WellPosedAtStandstill) {
  TireTransientParams p;
  TireTransientState s;
  // At rest nothing moves: no 0/0, exact zero.
  TireSlip out = tire_transient_step(p, 0.0, 0.0, 0.0, 1e-3, &s);
  EXPECT_EQ(out.kappa, 0.0);
  EXPECT_EQ(out.alpha, 0.0);
  // A creeping contact patch at standstill: a spring that saturates at the
  // friction limit (Dahl), never beyond it.
  for (int i = 0; i < 100000; ++i) out = tire_transient_step(p, 0.0, 0.01, 0.01, 1e-3, &s);
  EXPECT_TRUE(std::isfinite(out.kappa) && std::isfinite(out.alpha));
  EXPECT_NEAR(s.u / p.sigma_x, p.kappa_sat, 1e-6);
  EXPECT_NEAR(s.v / p.sigma_y, p.alpha_sat, 1e-6);
  // A locked wheel stopping from speed keeps at most the saturated deflection.
  s = TireTransientState{};
  for (double v = 20.0; v > 0.0; v -= 0.01) out = tire_transient_step(p, v, 0.0, -v, 1e-3, &s);
  out = tire_transient_step(p, 0.0, 0.0, 0.0, 1e-3, &s);  // at rest
  EXPECT_LE(std::abs(s.u / p.sigma_x), p.kappa_sat * (1.0 + 1e-12));
}

}  // namespace
}  // namespace griplab
