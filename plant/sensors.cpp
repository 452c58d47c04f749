#include "plant/sensors.hpp"

#include <cmath>
#include <string>

#include "common/units.hpp"

namespace griplab {

namespace {

// --- Random numbers: splitmix64 seeding, xoshiro256**, Box-Muller. Written
// out so that a seed gives the same noise on every platform and library.
std::uint64_t splitmix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

std::uint64_t next_u64(std::uint64_t* s) {
  const std::uint64_t result = rotl(s[1] * 5, 7) * 9;
  const std::uint64_t t = s[1] << 17;
  s[2] ^= s[0];
  s[3] ^= s[1];
  s[1] ^= s[2];
  s[0] ^= s[3];
  s[2] ^= t;
  s[3] = rotl(s[3], 45);
  return result;
}

double uniform01(std::uint64_t* s) { return (next_u64(s) >> 11) * 0x1.0p-53; }

double gaussian(std::uint64_t* s) {
  const double u1 = 1.0 - uniform01(s);  // (0, 1]
  const double u2 = uniform01(s);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

void seed_stream(SensorSuite::NoiseState& st, std::uint64_t seed, std::uint64_t channel, const NoiseModel& m) {
  std::uint64_t x = seed ^ (0xD1B54A32D192ED03ull * (channel + 1));
  for (auto& r : st.rng) r = splitmix64(x);
  st.bias = m.bias + m.bias_sd * gaussian(st.rng);
}

double quantise(double x, double q) { return q > 0.0 ? q * std::round(x / q) : x; }

// --- Parsing.
void parse_noise(JsonObject& o, NoiseModel& m, const std::string& unit, double scale) {
  m.enabled = o.boolean_or("enabled", m.enabled);
  m.noise_sd = scale * o.nonnegative_or("noise_sd_" + unit, m.noise_sd / scale);
  m.bias = scale * o.number_or("bias_" + unit, m.bias / scale);
  m.bias_sd = scale * o.nonnegative_or("bias_sd_" + unit, m.bias_sd / scale);
  m.bias_walk = scale * o.nonnegative_or("bias_walk_" + unit + "_per_sqrt_s", m.bias_walk / scale);
  m.quantum = scale * o.nonnegative_or("quantum_" + unit, m.quantum / scale);
}

void parse_group_common(JsonObject& o, bool& enabled, double& rate) {
  enabled = o.boolean_or("enabled", enabled);
  rate = o.positive_or("rate_hz", rate);
}

// A group whose noise keys sit in the group object itself.
template <class G>
void parse_flat_group(JsonObject& parent, const std::string& key, G& g, const std::string& unit, double scale) {
  if (!parent.has(key)) return;
  JsonObject o = parent.object(key);
  g.enabled = o.boolean_or("enabled", g.enabled);
  g.rate_hz = o.positive_or("rate_hz", g.rate_hz);
  g.noise.enabled = true;
  const bool en = g.enabled;
  parse_noise(o, g.noise, unit, scale);
  g.enabled = en && g.noise.enabled;
  o.finish();
}

void parse_channel(JsonObject& parent, const std::string& key, NoiseModel& m, const std::string& unit) {
  if (!parent.has(key)) return;
  JsonObject o = parent.object(key);
  parse_noise(o, m, unit, 1.0);
  o.finish();
}

}  // namespace

SensorConfig parse_sensor_config(JsonObject& s) {
  SensorConfig c;
  if (s.has("imu")) {
    JsonObject o = s.object("imu");
    parse_group_common(o, c.imu.enabled, c.imu.rate_hz);
    parse_channel(o, "ax", c.imu.ax, "mps2");
    parse_channel(o, "ay", c.imu.ay, "mps2");
    parse_channel(o, "r", c.imu.r, "rad_per_s");
    parse_channel(o, "p", c.imu.p, "rad_per_s");
    o.finish();
  }
  if (s.has("wheel_speed")) {
    JsonObject o = s.object("wheel_speed");
    parse_group_common(o, c.wheel_speed.enabled, c.wheel_speed.rate_hz);
    c.wheel_speed.teeth = o.integer_or("teeth", c.wheel_speed.teeth);
    if (c.wheel_speed.teeth < 1 || c.wheel_speed.teeth > 1000) o.fail("teeth", "expected an integer between 1 and 1000");
    c.wheel_speed.timer_resolution = o.nonnegative_or("timer_resolution_s", c.wheel_speed.timer_resolution);
    c.wheel_speed.noise_rel = o.nonnegative_or("noise_rel", c.wheel_speed.noise_rel);
    c.wheel_speed.min_speed = o.nonnegative_or("min_speed_rad_per_s", c.wheel_speed.min_speed);
    o.finish();
  }
  parse_flat_group(s, "steer", c.steer, "rad", 1.0);
  parse_flat_group(s, "pressure", c.pressure, "bar", bar_to_pa(1.0));
  parse_flat_group(s, "drive_torque", c.drive_torque, "Nm", 1.0);
  parse_flat_group(s, "tierod", c.tierod, "N", 1.0);
  if (s.has("ground_speed")) {
    JsonObject o = s.object("ground_speed");
    parse_group_common(o, c.ground_speed.enabled, c.ground_speed.rate_hz);
    c.ground_speed.x = o.number_or("x_m", c.ground_speed.x);
    c.ground_speed.y = o.number_or("y_m", c.ground_speed.y);
    c.ground_speed.z = o.number_or("z_m", c.ground_speed.z);
    parse_channel(o, "vx", c.ground_speed.vx, "mps");
    parse_channel(o, "vy", c.ground_speed.vy, "mps");
    o.finish();
  }
  if (s.has("faults")) c.faults = parse_sensor_faults(s, "faults");
  s.finish();
  return c;
}

bool SensorSuite::Group::due(double t) {
  if (t + 1e-9 * period < next_t) return false;
  // Next grid point k * period strictly after t.
  const double k = std::floor(t / period + 1e-9) + 1.0;
  next_t = k * period;
  return true;
}

SensorSuite::SensorSuite(const SensorConfig& config, const VehicleParams& vehicle, std::uint64_t seed)
    : config_(config), vehicle_(vehicle), faults_(config.faults, seed) {
  imu_.period = 1.0 / config_.imu.rate_hz;
  wheel_.period = 1.0 / config_.wheel_speed.rate_hz;
  steer_.period = 1.0 / config_.steer.rate_hz;
  pressure_.period = 1.0 / config_.pressure.rate_hz;
  drive_.period = 1.0 / config_.drive_torque.rate_hz;
  ground_.period = 1.0 / config_.ground_speed.rate_hz;
  tierod_.period = 1.0 / config_.tierod.rate_hz;
  // One stream per channel, keyed by a fixed channel number.
  seed_stream(ns_ax_, seed, 0, config_.imu.ax);
  seed_stream(ns_ay_, seed, 1, config_.imu.ay);
  seed_stream(ns_r_, seed, 2, config_.imu.r);
  seed_stream(ns_p_, seed, 3, config_.imu.p);
  seed_stream(ns_steer_, seed, 4, config_.steer.noise);
  seed_stream(ns_vx_, seed, 5, config_.ground_speed.vx);
  seed_stream(ns_vy_, seed, 6, config_.ground_speed.vy);
  NoiseModel wheel_noise{true, config_.wheel_speed.noise_rel, 0, 0, 0, 0};
  for (int w = 0; w < kNumWheels; ++w) {
    seed_stream(ns_press_[w], seed, 10 + w, config_.pressure.noise);
    seed_stream(ns_drive_[w], seed, 20 + w, config_.drive_torque.noise);
    seed_stream(ns_wheel_[w], seed, 30 + w, wheel_noise);
  }
  for (int s = 0; s < kNumAxles; ++s) seed_stream(ns_tierod_[s], seed, 40 + s, config_.tierod.noise);
}

double SensorSuite::noisy(const NoiseModel& m, NoiseState& s, double x, double dt_since) {
  if (m.bias_walk > 0.0 && dt_since > 0.0) s.bias += m.bias_walk * std::sqrt(dt_since) * gaussian(s.rng);
  const double n = m.noise_sd > 0.0 ? m.noise_sd * gaussian(s.rng) : 0.0;
  return quantise(x + s.bias + n, m.quantum);
}

bool SensorSuite::sample(const TruthFrame& T, SensorFrame* out) {
  const double t = T.t;
  const double dt = first_ ? 0.0 : t - last_t_;
  if (first_) {
    // Samples fall on the grid k * period of each group, from the first call on.
    for (Group* g : {&imu_, &wheel_, &steer_, &pressure_, &drive_, &ground_, &tierod_})
      g->next_t = g->period * std::ceil(t / g->period - 1e-9);
  }
  out->t = t;
  out->valid = 0;

  // Tooth wheels advance every call (edges are timed inside the step).
  const SensorConfig::WheelSpeed& ws = config_.wheel_speed;
  const double pitch = 2.0 * kPi / ws.teeth;
  for (int w = 0; w < kNumWheels; ++w) {
    ToothWheel& tw = tooth_[w];
    const double travel = std::abs(T.omega[w]) * dt;
    const double a0 = tw.angle, a1 = tw.angle + travel;
    while (travel > 0.0 && tw.next_edge <= a1) {
      double te = t - dt + (tw.next_edge - a0) / travel * dt;
      if (ws.timer_resolution > 0.0) te = ws.timer_resolution * std::floor(te / ws.timer_resolution);
      if (tw.window_first_t < 0.0) {
        tw.window_first_t = te;
        tw.window_edges = 0;
      } else {
        ++tw.window_edges;
      }
      tw.last_edge_t = te;
      tw.next_edge += pitch;
    }
    tw.angle = a1;
    // Keep the numbers small on long runs.
    if (tw.angle > 1e4) {
      tw.angle -= 1e4;
      tw.next_edge -= 1e4;
    }
  }

  if (config_.imu.enabled && imu_.due(t)) {
    const double dts = first_ ? 0.0 : t - imu_last_t_;
    imu_last_t_ = t;
    // Specific force at the IMU point in the body frame: rotate the CG
    // acceleration (yaw frame) and gravity into the body, add the lever terms.
    const double cf = std::cos(T.phi), sf = std::sin(T.phi), ct = std::cos(T.theta), st = std::sin(T.theta);
    const double azg = T.az + kGravity;
    const double w1 = ct * T.ax - st * azg, w2 = T.ay, w3 = st * T.ax + ct * azg;  // Ry^T (a - g)
    double fx = w1, fy = cf * w2 + sf * w3;
    const double rx = vehicle_.imu_x, ry = vehicle_.imu_y, rz = vehicle_.imu_z;
    const double p = T.p, q = T.q, r = T.r;
    // alpha x r + omega x (omega x r), x and y components.
    const double wr = p * rx + q * ry + r * rz;
    const double w2n = p * p + q * q + r * r;
    fx += (T.qdot * rz - T.rdot * ry) + (p * wr - w2n * rx);
    fy += (T.rdot * rx - T.pdot * rz) + (q * wr - w2n * ry);
    const SensorConfig::Imu& c = config_.imu;
    if (c.ax.enabled) { out->ax = noisy(c.ax, ns_ax_, fx, dts); out->valid |= kHasAx; }
    if (c.ay.enabled) { out->ay = noisy(c.ay, ns_ay_, fy, dts); out->valid |= kHasAy; }
    if (c.r.enabled) { out->r = noisy(c.r, ns_r_, T.r, dts); out->valid |= kHasR; }
    if (c.p.enabled) { out->p = noisy(c.p, ns_p_, T.p, dts); out->valid |= kHasP; }
  }

  if (ws.enabled && wheel_.due(t)) {
    const double timeout = ws.min_speed > 0.0 ? pitch / ws.min_speed : 1.0;
    for (int w = 0; w < kNumWheels; ++w) {
      ToothWheel& tw = tooth_[w];
      const double noise = gaussian(ns_wheel_[w].rng);  // drawn every sample: streams stay aligned
      if (tw.window_edges > 0 && tw.last_edge_t > tw.window_first_t) {
        tw.last_reading = tw.window_edges * pitch / (tw.last_edge_t - tw.window_first_t);
        tw.window_first_t = tw.last_edge_t;  // the last edge opens the next window
        tw.window_edges = 0;
      } else if (tw.last_edge_t < 0.0 || t - tw.last_edge_t > timeout) {
        tw.last_reading = 0.0;
      } else {
        // No complete period in this window: no new reading (an ECU knows no
        // edge came; the controllers keep the last value, the log leaves the
        // cell empty).
        continue;
      }
      double y = tw.last_reading * (1.0 + ws.noise_rel * noise);
      if (tw.last_reading < ws.min_speed) y = 0.0;
      out->omega[w] = y;
      out->valid |= omega_bit(w);
    }
  }

  if (config_.steer.enabled && steer_.due(t)) {
    // The steering-wheel angle behind the road-wheel angles: the mean front
    // rack angle times the ratio (what the column sensor reads).
    out->steer_sw = noisy(config_.steer.noise, ns_steer_, T.steer_sw, 0.0);
    out->valid |= kHasSteer;
  }

  if (config_.pressure.enabled && pressure_.due(t)) {
    for (int w = 0; w < kNumWheels; ++w) out->pbrake[w] = noisy(config_.pressure.noise, ns_press_[w], T.pressure[w], 0.0);
    out->valid |= kHasPressure;
  }

  if (config_.drive_torque.enabled && drive_.due(t)) {
    for (int w = 0; w < kNumWheels; ++w) out->drive_torque[w] = noisy(config_.drive_torque.noise, ns_drive_[w], T.drive_torque[w], 0.0);
    out->valid |= kHasDriveTorque;
  }

  if (config_.ground_speed.enabled && ground_.due(t)) {
    const double dts = first_ ? 0.0 : t - ground_last_t_;
    ground_last_t_ = t;
    const SensorConfig::GroundSpeed& g = config_.ground_speed;
    // Velocity of the mounting point: v_CG + omega x r (horizontal part).
    const double vx = T.vx + T.q * g.z - T.r * g.y;
    const double vy = T.vy + T.r * g.x - T.p * g.z;
    if (g.vx.enabled) { out->vx = noisy(g.vx, ns_vx_, vx, dts); out->valid |= kHasVx; }
    if (g.vy.enabled) { out->vy = noisy(g.vy, ns_vy_, vy, dts); out->valid |= kHasVy; }
  }

  if (config_.tierod.enabled && tierod_.due(t)) {
    // Ray's white paper, eqs. (1, 2).
    for (int s = 0; s < kNumAxles; ++s) {
      const int w = s == 0 ? kFL : kFR;
      const double f = vehicle_.tierod_cz * T.fz[w] + vehicle_.tierod_cy * T.fy[w] + vehicle_.tierod_cm * T.mz[w];
      out->tierod[s] = noisy(config_.tierod.noise, ns_tierod_[s], f, 0.0);
    }
    out->valid |= kHasTierod;
  }

  // Every fresh sample of the stamped channels carries its measurement time
  // (the faults may replace it: a delayed sample keeps its own).
  for (int c = 0; c < SensorFrame::kStampedChannels; ++c)
    if (out->valid & (1u << c)) out->sample_t[c] = t;
  faults_.apply(out);
  first_ = false;
  last_t_ = t;
  return out->valid != 0;
}

}  // namespace griplab
