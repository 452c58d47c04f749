// Baseline ABS: production-style rule logic on wheel speeds and brake
// pressures only (Bosch Automotive Handbook, "Antilock braking system",
// control cycle on high and low friction; Burckhardt, "Fahrwerktechnik:
// Radschlupf-Regelsysteme", 1993; Kiencke & Nielsen, "Automotive Control
// Systems", 2nd ed. 2005, ch. 8).
//
// Signals, per wheel w: circumferential speed v_w = R omega_w (m/s) and
// acceleration a_w = R d(omega_w)/dt (m/s^2, first-order filtered); a vehicle
// reference speed v_ref built from the wheel speeds (ReferenceSpeed); slip
// speed s_w = v_ref - v_w.
//
// The cycle (phase numbers of the handbook's figure in brackets):
//   inactive  --a_w < -a-->            hold   [2]   (or dump at once if s_w > lambda_1 v_ref + dv0)
//   hold      --s_w > slip threshold--> dump   [3]
//   dump      --a_w > -a, or abs_dump_fraction of the pulse's starting level released-->
//                                      hold   [4]   (a dump lasts at least abs_dump_pulse; after
//                                                  abs_hold_time the hold dumps again while the wheel
//                                                  slips or still decelerates beyond -a: low friction)
//   hold      --a_w > +A-->            build  [5]   (high friction: the wheel re-accelerates strongly)
//             --a_w > +a-->            hold   [6]
//   hold [6]  --a_w < +a-->            slow (stepped) build [7], fast up to rebuild_fraction of the
//                                      lock-pressure estimate (the mean of the last dump's start
//                                      and end levels), then at abs_slow_build_rate times that
//                                      pressure per second; fast throughout while no dump has
//                                      measured a lock pressure (the onset hold at -a is the
//                                      wheel's reply to the pedal ramp, not a lock)
//   slow build --a_w < -a or slip-->   hold/dump: the next cycle [8]
// Pressure commands are rates integrated into a command level (Pa) that the
// plant's modulator follows (first-order lag with build/dump rate limits);
// the command never exceeds the wheel's demand.
//
// Where the numbers come from: the handbook (and Burckhardt) give the
// structure and the order of the thresholds, not values for a vehicle. -a
// must exceed the largest vehicle deceleration (mu_peak g, 12 m/s^2 for the
// default tire on dry), +a << +A, lambda_1 below the tire's slip of peak on
// dry (0.16 for the default tire; 0.13 wet, 0.08 snow, 0.05 ice) where the
// curve is flat; ECE R13-H, Annex 6, asks an adhesion utilisation of at least
// 0.75. The defaults and their measured sensitivity: README "Baseline ABS".
//
// Axle logic (applied by the ControlStack to every ABS mode): select-low on
// the rear axle (both rear wheels get the lower ABS limit: lateral stability)
// and the yaw-moment build-up delay on the front axle (GMA: on split friction,
// detected as one front's ABS limit below yaw_moment_split_ratio times the
// other front's pressure, the high-friction front wheel's pressure may exceed
// the low wheel's by an allowance that grows at a limited rate, so the driver
// can counter-steer). In the ControlStack the allowance and its rate are a
// yaw moment over the vehicle's N m/Pa (front_yaw_moment_per_pa), the rate
// falling as (v0 / v)^2 above yaw_moment_delay_reference_speed.
#pragma once

#include <limits>

#include "common/frames.hpp"
#include "common/wheel.hpp"
#include "controllers/controller.hpp"

