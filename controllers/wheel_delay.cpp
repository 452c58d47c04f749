#include "controllers/wheel_delay.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

WheelDelayPredictor::WheelDelayPredictor(const VehicleParams& v, double filter_time)
    : inertia_(v.wheel_inertia), filter_time_(std::max(0.0, filter_time)) {}

double WheelDelayPredictor::torque_integral(int w, double a, double b, const State& st) {
  if (st.count == 0 || !(b >= a)) return kNaN;
  const int oldest = (st.head - st.count + 1 + kHistory) % kHistory;
  if (a < st.t[oldest]) return kNaN;
  double sum = 0.0;
  // After the newest step the torque is taken as constant.
  const double t_new = st.t[st.head];
  const double q_new = st.torque[st.head][w];
  if (b > t_new) sum += q_new * (b - std::max(a, t_new));
  // Segments [t_i, t_{i+1}], newest first, until they end before a.
  int i = st.head;
  for (int n = 1; n < st.count; ++n) {
    const int j = (i - 1 + kHistory) % kHistory;  // the step before i
    const double t0 = st.t[j], t1 = st.t[i];
    if (t1 <= a) break;
    const double lo = std::max(a, t0), hi = std::min(b, t1);
    if (hi > lo && t1 > t0) {
      const double q0 = st.torque[j][w], q1 = st.torque[i][w];
      const double f0 = (lo - t0) / (t1 - t0), f1 = (hi - t0) / (t1 - t0);
      sum += (hi - lo) * (q0 + 0.5 * (f0 + f1) * (q1 - q0));
    }
    i = j;
  }
  return sum;
}

void WheelDelayPredictor::step(double t, const PerWheel<double>& brake_torque, const SensorFrame& s, State* st) const {
  if (!std::isfinite(t)) return;
  // A step at the time of the newest one replaces it (no zero-length segment).
  if (st->count > 0 && t <= st->t[st->head]) {
    if (t == st->t[st->head]) st->torque[st->head] = brake_torque;
  } else {
    st->head = (st->head + 1) % kHistory;
    st->t[st->head] = t;
    st->torque[st->head] = brake_torque;
    st->count = std::min(st->count + 1, kHistory);
  }
  for (int w = 0; w < kNumWheels; ++w) {
    const int c = 4 + w;
    if (!s.has(omega_bit(w)) || !std::isfinite(s.omega[w])) continue;
    const double stamp = s.sample_time(c);
    if (!std::isfinite(stamp) || stamp == st->last_stamp[w]) continue;  // no new message
    st->last_stamp[w] = stamp;
    st->stale[w] = stamp < s.t;
    if (std::isfinite(st->newest_t[w]) && !(stamp > st->newest_t[w])) continue;  // old news
    const double y = s.omega[w];
    if (std::isfinite(st->newest_t[w])) {
      const double h = stamp - st->newest_t[w];
      const double tb = torque_integral(w, st->newest_t[w], stamp, *st);
      if (std::isfinite(tb)) {
        const double d = inertia_ * (y - st->newest_omega[w]) / h + tb / h;
        if (st->have_torque[w]) {
          st->tire_torque[w] += (h / (filter_time_ + h)) * (d - st->tire_torque[w]);
        } else {
          st->tire_torque[w] = d;
          st->have_torque[w] = true;
        }
      }
    }
    st->newest_t[w] = stamp;
    st->newest_omega[w] = y;
  }
}

double WheelDelayPredictor::predict(int w, double t, const State& st) const {
  if (!st.stale[w] || !st.have_torque[w] || !std::isfinite(st.newest_t[w]) || !(inertia_ > 0.0)) return kNaN;
  const double t0 = st.newest_t[w];
  if (!(t >= t0)) return kNaN;
  const double tb = torque_integral(w, t0, t, st);
  if (!std::isfinite(tb)) return kNaN;
  const double omega = st.newest_omega[w] + (st.tire_torque[w] * (t - t0) - tb) / inertia_;
  return std::max(0.0, omega);
}

}  // namespace griplab
