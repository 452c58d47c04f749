// Units and physical constants. Everything inside GripLab is SI
// (m, s, kg, N, N m, rad, rad/s, Pa); these helpers convert at the file and
// screen boundary only.
#pragma once

namespace griplab {

inline constexpr double kGravity = 9.81;  // m/s^2, the value of the reference numbers
inline constexpr double kPi = 3.14159265358979323846;

inline constexpr double kph_to_mps(double v) { return v / 3.6; }
inline constexpr double mps_to_kph(double v) { return v * 3.6; }
inline constexpr double deg_to_rad(double a) { return a * kPi / 180.0; }
inline constexpr double rad_to_deg(double a) { return a * 180.0 / kPi; }
inline constexpr double bar_to_pa(double p) { return p * 1.0e5; }
inline constexpr double pa_to_bar(double p) { return p * 1.0e-5; }

}  // namespace griplab
