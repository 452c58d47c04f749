// The control stack: ABS, TCS and ESC arbitrated with the driver.
//
// Inputs are the common/ signal frames only (SensorFrame, TireForceEstimate,
// FrictionBelief, DriverCommand); the output is an Actuation: per-wheel brake
// pressure commands (Pa, in [0, max_pressure]) through the plant's modulator,
// the total drive torque at the driven axle (N m) and the steering-wheel angle
// passed through. Units SI, wheels fl, fr, rl, rr. Sign conventions are those
// of common/frames.hpp: slip ratio kappa < 0 when braking; the belief's
// kappa_peak is a positive magnitude.
//
// Modes (SPEC "The scenario file", key `controller`):
//   abs: off | baseline | peak_aware | oracle
//   tcs, esc: off | baseline | estimator_aware | oracle
// - baseline: wheel speeds (and brake pressures) only, production-style rules
//   (controllers/abs_baseline.hpp, tcs.hpp, esc.hpp).
// - peak_aware / estimator_aware: use the EKBF's TireForceEstimate and the
//   FrictionBelief; fall back to the baseline law while the belief is not
//   confident or the estimate is not valid and healthy.
// - oracle: the same law as peak_aware / estimator_aware, fed by the runner
//   with a belief and an estimate it builds from truth (true friction, the
//   plant tire's true optimal slip and peak force, true vx, vy). The
//   controller itself never sees a TruthFrame: for the oracle modes the runner
//   simply passes truth-derived frames in ControlInputs::oracle_estimate and
//   oracle_belief (see make_oracle_inputs), which are always valid and
//   confident, so the oracle never falls back.
//
// Arbitration, per wheel w (ControlStack::step):
//   demand_w = driver.brake_pressure + esc_w        (ESC only adds)
//   pressure_w = min(demand_w, abs_w(demand_w))     (ABS only lowers)
//   rear select-low and front yaw-moment build-up delay (abs_baseline.hpp)
//   pressure_w += tcs_w                             (TCS brake on a spinning driven wheel,
//                                                    only while the driver does not brake)
//   drive_torque = min(throttle * max_drive_torque, tcs torque limit), and 0
//   while ABS regulates.
// Every output is finite and clamped; step() allocates nothing.
#pragma once

#include <memory>
#include <string>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"

namespace griplab {

enum class AbsMode { kOff, kBaseline, kPeakAware, kOracle };
enum class TcsMode { kOff, kBaseline, kEstimatorAware, kOracle };
enum class EscMode { kOff, kBaseline, kEstimatorAware, kOracle };

// Name <-> mode. A bad name throws InputError listing the valid names;
// `where` is prefixed to the message (e.g. "scenario.json: controller.abs").
AbsMode parse_abs_mode(const std::string& name, const std::string& where = "");
TcsMode parse_tcs_mode(const std::string& name, const std::string& where = "");
EscMode parse_esc_mode(const std::string& name, const std::string& where = "");
const char* to_string(AbsMode m);
const char* to_string(TcsMode m);
const char* to_string(EscMode m);
inline bool is_oracle(AbsMode m) { return m == AbsMode::kOracle; }
inline bool is_oracle(TcsMode m) { return m == TcsMode::kOracle; }
inline bool is_oracle(EscMode m) { return m == EscMode::kOracle; }

// Every threshold and gain, with its default. JSON key in brackets (the
// scenario's "controller" object); README.md ("Controllers") says where each comes
// from.
struct ControllerParams {
  AbsMode abs = AbsMode::kOff;  // [abs]
  TcsMode tcs = TcsMode::kOff;  // [tcs]
  EscMode esc = EscMode::kOff;  // [esc]