namespace griplab {

enum AbsPhase : int {
  kAbsInactive = 0,
  kAbsHoldDecel = 1,      // [2] -a crossed: hold
  kAbsDump = 2,           // [3] slip threshold crossed: dump
  kAbsHoldAfterDump = 3,  // [4] hold while the wheel recovers
  kAbsHoldAccel = 4,      // [6] +a crossed: hold
  kAbsFastBuild = 5,      // [5] +A crossed: build fast
  kAbsSlowBuild = 6,      // [7] stepped build
};

// Wheel circumferential speeds and filtered accelerations from the wheel-speed
// sensors. A channel without a fresh sample keeps its last value, except when
// it has lost its signal (below): then its speed and acceleration are a
// substitute wheel's.
//
// Signal loss (wheel_signal_timeout_s, Bosch Automotive Handbook, "ABS":
// a failed wheel-speed signal is left out and the wheel is controlled with
// its axle partner's signal). Wheel w has lost its signal when
//   - its last accepted sample is older than the newest wheel's by more than
//     the timeout (one stale wheel while others report: not a lost CAN message
//     of all four, which keeps every last value as before), and
//   - its held reading does not slip against the fastest fresh wheel (by the
//     ABS slip threshold, lambda_1 v + dv0) while that wheel runs above
//     max(abs_min_speed, 10 m/s). A tooth-wheel sensor gives no edge within a sample
//     period when its wheel runs slowly (48 teeth at 200 Hz: below about
//     9 m/s), so a locking wheel falls silent too; it gets there only
//     through slipping readings, and its held low reading keeps the law
//     releasing it. A wheel that was rolling with the others cannot.
// "Fresh" is a changed reading (a frame may repeat the last value of a
// channel between its samples, with its valid bit set; the sensor noise
// makes two real samples differ).
// A valid reading of 0 is an open circuit, not a lock, when it comes within
// the timeout of the wheel's last fresh non-zero reading and that reading
// rolled with the fastest other wheel (same test): a wheel does not go from
// rolling to standing within one sample period without slipping readings in
// between (18 m/s in 5 ms is 3600 m/s^2, a locking wheel reaches some
// 600 m/s^2), and a tooth-wheel sensor reads 0 only after no edge for
// 2 pi / teeth / min speed (65 ms by default; this needs it above the
// timeout). Zeros are then rejected (the wheel falls silent, so it is lost
// after the timeout) until the first non-zero reading.
// The substitute is the same-axle wheel, if it has its signal, else the
// slowest wheel with a signal (select-low). The lost wheel rejoins with its
// first accepted sample: its speed restarts there, its filtered
// acceleration continues from the substitute's (no derivative over the gap).
// Without a lost wheel every output is what it was without this logic.
class WheelKinematics {
 public:
  struct State {
    PerWheel<double> omega{};   // last sample (the substitute's while lost), rad/s
    PerWheel<double> t_last{};  // time of the wheel's own last accepted sample, s
    PerWheel<double> accel{};   // filtered R domega/dt, m/s^2
    PerWheel<bool> seen{};
    PerWheel<int> follow{-1, -1, -1, -1};  // lost: the substitute wheel; -1: own signal
    PerWheel<double> raw{};         // last accepted reading as read, rad/s
    PerWheel<double> t_fresh{};     // when it last changed (a fresh sample), s
    PerWheel<bool> open_circuit{};  // zeros rejected until a non-zero reading
  };
  // The fastest fresh wheel must run above this for a silent or zero wheel
  // to count as lost. A wheel that rolls with it (>= 8.3 m/s) and goes
  // silent for the timeout must have dropped below about 1.5 m/s (48 teeth:
  // no edge in 30 ms) within about two sample periods: some 700 m/s^2, more
  // than the largest brake torque over the wheel's inertia gives (sedan:
  // about 600 m/s^2). At 5 m/s it does happen: in a fault-free baseline run
  // (80 km/h, dry, seed 1) a front wheel read 4.88 m/s with the others at
  // 5.04 m/s, dipped towards lock and gave no edge for 40 ms.
  static constexpr double kSignalLossMinSpeed = 10.0;  // m/s
  // The filter's time constant is filter_time above slow_speed and grows as
  // slow_speed / v below it (at most 4 times). signal_timeout <= 0: no
  // signal-loss logic.
  WheelKinematics(double wheel_radius, double filter_time, double slow_speed)
      : radius_(wheel_radius), tau_(filter_time), slow_speed_(slow_speed) {}
  // filter_time, slow_speed, signal timeout and the slip test from p.
  WheelKinematics(double wheel_radius, const ControllerParams& p)
      : radius_(wheel_radius),
        tau_(p.abs_accel_filter),
        slow_speed_(p.abs_accel_filter_speed),
        timeout_(p.wheel_signal_timeout),
        slip_fraction_(p.abs_slip_threshold),
        slip_offset_(p.abs_slip_offset),
        min_speed_(p.abs_min_speed) {}
  void step(const SensorFrame& s, State* st) const;
  double speed(const State& st, int w) const { return radius_ * st.omega[w]; }
  static bool lost(const State& st, int w) { return st.follow[w] >= 0; }

