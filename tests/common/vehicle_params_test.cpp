// VehicleParams: the default vehicle loads; every derived default equals the
// formula documented in common/vehicle_params.hpp and README.md ("Conventions, files and the vehicle file"); static
// loads balance the weight and the pitch moment; bad files give the exact
// one-line messages.
#include "common/vehicle_params.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "common/error.hpp"
#include "tests/common/test_util.hpp"
#include "common/units.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

const std::string kSedan = GRIPLAB_SOURCE_DIR "/data/vehicles/sedan.json";

using test::input_error;

// The sedan with only its required keys: every optional one takes its default.
Json required_only() {
  Json j = load_json_file(kSedan);
  Json r;
  for (const char* k : {"mass_kg", "yaw_inertia_kgm2", "roll_inertia_kgm2", "pitch_inertia_kgm2", "cg_to_front_axle_m",
                        "cg_to_rear_axle_m", "cg_height_m", "track_front_m", "track_rear_m", "wheel_radius_m",
                        "wheel_inertia_kgm2", "tire"})
    r[k] = j.at(k);
  return r;
}

TEST(VehicleParams, SedanLoadsWithItsValuesInSi) {
  VehicleParams v = load_vehicle_file(kSedan);
  Json j = load_json_file(kSedan);
  EXPECT_EQ(v.mass, j["mass_kg"].get<double>());
  EXPECT_EQ(v.a, j["cg_to_front_axle_m"].get<double>());
  EXPECT_EQ(v.b, j["cg_to_rear_axle_m"].get<double>());
  EXPECT_EQ(v.track[kFront], j["track_front_m"].get<double>());
  EXPECT_EQ(v.track[kRear], j["track_rear_m"].get<double>());
  EXPECT_EQ(v.spring[kFront], j["spring_front_N_per_m"].get<double>());  // given values win over defaults
  EXPECT_EQ(v.damper[kRear], j["damper_rear_Ns_per_m"].get<double>());
  EXPECT_EQ(v.unsprung_mass[kFront], j["unsprung_mass_front_kg"].get<double>());
  EXPECT_EQ(v.brake_split_front, j["brake_split_front"].get<double>());
  EXPECT_EQ(v.width, j["width_m"].get<double>());
  EXPECT_EQ(v.driven, DrivenAxle::kRear);
  // The tire path is made absolute, relative to the vehicle file, and exists.
  EXPECT_TRUE(fs::path(v.tire_file).is_absolute());
  EXPECT_TRUE(fs::is_regular_file(v.tire_file)) << v.tire_file;
  EXPECT_EQ(fs::path(v.tire_file).filename(), "Chrono_Sedan_Pac02Tire.tir");
  EXPECT_EQ(v.source, kSedan);
}

TEST(VehicleParams, StaticLoadsBalanceWeightAndPitchMoment) {
  for (const Json& j : {load_json_file(kSedan), required_only()}) {
    VehicleParams v = parse_vehicle(j, kSedan);
    const double fzf = v.static_fz(kFront), fzr = v.static_fz(kRear);
    EXPECT_NEAR(2.0 * fzf + 2.0 * fzr, v.mass * kGravity, 1e-9 * v.mass * kGravity);
    // Moments about the CG: front axle load times a equals rear axle load times b.
    EXPECT_NEAR(2.0 * fzf * v.a, 2.0 * fzr * v.b, 1e-9 * v.mass * kGravity);
    EXPECT_GT(fzf, fzr);  // the sedan's CG is ahead of mid-wheelbase (a < b)
  }
  // A vehicle with the CG at mid-wheelbase loads both axles equally.
  Json j = required_only();
  j["cg_to_front_axle_m"] = 1.3;
  j["cg_to_rear_axle_m"] = 1.3;
  VehicleParams v = parse_vehicle(j, kSedan);
  EXPECT_DOUBLE_EQ(v.static_fz(kFront), 0.25 * v.mass * kGravity);
  EXPECT_DOUBLE_EQ(v.static_fz(kRear), 0.25 * v.mass * kGravity);
}

