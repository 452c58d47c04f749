// Peak-aware ABS: regulates each wheel at the slip of peak braking force
// given by the friction belief (L. R. Ray, "ABS systems that know the peak
// traction force", white paper and ASME IMECE 1995), with the peak force as
// feed-forward and feedback on wheel speed.
//
// Wheel spin dynamics (wheel frame, Fx < 0 braking, T_b >= 0):
//   I domega/dt = -R Fx - T_b
// Target |kappa| s* = abs_target_slip_fraction * kappa_peak; target wheel speed
//   omega* = v_wx (1 - s*) / R_e
// with v_wx the wheel centre's speed along the wheel heading, from the EKBF's
// vx, vy, r and the steer angle, and R_e the effective rolling radius the
// ControlStack calibrates while the wheel rolls freely (R_e = v_wx / omega,
// low-passed; the loaded radius R of VehicleParams until then). Brake torque law:
//   T_b = R F_peak + I (1 - s*) a_dec / R           (feed-forward: holds the wheel at
//                                                    omega* while the car decelerates at a_dec)
//       + I K (omega - omega*) + I Ki integral(omega - omega*) dt
// and pressure P = T_b / brake_gain[axle], in [0, max_pressure]. At the
// target slip with a_dec = 0 and a zero integral, P = R F_peak / brake_gain
// exactly. The integral (which absorbs pad-friction and peak-force errors) is
// clamped to +-abs_integral_limit R F_peak and runs only while the law lowers
// the pressure below the demand (conditional integration: no wind-up while the
// driver brakes gently). Units SI.
#pragma once

#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"
#include "controllers/controller.hpp"

namespace griplab {

class PeakAwareAbs {
 public:
  struct WheelState {
    double integral = 0.0;  // N m
    bool limiting = false;  // the law held the pressure below the demand in the last step
  };
  struct State {
    PerWheel<WheelState> wheel{};
  };
  // One wheel's inputs.
  struct WheelInput {
    double v_wx = 0.0;        // wheel centre speed along the wheel heading, m/s
    double omega = 0.0;       // measured wheel speed, rad/s
    double fx_peak = 0.0;     // belief: peak |Fx| at the current load, N
    double kappa_peak = 0.0;  // belief: |kappa| of the peak
    double a_dec = 0.0;       // vehicle deceleration (>= 0), m/s^2
    double demand = 0.0;      // pressure demand, Pa
    double dt = 0.0;          // s
    double rolling_radius = 0.0;  // effective rolling radius for the target speed, m (<= 0: wheel_radius)
  };
  PeakAwareAbs(const VehicleParams& v, const ControllerParams& p);

  // The law's pressure (before min with the demand) and the state update.
  double step(int wheel, const WheelInput& in, WheelState* ws) const;
  // Feed-forward brake torque, N m.
  double feedforward_torque(const WheelInput& in) const;
  double target_omega(const WheelInput& in) const;
  // Sets the integral so that the law, without its own history, would command
  // p_applied now (bumpless hand-over from the baseline law).
  void align(int wheel, const WheelInput& in, double p_applied, WheelState* ws) const;

 private:
  double torque_without_integral(const WheelInput& in) const;
  double radius_;
  double inertia_;
  PerAxle<double> gain_;
  double max_pressure_;
  ControllerParams p_;
};

}  // namespace griplab