  // --- baseline ABS (Bosch-style cycle: thresholds on the wheel's circumferential
  //     acceleration R*domega/dt and on slip against a reference speed) ---
  double abs_decel_threshold = 16.0;      // -a: wheel deceleration that stops the build, m/s^2 [abs_decel_threshold_mps2]
  double abs_accel_threshold = 10.0;      // +a: wheel re-acceleration that ends the dump/hold, m/s^2 [abs_accel_threshold_mps2]
  double abs_accel_high_threshold = 60.0; // +A: strong re-acceleration (high friction): rebuild fast, m/s^2 [abs_accel_high_threshold_mps2]
  double abs_slip_threshold = 0.12;       // lambda_1: slip (vs reference speed) that starts the dump [abs_slip_threshold]
  double abs_hold_slip = 0.03;            // slip needed besides -a for a hold (onset and low-speed oscillations) [abs_hold_slip]
  double abs_slip_offset = 0.5;           // speed dead band added to lambda_1 * v_ref, m/s [abs_slip_offset_mps]
  double abs_slow_build_rate = 2.0;       // stepped (slow) re-build rate per pressure of the last dump, 1/s [abs_slow_build_rate_per_s]
  double abs_slow_build_min_rate = 20e5;  // and at least, Pa/s [abs_slow_build_min_rate_bar_per_s]
  double abs_dump_pulse = 0.005;          // shortest dump, s [abs_dump_pulse_s]
  double abs_fast_build_rate = 1200e5;    // fast re-build after +A, Pa/s [abs_fast_build_rate_bar_per_s]
  double abs_dump_rate = 2500e5;          // dump rate, Pa/s [abs_dump_rate_bar_per_s]
  double abs_min_speed = 2.0;             // ABS off below this reference speed, m/s [abs_min_speed_mps]
  double wheel_signal_timeout = 0.03;     // a wheel without an accepted sample this much longer than the newest wheel has lost its signal (0: off), s [wheel_signal_timeout_s]
  double abs_accel_filter = 0.008;        // time constant of the wheel acceleration filter, s [abs_accel_filter_s]
  double abs_accel_filter_speed = 12.0;   // below this wheel speed the filter slows as 1/v (up to 4x), m/s [abs_accel_filter_speed_mps]
  double abs_hold_time = 0.008;           // shortest hold between two dump pulses, s [abs_hold_time_s]
  double abs_rebuild_fraction = 0.9;      // re-build quickly up to this fraction of the lock-pressure estimate, then slowly [abs_rebuild_fraction]
  double abs_exit_time = 0.3;             // ABS exits after this long at the driver's demand without a new cycle, s [abs_exit_time_s]
  double abs_dump_fraction = 0.3;         // one dump pulse releases at most this fraction of the level it starts from; the hold after it decides on the next pulse [abs_dump_fraction]
  // Reference speed: max of the wheel speeds, slew-limited.
  double ref_decel_max = 13.0;            // largest extrapolation deceleration, m/s^2 [ref_decel_max_mps2]
  double ref_decel_min = 0.5;             // smallest extrapolation deceleration, m/s^2 [ref_decel_min_mps2]
  double ref_decel_margin = -0.3;         // margin over the learnt vehicle deceleration, m/s^2 [ref_decel_margin_mps2]
  double ref_decel_cap_margin = 0.5;      // drag and rolling resistance the brake-torque cap leaves out, m/s^2 [ref_decel_cap_margin_mps2]
  double ref_decel_filter = 0.05;         // time constant of the learnt deceleration, s [ref_decel_filter_s]
  double ref_accel_max = 1.0;             // largest rise of the reference while braking, m/s^2 (a wheel overshooting the car after a dump must not lift it) [ref_accel_max_mps2]
  double ref_peak_rise = 5.0;             // re-acceleration of the fastest wheel that marks an ABS recovery, m/s^2 [ref_peak_rise_mps2]
  double ref_peak_rise_time = 0.02;       // ... sustained this long, s [ref_peak_rise_time_s]
  double ref_peak_interval = 0.03;        // shortest time between two recovery peaks used for the slope, s [ref_peak_interval_s]
  double ref_peak_slip = 0.03;            // slip a recovered wheel keeps at its peak [ref_peak_slip]
  // Axle logic (all ABS modes).
  bool rear_select_low = true;            // rear axle gets the lower of its two pressures [rear_select_low]
  // The two pressure keys are used as given only without the moment form
  // below (AxleLogic without a vehicle, or either key given without a moment key).
  double yaw_moment_delay_rate = 40e5;    // front left-right pressure difference may grow at most this fast on split friction, Pa/s [yaw_moment_delay_rate_bar_per_s]
  double yaw_moment_delay_initial = 10e5; // difference allowed at once, Pa [yaw_moment_delay_initial_bar]
  // Hand-back ramp (all ABS modes): when the ABS ends under the brake (the
  // peak-aware law below abs_peak_min_speed, the baseline and the oracle
  // below abs_min_speed), each wheel's pressure rises towards the demand at
  // the build-up delay's yaw-moment rate over the car's yaw moment per Pa of
  // all four wheels (front + rear), from the largest pressure the wheel had
  // recently (a peak hold that decays at that rate while the ABS runs),
  // instead of jumping to the demand in one step, on split friction (the
  // build-up delay's split test, yaw_moment_split_ratio, held for more than
  // half of the stop's ABS time; off a split the jump stays). There the
  // jump locked all four wheels at 1-3 m/s: the high side's sliding force
  // against the low side's yawed volvo_v40 at 15-24 deg/s with the tires'
  // lateral force gone (README "Split friction: the ABS hand-back ramp"). The
  // ramp lets the yaw moment grow no faster than the build-up delay does.
  bool abs_hand_back_ramp = true;         // [abs_hand_back_ramp]
  double yaw_moment_split_ratio = 0.5;    // split friction: one front's ABS limit below this fraction of the other's pressure [yaw_moment_split_ratio]
  // The build-up delay as a yaw moment (used by the ControlStack, which knows
  // the vehicle; 0: the two pressure keys above are used as they are). The
  // driver has to counter the brake-force yaw moment dM = dp k_b,f / R t_f / 2
  // (k_b,f the front brake gain, t_f the front track), not a pressure: the
  // same pressure difference gives 34.4 N m/bar on the default sedan and
  // 49.5 N m/bar on volvo_v40. The defaults are the former pressure defaults
  // (40 bar/s, 10 bar) times the default sedan's 3.43594888729092e-4 N m/Pa,
  // to the last digit: the sedan gets exactly 40 bar/s and 10 bar (a 0.03 %
  // change of the rate moved the uniform roads' baseline stops by up to 6 %,
  // brake_ice 341 -> 363 m, through the transient split detection while the
  // fronts cycle: chaotic, README).
  double yaw_moment_delay_moment_rate = 1374.379554916368;  // N m/s at the reference speed [yaw_moment_delay_moment_rate_Nm_per_s]
  double yaw_moment_delay_moment_initial = 343.594888729092; // N m [yaw_moment_delay_moment_initial_Nm]
  // Speed scaling of the build-up rate: rate * min(1, v_0 / v)^2, v the ABS
  // reference speed, v_0 this. Above v_0: the driver's yaw-rate loop steers
  // (L / v) per unit yaw-rate error, his preview grows with v and the
  // lateral drift is the integral of v psi, so the lateral excursion a given
  // moment ramp causes grows as v^2; the build-up rate that keeps it the
  // same falls as 1 / v^2. Below v_0 it is not raised: the yaw rate a moment
  // ramp causes before the driver reacts, dM/dt t^2 / (2 Iz), does not
  // depend on the speed (and a faster ramp at low speed moved the uniform
  // roads' baseline stops, brake_wet +14 %, through the transient split
  // detection). 0: no speed scaling. m/s [yaw_moment_delay_reference_speed_kph]
  double yaw_moment_delay_reference_speed = 100.0 / 3.6;
  // Yaw-rate gate of the build-up delay (all ABS modes; the gyro's yaw rate):
  // while the car yaws towards the high-friction front's side faster than
  // this, the allowed difference shrinks at yaw_moment_delay_rate instead of
  // growing (0: off, the allowance grows with time only). Off by default:
  // measured with 0.035 (the ESC's yaw-rate dead band, esc_yaw_deadband_radps),
  // volvo_v40 on split friction 0.79 / 1.84 / 0.81 m -> 0.48 / 0.52 / 0.50 m
  // (baseline / peak-aware / oracle, with the split scenario's driver), the
  // sedan's split stops +6 / +2 / +4 %, but it also acts on uniform roads (the
  // split test fires transiently while the fronts cycle, and a gyro bias reads
  // as yaw): with the baseline ABS on brake_dry, 4 seeds, the fault-free
  // estimator was unhealthy in 11.6 % of the samples (9.1 % without) and the
  // imu_bias_step and lost_samples faults left vx errors of 1.46 / 1.40 m/s
  // (SensorFaultClosedLoop.BaselineAbs). rad/s [yaw_moment_yaw_rate_gate_radps]
  double yaw_moment_yaw_rate_gate = 0.0;