TEST(VehicleParams, DerivedDefaultsFollowTheDocumentedFormulas) {
  VehicleParams v = parse_vehicle(required_only(), kSedan);
  const double m = v.mass, g = kGravity, L = v.a + v.b, R = v.wheel_radius;
  const double tol = 1e-12;
  EXPECT_DOUBLE_EQ(v.wheelbase(), L);
  // Unsprung mass 0.045 m per corner; sprung mass the rest.
  EXPECT_NEAR(v.unsprung_mass[kFront], 0.045 * m, tol * m);
  EXPECT_NEAR(v.unsprung_mass[kRear], 0.045 * m, tol * m);
  const double ms = m - 4.0 * 0.045 * m;
  EXPECT_NEAR(v.sprung_mass(), ms, tol * m);
  // Springs: ride frequency sqrt(k / m_corner) / (2 pi) of 1.3 Hz front, 1.5 Hz rear,
  // with the sprung corner masses of the static weight split.
  const double mcf = 0.5 * ms * v.b / L, mcr = 0.5 * ms * v.a / L;
  EXPECT_NEAR(std::sqrt(v.spring[kFront] / mcf) / (2.0 * kPi), 1.3, 1e-12);
  EXPECT_NEAR(std::sqrt(v.spring[kRear] / mcr) / (2.0 * kPi), 1.5, 1e-12);
  // Dampers: damping ratio c / (2 sqrt(k m_corner)) = 0.35.
  EXPECT_NEAR(v.damper[kFront] / (2.0 * std::sqrt(v.spring[kFront] * mcf)), 0.35, 1e-12);
  EXPECT_NEAR(v.damper[kRear] / (2.0 * std::sqrt(v.spring[kRear] * mcr)), 0.35, 1e-12);
  // Anti-roll bars: 0.8 (front) and 0.3 (rear) of the springs' roll stiffness k t^2 / 2.
  EXPECT_NEAR(v.antiroll[kFront], 0.8 * 0.5 * v.spring[kFront] * v.track[kFront] * v.track[kFront], 1e-9 * v.antiroll[kFront]);
  EXPECT_NEAR(v.antiroll[kRear], 0.3 * 0.5 * v.spring[kRear] * v.track[kRear] * v.track[kRear], 1e-9 * v.antiroll[kRear]);
  EXPECT_EQ(v.roll_center_height[kFront], 0.05);
  EXPECT_EQ(v.roll_center_height[kRear], 0.10);
  EXPECT_EQ(v.suspension_travel, 0.08);
  EXPECT_DOUBLE_EQ(v.bump_stop_stiffness, 10.0 * v.spring[kFront]);
  // Brakes: at 100 bar the four wheels together give 1.4 m g R (a 1.4 g stop), split brake_split_front.
  EXPECT_EQ(v.brake_split_front, 0.68);
  const double total_at_100bar = 2.0 * (v.brake_gain[kFront] + v.brake_gain[kRear]) * bar_to_pa(100.0);
  EXPECT_NEAR(total_at_100bar, 1.4 * m * g * R, 1e-9 * m * g * R);
  EXPECT_NEAR(v.brake_gain[kFront] / (v.brake_gain[kFront] + v.brake_gain[kRear]), 0.68, 1e-12);
  EXPECT_EQ(v.pad_friction_speed_slope, -0.003);
  EXPECT_DOUBLE_EQ(v.max_pressure, 200e5);
  EXPECT_EQ(v.brake_lag, 0.010);
  EXPECT_DOUBLE_EQ(v.brake_build_rate, 1500e5);
  EXPECT_DOUBLE_EQ(v.brake_dump_rate, 2500e5);
  // Steering, powertrain, aerodynamics, tie rods, IMU, width.
  EXPECT_EQ(v.steering_ratio, 16.0);
  EXPECT_EQ(v.ackermann, 1.0);
  EXPECT_EQ(v.roll_steer[kFront], -0.05);
  EXPECT_EQ(v.roll_steer[kRear], 0.02);
  EXPECT_EQ(v.compliance_steer[kFront], -1.0e-6);
  EXPECT_EQ(v.compliance_steer[kRear], 3.0e-7);
  EXPECT_EQ(v.driven, DrivenAxle::kRear);
  EXPECT_NEAR(v.max_drive_torque, 0.6 * m * g * R, 1e-9 * m * g * R);
  EXPECT_EQ(v.engine_lag, 0.08);
  EXPECT_EQ(v.drag_area, 0.65);
  EXPECT_EQ(v.air_density, 1.2);
  EXPECT_EQ(v.rolling_resistance, 0.010);
  EXPECT_EQ(v.tierod_cz, 0.02);
  EXPECT_EQ(v.tierod_cy, 0.08);
  EXPECT_EQ(v.tierod_cm, 7.0);
  EXPECT_EQ(v.imu_x, 0.0);
  EXPECT_EQ(v.imu_y, 0.0);
  EXPECT_EQ(v.imu_z, 0.0);
  EXPECT_DOUBLE_EQ(v.width, v.track[kFront] + 0.25);
  // Tire vertical properties: unset (0) until the .tir is known; then the .tir's, else 200000 N/m and 500 N s/m.
  EXPECT_EQ(v.tire_vertical_stiffness, 0.0);
  EXPECT_EQ(v.tire_vertical_damping, 0.0);
  VehicleParams a = v, b = v;
  apply_tire_defaults(a, 0.0, 0.0);
  EXPECT_EQ(a.tire_vertical_stiffness, 200000.0);
  EXPECT_EQ(a.tire_vertical_damping, 500.0);
  apply_tire_defaults(b, 310000.0, 50.0);
  EXPECT_EQ(b.tire_vertical_stiffness, 310000.0);
  EXPECT_EQ(b.tire_vertical_damping, 50.0);
  // Wheel geometry: fl at (+a, +t/2), rr at (-b, -t/2).
  EXPECT_EQ(v.wheel_x(kFL), v.a);
  EXPECT_EQ(v.wheel_y(kFL), 0.5 * v.track[kFront]);
  EXPECT_EQ(v.wheel_x(kRR), -v.b);
  EXPECT_EQ(v.wheel_y(kRR), -0.5 * v.track[kRear]);
}

