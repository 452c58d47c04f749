// Wheel and axle indexing. Wheels are ordered fl, fr, rl, rr; axles f, r.
// Vehicle frame (ISO 8855): x forward, y left, z up; left wheels sit at +y.
#pragma once

#include <array>
#include <string_view>

namespace griplab {

enum Wheel : int { kFL = 0, kFR = 1, kRL = 2, kRR = 3 };
enum Axle : int { kFront = 0, kRear = 1 };

inline constexpr int kNumWheels = 4;
inline constexpr int kNumAxles = 2;

inline constexpr std::array<std::string_view, kNumWheels> kWheelNames{"fl", "fr", "rl", "rr"};
inline constexpr std::array<std::string_view, kNumAxles> kAxleNames{"f", "r"};

inline constexpr int axle_of(int wheel) { return wheel / 2; }
inline constexpr bool is_left(int wheel) { return wheel % 2 == 0; }
// +1 for a left wheel, -1 for a right wheel: the sign of its y coordinate.
inline constexpr double side_sign(int wheel) { return is_left(wheel) ? 1.0 : -1.0; }
inline constexpr int wheel_of(int axle, bool left) { return 2 * axle + (left ? 0 : 1); }

template <class T>
using PerWheel = std::array<T, kNumWheels>;
template <class T>
using PerAxle = std::array<T, kNumAxles>;

}  // namespace griplab