  // --- peak-aware / oracle ABS (slip regulation at the belief's peak) ---
  double abs_target_slip_fraction = 0.95; // target |kappa| = fraction * kappa_peak [abs_target_slip_fraction]
  double abs_speed_gain = 60.0;           // wheel-speed feedback bandwidth K, 1/s: T += K*I*(omega - omega*) [abs_speed_gain_per_s]
  double abs_integral_gain = 600.0;       // integral feedback, 1/s^2 (torque per I per rad/s per s) [abs_integral_gain_per_s2]
  double abs_integral_limit = 0.5;        // integral torque at most this fraction of R*F_peak [abs_integral_limit]
  double abs_radius_filter = 0.2;         // effective rolling radius calibration (free rolling), time constant, s [abs_radius_filter_s]
  double abs_radius_min_speed = 5.0;      // calibrate above this speed, m/s [abs_radius_min_speed_mps]
  double abs_radius_max_throttle = 0.1;   // ... and below this throttle [abs_radius_max_throttle]
  // Plausibility of the estimator's speed against the wheel-speed reference:
  // the peak-aware law is used only while |vx_est - v_ref| <= offset + fraction v_ref
  // (a diverged estimate falls back to the baseline law, as production ECUs
  // cross-check their speed sources).
  double abs_plausibility_offset = 3.0;   // m/s [abs_plausibility_offset_mps]
  double abs_plausibility_fraction = 0.15;// [abs_plausibility_fraction]
  // The baseline law inside the peak-aware ABS (the wheels whose belief is
  // not confident) takes its slip against a reference no higher than the
  // estimate's speed: min(v_ref, max_w v_wx R / R_e,w), v_wx the wheels'
  // heading speeds from (vx, vy, r) of the estimate, R_e,w their calibrated
  // rolling radii (the wheel speeds' units: on volvo_v40 omega R reads 2.4 %
  // over the car rolling free), while the estimate is usable for the law
  // (plausible, healthy; not the oracle). When a released front overshoots the
  // car (its wheel-tire oscillation, omega R / v up to 1.16) the wheel-speed
  // reference follows it up and its extrapolation holds it 0.4-1.2 m/s above
  // the car; the baseline then dumps against a slip that is not there (the
  // long mode of braking in a turn). The reference is not raised where it
  // runs low (dry, every wheel slipping: the baseline's thresholds work
  // with that reference). The baseline ABS mode, which sees no estimate, is
  // unchanged. Off by default: braking in a turn gains 2.7 m over 12 seeds
  // (its long mode is gone), but on volvo_v40 split the yaw rate reaches
  // 10.6 deg/s on seed 1 of 8 (target 10) and the gyro saturation in a
  // turn, seed 1, misses its 15 % by 0.1 m (docs/controllers-journal.md,
  // "The baseline law's reference capped at the estimate's speed").
  bool abs_reference_estimate_cap = false;  // [abs_reference_estimate_cap]
  // Safety of the peak-aware law (not the oracle, whose slip and belief are
  // true). Below abs_peak_min_speed the estimated slip cannot place the wheel
  // on its curve (a speed error dv is a slip error dv / v: 0.2 m/s at 3 m/s
  // is 0.07, at or beyond the peak slip of every surface, 0.04-0.15): the
  // peak-aware ABS hands back to the driver (the demand passes, a wheel may
  // lock, as production ABS allows at a few m/s) while the wheel-speed
  // reference is below it.
  double abs_peak_min_speed = 3.0;        // m/s [abs_peak_min_speed_mps]
  // The vehicle's measured acceleration proves a minimum friction: the sum of
  // the belief's peak forces must explain m |(ax, ay)| (held: the largest
  // recent value, decaying at abs_accel_hold_decay), else the belief is
  // contradicted and every wheel runs the baseline law:
  //   sum_w fx_peak_w >= (1 - abs_belief_margin) m a_hold.
  double abs_belief_margin = 0.3;         // [abs_belief_margin]
  double abs_accel_hold_decay = 20.0;     // m/s^2 per s: forgets 1 g in 0.5 s, about the time the belief takes to follow a new surface [abs_accel_hold_decay_mps3]
  // ... and from above: the wheels the peak-aware law holds below their
  // demand regulate at their believed peaks and the others only add braking
  // force, so m |(ax, ay)| must reach the sum of those wheels' fx_peak; when
  // m |a| < (1 - abs_belief_upper_margin) sum_regulated fx_peak the belief is
  // too high (a friction drop it has not followed yet, a stale wheel) and
  // every wheel runs the baseline law, all at once (0: off). Off by default:
  // 0.3 takes the friction jump's lateral deviation from 0.53 to 0.11 m, but
  // braking in a turn with the gyro saturated, seed 2, then does not stop
  // within 8 s (the belief collapses at low speed afterwards, as before).
  double abs_belief_upper_margin = 0.0;   // [abs_belief_upper_margin]
  // Lower-bound take-over (peak-aware only; the oracle's belief is always
  // confident). While a wheel's belief is not confident but its 90 % lower
  // bound is established, mu_lo >= abs_lower_bound_ratio * mu_mean, the
  // peak-aware law runs on the peaks of mu_lo's curve instead of the
  // baseline law cycling: feed-forward F_peak(mu_lo) = (mu_lo / mu_mean)
  // fx_peak and target slip from kappa_peak(mu_lo) <= (mu_lo / mu_mean)
  // kappa_peak (the belief reports the peaks of mu_mean when it is not
  // confident). Why it is safe: the road is below mu_lo with only 5 %
  // posterior probability, so the law commands no more force than the road
  // has shown, and its target slip is at most the slip of peak of mu_lo's
  // curve, below the true curve's peak slip (the slip of peak grows with
  // friction: sqrt(mu) in the road family of tire/magic_formula.hpp, so the
  // linear scaling is the more conservative), i.e. on the stable side: the
  // wheel is regulated, it does not lock - as long as its normal load holds
  // (not at the onset pitch, see below) and it carries no lateral force
  // (not in a turn, measured below). The same checks as for a confident
  // belief apply (estimate healthy and plausible, the measured acceleration
  // explained by the belief's peaks). The ratio excludes a belief without
  // evidence (the uniform prior's mu_lo / mu_mean is about 0.15 on dry at
  // the onset, measured), on which the law would brake far below the road.
  // 0: off (the baseline law runs on every unconfident belief, as before).
  // Where it runs: only in place of the baseline's re-build (after the
  // baseline has dumped the wheel once, while it is in its slow build; its
  // holds and dumps still act), and once per stop and wheel (after the
  // baseline had to hold or dump a wheel the law held, that wheel stays
  // with the baseline until its belief is confident or the brake is
  // released). Measured with 0.5 (README, take): dry over seeds 1-6, mean
  // sedan 36.13 -> 35.80 m (seed 1 36.70 -> 35.82, +3.0 % over the oracle),
  // volvo_v40 45.92 -> 44.48, uahl_vehicle 39.85 -> 38.43; but braking in a
  // turn (4 seeds) 35.58 -> 40.37 m and, under sensor faults, dropout +5 ->
  // +27 % and delayed wheel speeds +22 -> +43 %: off by default. (In a turn
  // the tire also carries lateral force, and F_peak(mu_lo) is a pure
  // longitudinal peak: the bound above does not hold in combined slip; the
  // take-over now runs on mu_lo's friction ellipse, next key.) With the
  // ellipse, 0.5 measured (README, comb; 4 seeds, faults 8): the turn 35.58
  // -> 35.90 m (was 40.23 without it), but the turn with the gyro saturated
  // 39.75 -> 41.04 m, dropout +3 -> +8 %, delayed wheel speeds +25 -> +42 %
  // and volvo_v40 snow 140.05 -> 148.56 m: still off by default.
  // Re-measured on 2026-12-18 after main's delay compensation and health keys
  // (README, takeover; faults and the turn over 12 seeds): the fault costs
  // are gone (dropout +5.0 -> +1.8 %, delayed +4.9 -> +4.6 %), but dry seed
  // 1 stays +3.1 % over the oracle (35.86 m), 2 of 12 fault-free turn seeds
  // stop only after the 8 s (51.4 / 49.7 m against 44.5 / 42.7 off), and
  // spikes lose 5-7 m on 2 of 12 seeds: still off.
  double abs_lower_bound_ratio = 0.0;     // [abs_lower_bound_ratio] (0.5 measured)
  // Combined slip on mu_lo's curve (the take-over only). A tire that carries
  // lateral force has less longitudinal force left than its pure-braking
  // peak: the take-over's peaks are those of mu_lo's friction ellipse,
  //   u = (|Fy_w| + z sigma_Fy,w) / (mu_lo / mu_mean) fy_peak_w,
  //   F_peak = sqrt(1 - u^2) F_peak(mu_lo), kappa_peak = sqrt(1 - u^2) kappa_peak(mu_lo),
  // with Fy_w the EKBF's per-wheel lateral force, sigma its standard
  // deviation and z = 1.645 (one-sided 95 %, the same level as mu_lo). The
  // slip is scaled with the force: on a concave force-slip curve through
  // the origin the pure-slip force at the scaled slip is at least the
  // scaled force, and a smaller slip leaves more lateral force. Where
  // u > abs_lower_bound_lateral_max (the lateral demand is high, or its
  // estimate too uncertain to bound it), or Fy, its variance or fy_peak is
  // not finite, the wheel stays with the baseline law. 0: the take-over
  // runs only with u = 0 (no lateral force at all, i.e. never in practice);
  // 1: any u < 1. Measured (turn, 4 seeds): 0.7 35.90 m, 0.5 41.82 m, 1.0
  // 40.69 m (and with the gyro saturated one run of 1.0 did not stop in
  // 8 s). The ellipse at the estimated |Fy| (sigma only in the gate) gave
  // volvo_v40 snow 137.70 m but dropout +21 % and an ax bias +19 %: not in.
  double abs_lower_bound_lateral_max = 0.7;  // [abs_lower_bound_lateral_max]
  // The take-over also needs the wheel's own channel healthy: the estimate
  // healthy (not a local fault the law on a confident belief tolerates) and
  // the wheel's speed consistent with the filter (wheel_consistent). true:
  // required; false: the checks of a confident belief only.
  bool abs_lower_bound_healthy_wheel = true;  // [abs_lower_bound_healthy_wheel]
  // Probing after a suspected rise (peak-aware only). When the peak-aware
  // law hands a wheel back to the baseline (its belief is no longer
  // confident) while the wheel's estimated braking force exceeds the peak
  // its belief promised, |Fx_w| - z sigma_Fx,w > fx_peak_w with z this key,
  // the road has more friction than the belief held (a low-to-high jump
  // the belief has not followed yet): the pressure the law applied is no
  // lock level, so the baseline forgets it (lock_known = false) and
  // re-builds at its fast rate until the wheel slips, instead of the slow
  // build scaled by the old, low-friction level. The wheel then reaches the
  // new peak's slip, where the hypotheses differ and the belief can follow.
  // 0: off. Off by default (2.0 measured, README jump): the low-to-high
  // jump stops 11 % shorter on the sedan (4 seeds, 62.4 -> 55.8 m) and on
  // volvo_v40 (70.9 -> 64.4 m), and the sedan's belief follows the jump
  // sooner; but on volvo_v40 the probe also runs on dry (its belief is
  // low there, the EKBF's vx 0.6 m/s high) and the baseline's cycling that
  // follows leaves the wheels without evidence (within 0.05: dry 70.9 ->
  // 65.2 %, jump 67.8 -> 59.5 %, means of 4 seeds).
  double abs_rise_probe_sigma = 0.0;  // [abs_rise_probe_sigma] (2.0 measured)
  // The baseline's re-build keeps probing under the take-over (the take-over
  // only): the command is the larger of the law on mu_lo and the baseline's
  // slow build (tracked from the applied pressure), and the law's integral
  // is aligned to the applied pressure when the re-build is the larger. The
  // law on mu_lo then lifts the re-build to the lower bound's level at once
  // and never holds the wheel below where the baseline would have it; the
  // wheel still goes on to its peak, where the baseline holds or dumps it
  // (and the take-over ends: once per stop and wheel). Why: a wheel held at
  // mu_lo's target slip, on the stable side of the peak, gives the belief
  // no evidence of the peak, so it never becomes confident and its interval
  // widens (volvo_v40 snow, seed 1: the fronts on the take-over from 0.8 to
  // 6.5 s, never confident; mu_lo stays at 0.23 while mu_mean drifts 0.31 ->
  // 0.40, so mu_lo / mu_mean and with it the target slip fall, 0.75 -> 0.5,
  // and the fronts go from 20 to 9 bar while the baseline holds 20 bar;
  // 147.4 m against 140.8 m with the take-over off, 137.1 m with the probe).
  // Measured with the take-over on (README, dryon): volvo_v40 snow 148.6 ->
  // 137.9 m (off 140.1, 4 seeds), sedan dry seed 1 35.81 -> 35.86 m.
  // false: the law on mu_lo alone (the former take-over).
  bool abs_lower_bound_probe = true;  // [abs_lower_bound_probe]
  // Per-wheel fallback under sensor faults (peak-aware and oracle ABS; issue
  // 9, item 5). A wheel whose speed the controller cannot trust (the
  // estimate's wheel_consistent[w] is false while the estimate is unhealthy,
  // or WheelKinematics has found its signal lost) is "faulty":
  //   - it never runs the peak-aware law (its slip comes from that speed);
  //   - while its axle partner is not faulty it takes the partner's ABS
  //     command (limit and cycle state), as production ABS controls a wheel
  //     with a failed sensor from the other wheel of its axle; with both
  //     wheels of an axle faulty they run the baseline law;
  //   - the reference speed leaves it out while some wheel is not faulty.
  // An unhealthy estimate still drives the peak-aware law on the other wheels
  // when the fault is local: some wheel is faulty and every axle keeps a
  // wheel that is not (a fault the estimator has put on a wheel it excludes;
  // anything else, e.g. the common-mode CUSUM that flags all four wheels or
  // an IMU fault that flags none, still sends every wheel to the baseline
  // law). false: the former whole-car fallback (any unhealthy estimate sends
  // every wheel to the baseline law; wheel_consistent is not read).
  bool abs_per_wheel_fallback = true;     // [abs_per_wheel_fallback]
  // A wheel stays faulty, and after an unhealthy estimate whose fault is not
  // local every wheel stays on the baseline law, until the sign has been
  // absent this long. 0: off (default). Measured with 0.1 s (the
  // estimator's own quiet time for a wheel channel): delayed wheel speeds no
  // better, spikes and an ax bias much worse (README, fb), because the
  // baseline law then runs longer. s [abs_fault_return_s]
  double abs_fault_return = 0.0;
  // A faulty wheel that takes its partner's command (abs_per_wheel_fallback)
  // runs open loop: its own speed is not read, so nothing sees it if the
  // partner's level is past its own peak (a lighter wheel, a lower road, a
  // partner whose integral sits above its believed peak), and it locks. With
  // this key the follower's pressure is at most the feed-forward of the
  // peak-aware law on the lower end of its own belief, the brake torque
  //   T = R F_lo + I (1 - s*) a_dec / R,  F_lo = (mu_lo / mu_mean) fx_peak,
  // s* = abs_target_slip_fraction (mu_lo / mu_mean) kappa_peak: the road
  // carries F_lo with 95 % posterior probability, so the wheel is held on the
  // stable side of its peak without a speed (for a one-sided belief fx_peak
  // is already mu_lo's, and F_lo is lower still by mu_lo / mu_mean >= 0.85).
  // Only while the wheel's belief is confident with finite peaks and interval
  // (else the partner's command as before: the lower end of an unexcited
  // belief, 0.15 of the mean on dry at the onset, would leave the wheel
  // almost unbraked); a pure longitudinal peak, so in a turn it caps less
  // than the friction ellipse would (never more than the partner's command).
  // false: the partner's command alone (the former rule). Measured (README,
  // dropout2): dropout_zero of fl, peak-aware, seed 2: fl locked (slip
  // -0.17 -> -0.68) at fr's 101 bar in the 0.5 s window, and the stop took
  // 35.1 m (38.4 m with the four health keys) against 23.5-23.9 m of the
  // other seeds. [abs_follower_lower_bound]
  bool abs_follower_lower_bound = true;
  // Delayed wheel-speed messages (a sample whose time stamp,
  // SensorFrame::sample_t, is before the frame that brought it): the
  // peak-aware law runs its speed feedback on the wheel's speed now,
  // predicted from its newest sample and the brake torque applied since
  // (WheelDelayPredictor, controllers/wheel_delay.hpp: a Smith predictor).
  // false: no speed feedback on a stale wheel (the believed peak's torque and
  // the integral as it stands). [abs_delay_compensation]
  bool abs_delay_compensation = true;
  // Time constant of the predictor's tire-torque observer, s
  // [abs_delay_torque_filter_s]
  double abs_delay_torque_filter = 0.01;

