// Vehicle parameters (SPEC "The vehicle file"), loaded and validated once.
//
// Required keys (unit-suffixed, converted to SI on load): mass_kg,
// yaw_inertia_kgm2, roll_inertia_kgm2, pitch_inertia_kgm2, cg_to_front_axle_m,
// cg_to_rear_axle_m, cg_height_m, track_front_m, track_rear_m, wheel_radius_m,
// wheel_inertia_kgm2, tire (a .tir path relative to the vehicle file).
// Every other key is optional; its default (derived from the required ones)
// is documented next to the field and in the README.
#pragma once

#include <string>

#include "common/json_io.hpp"
#include "common/wheel.hpp"

namespace griplab {

enum class DrivenAxle { kFront, kRear, kAll };

struct VehicleParams {
  std::string source;     // the file it came from
  std::string tire_file;  // absolute path of the .tir

  // --- required ---
  double mass = 0.0;            // total mass, kg
  double yaw_inertia = 0.0;     // Izz, kg m^2
  double roll_inertia = 0.0;    // Ixx of the sprung mass about its CG, kg m^2
  double pitch_inertia = 0.0;   // Iyy, kg m^2
  double a = 0.0;               // CG to front axle, m
  double b = 0.0;               // CG to rear axle, m
  double cg_height = 0.0;       // m
  PerAxle<double> track{};      // m
  double wheel_radius = 0.0;    // loaded radius for kinematics, m
  double wheel_inertia = 0.0;   // spin inertia of one wheel (with its brake disc and axle share), kg m^2

  // --- optional (defaults in brackets) ---
  PerAxle<double> unsprung_mass{};     // per corner, kg [0.045 m each]
  PerAxle<double> spring{};            // wheel-rate of one corner, N/m [ride 1.3 Hz front, 1.5 Hz rear]
  PerAxle<double> damper{};            // N s/m [damping ratio 0.35 of the corner]
  PerAxle<double> antiroll{};          // anti-roll bar, N m/rad of body roll [front 0.8, rear 0.3 of the springs' roll stiffness]
  PerAxle<double> roll_center_height{};// m [0.05 front, 0.10 rear]
  double suspension_travel = 0.08;     // m to the bump/rebound stops [0.08]
  double bump_stop_stiffness = 0.0;    // N/m [10 x front spring]
  double tire_vertical_stiffness = 0.0;// N/m [.tir VERTICAL_STIFFNESS, else 200000]
  double tire_vertical_damping = 0.0;  // N s/m [.tir VERTICAL_DAMPING, else 500]
  PerAxle<double> brake_gain{};        // brake torque per wheel pressure at nominal pad friction, N m/Pa
                                       // [total 1.4 m g R per 100 bar, split brake_split_front]
  double brake_split_front = 0.68;     // front share of brake torque [0.68]
  double pad_friction_speed_slope = -0.003;  // relative pad-friction change per m/s above 10 m/s (plant only) [-0.003]
  double max_pressure = 200e5;         // Pa [200 bar]
  double brake_lag = 0.010;            // s, first-order hydraulic lag [0.010]
  double brake_build_rate = 1500e5;    // Pa/s, modulator build rate limit [1500 bar/s]
  double brake_dump_rate = 2500e5;     // Pa/s, modulator dump rate limit [2500 bar/s]
  double steering_ratio = 16.0;        // steering-wheel angle per road-wheel angle [16]
  double ackermann = 1.0;              // 1 = full Ackermann geometry, 0 = parallel steer [1]
  PerAxle<double> roll_steer{};        // road-wheel steer per body roll angle, rad/rad [front -0.05, rear 0.02]
  PerAxle<double> compliance_steer{};  // road-wheel steer per axle lateral force, rad/N [front -1e-6, rear 3e-7]
  DrivenAxle driven = DrivenAxle::kRear;  // [rear]
  double max_drive_torque = 0.0;       // N m at the driven wheels in total [0.6 m g R]
  double engine_lag = 0.08;            // s [0.08]
  double drag_area = 0.65;             // Cd A, m^2 [0.65]
  double air_density = 1.2;            // kg/m^3 [1.2]
  double rolling_resistance = 0.010;   // coefficient [0.010]
  double tierod_cz = 0.02;             // tie-rod force per normal load [0.02]
  double tierod_cy = 0.08;             // per lateral force [0.08]
  double tierod_cm = 7.0;              // per aligning moment, 1/m [7.0]
  double imu_x = 0.0, imu_y = 0.0, imu_z = 0.0;  // IMU position from the CG, m [0, 0, 0]
  double width = 0.0;                  // overall width, m [track_front + 0.25]

  double wheelbase() const { return a + b; }
  double sprung_mass() const { return mass - 2.0 * (unsprung_mass[0] + unsprung_mass[1]); }
  // Static normal load of one wheel of the axle (flat road, at rest).
  double static_fz(int axle) const;
  // Position of a wheel's contact centre from the CG in the vehicle frame, m.
  double wheel_x(int wheel) const { return axle_of(wheel) == kFront ? a : -b; }
  double wheel_y(int wheel) const { return side_sign(wheel) * 0.5 * track[axle_of(wheel)]; }
};

// Parses a vehicle JSON object (already loaded, possibly with overrides
// applied) that came from `file`. Tire vertical defaults are filled from the
// .tir by the caller when it has it (see apply_tire_defaults). `key_path` is
// where the object sits inside `file` ("vehicle" for a scenario's inline
// vehicle; "" for a vehicle file), so that messages name "vehicle.mass_kg".
VehicleParams parse_vehicle(const Json& j, const std::string& file, const std::string& key_path = "");
VehicleParams load_vehicle_file(const std::string& path);

// Fills the tire-dependent defaults that the vehicle file left unset.
void apply_tire_defaults(VehicleParams& v, double vertical_stiffness, double vertical_damping);

}  // namespace griplab