 private:
  // v_held is implausibly far from v_fast's wheel to be a slowing wheel.
  bool rolls_with(double v_held, double v_fast) const;
  double radius_;
  double tau_;
  double slow_speed_;
  double timeout_ = 0.0;
  double slip_fraction_ = 0.0;
  double slip_offset_ = 0.0;
  double min_speed_ = 0.0;
};

// v_ref(k) = clamp(max_w v_w, v_ref(k-1) - a_ext dt, v_ref(k-1) + a_up dt)
// (Burckhardt: the reference follows the fastest wheel, slew-limited; it
// extrapolates while every wheel runs below it), with the extrapolation
// a_ext = clamp(decel_cap, ref_decel_min, ref_decel_max): decel_cap is the
// deceleration the brake pressures can cause, sum_w gain_w p_w / (R m) +
// ref_decel_cap_margin (wheel speeds and pressures are what a baseline ECU
// has), ref_decel_max the most any car can do on a dry road (about 1.3 g).
// The car cannot decelerate faster than its brakes make it, so the
// extrapolated reference does not fall below the true speed by more than the
// cap's slack; a_up = ref_accel_max while braking. The reference starts at the
// first non-zero wheel speed (not at the zeros read before the first sample).
// decel_learnt (the low-passed slope while tracking, and the slope between the
// re-acceleration peaks of the fastest wheel during ABS cycles) is kept for
// diagnostics and no longer sets the extrapolation; at each recovery peak v_ref
// is still pulled down to at most (1 + ref_peak_slip) times that wheel's speed.
class ReferenceSpeed {
 public:
  struct State {
    double v_ref = 0.0;         // m/s
    double decel_learnt = 0.0;  // m/s^2, >= 0
    double decel_cap = 1e9;     // m/s^2
    double vmax_prev = 0.0;     // fastest wheel in the last step, m/s
    double vmax_rate = 0.0;     // its filtered rate, m/s^2
    bool rising = false;        // it re-accelerates (an ABS cycle's recovery)
    double t_rising = 0.0;      // how long its rate has been above ref_peak_rise, s
    bool has_peak = false;
    double t = 0.0, t_peak = 0.0, v_peak = 0.0;  // the last recovery peak
    bool extrapolating = false;
    bool initialized = false;
  };
  explicit ReferenceSpeed(const ControllerParams& p) : p_(p) {}
  // in_cycle: some wheel is in an ABS cycle. decel_cap: the largest vehicle
  // deceleration the brakes can cause now (sum of brake torques from the
  // pressures over R m, plus a margin), m/s^2: the reference never falls
  // faster, so wheels that sink together on ice still show their slip.
  void step(const PerWheel<double>& v_wheel, bool braking, bool in_cycle, double decel_cap, double dt,
            State* st) const;
  double extrapolation_decel(const State& st) const;
  double rise_limit(bool braking) const;