  // --- TCS ---
  double tcs_slip_threshold = 0.08;       // baseline: spin (driven vs non-driven speed) threshold as a fraction of speed [tcs_slip_threshold]
  double tcs_slip_offset = 0.7;           // baseline spin dead band, m/s [tcs_slip_offset_mps]
  double tcs_torque_gain = 300.0;         // baseline: torque reduction per m/s of mean excess spin, N m/(m/s) [tcs_torque_gain_Nm_per_mps]
  double tcs_torque_integral_gain = 1500.0; // baseline: N m/(m/s)/s [tcs_torque_integral_gain_Nm_per_mps_s]
  double tcs_brake_gain = 30e5;           // baseline: brake pressure per m/s of left-right spin difference, Pa/(m/s) [tcs_brake_gain_bar_per_mps]
  double tcs_brake_integral_gain = 150e5; // baseline: Pa/(m/s)/s [tcs_brake_integral_gain_bar_per_mps_s]
  double tcs_brake_threshold = 1.0;       // baseline: left-right driven wheel speed difference that starts brake intervention, m/s [tcs_brake_threshold_mps]
  double tcs_target_slip_fraction = 0.9;  // estimator-aware: target slip = fraction * kappa_peak [tcs_target_slip_fraction]
  double tcs_engine_speed_gain = 4.0;     // estimator-aware wheel-speed feedback through the (slow) engine, 1/s [tcs_engine_speed_gain_per_s]
  double tcs_brake_speed_gain = 40.0;     // estimator-aware wheel-speed feedback through the brake, 1/s [tcs_brake_speed_gain_per_s]
  double tcs_min_speed = 0.5;             // below this the slip is computed against this speed, m/s [tcs_min_speed_mps]
  double tcs_slip_integral_gain = 4.0;    // estimator-aware: integral of the slip error, in units of the belief's secant slope R F_peak / s* per s (loop rate about gain / 2), 1/s [tcs_slip_integral_gain_per_s]
  // Estimator-aware (not the oracle): the measured acceleration proves a minimum
  // traction: the driven wheels' feed-forward peak forces are scaled up
  // together (their ratio kept) until they explain (1 - margin) m a_hold,
  // a_hold the largest recent a_x, decaying (as the ABS's belief check).
  double tcs_belief_margin = 0.3;         // [tcs_belief_margin]
  double tcs_accel_hold_decay = 20.0;     // m/s^2 per s [tcs_accel_hold_decay_mps3]

