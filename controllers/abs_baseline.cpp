#include "controllers/abs_baseline.hpp"

#include <algorithm>
#include <cmath>

#include "common/units.hpp"

namespace griplab {

bool WheelKinematics::rolls_with(double v_held, double v_fast) const {
  // Not slipping against the fast wheel by the ABS slip threshold, while that
  // wheel runs where a tooth wheel gives a sample every period (see the
  // header).
  return v_fast >= std::max(min_speed_, kSignalLossMinSpeed) &&
         !(v_fast - v_held > slip_fraction_ * v_fast + slip_offset_);
}

void WheelKinematics::step(const SensorFrame& s, State* st) const {
  const bool loss_logic = timeout_ > 0.0;
  for (int w = 0; w < kNumWheels; ++w) {
    if (!s.has(omega_bit(w)) || !std::isfinite(s.omega[w])) continue;
    const double y = s.omega[w];
    // A frame may repeat a channel's last value between samples (the
    // harness's held frame): only a changed value is a fresh sample.
    const bool fresh_sample = !st->seen[w] || y != st->raw[w];
    if (loss_logic && st->seen[w]) {
      if (!(y > 0.0)) {
        if (st->open_circuit[w]) continue;
        // A 0 right after a fresh reading of a wheel that rolled with the
        // others: an open circuit.
        double v_other = 0.0;
        for (int q = 0; q < kNumWheels; ++q) {
          if (q != w && s.has(omega_bit(q)) && std::isfinite(s.omega[q])) {
            v_other = std::max(v_other, radius_ * s.omega[q]);
          }
        }
        if (fresh_sample && s.t - st->t_fresh[w] <= timeout_ && rolls_with(radius_ * st->omega[w], v_other)) {
          st->open_circuit[w] = true;
          continue;
        }
      } else {
        st->open_circuit[w] = false;
      }
    }
    if (fresh_sample) {
      st->raw[w] = y;
      st->t_fresh[w] = s.t;
    }
    if (!st->seen[w]) {
      st->seen[w] = true;
      st->omega[w] = y;
      st->t_last[w] = s.t;
      st->accel[w] = 0.0;
      continue;
    }
    if (st->follow[w] >= 0) {
      if (!fresh_sample) continue;
      // Rejoin: restart the speed here; the acceleration continues from the
      // substitute's (a derivative over the gap means nothing).
      st->follow[w] = -1;
      st->omega[w] = y;
      st->t_last[w] = s.t;
      continue;
    }
  const double h = s.t - st->t_last[w];
    if (!(h > 0.0)) continue;
    const double raw = radius_ * (s.omega[w] - st->omega[w]) / h;
    // Longer filtering at low speed, where the wheel-tire torsional mode is
    // lightly damped (its damping rate is v / relaxation length).
    const double v = radius_ * std::abs(s.omega[w]);
    const double tau = tau_ * std::clamp(v > 0.0 ? slow_speed_ / v : 4.0, 1.0, 4.0);
    st->accel[w] += (h / (tau + h)) * (raw - st->accel[w]);
    st->omega[w] = s.omega[w];
    st->t_last[w] = s.t;
  }
  if (!loss_logic) return;
  // Which wheels have lost their signal.
  double t_newest = -1e300;
  for (int w = 0; w < kNumWheels; ++w) {
    if (st->seen[w]) t_newest = std::max(t_newest, st->t_fresh[w]);
  }
  auto fresh = [&](int q) {
    return st->seen[q] && st->follow[q] < 0 && !st->open_circuit[q] && t_newest - st->t_fresh[q] <= timeout_;
  };
  double v_fresh = 0.0;
  for (int q = 0; q < kNumWheels; ++q) {
    if (fresh(q)) v_fresh = std::max(v_fresh, radius_ * st->omega[q]);
  }
  PerWheel<bool> lost{};
  bool any = false;
  for (int w = 0; w < kNumWheels; ++w) {
    lost[w] = st->follow[w] >= 0 ||
              (st->seen[w] && !fresh(w) && rolls_with(radius_ * st->omega[w], v_fresh));
    any = any || lost[w];
  }
  if (!any) return;
  // Substitutes: the axle partner, else the slowest wheel with a signal.
  for (int w = 0; w < kNumWheels; ++w) {
    if (!lost[w]) continue;
    const int partner = w ^ 1;  // fl<->fr, rl<->rr
    int q = -1;
    if (st->seen[partner] && !lost[partner]) {
      q = partner;
    } else {
      for (int c = 0; c < kNumWheels; ++c) {
        if (st->seen[c] && !lost[c] && (q < 0 || st->omega[c] < st->omega[q])) q = c;
      }
    }
    if (q < 0) continue;  // cannot happen: the newest wheel is fresh
    st->follow[w] = q;
    st->omega[w] = st->omega[q];
    st->accel[w] = st->accel[q];
  }
}

double ReferenceSpeed::extrapolation_decel(const State& st) const {
  // The physical bound: the car decelerates no faster than its brakes (and
  // the road torque that spins a recovering wheel up) can make it, and no
  // faster than any car can (ref_decel_max). A learnt slope below it made
  // the reference fall too slowly at the onset of ABS (the slope learnt
  // during the pedal ramp), so that the wheels showed slip they did not have.
  return std::max(p_.ref_decel_min, std::min(p_.ref_decel_max, st.decel_cap));
}

double ReferenceSpeed::rise_limit(bool braking) const {
  // Off the brakes the vehicle may accelerate (and the reference follows a
  // spinning wheel no faster than a strong car accelerates, 1 g).
  return braking ? p_.ref_accel_max : std::max(p_.ref_accel_max, kGravity);
}

void ReferenceSpeed::step(const PerWheel<double>& v_wheel, bool braking, bool in_cycle, double decel_cap, double dt,
                          State* st) const {
  double vmax = v_wheel[0];
  for (int w = 1; w < kNumWheels; ++w) vmax = std::max(vmax, v_wheel[w]);
  if (!std::isfinite(vmax)) vmax = st->v_ref;
  if (!st->initialized) {
    // Before the first wheel-speed sample every speed reads 0: starting the
    // reference there made it climb for seconds at the rise limit while the
    // car rolled at speed (every slip read far too small; the cause of most
    // of the baseline's lost distance and of the wheel lock on ice). It
    // starts at the first non-zero wheel speed instead.
    if (!(vmax > 0.0)) return;
    st->v_ref = vmax;
    st->vmax_prev = st->v_ref;
    st->decel_learnt = 0.0;
    st->initialized = true;
    return;
  }
  if (!(dt > 0.0)) return;
  st->t += dt;
  st->decel_cap = std::max(decel_cap, p_.ref_decel_min);
  const double lo = st->v_ref - extrapolation_decel(*st) * dt;
  const double hi = st->v_ref + rise_limit(braking) * dt;
  double v_new = std::max(0.0, std::clamp(vmax, lo, hi));
  st->extrapolating = vmax < lo;
  const double k = dt / (p_.ref_decel_filter + dt);
  const double wheel_decel = (st->vmax_prev - vmax) / dt;
  st->vmax_rate += (dt / (p_.abs_accel_filter + dt)) * (-wheel_decel - st->vmax_rate);
  if (!in_cycle) {
    st->rising = false;
    st->has_peak = false;
    if (!st->extrapolating) {
      // Tracking a stable wheel: learn the slope of the reference.
      const double slope_decel = std::max(0.0, (st->v_ref - v_new) / dt);
      st->decel_learnt += k * (slope_decel - st->decel_learnt);
    } else if (wheel_decel > st->decel_learnt && wheel_decel <= p_.ref_decel_max) {
      // The fastest wheel falls faster than the reference at a rate a vehicle
      // can decelerate (the onset of braking): learn upwards only. A locking
      // wheel (an implausible rate, or zero once locked) teaches nothing.
      st->decel_learnt += k * (wheel_decel - st->decel_learnt);
    }
  } else {
    // During ABS cycles the wheels run below the vehicle speed and recover to
    // it once per cycle: the vehicle deceleration is the slope between the
    // peaks of the fastest wheel's speed (Burckhardt's reference from the
    // re-acceleration maxima).
    // A recovery is a sustained re-acceleration, not one swing of the
    // wheel-tire oscillation.
    st->t_rising = st->vmax_rate > p_.ref_peak_rise ? st->t_rising + dt : 0.0;
    if (st->t_rising >= p_.ref_peak_rise_time) st->rising = true;
    if (st->rising && st->vmax_rate <= 0.0) {
      st->rising = false;
      if (st->has_peak && st->t - st->t_peak >= p_.ref_peak_interval) {
        const double h = st->t - st->t_peak;
        const double slope = (st->v_peak - vmax) / h;
        if (slope >= 0.0 && slope <= p_.ref_decel_max) {
          st->decel_learnt += (h / (p_.ref_decel_filter + h)) * (slope - st->decel_learnt);
        }
      }
      // A recovered wheel runs at most ref_peak_slip below the vehicle.
      v_new = std::min(v_new, std::max(vmax, 0.0) * (1.0 + p_.ref_peak_slip));
      st->has_peak = true;
      st->t_peak = st->t;
      st->v_peak = vmax;
    }
  }
  st->decel_learnt = std::min(st->decel_learnt, st->decel_cap);
  st->vmax_prev = vmax;
  st->v_ref = v_new;
}

bool BaselineAbs::slipping(double v_ref, double v_wheel) const {
  return v_ref - v_wheel > p_.abs_slip_threshold * v_ref + p_.abs_slip_offset;
}

double BaselineAbs::output(const WheelState& ws, double demand) {
  return active(ws) ? std::min(demand, ws.p_cmd) : demand;
}

void BaselineAbs::track(double p_applied, bool limiting, WheelState* ws) const {
  if (!limiting) {
    *ws = WheelState{};
    return;
  }
  // The other law holds the wheel near its peak: continue from there with a
  // slow build, as after a completed cycle.
  if (ws->phase == kAbsInactive || ws->phase == kAbsDump || ws->phase == kAbsHoldDecel) {
    ws->phase = kAbsSlowBuild;
    ws->t_phase = 0.0;
  }
  ws->p_cmd = p_applied;
  ws->p_last_dump = p_applied;
  ws->p_dump_start = p_applied;
  ws->lock_known = true;  // the other law held the wheel at its peak
  ws->t_at_demand = 0.0;
}

void BaselineAbs::step(const Input& in, State* st) const {
  for (int w = 0; w < kNumWheels; ++w) step_wheel(in, w, &st->wheel[w]);
  // A wheel without its signal runs the substitute's cycle (its own inputs
  // are the substitute's already): its command is that wheel's, within its
  // own demand.
  for (int w = 0; w < kNumWheels; ++w) {
    const int q = in.follow[w];
    if (q < 0 || q >= kNumWheels || q == w || in.follow[q] >= 0) continue;
    st->wheel[w] = st->wheel[q];
    st->wheel[w].p_cmd = std::clamp(st->wheel[w].p_cmd, 0.0, std::max(0.0, in.demand[w]));
  }
}

void BaselineAbs::step_wheel(const Input& in, int w, WheelState* ws) const {
  const double demand = in.demand[w];
  const double dt = in.dt;
  const double acc = in.accel[w];
  // Below the minimum speed, or without a demand, ABS is off.
  if (in.v_ref < p_.abs_min_speed || !(demand > 0.0)) {
    *ws = WheelState{};
    return;
  }
  const bool slip = slipping(in.v_ref, in.v_wheel[w]);
  // -a alone is not a lock tendency: at the onset of braking and at low speed
  // the wheel and the tire's carcass oscillate with large accelerations and
  // little slip.
  const bool some_slip = in.v_ref - in.v_wheel[w] > p_.abs_hold_slip * in.v_ref;
  const double minus_a = -p_.abs_decel_threshold;
  const double plus_a = p_.abs_accel_threshold;
  const double plus_A = p_.abs_accel_high_threshold;
  auto go = [ws](int phase) {
    ws->phase = phase;
    ws->t_phase = 0.0;
  };
  auto start_dump = [&]() {
    ws->p_dump_start = ws->p_cmd;
    ws->p_pulse_start = ws->p_cmd;
    go(kAbsDump);
  };
  ws->t_phase += dt;
  switch (ws->phase) {
    case kAbsInactive:
      if ((acc < minus_a && some_slip) || slip) {
        ws->p_cmd = std::clamp(in.p_actual[w], 0.0, demand);
        // No dump yet, so no lock pressure is known: a hold that ends
        // without slip re-builds at the fast rate (at the onset the pedal
        // ramp is still below the lock pressure).
        ws->p_last_dump = 0.0;
        ws->p_dump_start = 0.0;
        ws->lock_known = false;
        ws->t_at_demand = 0.0;
        if (slip) {
          start_dump();
        } else {
          go(kAbsHoldDecel);
        }
      }
      break;
    case kAbsHoldDecel:
      if (slip) {
        start_dump();
      } else if (acc > minus_a || !some_slip) {
        go(kAbsSlowBuild);
      }
      break;
    case kAbsDump:
      // Hold once the wheel stops decelerating hard (-a), after at least one
      // dump pulse.
      if ((acc > minus_a && ws->t_phase >= p_.abs_dump_pulse) ||
          ws->p_cmd <= (1.0 - p_.abs_dump_fraction) * ws->p_pulse_start) {
        // The wheel stopped locking somewhere between the dump's start and
        // end: the estimate of its lock pressure for the re-build.
        if (ws->p_cmd < ws->p_dump_start) {  // not after a dump pulse that followed a hold
          ws->p_last_dump = 0.5 * (ws->p_dump_start + ws->p_cmd);
          ws->lock_known = true;
        }
        go(kAbsHoldAfterDump);
      }
      break;
    case kAbsHoldAfterDump:
      if (acc > plus_A) {
        go(kAbsFastBuild);
      } else if (acc > plus_a) {
        go(kAbsHoldAccel);
      } else if ((slip || acc < minus_a) && ws->t_phase >= p_.abs_hold_time) {
        ws->p_pulse_start = ws->p_cmd;
        go(kAbsDump);  // the wheel does not recover yet: dump further
      } else if (!slip && ws->t_phase >= p_.abs_hold_time) {
        go(kAbsSlowBuild);
      }
      break;
    case kAbsHoldAccel:
      if (acc > plus_A) {
        go(kAbsFastBuild);
      } else if (acc < plus_a) {
        go(kAbsSlowBuild);
      }
      break;
    case kAbsFastBuild:
      if (acc < plus_A) go(kAbsHoldAccel);
      break;
    case kAbsSlowBuild:
      if (slip) {
        start_dump();
      } else if (acc < minus_a && some_slip) {
        go(kAbsHoldDecel);
      }
      break;
    default:
      go(kAbsInactive);
      break;
  }
  // Pressure rate of the phase.
  switch (ws->phase) {
    case kAbsDump:
      ws->p_cmd -= p_.abs_dump_rate * dt;
      break;
    case kAbsFastBuild:
      ws->p_cmd += p_.abs_fast_build_rate * dt;
      break;
    case kAbsSlowBuild: {
      // Fast up to a fraction of the last dump level, then a slow build
      // scaled by that level (the level that locked the wheel: a low-friction
      // road builds proportionally slower).
      const double fast_until = p_.abs_rebuild_fraction * ws->p_last_dump;
      const double slow = std::max(p_.abs_slow_build_rate * ws->p_last_dump, p_.abs_slow_build_min_rate);
      const double rate = !ws->lock_known || ws->p_cmd < fast_until ? p_.abs_fast_build_rate : slow;
      ws->p_cmd += rate * dt;
      if (ws->p_cmd >= demand) {
        ws->t_at_demand += dt;
        if (ws->t_at_demand >= p_.abs_exit_time) {
          *ws = WheelState{};
          return;
        }
      }
      break;
    }
    default:
      break;
  }
  if (!std::isfinite(ws->p_cmd)) ws->p_cmd = 0.0;
  ws->p_cmd = std::clamp(ws->p_cmd, 0.0, demand);
}

double front_yaw_moment_per_pa(const VehicleParams& v) {
  const double k = v.brake_gain[kFront], R = v.wheel_radius, t = v.track[kFront];
  if (!(k > 0.0) || !(R > 0.0) || !(t > 0.0)) return 0.0;
  return k / R * 0.5 * t;
}

AxleLogic::AxleLogic(const ControllerParams& p, double moment_per_pa)
    : p_(p), rate_(p.yaw_moment_delay_rate), initial_(p.yaw_moment_delay_initial) {
  if (moment_per_pa > 0.0 && std::isfinite(moment_per_pa) && p.yaw_moment_delay_moment_rate > 0.0) {
    rate_ = p.yaw_moment_delay_moment_rate / moment_per_pa;
    initial_ = p.yaw_moment_delay_moment_initial / moment_per_pa;
  }
}

double AxleLogic::build_up_rate(double speed) const {
  const double v0 = p_.yaw_moment_delay_reference_speed;
  if (!std::isfinite(speed) || !(v0 > 0.0)) return rate_;
  const double q = std::min(1.0, v0 / std::max(speed, 1.0));
  return rate_ * q * q;
}

void AxleLogic::apply(const PerWheel<bool>& limited, const PerWheel<double>& limit, double dt,
                      PerWheel<double>* pressure, State* st, double yaw_rate, double speed) const {
  PerWheel<double>& p = *pressure;
  // Front: yaw-moment build-up delay. Split friction shows as one front
  // wheel held by ABS far below the other's pressure (its limit below
  // yaw_moment_split_ratio times the other's): then the other may exceed it
  // only by an allowance that grows at a limited rate. On a uniform road the
  // two fronts cycle near the same level and each follows its own law.
  double low = 0.0, high = 0.0;
  bool split = false;
  int hi = kFL;
  if (limited[kFL] || limited[kFR]) {
    const int lo = !limited[kFR] || (limited[kFL] && limit[kFL] <= limit[kFR]) ? kFL : kFR;
    hi = lo == kFL ? kFR : kFL;
    low = limit[lo];
    high = p[hi];
    split = low < p_.yaw_moment_split_ratio * high;
  }
  const double rate = build_up_rate(speed);
  if (!split || rate <= 0.0) {
    st->front_split = false;
    st->allowance = initial_;
  } else {
    if (!st->front_split) {
      st->front_split = true;
      st->allowance = initial_;
    } else {
      // Yaw-rate gate: while the car yaws towards the high-friction side
      // faster than the gate (the driver's counter-steer is not holding it),
      // the allowance shrinks at the build-up rate instead of growing, down
      // to the initial difference. Unknown yaw rate or gate 0: it grows.
      const double towards_high = side_sign(hi) * yaw_rate;
      const bool yawing = p_.yaw_moment_yaw_rate_gate > 0.0 && std::isfinite(yaw_rate) &&
                          towards_high > p_.yaw_moment_yaw_rate_gate;
      if (yawing)
        st->allowance = std::max(initial_, st->allowance - rate * dt);
      else
        st->allowance += rate * dt;
    }
    const double cap = low + st->allowance;
    p[kFL] = std::min(p[kFL], cap);
    p[kFR] = std::min(p[kFR], cap);
  }
  // Rear: select-low.
  if (p_.rear_select_low && (limited[kRL] || limited[kRR])) {
    double low = limited[kRL] ? limit[kRL] : limit[kRR];
    if (limited[kRL] && limited[kRR]) low = std::min(limit[kRL], limit[kRR]);
    p[kRL] = std::min(p[kRL], low);
    p[kRR] = std::min(p[kRR], low);
  }
}

}  // namespace griplab
