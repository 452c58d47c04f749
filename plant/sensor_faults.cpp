#include "plant/sensor_faults.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "common/error.hpp"
#include "common/wheel.hpp"

namespace griplab {

namespace {

struct TypeName {
  SensorFaultType type;
  const char* name;
};
constexpr TypeName kTypes[] = {
    {SensorFaultType::kWheelSpeedDropout, "wheel_speed_dropout"},
    {SensorFaultType::kWheelSpeedStuck, "wheel_speed_stuck"},
    {SensorFaultType::kWheelSpeedSpikes, "wheel_speed_spikes"},
    {SensorFaultType::kImuBiasStep, "imu_bias_step"},
    {SensorFaultType::kGyroSaturation, "gyro_saturation"},
    {SensorFaultType::kLostSamples, "lost_samples"},
    {SensorFaultType::kDelayedSamples, "delayed_samples"},
};

// splitmix64 as the generator (Steele, Lea, Flood 2014): one 64-bit word of
// state per fault, the same sequence on every platform.
std::uint64_t next_u64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double uniform01(std::uint64_t& x) { return (next_u64(x) >> 11) * 0x1.0p-53; }

// The value of channel `ch` (bit position of its SensorBit) in a frame.
double& channel_value(SensorFrame& f, int ch) {
  switch (ch) {
    case 0: return f.ax;
    case 1: return f.ay;
    case 2: return f.r;
    case 3: return f.p;
    default: return f.omega[ch - 4];
  }
}

int parse_wheel(JsonObject& o, const std::string& key) {
  const std::string n = o.string(key);
  for (int w = 0; w < kNumWheels; ++w)
    if (n == kWheelNames[w]) return w;
  o.fail(key, "expected one of fl, fr, rl, rr, got '" + n + "'");
}

std::uint32_t parse_axis(JsonObject& o, const std::string& key, bool gyro_only) {
  const std::string n = o.string(key);
  if (n == "r") return kHasR;
  if (n == "p") return kHasP;
  if (!gyro_only && n == "ax") return kHasAx;
  if (!gyro_only && n == "ay") return kHasAy;
  o.fail(key, std::string(gyro_only ? "expected one of r, p" : "expected one of ax, ay, r, p") + ", got '" + n + "'");
}

std::uint32_t parse_channel(JsonObject& o, const std::string& key) {
  const std::string n = o.string(key);
  if (n == "imu") return kFaultImuChannels;
  if (n == "wheel_speed") return kFaultWheelChannels;
  const char* imu[] = {"ax", "ay", "r", "p"};
  for (int c = 0; c < 4; ++c)
    if (n == imu[c]) return 1u << c;
  for (int w = 0; w < kNumWheels; ++w)
    if (n == "omega_" + std::string(kWheelNames[w])) return omega_bit(w);
  o.fail(key, "expected one of ax, ay, r, p, omega_fl, omega_fr, omega_rl, omega_rr, imu, wheel_speed, got '" + n + "'");
}

double parse_probability(JsonObject& o) {
  const double p = o.number("probability");
  if (!(p > 0.0 && p <= 1.0)) o.fail("probability", "expected a probability in (0, 1]");
  return p;
}

}  // namespace

const char* to_string(SensorFaultType t) {
  for (const TypeName& n : kTypes)
    if (n.type == t) return n.name;
  return "?";
}

std::vector<SensorFault> parse_sensor_faults(JsonObject& parent, const std::string& key) {
  std::vector<SensorFault> out;
  const Json& arr = parent.raw(key);
  if (!arr.is_array()) parent.fail(key, "expected an array of fault objects, got " + json_type_name(arr));
  if (arr.size() > static_cast<std::size_t>(kMaxSensorFaults))
    parent.fail(key, "expected at most " + std::to_string(kMaxSensorFaults) + " faults");
  for (std::size_t i = 0; i < arr.size(); ++i) {
    JsonObject o(arr[i], parent.file(), parent.key_path(key + "[" + std::to_string(i) + "]"));
    SensorFault f;
    const std::string type = o.string("type");
    bool known = false;
    for (const TypeName& n : kTypes)
      if (type == n.name) f.type = n.type, known = true;
    if (!known) {
      std::string names;
      for (const TypeName& n : kTypes) names += std::string(names.empty() ? "" : ", ") + n.name;
      o.fail("type", "expected one of " + names + ", got '" + type + "'");
    }
    f.start = o.nonnegative_or("start_s", 0.0);
    if (o.has("end_s")) {
      f.end = o.number("end_s");
      if (!(f.end > f.start)) o.fail("end_s", "expected end_s > start_s");
    } else {
      o.accept("end_s");
    }
    switch (f.type) {
      case SensorFaultType::kWheelSpeedDropout: {
        f.channels = omega_bit(parse_wheel(o, "wheel"));
        const std::string mode = o.string_or("output", "invalid");
        if (mode == "zero") f.output_zero = true;
        else if (mode != "invalid") o.fail("output", "expected one of invalid, zero, got '" + mode + "'");
        break;
      }
      case SensorFaultType::kWheelSpeedStuck:
        f.channels = omega_bit(parse_wheel(o, "wheel"));
        if (o.has("value_rad_per_s")) {
          f.has_value = true;
          f.value = o.nonnegative_or("value_rad_per_s", 0.0);
        } else {
          o.accept("value_rad_per_s");
        }
        break;
      case SensorFaultType::kWheelSpeedSpikes:
        f.channels = omega_bit(parse_wheel(o, "wheel"));
        f.amplitude = o.positive("amplitude_rad_per_s");
        f.probability = parse_probability(o);
        break;
      case SensorFaultType::kImuBiasStep: {
        f.channels = parse_axis(o, "axis", false);
        const bool accel = (f.channels & (kHasAx | kHasAy)) != 0;
        // The key carries the axis' unit; the other unit is not a key of this fault.
        f.bias = o.number(accel ? "bias_mps2" : "bias_rad_per_s");
        break;
      }
      case SensorFaultType::kGyroSaturation:
        f.channels = parse_axis(o, "axis", true);
        f.limit = o.positive("limit_rad_per_s");
        break;
      case SensorFaultType::kLostSamples:
        f.channels = parse_channel(o, "channel");
        f.probability = parse_probability(o);
        break;
      case SensorFaultType::kDelayedSamples:
        f.channels = parse_channel(o, "channel");
        if (!o.has("delay_samples")) o.fail("delay_samples", "missing required key, expected an integer");
        f.delay_samples = o.integer_or("delay_samples", 0);
        if (f.delay_samples < 1 || f.delay_samples > kMaxFaultDelaySamples)
          o.fail("delay_samples", "expected an integer between 1 and " + std::to_string(kMaxFaultDelaySamples));
        break;
    }
    o.finish();
    out.push_back(f);
  }
  return out;
}

SensorFaultInjector::SensorFaultInjector(const std::vector<SensorFault>& faults, std::uint64_t seed)
    : faults_(faults), state_(faults.size()) {
  if (faults_.size() > static_cast<std::size_t>(kMaxSensorFaults))
    throw InputError("sensors.faults: expected at most " + std::to_string(kMaxSensorFaults) + " faults");
  for (std::size_t i = 0; i < faults_.size(); ++i) {
    // A stream per fault index, apart from the sensor noise streams (those
    // mix the seed with small channel numbers).
    std::uint64_t x = seed ^ (0x2545F4914F6CDD1Dull * (i + 1001));
    state_[i].rng = next_u64(x);
  }
}

void SensorFaultInjector::apply(SensorFrame* out) {
  const std::uint32_t fresh = out->valid;  // channels that sampled now
  const double t = out->t;
  active_ = 0;
  for (std::size_t i = 0; i < faults_.size(); ++i) {
    const SensorFault& f = faults_[i];
    State& st = state_[i];
    const bool on = f.active(t);
    if (on) active_ |= 1u << i;
    const std::uint32_t mine = f.channels & fresh;
    if (mine == 0) continue;
    if (f.type == SensorFaultType::kLostSamples) {
      if (on && uniform01(st.rng) < f.probability) out->valid &= ~mine;
      continue;
    }
    for (int ch = 0; ch < kFaultChannels; ++ch) {
      const std::uint32_t bit = 1u << ch;
      if (!(mine & bit)) continue;
      double& y = channel_value(*out, ch);
      const bool valid = (out->valid & bit) != 0;
      switch (f.type) {
        case SensorFaultType::kWheelSpeedDropout:
          if (on) {
            if (f.output_zero) y = 0.0;
            else out->valid &= ~bit;
          }
          break;
        case SensorFaultType::kWheelSpeedStuck:
          if (!on) {
            if (valid) st.last[ch] = y, st.have_last[ch] = true;
          } else if (f.has_value) {
            y = f.value;
          } else if (st.have_last[ch]) {
            y = st.last[ch];
          } else if (valid) {
            st.last[ch] = y, st.have_last[ch] = true;  // the first reading in the window sticks
          }
          break;
        case SensorFaultType::kWheelSpeedSpikes:
          if (on) {
            const double u = uniform01(st.rng);
            const double sign = uniform01(st.rng) < 0.5 ? -1.0 : 1.0;
            if (u < f.probability) y = std::max(0.0, y + sign * f.amplitude);
          }
          break;
        case SensorFaultType::kImuBiasStep:
          if (on) y += f.bias;
          break;
        case SensorFaultType::kGyroSaturation:
          if (on) y = std::clamp(y, -f.limit, f.limit);
          break;
        case SensorFaultType::kDelayedSamples: {
          History& h = st.hist[ch];
          constexpr int n = kMaxFaultDelaySamples + 1;
          h.head = (h.head + 1) % n;
          h.value[h.head] = y;
          h.valid[h.head] = valid;
          h.stamp[h.head] = out->sample_time(ch);
          h.count = std::min(h.count + 1, n);
          if (on) {
            if (h.count > f.delay_samples) {
              const int k = (h.head - f.delay_samples + n) % n;
              y = h.value[k];
              out->sample_t[ch] = h.stamp[k];  // the sample's own measurement time
              if (h.valid[k]) out->valid |= bit;
              else out->valid &= ~bit;
            } else {
              out->valid &= ~bit;
            }
          }
          break;
        }
        case SensorFaultType::kLostSamples:
          break;  // handled above
      }
    }
  }
}

}  // namespace griplab