TEST(VehicleParams, DefaultsFollowTheVehicleNotConstants) {
  // Doubling the mass doubles the mass-proportional defaults; moving the CG back moves load rearwards.
  Json j = required_only();
  VehicleParams v1 = parse_vehicle(j, kSedan);
  j["mass_kg"] = 2.0 * j["mass_kg"].get<double>();
  VehicleParams v2 = parse_vehicle(j, kSedan);
  EXPECT_NEAR(v2.spring[kFront] / v1.spring[kFront], 2.0, 1e-12);
  EXPECT_NEAR(v2.max_drive_torque / v1.max_drive_torque, 2.0, 1e-12);
  EXPECT_NEAR(v2.brake_gain[kRear] / v1.brake_gain[kRear], 2.0, 1e-12);
  EXPECT_NEAR(v2.damper[kFront] / v1.damper[kFront], 2.0, 1e-12);  // c ~ sqrt(k m) ~ m
}

TEST(VehicleParams, GivenOptionalKeysAreConvertedToSi) {
  Json j = required_only();
  j["brake_gain_front_Nm_per_bar"] = 120.0;
  j["max_pressure_bar"] = 180.0;
  j["brake_build_rate_bar_per_s"] = 1000.0;
  j["tire_vertical_stiffness_N_per_m"] = 250000.0;
  j["driven_axle"] = "all";
  j["wheelbase_m"] = j["cg_to_front_axle_m"].get<double>() + j["cg_to_rear_axle_m"].get<double>();
  VehicleParams v = parse_vehicle(j, kSedan);
  EXPECT_DOUBLE_EQ(v.brake_gain[kFront], 120.0 / 1e5);  // N m/bar -> N m/Pa
  EXPECT_DOUBLE_EQ(v.max_pressure, 180e5);
  EXPECT_DOUBLE_EQ(v.brake_build_rate, 1000e5);
  EXPECT_EQ(v.tire_vertical_stiffness, 250000.0);
  apply_tire_defaults(v, 123.0, 7.0);  // a value from the file is kept
  EXPECT_EQ(v.tire_vertical_stiffness, 250000.0);
  EXPECT_EQ(v.tire_vertical_damping, 7.0);
  EXPECT_EQ(v.driven, DrivenAxle::kAll);
}

