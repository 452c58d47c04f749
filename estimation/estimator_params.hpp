// Parameters of the 8-DOF estimation model and of the 21-state EKBF
// (Ray 1995 IEEE TCST 3(1); Ray 1997 Automatica 33(10)).
//
// The estimator has its own parameter set, derived from a VehicleParams but
// free to differ from the plant's (a real engineer knows the vehicle only
// approximately): the scenario's "estimator" object can scale mass, inertias
// and pad friction to study a wrong model. All fields SI (kg, m, s, N, rad).
#pragma once

#include <array>

#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "common/wheel.hpp"

namespace griplab {

class MagicFormula;

enum class FilterForm {
  kKalmanBucy,          // continuous-time EKBF: x and Riccati ODE integrated (RK4) between samples (the seed's form)
  kContinuousDiscrete,  // continuous-discrete EKF: x integrated, P through Phi = exp(F dt) (2nd-order) and Q_d (Van Loan, 2nd-order)
};

// Measurement channels of the estimation model, in the order of the
// measurement vector z (size kEstMeasurements).
enum EstChannel : int {
  kZAx = 0, kZAy = 1, kZR = 2, kZP = 3,
  kZOmegaFL = 4,  // + wheel index
  kZVx = 8, kZVy = 9,
};
inline constexpr int kEstMeasurements = 10;  // sensor channels
// Pseudo-measurements after the sensor channels: the slip velocity of a
// free-rolling wheel, omega_w R - v_wx = 0 (kZFreeFL + wheel index).
inline constexpr int kZFreeFL = kEstMeasurements;
inline constexpr int kEstPseudo = 4;

// Channel groups gated together by the chi-square test on their normalised
// innovation: accelerometers (ax, ay), gyros (r, p), each wheel speed on its
// own (one bad wheel must not take the other three out), ground speed (vx, vy).
enum EstGroup : int { kGroupAccel = 0, kGroupGyro = 1, kGroupWheelFL = 2, kGroupGroundSpeed = 6, kGroupFreeRolling = 7 };
inline constexpr int kEstGroups = 8;
constexpr int wheel_group(int w) { return kGroupWheelFL + w; }

struct EstimatorParams {
  // --- 8-DOF model (Ray 1997, section 2) ---
  double mass = 0.0;           // total mass m, kg
  double sprung_mass = 0.0;    // m_s, kg
  double yaw_inertia = 0.0;    // Izz, kg m^2
  double roll_inertia = 0.0;   // Ixx of the sprung mass about its own CG, kg m^2
  double a = 0.0, b = 0.0;     // CG to front / rear axle, m
  double cg_height = 0.0;      // m
  // Roll (see estimator_params_from_vehicle for the derivation): the model's
  // steady roll m_s h' a_y = (K_phi - m_s g h') phi is the whole vehicle's
  // roll-moment balance, so m_s h' is the roll-moment gain of a_y, not the
  // sprung mass's CG height above a roll axis alone.
  double roll_arm = 0.0;       // h' = [m h + sum(I_w)/R - sum_a f_a h_rc,a m_a] / m_s, m
  double roll_stiffness = 0.0; // K_phi = sum_a (suspension in series with the tires) + g sum(I_w)/R, N m/rad
  double roll_damping = 0.0;   // C_phi: dampers 0.5 c t^2 per axle, N m s/rad
  PerAxle<double> track{};     // m
  PerAxle<double> roll_center_height{};    // m
  // Per axle, for the normal loads: suspension roll stiffness (0.5 k t^2 +
  // anti-roll bar), the tires' (0.5 k_t t^2) in series with it, and the
  // dampers' 0.5 c t^2.
  PerAxle<double> suspension_roll_stiffness{};  // N m/rad
  PerAxle<double> tire_roll_stiffness{};        // N m/rad
  PerAxle<double> suspension_roll_damping{};    // N m s/rad
  double wheel_radius = 0.0;   // R, m: kinematic rolling radius v / omega (see estimator_params_from_vehicle)
  // The tire force's lever arm in the wheel equation (issue 5, absfx2). The
  // road force acts at the contact, the loaded radius R0 - Fz_w / k_t below
  // the wheel centre (the plant's), not at the kinematic radius R: under
  // braking the loaded fronts' lever is about 4 % shorter than R (sedan 0.323
  // against 0.337 m) and the unloaded rears' 0.5 %, so with R the wheel
  // equation read the fronts' |Fx| about 4 % low, and the ax update spread the
  // sum's mismatch over all four wheels (the steady +60 N front / -90 N rear
  // bias while rolling, README "Per-wheel Fx RMSE ... absfx2"). With
  // loaded_radius_lever the lever of wheel w is R0 - Fz_w / k_t at the input
  // load (the estimator's own, EstInput::fz); R stays the kinematic radius
  // (slips, free rolling). R0 is the tire file's UNLOADED_RADIUS (0 without a
  // tire file: the lever stays R).
  bool loaded_radius_lever = false;  // [loaded_radius_lever]
  double unloaded_radius = 0.0;      // R0, m (0: unknown)
  double wheel_inertia = 0.0;  // Iw, kg m^2
  PerAxle<double> brake_gain{};  // brake torque per wheel pressure at a CONSTANT pad friction, N m/Pa
  double steering_ratio = 16.0;  // steering-wheel angle / road-wheel angle
  double ackermann = 1.0;        // 1 = full Ackermann, 0 = parallel
  PerAxle<double> roll_steer{};        // rad/rad of the estimated roll angle
  PerAxle<double> compliance_steer{};  // rad/N of the estimated axle lateral force
  double pitch_gain = 0.0;       // quasi-static pitch per longitudinal acceleration, -m_s h / K_theta, rad/(m/s^2)
  // Pitch and heave of the sprung mass on its springs and the tires, for the
  // longitudinal load transfer (estimation/pitch_model.hpp): the vehicle
  // file's values.
  double pitch_inertia = 0.0;               // Iyy of the whole vehicle about its CG, kg m^2
  PerAxle<double> unsprung_mass{};          // per corner, kg
  PerAxle<double> spring{};                 // wheel rate of one corner, N/m
  PerAxle<double> damper{};                 // one corner, N s/m
  double suspension_travel = 0.08;          // to the bump and rebound stops, m
  double bump_stop_stiffness = 0.0;         // N/m
  double tire_vertical_stiffness = 200000.0;  // one tire, N/m
  double tire_vertical_damping = 500.0;       // one tire, N s/m
  // The normal loads' longitudinal transfer from the pitch model, and its
  // pitch in the ax measurement (EstInput::pitch_offset), instead of the
  // static m a_x h / L and the quasi-static pitch. Off by default: the loads
  // are right at the brake onset with it, but the closed loop downstream
  // (friction belief, peak-aware ABS) gets worse under sensor faults and
  // braking in a turn (docs/estimation-journal.md, "The pitch model on split friction, re-measured"). With it on, use
  // loaded_radius_lever too: the static transfer's front loads were about
  // 2.5 % low and cancelled the kinematic lever's low front |Fx| in |Fx| / Fz;
  // with the model's right loads only the lever removes that error (the
  // low-to-high jump's front belief, README "pjump";
  // EstimatorClosedLoop.FrontForcesAndLoadsOnTheHighSideOfTheLowToHighJump).
  bool pitch_dynamics = false;  // [pitch_dynamics]
  double drag = 0.0;             // 0.5 rho Cd A, N s^2/m^2
  // Rolling resistance in the wheel equation (wheel_rolling_resistance), the
  // plant's form c_rr Fz_w R tanh(omega_w R / v_rr) with the estimated loads.
  // Without it the wheels' Fx sum is about c_rr m g high (107 N on the
  // sedan), and through ax and -Fy_f sin(delta) that moved the front axle's
  // Fy by +3.5 % in a steady turn (README, EKBF front-axle Fy bias). Off by
  // default, as are fy_load_split and ax_model_error: on their own the two
  // model terms overshoot the bias (front -4 to -9 %), and the ax model
  // error that the three need together costs the wrong-model and
  // locked-wheel cases their vx (README).
  double rolling_resistance = 0.0;         // c_rr, the vehicle file's rolling_resistance
  double rolling_resistance_speed = 0.05;  // v_rr, m/s (the plant's)
  bool wheel_rolling_resistance = false;   // [rolling_resistance]
  // Split each axle's Fy between its wheels by the estimated normal loads
  // (as fill_estimate reports them) instead of 1/2 each, in the model's X,
  // Y and yaw moment.
  bool fy_load_split = false;  // [fy_load_split]
  double imu_x = 0.0, imu_y = 0.0, imu_z = 0.0;  // IMU position from the CG, m
  double gss_x = 0.0, gss_y = 0.0;               // ground-speed sensor position from the CG, m
  double tierod_cz = 0.02, tierod_cy = 0.08, tierod_cm = 7.0;  // seed eq. (1, 2): F_tierod = cz Fz + cy Fy + cm Mz
  // Brake torque as dry friction: the torque that would stop the wheel within
  // brake_lock_time, limited to the capacity T_b (a locked wheel stays locked
  // while T_b holds it; a spinning one sees T_b against its motion).
  double brake_lock_time = 0.005;  // s

