#include "estimation/noise_identification.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "estimation/tire_force_estimator.hpp"

namespace griplab {

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

// Channel accessors over SensorFrames.
struct Chan {
  std::uint32_t bit;
  double (*get)(const SensorFrame&);
};
const Chan kChans[] = {
    {kHasAx, [](const SensorFrame& f) { return f.ax; }},
    {kHasAy, [](const SensorFrame& f) { return f.ay; }},
    {kHasR, [](const SensorFrame& f) { return f.r; }},
    {kHasP, [](const SensorFrame& f) { return f.p; }},
    {omega_bit(0), [](const SensorFrame& f) { return f.omega[0]; }},
    {omega_bit(1), [](const SensorFrame& f) { return f.omega[1]; }},
    {omega_bit(2), [](const SensorFrame& f) { return f.omega[2]; }},
    {omega_bit(3), [](const SensorFrame& f) { return f.omega[3]; }},
    {kHasVx, [](const SensorFrame& f) { return f.vx; }},
    {kHasVy, [](const SensorFrame& f) { return f.vy; }},
};
constexpr int kNChan = 10;

double median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const std::size_t k = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// Second differences of the fresh samples of channel c in frames [i0, i1).
std::vector<double> second_differences(const std::vector<SensorFrame>& f, std::size_t i0, std::size_t i1, int c) {
  std::vector<double> y, d;
  for (std::size_t i = i0; i < i1; ++i)
    if (f[i].has(kChans[c].bit)) y.push_back(kChans[c].get(f[i]));
  for (std::size_t k = 1; k + 1 < y.size(); ++k) d.push_back(y[k + 1] - 2.0 * y[k] + y[k - 1]);
  return d;
}

// Robust white-noise sd from second differences: 1.4826 MAD / sqrt(6).
double sigma_from(const std::vector<double>& d) {
  if (d.size() < 10) return kNaN;
  const double med = median(d);
  std::vector<double> a(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) a[i] = std::abs(d[i] - med);
  return 1.4826 * median(a) / std::sqrt(6.0);
}

// Spread of the second differences of channel c in a window (the noise plus
// whatever the signal's curvature adds): RMS.
double spread(const std::vector<SensorFrame>& f, std::size_t i0, std::size_t i1, int c) {
  const auto d = second_differences(f, i0, i1, c);
  if (d.size() < 3) return kNaN;
  double s = 0.0;
  for (double x : d) s += x * x;
  return std::sqrt(s / d.size());
}

}  // namespace

SensorNoiseEstimate identify_sensor_noise(const std::vector<SensorFrame>& f, double window_s, double wheel_radius) {
  SensorNoiseEstimate out;
  if (f.size() < 3) return out;
  // Windows of window_s, half-overlapping.
  std::vector<std::pair<std::size_t, std::size_t>> win;
  const double t0 = f.front().t, t1 = f.back().t;
  for (double a = t0; a + window_s <= t1 + 1e-9 || win.empty(); a += 0.5 * window_s) {
    const auto lo = std::lower_bound(f.begin(), f.end(), a, [](const SensorFrame& x, double t) { return x.t < t; });
    const auto hi = std::lower_bound(f.begin(), f.end(), a + window_s, [](const SensorFrame& x, double t) { return x.t < t; });
    win.emplace_back(lo - f.begin(), hi - f.begin());
    if (a + window_s > t1) break;
  }
  // Steadiness score: sum over the motion channels present of the window's
  // second-difference RMS, normalised by that channel's median over windows.
  const int score_ch[] = {0, 1, 2, 4, 5, 6, 7};
  std::vector<double> score(win.size(), 0.0);
  for (int c : score_ch) {
    std::vector<double> s(win.size());
    for (std::size_t w = 0; w < win.size(); ++w) s[w] = spread(f, win[w].first, win[w].second, c);
    std::vector<double> fin;
    for (double x : s)
      if (std::isfinite(x)) fin.push_back(x);
    const double med = median(fin);
    if (!(med > 0.0)) continue;
    for (std::size_t w = 0; w < win.size(); ++w) score[w] += std::isfinite(s[w]) ? s[w] / med : 1e3;
  }
  std::size_t best = 0;
  for (std::size_t w = 1; w < win.size(); ++w)
    if (score[w] < score[best]) best = w;
  const auto [i0, i1] = win[best];
  out.t_from = f[i0].t;
  out.t_to = f[std::max(i0, i1 - 1)].t;
  double sig[kNChan];
  for (int c = 0; c < kNChan; ++c) sig[c] = sigma_from(second_differences(f, i0, i1, c));
  out.sigma_ax = sig[0];
  out.sigma_ay = sig[1];
  out.sigma_r = sig[2];
  out.sigma_p = sig[3];
  // Wheel speeds: the RMS over the wheels that have a value.
  double s2 = 0.0, v = 0.0;
  int n = 0, nv = 0;
  for (int w = 0; w < 4; ++w)
    if (std::isfinite(sig[4 + w])) s2 += sig[4 + w] * sig[4 + w], ++n;
  out.sigma_omega = n ? std::sqrt(s2 / n) : kNaN;
  for (std::size_t i = i0; i < i1; ++i)
    for (int w = 0; w < 4; ++w)
      if (f[i].has(omega_bit(w))) v += f[i].omega[w] * wheel_radius, ++nv;
  out.mean_speed = nv ? v / nv : 0.0;
  out.sigma_vx = sig[8];
  out.sigma_vy = sig[9];
  return out;
}