TEST(VehicleParams, BadFilesGiveTheExactMessage) {
  const std::string f = kSedan;
  auto with = [](const char* key, const Json& value) {
    Json j = required_only();
    j[key] = value;
    return j;
  };
  auto without = [](const char* key) {
    Json j = required_only();
    j.erase(key);
    return j;
  };
  auto msg = [&](const Json& j) { return input_error([&] { parse_vehicle(j, f); }); };
  EXPECT_EQ(msg(with("mass_kg", -1093.3)), f + ": mass_kg: expected a positive number, got -1093.3");
  EXPECT_EQ(msg(with("mass_kg", "1093")), f + ": mass_kg: expected a number, got a string");
  EXPECT_EQ(msg(with("mass_kg", 1.0933)), f + ": mass_kg: expected a vehicle mass between 50 and 60000 kg");
  EXPECT_EQ(msg(with("yaw_inertia_kgm2", 0)), f + ": yaw_inertia_kgm2: expected a positive number, got 0");
  EXPECT_EQ(msg(with("tire", 3)), f + ": tire: expected a string, got a number");
  EXPECT_EQ(msg(without("tire")), f + ": tire: missing required key, expected a string");
  EXPECT_EQ(msg(without("cg_height_m")), f + ": cg_height_m: missing required key, expected a number");
  EXPECT_EQ(msg(with("spring_frnt_N_per_m", 20000)), f + ": spring_frnt_N_per_m: unknown key");
  EXPECT_EQ(msg(with("mass", 1000)), f + ": mass: unknown key");
  // a + b against the wheelbase.
  EXPECT_EQ(msg(with("wheelbase_m", 2.7)), f + ": wheelbase_m: expected cg_to_front_axle_m + cg_to_rear_axle_m = 2.578920, got 2.700000");
  EXPECT_EQ(msg(with("wheelbase_m", 2.5789)), "");  // within 1 mm
  EXPECT_EQ(msg(with("brake_split_front", 1.2)), f + ": brake_split_front: expected a number between 0 and 1");
  EXPECT_EQ(msg(with("driven_axle", "middle")), f + ": driven_axle: expected one of front, rear, all, got 'middle'");
  EXPECT_EQ(msg(with("roll_center_height_front_m", 0.6)), f + ": roll_center_height_front_m: expected a roll centre below the CG height");
  EXPECT_EQ(msg(with("antiroll_rear_Nm_per_rad", -5)), f + ": antiroll_rear_Nm_per_rad: expected a number >= 0, got -5");
  EXPECT_EQ(msg(with("unsprung_mass_front_kg", 500)), f + ": unsprung_mass_front_kg: expected unsprung masses well below the total mass");
  EXPECT_EQ(msg(with("cg_height_m", 574.869)), f + ": cg_height_m: expected a CG height below 3 m");
  // A vehicle file that is not an object.
  EXPECT_EQ(input_error([&] { parse_vehicle(Json::array(), f); }), f + ": (top level): expected an object, got an array");
}

}  // namespace
}  // namespace griplab