  // --- wheel-speed sensors (tooth wheel read by period measurement) ---
  // A reading is the mean speed over the window from the last tooth edge
  // before the previous reading to the last edge before this one, so it lags:
  // z = omega - lag domega/dt (see TireForceEstimator). 0 reads "below
  // wheel_speed_min" (true speed between 0 and it).
  int wheel_teeth = 48;          // teeth per revolution [48]
  double wheel_speed_min = 2.0;  // rad/s: the sensor reads 0 below [2]

  // --- filter ---
  FilterForm form = FilterForm::kKalmanBucy;
  double max_substep = 0.002;    // s: longer sample intervals are split into sub-steps
  // Process-noise intensities (spectral densities) of the model states.
  double q_v = 0.05;             // vx, vy, (m/s^2)^2 s  [0.05]
  double q_r = 0.01;             // r, p, (rad/s^2)^2 s  [0.01]
  double q_phi = 1e-6;           // phi, rad^2/s  [1e-6]
  double q_omega = 1.0;          // wheel speeds, (rad/s^2)^2 s  [1.0]
  double q_dfx = 1.0e10;         // second-order random walk: d(dFx/dt)/dt, N^2/s^3  [1e10]
  double q_dfy = 1.0e10;         // same for the axle Fy, N^2/s^3  [1e10]
  double q_f = 1.0e4;            // small direct noise on the forces themselves, N^2/s  [1e4]
  // Measurement noise standard deviations (converted to variances in the filter).
  double sigma_ax = 0.05, sigma_ay = 0.05;  // m/s^2
  // Model error of the ax channel, added to sigma_ax in the filter's ax
  // variance (not in the normal loads' variance, which takes the sensor's):
  // the model's sum of X forces is uncertain by tens of N (drag, pitch,
  // loaded radius, sensor bias: bias_sd 0.02 m/s^2 is 22 N on the sedan),
  // and at steer delta the filter puts an X error eps into the front axle's
  // Fy as about eps / sin(delta) (7.5 eps at 0.13 rad). Measured on
  // characterise_lateral, sedan / volvo_v40 / uahl_vehicle, seeds 1-2
  // (README, EKBF front-axle Fy bias). 0.5 with the two model terms above
  // removes the bias on the sedan and the volvo_v40.
  double ax_model_error = 0.0;  // m/s^2 [0]
  // Two-stage (Friedland) X-force bias, EstInput::x_bias (README, "two-stage
  // X-force bias"): a scalar random walk b, N, estimated outside the 21-state
  // filter from every fused channel through the sensitivity V = dx/db of the
  // bias-free filter (a shadow filter started each step from the filter at
  // x + delta V, run with b + delta). A constant X-balance residual then ends
  // in b, not in -Fy_f sin(delta) or the wheel forces, while ax keeps its
  // sensor weight. b is held in braking (a wheel's brake capacity at
  // free_rolling_torque or more: the pad friction's error is what ax must
  // correct there), below health_min_speed and while ax is not fused.
  // x_bias_time = 0: off (b = 0, no shadow filter, the estimator is bitwise
  // the one without it). Costs one more EKBF step per frame when on.
  double x_bias_time = 0.0;    // tau, s: b's drift is x_bias_drift per tau [0 = off]
  double x_bias_sd = 0.1;      // m/s^2: b's prior sd, over the mass [0.1]
  double x_bias_drift = 0.05;  // m/s^2: b's random-walk sd over tau, over the mass [0.05]
  double x_bias_max = 0.5;     // m/s^2: |b| <= x_bias_max mass [0.5]
  double sigma_r = 0.002, sigma_p = 0.002;  // rad/s
  double sigma_omega = 0.1;                 // rad/s
  // Relative noise of a tooth-wheel reading (the sensors' noise_rel: a
  // period measurement's error scales with the speed), added in quadrature:
  // variance sigma_omega^2 + (sigma_omega_rel omega_read)^2. 0 (default):
  // the constant sigma_omega alone, as before.
  double sigma_omega_rel = 0.0;             // [0]
  double sigma_vx = 0.05, sigma_vy = 0.05;  // m/s
  // Initial standard deviations.
  double p0_v = 0.5, p0_rate = 0.02, p0_phi = 0.01, p0_omega = 0.5, p0_force = 2000.0, p0_dforce = 2.0e4;
  // Innovation gating: a channel group whose NIS exceeds the chi-square
  // quantile of `gate_probability` for its dof is down-weighted to the gate
  // (an outlier moves the state little); still over it `max_reject_time`
  // after the first rejection, the states that predict it are inflated by
  // `reject_inflation` x NIS / gate (the filter is what is wrong: a fast
  // transient, or the end of a fault).
  double gate_probability = 0.9999;
  double max_reject_time = 0.05;  // s
  double reject_inflation = 1.0;
  bool gating = true;
  // Channel groups over the gate are only flagged (the health flag), not
  // down-weighted, unless this is set: in ABS cycling the wheel-tire
  // transients outrun the force random walks, and down-weighting the wheel
  // speeds or the accelerometers there lets the filter lose track (measured
  // on brake_dry..brake_jump_high_low: vx RMSE 0.05-0.09 m/s flagged-only,
  // 0.1-0.4 m/s or divergence down-weighted). Set it where outliers, not
  // transients, dominate (spiky logs).
  bool downweight_outliers = false;
  // Free-rolling pseudo-measurement: a wheel with (almost) no brake and drive
  // torque rolls with small slip, so omega_w R - v_wx = 0 with standard
  // deviation (free_slip + |Fx_w| / (10 Fz_static,w)) max(|vx|, 1) + 0.05 m/s
  // (a slip stiffness of at least 10 Fz). Without it nothing but the
  // integrated forces tells vx, which drifts (slip errors of several percent
  // after a long stop or a cruise).
  bool free_rolling = true;
  double free_rolling_torque = 20.0;  // N m: brake capacity and |drive torque| below this count as free
  double free_slip = 0.005;           // slip of a free-rolling wheel (rolling resistance, noise)
  // A free wheel is also required to be settled: the road's torque on it,
  // R |Fx_w| of the estimate, below free_rolling_torque too. Without it a
  // wheel released from deep slip on ice, still spinning up under its small
  // tire force 0.2 s after the release (slip -0.074), was fused as free
  // rolling and pulled vx 0.53 m/s low in two samples, with a reported sd of
  // 0.13 m/s (docs/estimation-journal.md, icevx). Off by default: with it
  // the gyro saturation in a turn misses its target (docs/estimation-journal.md,
  // "free_rolling_settled with a settling hold") [free_rolling_settled].
  bool free_rolling_settled = false;
  // ... and for at least this long (s): a wheel spinning up after a release
  // overshoots, and its estimated force crosses zero on the way, below the
  // bound for one sample while the tire carries 500 N (double lane change
  // on mu 0.3: vx 0.34 m/s high in one update, a 45 ms false alarm). One
  // 200 Hz sample interval: the force must be below the bound at two
  // consecutive samples [free_rolling_settle_s].
  double free_rolling_settle = 0.005;
  // The free-rolling slip bound |Fx_w| / (10 Fz) takes the wheel's estimated
  // load where it is below the static one (a wheel unloaded by pitch and
  // roll has a proportionally smaller slip stiffness). false: the static
  // load, as before (README, freeload) [free_rolling_dynamic_load].
  bool free_rolling_dynamic_load = true;
  // The free-rolling pseudo-measurement on each wheel's loaded rolling
  // radius, R_e(Fz_w) = wheel_radius + rolling_radius_load_slope (Fz_w -
  // rolling_radius_static_fz), at the last estimate's load, in place of the
  // one wheel_radius (the mean of the axles' static R_e). The tire's R_e
  // falls with its load, and a turn's load transfer is large. false: the one
  // radius (docs/estimation-journal.md, "The EKBF's lateral speed drift
  // under steering") [free_rolling_loaded_radius].
  bool free_rolling_loaded_radius = false;
  // The ay channel's IMU lever term r-dot x_imu on the measured yaw rate's
  // derivative (low-passed with gyro_rdot_filter) instead of the model's
  // r-dot from the force states. The gyro holds r, but the model's r-dot can
  // stay biased for seconds (yaw moments it lacks or lags), and the ay
  // channel then moved the axle Fy states off the lateral balance: volvo_v40
  // (IMU 0.4 m ahead of the CG), split friction, vy 1.8 m/s off
  // (docs/estimation-journal.md, "volvo_v40's drift") [ay_lever_gyro_rdot].
  bool ay_lever_gyro_rdot = false;
  double gyro_rdot_filter = 0.05;  // s [gyro_rdot_filter_s]
  double rolling_radius_load_slope = 0.0;  // dR_e/dFz at rolling_radius_static_fz, m/N (from the tire file; 0 without)
  double rolling_radius_static_fz = 0.0;   // the load where R_e = wheel_radius: the mean of the axles' static loads, N
  // Locked-wheel hold: a wheel whose last speed reading was 0 (below
  // wheel_speed_min) while its brake capacity exceeds the tire's torque R |Fx_w|
  // is held by the brake; its wheel equation then says nothing about Fx_w
  // (only the sum over the wheels is seen, through ax), and the second-order
  // random walk would carry the force rate it had at the lock on for as long
  // as the wheel stays locked (the ABS hands over to the driver's pressure
  // below a few m/s: on snow and ice for 1-2 s). A sliding, locked tire's
  // force changes only with its load and the carcass relaxation, so each
  // update adds the pseudo-measurement dFx_w/dt = 0 with standard deviation
  // locked_force_rate x its static load per second. Off by default, as
  // missing_reading_bound (below): together they bring the worst-wheel Fx
  // RMSE of the default suite down on 17 of 18 rows, but cost the sensor-fault
  // runs (fault-free baseline ABS: largest vx error after the onset 0.83 ->
  // 1.20 m/s, target 1.0; zero dropout with the peak-aware ABS +10.7 -> +13.0 %).
  bool locked_hold = false;
  // Missing wheel-speed reading: a period-measuring sensor that gave no sample
  // (no tooth edge) for longer than its usual interval says the wheel turned
  // less than one tooth pitch since its last reading; where the state's wheel
  // speed is above pitch / elapsed, it is pulled to that bound (sd half of
  // it). Without it a wheel that locks is unobserved for up to one tooth pitch
  // at the minimum speed (65 ms with 48 teeth and 2 rad/s), and the ax and
  // gyro updates move its force and speed in the directions nothing else sees.
  bool missing_reading_bound = false;
  double locked_force_rate = 0.5;     // 1/s: sd of a locked wheel's dFx/dt over its static load
  // Innovation-matched force process noise, per wheel (README, "the fault-free
  // false alarm with the baseline ABS", sixth session). The dFx random walk of
  // wheel w gets the extra intensity q_dfx (s_w - 1), added to P(dFx_w, dFx_w)
  // before each prediction. Each fused reading of the wheel (nu its
  // normalised innovation, G the one-channel gate chi2(1, gate_probability))
  // multiplies s_w by min(nu^2 / G, 10)^g when it is over the gate and by
  // exp(-g) when it is not; s_w in [1, force_noise_max_scale]. A filter that
  // follows its wheels stays at s_w = 1 (bitwise the filter without it); one
  // that has lost a wheel-tire transient (low-speed ABS cycling, where the
  // force moves by kilonewtons in 20 ms while the random walk allows ~60 N per
  // 10 ms) loosens that wheel's force until its readings are back inside the
  // gate. Frozen while a sensor check holds a fault of the wheel or the common
  // mode (sensor_health.hpp): a faulty reading must be flagged, not absorbed.
  // On by default since keys4, with the three keys below: alone it removes
  // the fault-free false alarm with the baseline ABS (unhealthy from 1.8 s,
  // 4 seeds: 9.1 -> 2.4 %) but costs figures elsewhere (brake_jump_high_low
  // peak-aware stop +1.2 %, its belief within 0.05 97.0 -> 95.0 %;
  // brake_in_turn peak-aware seed 3 35.3 -> 44.1 m), which the speed bound
  // removes; the bound's imu_bias_step losses are what common_mode_excludes_ax
  // with ax_rejoin_on_agreement removes (README, health9, health9b, falarm,
  // falarm2, dropout2, keys4). false: bitwise the filter without the rule.
  bool adaptive_force_noise = true;
  double force_noise_gain = 0.5;          // g, per fused reading
  double force_noise_max_scale = 1000.0;  // largest s_w
  // Speed bound on s_w (health9b): the scale is only let grow where the
  // wheel-tire mode outruns the filter. The mode's rate is C_kappa R^2 / (Iw v)
  // with C_kappa = 10 Fz_static,w (the estimator's lower slip stiffness, as in
  // the free-rolling pseudo-measurement); the filter's force bandwidth, for the
  // chain jerk -> dFx -> Fx -> omega (gain R / Iw) seen by a wheel reading of sd
  // sigma_omega every T s (the shortest reading interval seen), is
  // omega_f = (q_dfx (R / Iw)^2 / (sigma_omega^2 T))^(1/6). They are equal at
  // v_max,w = C_kappa R^2 / (Iw omega_f); since omega_f grows as the sixth root
  // of the intensity, the scale that brings the bandwidth up to the mode's rate
  // at speed v is (v_max,w / v)^6, and s_w is held at most
  // max(1, (v_max,w / v)^6) (and force_noise_max_scale): 1 above v_max,w.
  // Sedan: v_max 14 m/s (front), 11 m/s (rear). force_noise_max_speed > 0
  // sets v_max for every wheel instead (m/s); 0: computed as above.
  // On by default since keys4 (README, health9b, falarm, keys4): with it the
  // default suite's stops and beliefs and brake_in_turn equal the filter
  // without the rule, and the fault-free baseline false alarm is 2.7 %.
  // Without the ax keys below it misses two imu_bias_step targets (baseline
  // vx error after 1.16 m/s, limit 1.0; peak-aware stop +16.6 %, limit 15 %):
  // the bias leaves vx 0.8 m/s high, which common_mode_excludes_ax halves.
  bool force_noise_speed_bound = true;
  double force_noise_max_speed = 0.0;
  // While the CUSUM on the wheels' common-mode innovation is in alarm
  // (sensor_health.hpp: an ax bias or a wheel-speed delay), ax is left out of
  // the update. Fused, an ax bias is taken up by the force states and, through
  // them, integrated into vx, which the wheel speeds do not observe in
  // braking (every slip is free): after +2 m/s^2 for 0.5 s vx stayed 0.8 m/s
  // high for more than a second; left out, about half of that. The CUSUM
  // never alarms in fault-free runs of the true model, so they are bitwise
  // unchanged. Alone (without ax_rejoin_on_agreement) a wrong brake model
  // (pad friction x0.8) also makes the CUSUM alarm, and leaving ax out then
  // trusts the wrong brake torques (EstimatorOnPlant.WrongModelMassInertiaAndPadFriction
  // worst Fx RMSE 7.2 -> 10.9 %, limit 10 %; README, falarm). On by default
  // since keys4, with ax_rejoin_on_agreement.
  bool common_mode_excludes_ax = true;
  // With common_mode_excludes_ax (README, falarm2):
  // - the alarm is taken as ax's only when fused ax was itself over its
  //   one-channel gate chi2(1, gate_probability) from max_reject_time before
  //   the CUSUM left 0 until the alarm (a bias step shows as a 16-18 sigma ax
  //   innovation one or two frames before the wheels disagree). A wrong brake
  //   model (pad friction x0.8) makes the wheels alarm while ax stays inside
  //   its gate: ax stays fused (measured: left out, the wheels-only prediction
  //   of ax is 5-8 sigma off, so rejoining on agreement alone does not help);
  // - ax, once left out, rejoins only when it agrees with the state predicted
  //   from the other channels: its normalised innovation against the full
  //   S = H P H' + R at the prior inside the same gate, with the alarm down
  //   (like a stuck wheel that rejoins when its reading changes).
  // An ax step after the alarm went up does not count (cause before effect):
  // with the identified noise file (data/estimator) a pad friction x0.8 makes
  // the wheels alarm at 0.425 s of the dry ramp, and ax's innovation, growing
  // with the wrong brake torques, leaves its gate only at 0.755 s (README, keys4).
  // Without it ax is left out on exactly the frames on which the alarm holds.
  // On by default since keys4 (with the three keys above every sensor-fault
  // target is met, and the fault-free baseline false alarm is 3 %).
  bool ax_rejoin_on_agreement = true;
  // Sensor-level fault checks (estimation/sensor_health.hpp): repeats
  // (stuck, clipped), the gyro range, the wheel-speed rate bound and zero
  // test, and a CUSUM on the wheel speeds' common-mode normalised innovation.
  bool sensor_checks = true;
  double repeat_false_alarm = 1e-6;  // a run of exact repeats this unlikely for the channel's learnt repeat rate: stuck
  double gyro_range = 0.0;           // rad/s: range of the yaw and roll gyros (0: unknown, no range check)
  double wheel_cusum_drift = 2.0;    // k of the CUSUM, in sigma of the wheels' mean normalised innovation
  double wheel_cusum_threshold = 10.0;  // h of the CUSUM
  double health_min_speed = 5.0;     // m/s: the CUSUM runs only above this estimated speed
  double fault_hold = 0.05;          // s: a detected fault keeps the health flag down this long after its last sign
  double intermittent_window = 0.1;  // s: two implausible readings of a wheel this close make it faulty
};

// Estimator parameters of a vehicle, at its nominal values (no errors).
// The wheel radius R (omega R is the wheel's rolling speed in the model) is
// the nominal tire's effective rolling radius when the vehicle names a .tir
// (v.tire_file, read here once): nominal_rolling_radius below. Without a tire
// file it is the vehicle file's wheel_radius_m.
EstimatorParams estimator_params_from_vehicle(const VehicleParams& v);

// Effective rolling radius (free-rolling v / omega) of the tire at the
// vehicle's static wheel loads and the tire's reference speed LONGVL: the mean
// of the two axles' MagicFormula::effective_rolling_radius, what the plant
// rolls on. One radius for the four wheels: the axles' loads differ, which
// leaves each axle a free-rolling slip of about +-(R_f - R_r) / (2 R) (sedan
// 5e-4, volvo_v40 1.1e-3), and the radius grows with speed (Q_V1).
double nominal_rolling_radius(const MagicFormula& tire, const VehicleParams& v);

// The tire's effective rolling radius at load fz and the reference speed
// LONGVL (two passes in omega), m.
double rolling_radius_at(const MagicFormula& tire, double fz);

// Applies the scenario's "estimator" object to *p. Keys (all optional):
//   form: "kalman_bucy" | "continuous_discrete"            ["kalman_bucy"]
//   mass_scale, yaw_inertia_scale, roll_inertia_scale, pad_friction_scale  [1]
//   rolling_resistance (bool) [false], fy_load_split (bool) [false]
//   max_substep_s [0.002]
//   q_v_m2_per_s3, q_r_rad2_per_s3, q_phi_rad2_per_s, q_omega_rad2_per_s3,
//   q_dfx_N2_per_s3, q_dfy_N2_per_s3, q_f_N2_per_s         (defaults above)
//   sigma_ax_mps2, sigma_ay_mps2, sigma_r_radps, sigma_p_radps,
//   sigma_omega_radps, sigma_vx_mps, sigma_vy_mps          (defaults above)
//   ax_model_error_mps2 [0]
//   x_bias_time_constant_s [0 = off], x_bias_sd_mps2 [0.1], x_bias_drift_mps2 [0.05],
//   x_bias_max_mps2 [0.5]
//   gss_x_m, gss_y_m                                       [0, 0]
//   wheel_teeth [48], wheel_speed_min_radps [2]
//   gating (bool) [true], gate_probability [0.9999], max_reject_time_s [0.05],
//   reject_inflation [1], downweight_outliers (bool) [false],
//   free_rolling (bool) [true], free_rolling_torque_Nm [20], free_slip [0.005]
//   free_rolling_settled (bool) [false], free_rolling_settle_s [0.005], free_rolling_dynamic_load (bool) [true],
//   free_rolling_loaded_radius (bool) [false], ay_lever_gyro_rdot (bool) [false], gyro_rdot_filter_s [0.05]
//   sensor_checks (bool) [true], repeat_false_alarm [1e-6], gyro_range_radps [0 = unknown],
//   wheel_cusum_drift [2], wheel_cusum_threshold [10], health_min_speed_mps [5],
//   fault_hold_s [0.05], intermittent_window_s [0.1]
//   adaptive_force_noise (bool) [true], force_noise_gain [0.5], force_noise_max_scale [1000],
//   force_noise_speed_bound (bool) [true], force_noise_max_speed_mps [0 = from the estimator's parameters],
//   common_mode_excludes_ax (bool) [true], ax_rejoin_on_agreement (bool) [true]
// Unknown key -> InputError naming it. Calls est.finish().
void parse_estimator_keys(JsonObject& est, EstimatorParams* p);

// The chi-square quantile for `dof` degrees of freedom (1..10) at
// probability `prob` (Wilson-Hilferty approximation, refined by Newton on the
// regularised incomplete gamma function).
double chi_square_quantile(int dof, double prob);

}  // namespace griplab
