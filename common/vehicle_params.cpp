#include "common/vehicle_params.hpp"

#include <cmath>

#include "common/error.hpp"
#include "common/units.hpp"

namespace griplab {

double VehicleParams::static_fz(int axle) const {
  const double L = wheelbase();
  return 0.5 * mass * kGravity * (axle == kFront ? b / L : a / L);
}

VehicleParams parse_vehicle(const Json& j, const std::string& file, const std::string& key_path) {
  JsonObject o(j, file, key_path);
  VehicleParams v;
  v.source = file;
  v.mass = o.positive("mass_kg");
  v.yaw_inertia = o.positive("yaw_inertia_kgm2");
  v.roll_inertia = o.positive("roll_inertia_kgm2");
  v.pitch_inertia = o.positive("pitch_inertia_kgm2");
  v.a = o.positive("cg_to_front_axle_m");
  v.b = o.positive("cg_to_rear_axle_m");
  v.cg_height = o.positive("cg_height_m");
  v.track[kFront] = o.positive("track_front_m");
  v.track[kRear] = o.positive("track_rear_m");
  v.wheel_radius = o.positive("wheel_radius_m");
  v.wheel_inertia = o.positive("wheel_inertia_kgm2");
  v.tire_file = resolve_path(file, o.string("tire"));

  o.string_or("name", "");
  o.string_or("source", "");  // free-text provenance
  if (o.has("wheelbase_m")) {
    double L = o.positive("wheelbase_m");
    if (std::abs(L - v.wheelbase()) > 1e-3)
      o.fail("wheelbase_m", "expected cg_to_front_axle_m + cg_to_rear_axle_m = " + std::to_string(v.wheelbase()) + ", got " + std::to_string(L));
  }
  const double m = v.mass, g = kGravity, L = v.wheelbase();
  // Sanity bounds that catch unit mistakes (grams for kilograms, mm for m).
  if (m < 50 || m > 60000) o.fail("mass_kg", "expected a vehicle mass between 50 and 60000 kg");
  if (v.cg_height > 3.0) o.fail("cg_height_m", "expected a CG height below 3 m");
  if (v.wheel_radius > 1.5) o.fail("wheel_radius_m", "expected a wheel radius below 1.5 m");
  if (L > 20.0) o.fail("cg_to_front_axle_m", "expected a wheelbase below 20 m");

  const double mu_default = 0.045 * m;
  v.unsprung_mass[kFront] = o.positive_or("unsprung_mass_front_kg", mu_default);
  v.unsprung_mass[kRear] = o.positive_or("unsprung_mass_rear_kg", mu_default);
  if (v.sprung_mass() <= 0.1 * m) o.fail("unsprung_mass_front_kg", "expected unsprung masses well below the total mass");
  const double ms = v.sprung_mass();
  const double corner_f = 0.5 * ms * v.b / L, corner_r = 0.5 * ms * v.a / L;
  auto ride = [](double mass, double hz) { return mass * std::pow(2.0 * kPi * hz, 2); };
  v.spring[kFront] = o.positive_or("spring_front_N_per_m", ride(corner_f, 1.3));
  v.spring[kRear] = o.positive_or("spring_rear_N_per_m", ride(corner_r, 1.5));
  v.damper[kFront] = o.positive_or("damper_front_Ns_per_m", 2.0 * 0.35 * std::sqrt(v.spring[kFront] * corner_f));
  v.damper[kRear] = o.positive_or("damper_rear_Ns_per_m", 2.0 * 0.35 * std::sqrt(v.spring[kRear] * corner_r));
  const double kroll_f = 0.5 * v.spring[kFront] * v.track[kFront] * v.track[kFront];
  const double kroll_r = 0.5 * v.spring[kRear] * v.track[kRear] * v.track[kRear];
  v.antiroll[kFront] = o.nonnegative_or("antiroll_front_Nm_per_rad", 0.8 * kroll_f);
  v.antiroll[kRear] = o.nonnegative_or("antiroll_rear_Nm_per_rad", 0.3 * kroll_r);
  v.roll_center_height[kFront] = o.nonnegative_or("roll_center_height_front_m", 0.05);
  v.roll_center_height[kRear] = o.nonnegative_or("roll_center_height_rear_m", 0.10);
  for (int ax = 0; ax < 2; ++ax)
    if (v.roll_center_height[ax] >= v.cg_height)
      o.fail(ax == kFront ? "roll_center_height_front_m" : "roll_center_height_rear_m", "expected a roll centre below the CG height");
  v.suspension_travel = o.positive_or("suspension_travel_m", 0.08);
  v.bump_stop_stiffness = o.positive_or("bump_stop_stiffness_N_per_m", 10.0 * v.spring[kFront]);
  // 0 = not given: apply_tire_defaults fills it from the .tir.
  o.accept("tire_vertical_stiffness_N_per_m");
  o.accept("tire_vertical_damping_Ns_per_m");
  v.tire_vertical_stiffness = o.has("tire_vertical_stiffness_N_per_m") ? o.positive("tire_vertical_stiffness_N_per_m") : 0.0;
  v.tire_vertical_damping = o.has("tire_vertical_damping_Ns_per_m") ? o.positive("tire_vertical_damping_Ns_per_m") : 0.0;

  v.brake_split_front = o.number_or("brake_split_front", 0.68);
  if (!(v.brake_split_front > 0.0 && v.brake_split_front < 1.0)) o.fail("brake_split_front", "expected a number between 0 and 1");
  const double total_gain = 1.4 * m * g * v.wheel_radius / bar_to_pa(100.0);  // N m / Pa over four wheels
  v.brake_gain[kFront] = o.positive_or("brake_gain_front_Nm_per_bar", bar_to_pa(0.5 * v.brake_split_front * total_gain)) / bar_to_pa(1.0);
  v.brake_gain[kRear] = o.positive_or("brake_gain_rear_Nm_per_bar", bar_to_pa(0.5 * (1.0 - v.brake_split_front) * total_gain)) / bar_to_pa(1.0);
  v.pad_friction_speed_slope = o.number_or("pad_friction_speed_slope_per_mps", -0.003);
  if (std::abs(v.pad_friction_speed_slope) > 0.05) o.fail("pad_friction_speed_slope_per_mps", "expected a magnitude below 0.05 per m/s");
  v.max_pressure = bar_to_pa(o.positive_or("max_pressure_bar", 200.0));
  v.brake_lag = o.positive_or("brake_lag_s", 0.010);
  v.brake_build_rate = bar_to_pa(o.positive_or("brake_build_rate_bar_per_s", 1500.0));
  v.brake_dump_rate = bar_to_pa(o.positive_or("brake_dump_rate_bar_per_s", 2500.0));

  v.steering_ratio = o.positive_or("steering_ratio", 16.0);
  v.ackermann = o.number_or("ackermann", 1.0);
  if (v.ackermann < 0.0 || v.ackermann > 1.5) o.fail("ackermann", "expected a number between 0 and 1.5");
  v.roll_steer[kFront] = o.number_or("roll_steer_front", -0.05);
  v.roll_steer[kRear] = o.number_or("roll_steer_rear", 0.02);
  v.compliance_steer[kFront] = o.number_or("compliance_steer_front_rad_per_N", -1.0e-6);
  v.compliance_steer[kRear] = o.number_or("compliance_steer_rear_rad_per_N", 3.0e-7);

  const std::string driven = o.string_or("driven_axle", "rear");
  if (driven == "rear") v.driven = DrivenAxle::kRear;
  else if (driven == "front") v.driven = DrivenAxle::kFront;
  else if (driven == "all") v.driven = DrivenAxle::kAll;
  else o.fail("driven_axle", "expected one of front, rear, all, got '" + driven + "'");
  v.max_drive_torque = o.positive_or("max_drive_torque_Nm", 0.6 * m * g * v.wheel_radius);
  v.engine_lag = o.positive_or("engine_lag_s", 0.08);
  v.drag_area = o.nonnegative_or("drag_area_m2", 0.65);
  v.air_density = o.positive_or("air_density_kg_per_m3", 1.2);
  v.rolling_resistance = o.nonnegative_or("rolling_resistance", 0.010);
  v.tierod_cz = o.number_or("tierod_cz", 0.02);
  v.tierod_cy = o.number_or("tierod_cy", 0.08);
  v.tierod_cm = o.number_or("tierod_cm_per_m", 7.0);
  v.imu_x = o.number_or("imu_x_m", 0.0);
  v.imu_y = o.number_or("imu_y_m", 0.0);
  v.imu_z = o.number_or("imu_z_m", 0.0);
  v.width = o.positive_or("width_m", v.track[kFront] + 0.25);
  o.finish();
  return v;
}

VehicleParams load_vehicle_file(const std::string& path) { return parse_vehicle(load_json_file(path), path); }

void apply_tire_defaults(VehicleParams& v, double vertical_stiffness, double vertical_damping) {
  if (v.tire_vertical_stiffness <= 0.0) v.tire_vertical_stiffness = vertical_stiffness > 0.0 ? vertical_stiffness : 200000.0;
  if (v.tire_vertical_damping <= 0.0) v.tire_vertical_damping = vertical_damping > 0.0 ? vertical_damping : 500.0;
}

}  // namespace griplab
