// Delayed wheel-speed samples: a wheel's speed now, predicted from its
// newest sample and the brake torque applied since (a Smith predictor, as in
// brake control over a CAN bus with a known message age).
//
// Wheel spin (wheel frame, T_b >= 0 the brake torque, D = -R Fx the tire's
// torque on the wheel, > 0 braking):
//   J domega/dt = D - T_b
// so from the newest sample (omega_n at its measurement time t_n, the
// message's time stamp SensorFrame::sample_t) the speed at t is
//   omega(t) = omega_n + (1/J) int_{t_n}^{t} (D - T_b(tau)) dtau.
// T_b(tau) is known (the controller's own history of the measured, or
// modelled, wheel pressures times brake_gain); D is estimated at the samples'
// times by a disturbance observer on the sample stream, with the brake
// torque of the same interval (not the torque of the frame that brought the
// sample: that would put the delay back into D):
//   D_k = J (omega_k - omega_{k-1}) / (t_k - t_{k-1}) + mean T_b over [t_{k-1}, t_k],
//   D^ += h / (tau_D + h) (D_k - D^),  h = t_k - t_{k-1},
// and held over the prediction (the tire torque near the peak changes little
// with slip; it is the brake torque the controller changes, and that part of
// the prediction is exact). A brake-gain error (pad friction) is taken into
// D^ at the brake torque of the samples; it cancels while the brake torque
// is steady, and scales only the change of the brake torque over the delay.
//
// Which samples are stale: a message whose stamp is before the frame that
// brought it (the estimator's TireForceEstimate::stale, from the same
// stamps); the flag holds until the channel's next fresh message. Only a
// stale wheel is predicted; a fresh or unstamped sample is used as it is, so
// runs without a delay are unchanged. A delivered sample older than the
// newest one already received (the first samples of a delay that sets in)
// brings no new information: the prediction runs from the newest.
//
// Fixed storage (a ring of kHistory control steps); no allocation, no I/O.
#pragma once

#include <array>
#include <limits>

#include "common/frames.hpp"
#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"

namespace griplab {

class WheelDelayPredictor {
 public:
  static constexpr int kHistory = 128;  // control steps of brake-torque history (0.64 s at 200 Hz)
  struct State {
    // Brake torque per wheel at the control steps (ring, newest at head).
    std::array<double, kHistory> t{};
    std::array<PerWheel<double>, kHistory> torque{};
    int head = -1;  // -1: empty
    int count = 0;
    PerWheel<double> last_stamp{kNaN, kNaN, kNaN, kNaN};  // stamp of the last message delivered
    PerWheel<bool> stale{};                                // ... it came stale
    PerWheel<double> newest_t{kNaN, kNaN, kNaN, kNaN};    // newest sample received: its time, s
    PerWheel<double> newest_omega{};                       // ... and its reading, rad/s
    PerWheel<double> tire_torque{};                        // D^, N m
    PerWheel<bool> have_torque{};                          // D^ has had a sample pair
  };
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  // filter_time: tau_D, s (>= 0).
  WheelDelayPredictor(const VehicleParams& v, double filter_time);

  // One control step at time t: records the brake torques applied now (N m,
  // per wheel), then takes the frame's wheel messages (their stamps and
  // readings) into the observer and the stale flags.
  void step(double t, const PerWheel<double>& brake_torque, const SensorFrame& s, State* st) const;

  // Wheel w's predicted speed at t (the time of the last step), or NaN when
  // the wheel is not stale, has no torque estimate yet, or its newest sample
  // is older than the history.
  double predict(int w, double t, const State& st) const;

  // Integral of wheel w's recorded brake torque over [a, b] (a <= b within
  // the history; piecewise linear between the steps, constant after the
  // newest), N m s; NaN when a is before the oldest step.
  static double torque_integral(int w, double a, double b, const State& st);

 private:
  double inertia_;
  double filter_time_;
};

}  // namespace griplab
