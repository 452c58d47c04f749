#include "estimation/pitch_model.hpp"

#include <algorithm>
#include <cmath>

#include "common/units.hpp"

namespace griplab {

PitchModel::PitchModel(const EstimatorParams& p) {
  const double g = kGravity, L = p.a + p.b;
  m_ = p.mass;
  h_ = p.cg_height;
  radius_ = p.wheel_radius;
  drag_ = p.drag;
  double mu_sum = 0.0;
  for (int a = 0; a < kNumAxles; ++a) {
    mu_[a] = 2.0 * p.unsprung_mass[a];
    mu_sum += mu_[a];
    k_[a] = p.spring[a];
    c_[a] = p.damper[a];
    static_share_[a] = (a == kFront ? p.b : p.a) / L;
    n0_[a] = m_ * g * static_share_[a];
    s0_[a] = n0_[a] - mu_[a] * g;
  }
  kt_ = p.tire_vertical_stiffness;
  ct_ = p.tire_vertical_damping;
  travel_ = p.suspension_travel;
  k_stop_ = p.bump_stop_stiffness;
  // The sprung CG from the total CG (at x = 0, height h) and the unsprung
  // masses at the axles, at the wheel centre height R.
  ms_ = std::max(m_ - mu_sum, 0.1 * m_);
  const double xs = -(mu_[kFront] * p.a - mu_[kRear] * p.b) / ms_;
  hs_ = (m_ * h_ - mu_sum * radius_) / ms_;
  x_anchor_[kFront] = p.a - xs;
  x_anchor_[kRear] = -p.b - xs;
  // Iyy of the whole car less the parallel-axis shares (as the plant does).
  double is = p.pitch_inertia - ms_ * (xs * xs + (hs_ - h_) * (hs_ - h_));
  for (int a = 0; a < kNumAxles; ++a) {
    const double xa = a == kFront ? p.a : -p.b;
    is -= mu_[a] * (xa * xa + (radius_ - h_) * (radius_ - h_));
  }
  is_ = std::max(is, 0.3 * p.pitch_inertia);
  reset();
}

void PitchModel::reset() {
  x_.fill(0.0);
  load_ = n0_;
  pitch_accel_ = 0.0;
}

PitchModel::Input PitchModel::scaled(const Input& in) const {
  Input out = in;
  const double fd = -drag_ * in.vx * std::abs(in.vx);
  const double residual = m_ * in.ax - fd - (in.fx[kFront] + in.fx[kRear]);
  for (int a = 0; a < kNumAxles; ++a) out.fx[a] = in.fx[a] + residual * static_share_[a];
  return out;
}

void PitchModel::derivative(const State& x, const Input& in, State* xdot, PerAxle<double>* load) const {
  const double z = x[0], th = x[1], vz = x[4], vth = x[5];
  const double fd = -drag_ * in.vx * std::abs(in.vx);
  double heave = 0.0;
  double moment = (h_ - hs_) * fd;
  const double d = radius_ - hs_;
  for (int a = 0; a < kNumAxles; ++a) {
    const double za = x[2 + a], vza = x[6 + a];
    const double s = za - z + x_anchor_[a] * th;
    const double ds = vza - vz + x_anchor_[a] * vth;
    double stop = 0.0;
    if (s > travel_) stop = k_stop_ * (s - travel_);
    else if (s < -travel_) stop = k_stop_ * (s + travel_);
    const double spring = s0_[a] + 2.0 * (k_[a] * s + c_[a] * ds + stop);
    const double n = std::max(0.0, n0_[a] - 2.0 * (kt_ * za + ct_ * vza));
    const double hf = in.fx[a] - mu_[a] * in.ax;
    const double j = hf - spring * th;
    const double v = spring - j * th;
    heave += v - s0_[a];
    moment += d * j - x_anchor_[a] * spring - (in.spin_torque[a] + radius_ * in.fx[a]);
    (*xdot)[6 + a] = ((n - n0_[a]) - (v - s0_[a])) / mu_[a];
    if (load) (*load)[a] = n;
  }
  (*xdot)[0] = vz;
  (*xdot)[1] = vth;
  (*xdot)[2] = x[6];
  (*xdot)[3] = x[7];
  (*xdot)[4] = heave / ms_;
  (*xdot)[5] = moment / is_;
}

void PitchModel::substep(double h, const Input& in) {
  State k1, k2, k3, k4, y;
  derivative(x_, in, &k1, nullptr);
  for (int i = 0; i < kStates; ++i) y[i] = x_[i] + 0.5 * h * k1[i];
  derivative(y, in, &k2, nullptr);
  for (int i = 0; i < kStates; ++i) y[i] = x_[i] + 0.5 * h * k2[i];
  derivative(y, in, &k3, nullptr);
  for (int i = 0; i < kStates; ++i) y[i] = x_[i] + h * k3[i];
  derivative(y, in, &k4, nullptr);
  for (int i = 0; i < kStates; ++i) x_[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
}

void PitchModel::advance(double dt, const Input& in) {
  bool ok = dt > 0.0 && std::isfinite(in.ax) && std::isfinite(in.vx);
  for (int a = 0; a < kNumAxles; ++a) ok = ok && std::isfinite(in.fx[a]) && std::isfinite(in.spin_torque[a]);
  if (!ok) return;  // held (a non-finite input moves nothing)
  const Input u = scaled(in);
  const double span = std::min(dt, kMaxLead);
  const int n = static_cast<int>(std::ceil(span / kMaxSubstep - 1e-9));
  const double h = span / n;
  for (int i = 0; i < n; ++i) substep(h, u);
  bool finite = true;
  for (double v : x_) finite = finite && std::isfinite(v);
  if (!finite) {  // cannot happen for finite inputs; start again from static
    reset();
    return;
  }
  State xd;
  derivative(x_, u, &xd, &load_);
  pitch_accel_ = xd[5];
}

void PitchModel::settle(const Input& in) {
  // The slowest mode (pitch and heave, about 1.5 Hz at a damping ratio of
  // 0.3-0.4) has decayed to below 1e-6 after 10 s.
  for (int i = 0; i < 5; ++i) advance(kMaxLead, in);
}

}  // namespace griplab