  // --- ESC ---
  double esc_cornering_stiffness_front = 80000.0; // nominal front axle cornering stiffness, N/rad [esc_cornering_stiffness_front_N_per_rad]
  double esc_cornering_stiffness_rear = 100000.0; // nominal rear axle cornering stiffness, N/rad [esc_cornering_stiffness_rear_N_per_rad]
  double esc_mu_nominal = 1.0;            // friction the baseline assumes [esc_mu_nominal]
  double esc_yaw_bound_factor = 1.0;      // |r_ref| <= factor * mu g / vx [esc_yaw_bound_factor]
  double esc_yaw_deadband = 0.035;        // yaw-rate error dead band, rad/s [esc_yaw_deadband_radps]
  double esc_yaw_gain = 8000.0;           // yaw moment per yaw-rate error, N m/(rad/s) [esc_yaw_gain_Nm_per_radps]
  double esc_sideslip_gain = 30000.0;     // yaw moment per sideslip beyond the limit, N m/rad [esc_sideslip_gain_Nm_per_rad]
  double esc_sideslip_rate_gain = 5000.0; // yaw moment per sideslip rate beyond the limit, N m/(rad/s) [esc_sideslip_rate_gain_Nm_per_radps]
  double esc_sideslip_limit_coeff = 0.02; // beta_max = atan(coeff * mu g) (Rajamani), s^2/m [esc_sideslip_limit_coeff]
  double esc_min_speed = 5.0;             // ESC off below, m/s [esc_min_speed_mps]
  double esc_max_pressure = 150e5;        // largest ESC pressure on one wheel, Pa [esc_max_pressure_bar]
  double esc_torque_reduction = 0.5;      // drive torque scale while ESC brakes [esc_torque_reduction]
  // ESC guards (estimator-aware and oracle; esc.hpp): friction floor from the IMU, sideslip gate.
  double esc_accel_filter = 0.05;         // low-pass time constant of (ax, ay), s [esc_accel_filter_s]
  double esc_mu_floor_hold = 2.0;         // the floor holds its peak for, s [esc_mu_floor_hold_s]
  double esc_mu_floor_decay = 0.25;       // then decays at, 1/s [esc_mu_floor_decay_per_s]
  double esc_mu_floor_margin = 0.3;       // |a| less this before / g (noise, bias, drag), m/s^2 [esc_mu_floor_margin_mps2]
  double esc_mu_floor_rel_margin = 0.1;   // and less this fraction of |a| (roll, bank) [esc_mu_floor_rel_margin]
  double esc_sideslip_gate_fraction = 0.7; // sideslip term only if |a| >= this mu g or yaw error [esc_sideslip_gate_fraction]
};

// Reads the scenario's "controller" object: abs, tcs, esc names and the tuning
// keys in brackets above (unit-suffixed; bar and bar/s converted to Pa and
// Pa/s); rejects unknown keys (calls j.finish()) and out-of-range values with
// an InputError naming the key.
void parse_controller_keys(JsonObject& j, ControllerParams* p);

// What the stack reads each control step. Pointers must stay valid for the
// call; `estimate` and `belief` may be null (then the estimator-aware modes
// use their baseline fallback). For the oracle modes the runner passes a
// truth-derived estimate and belief (make_oracle_inputs) in oracle_estimate
// and oracle_belief.
struct ControlInputs {
  const SensorFrame* sensors = nullptr;
  const TireForceEstimate* estimate = nullptr;
  const FrictionBelief* belief = nullptr;
  // Oracle modes read these when set (else estimate / belief), so that an
  // oracle ABS can run beside an estimator-aware TCS on one step.
  const TireForceEstimate* oracle_estimate = nullptr;
  const FrictionBelief* oracle_belief = nullptr;
  DriverCommand driver{};
  double t = 0.0;   // s
  double dt = 0.0;  // s since the previous step (the control period)
};

// What the stack did in the last step (for logs and tests).
struct ControlStatus {
  PerWheel<bool> abs_active{};      // ABS lowered the pressure of the wheel
  PerWheel<bool> abs_peak_law{};    // ... with the peak-aware law (false: baseline law)
  PerWheel<bool> abs_lower_bound_law{};  // ... the peak-aware law on mu_lo's peaks (an unconfident belief; abs_lower_bound_ratio)
  PerWheel<bool> abs_rise_probe{};  // the peak-aware law handed the wheel back while it delivered more than its believed peak: the baseline re-builds fast (abs_rise_probe_sigma)
  PerWheel<bool> abs_wheel_faulty{};  // the wheel's speed is not trusted (abs_per_wheel_fallback)
  PerWheel<int> abs_follows{-1, -1, -1, -1};  // ... and it takes this wheel's ABS command (-1: its own law)
  bool abs_hand_back_ramp = false;  // the ABS has ended under the brake and the pressures ramp to the demand (abs_hand_back_ramp)
  bool abs_belief_contradicted = false;  // the belief's peaks do not explain the measured acceleration (too low or, under ABS, too high)
  PerWheel<int> abs_phase{};        // baseline phase (AbsPhase in abs_baseline.hpp)
  double v_ref = 0.0;               // baseline reference speed, m/s
  double abs_v_ref_law = 0.0;       // reference of the baseline law inside the ABS (v_ref, or the estimate's speed below it: abs_reference_estimate_cap), m/s
  PerWheel<double> wheel_accel{};   // filtered R domega/dt, m/s^2
  bool tcs_active = false;
  bool esc_active = false;
  double r_ref = 0.0;               // ESC reference yaw rate, rad/s
  double esc_yaw_moment = 0.0;      // requested corrective yaw moment, N m (positive left)
  double tcs_torque_limit = 0.0;    // N m
};

class BaselineAbs;
class PeakAwareAbs;
class Tcs;
class Esc;

// The arbiter. Holds the state of each component; step() is the only
// mutating call and allocates nothing.
class ControlStack {
 public:
  ControlStack(const VehicleParams& vehicle, const ControllerParams& params, AbsMode abs, TcsMode tcs,
               EscMode esc);
  // Uses the modes in params.
  ControlStack(const VehicleParams& vehicle, const ControllerParams& params);
  ~ControlStack();
  ControlStack(const ControlStack&) = delete;
  ControlStack& operator=(const ControlStack&) = delete;