double innovation_log_likelihood(const std::vector<SensorFrame>& frames, const EstimatorParams& p) {
  TireForceEstimator est(p);
  double L = 0.0;
  for (const SensorFrame& f : frames) {
    est.update(f);
    const auto& info = est.filter().last_update();
    if (info.dof == 0) continue;
    double lds = 0.0;
    for (int c = 0; c < kEstMeasurements; ++c)
      if (info.used & (1u << c)) lds += std::log(info.innovation_var(c));
    L += -0.5 * (info.nis + lds);
  }
  return L;
}

NoiseIdentResult identify_noise(const std::vector<SensorFrame>& frames, const EstimatorParams& base,
                                const NoiseIdentOptions& opt) {
  NoiseIdentResult res;
  res.sensor = identify_sensor_noise(frames, opt.window_s, base.wheel_radius);
  EstimatorParams p = base;
  auto put = [&](const char* key, double v, double* field) {
    if (std::isfinite(v) && v > 0.0) {
      *field = v;
      res.keys.emplace_back(key, v);
    } else {
      res.notes.push_back(std::string(key) + ": channel absent or too few samples in the steady segment; kept " +
                          std::to_string(*field));
    }
  };
  if (opt.sensor_noise) {
    put("sigma_ax_mps2", res.sensor.sigma_ax, &p.sigma_ax);
    put("sigma_ay_mps2", res.sensor.sigma_ay, &p.sigma_ay);
    put("sigma_r_radps", res.sensor.sigma_r, &p.sigma_r);
    put("sigma_p_radps", res.sensor.sigma_p, &p.sigma_p);
    put("sigma_omega_radps", res.sensor.sigma_omega, &p.sigma_omega);
    put("sigma_vx_mps", res.sensor.sigma_vx, &p.sigma_vx);
    put("sigma_vy_mps", res.sensor.sigma_vy, &p.sigma_vy);
  }
  if (!opt.process_noise) return res;

  // Coordinate search of the innovation likelihood over multipliers of the
  // intensity groups.
  struct Q {
    const char* key;
    double EstimatorParams::*field;
  };
  const Q qs[] = {{"q_dfx_N2_per_s3", &EstimatorParams::q_dfx},
                  {"q_dfy_N2_per_s3", &EstimatorParams::q_dfy},
                  {"q_v_m2_per_s3", &EstimatorParams::q_v},
                  {"q_r_rad2_per_s3", &EstimatorParams::q_r},
                  {"q_phi_rad2_per_s", &EstimatorParams::q_phi},
                  {"q_omega_rad2_per_s3", &EstimatorParams::q_omega}};
  double best = innovation_log_likelihood(frames, p);
  for (int sweep = 0; sweep < opt.sweeps; ++sweep) {
    bool moved = false;
    for (const Q& q : qs) {
      const double q0 = p.*q.field;
      double bq = q0;
      for (double m : opt.grid) {
        if (m == 1.0) continue;
        EstimatorParams t = p;
        t.*q.field = q0 * (sweep == 0 ? m : std::sqrt(std::sqrt(m)));  // finer steps on later sweeps
        const double L = innovation_log_likelihood(frames, t);
        if (std::isfinite(L) && L > best) best = L, bq = t.*q.field;
      }
      if (bq != q0) moved = true;
      p.*q.field = bq;
    }
    if (!moved) break;
  }
  for (const Q& q : qs) res.keys.emplace_back(q.key, p.*q.field);
  res.log_likelihood = best;
  return res;
}

Json NoiseIdentResult::noise_file() const {
  Json j = Json::object();
  for (const auto& [k, v] : keys) j[k] = v;
  return j;
}

}  // namespace griplab