 private:
  ControllerParams p_;
};

class BaselineAbs {
 public:
  struct WheelState {
    int phase = kAbsInactive;
    double p_cmd = 0.0;        // ABS pressure level, Pa
    double t_phase = 0.0;      // time in the phase, s
    double p_last_dump = 0.0;  // lock-pressure estimate: mean of the last dump's start and end, Pa
    double p_dump_start = 0.0; // level at the start of the current/last dump, Pa
    double t_at_demand = 0.0;  // time spent at the demand in slow build, s
    double p_pulse_start = 0.0;// level at the start of the current dump pulse, Pa
    bool lock_known = false;   // p_last_dump comes from a dump (else the re-build is fast)
  };
  struct State {
    PerWheel<WheelState> wheel{};
  };
  struct Input {
    PerWheel<double> v_wheel{};   // R omega, m/s
    PerWheel<double> accel{};     // R domega/dt, m/s^2
    double v_ref = 0.0;           // m/s
    PerWheel<double> demand{};    // pressure demand (driver + ESC), Pa
    PerWheel<double> p_actual{};  // measured (or modelled) wheel pressure, Pa
    double dt = 0.0;
    // WheelKinematics::State::follow: a wheel that lost its signal takes the
    // substitute wheel's cycle state (its command follows that wheel's).
    PerWheel<int> follow{-1, -1, -1, -1};
  };
  explicit BaselineAbs(const ControllerParams& p) : p_(p) {}

  // Advances every wheel's cycle; the wheel's limit is state.wheel[w].p_cmd
  // while active(state.wheel[w]).
  void step(const Input& in, State* st) const;
  static bool active(const WheelState& ws) { return ws.phase != kAbsInactive; }
  // Output pressure of wheel w: min(demand, p_cmd) while active, else demand.
  static double output(const WheelState& ws, double demand);
  // Bumpless hand-over: another law controls the wheel at p_applied.
  void track(double p_applied, bool limiting, WheelState* ws) const;
  bool slipping(double v_ref, double v_wheel) const;

 private:
  void step_wheel(const Input& in, int w, WheelState* ws) const;
  ControllerParams p_;
};

// Front-axle yaw-moment build-up delay and rear select-low, on the pressures
// after the per-wheel ABS law. `limited[w]`: the ABS law lowers wheel w to
// `limit[w]`.
class AxleLogic {
 public:
  struct State {
    bool front_split = false;
    double allowance = 0.0;  // Pa
  };
  // `moment_per_pa`: the yaw moment of a unit front left-right pressure
  // difference, N m/Pa (front_yaw_moment_per_pa). When it and
  // yaw_moment_delay_moment_rate are positive, the build-up delay is the yaw
  // moment's (yaw_moment_delay_moment_rate / _initial over moment_per_pa);
  // otherwise the pressure keys are used as they are.
  explicit AxleLogic(const ControllerParams& p, double moment_per_pa = 0.0);
  // `yaw_rate`: the measured yaw rate, rad/s (NaN: unknown, the yaw-rate
  // gate of the build-up delay does not act). `speed`: the reference speed,
  // m/s (NaN: the build-up rate is not scaled with speed).
  void apply(const PerWheel<bool>& limited, const PerWheel<double>& limit, double dt, PerWheel<double>* pressure,
             State* st, double yaw_rate = std::numeric_limits<double>::quiet_NaN(),
             double speed = std::numeric_limits<double>::quiet_NaN()) const;
  // The build-up rate at `speed`, Pa/s: the reference rate times
  // min(1, v_0 / speed)^2 (unscaled when speed is NaN or v_0 is 0).
  double build_up_rate(double speed) const;
  double initial_allowance() const { return initial_; }

 private:
  ControllerParams p_;
  double rate_;     // Pa/s at the reference speed
  double initial_;  // Pa
};

// The yaw moment of a unit front left-right brake-pressure difference:
// brake_gain[front] / wheel_radius * track[front] / 2, N m/Pa (0 if any is
// not positive).
double front_yaw_moment_per_pa(const VehicleParams& v);

}  // namespace griplab