  Actuation step(const ControlInputs& in);
  void reset();
  const ControlStatus& status() const { return status_; }

  AbsMode abs_mode() const { return abs_mode_; }
  TcsMode tcs_mode() const { return tcs_mode_; }
  EscMode esc_mode() const { return esc_mode_; }

 private:
  struct Impl;
  VehicleParams vehicle_;
  ControllerParams params_;
  AbsMode abs_mode_;
  TcsMode tcs_mode_;
  EscMode esc_mode_;
  std::unique_ptr<Impl> impl_;  // allocated once, in the constructor
  ControlStatus status_;
};

// For the oracle: a belief and an estimate from true values the runner
// extracts from the plant's truth and tire (true friction under each
// wheel, the tire's true peak force at the current normal load and its slip
// and slip angle of peak). The runner fills an OracleTruth (no plant types),
// and passes the result in ControlInputs. This is the only place truth
// enters the controllers, and only for the oracle modes.
struct OracleTruth {
  double t = 0.0;
  double vx = 0.0, vy = 0.0, r = 0.0;  // true CG velocity (vehicle frame), yaw rate
  PerWheel<double> omega{};            // true wheel speeds, rad/s
  PerWheel<double> mu{};               // true road friction under each wheel
  PerWheel<double> fz{};               // true normal loads, N
  PerWheel<double> fx{}, fy{};         // true tire forces, N
  PerWheel<double> kappa{}, alpha{};   // true slips
  PerWheel<double> fx_peak{};          // true peak longitudinal force at fz and mu (positive), N
  PerWheel<double> fy_peak{};          // true peak lateral force (positive), N
  PerWheel<double> kappa_peak{};       // |kappa| of the true peak braking force
  PerWheel<double> alpha_peak{};       // |alpha| of the true peak lateral force, rad
};
void make_oracle_inputs(const OracleTruth& truth, TireForceEstimate* estimate, FrictionBelief* belief);

}  // namespace griplab
