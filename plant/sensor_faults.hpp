// Sensor faults injected into the plant's sensor suite (scenario key
// `sensors.faults`, a list; docs in the README "Sensor faults").
//
// A fault acts on one or more channels of a SensorFrame (a wheel speed
// omega_W, an IMU axis ax, ay, r, p, or a whole group) while it is active,
// start_s <= t < end_s, and only on the samples its channels give (a channel
// acts at its own rate; a frame in which it is not fresh is left alone).
// Faults and their effect on a fresh sample y (valid bit v):
//   wheel_speed_dropout  v = 0 (the sensor flags its sample invalid), or with
//                        "output": "zero" y = 0, v kept (an open circuit reads
//                        as a standing wheel);
//   wheel_speed_stuck    y = the last reading before start_s (or value_rad_per_s);
//   wheel_speed_spikes   with probability p per sample, y = max(0, y +- A),
//                        sign +1 or -1 with probability 1/2;
//   imu_bias_step        y = y + b;
//   gyro_saturation      y = clamp(y, -L, L) (an r or p gyro whose range is L);
//   lost_samples         with probability p per sample, v = 0 (one draw per
//                        sample for all the fault's channels: a lost message);
//   delayed_samples      y, v and the measurement time (SensorFrame::sample_t)
//                        = those of the channel's N-th previous sample
//                        (invalid while fewer than N are in the history): the
//                        message keeps its time stamp, so a receiver can see
//                        that it is stale.
// Faults apply in list order, each to the output of the ones before it.
// Random draws come from a stream per fault seeded from the scenario seed and
// the fault's index, so a run stays a pure function of its scenario and
// adding a fault leaves the others' draws and the sensor noise unchanged.
// Units SI (rad/s, m/s^2, s).
//
// Per-step path (apply): no allocation, no I/O, no virtual calls.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "common/frames.hpp"
#include "common/json_io.hpp"

namespace griplab {

enum class SensorFaultType {
  kWheelSpeedDropout,
  kWheelSpeedStuck,
  kWheelSpeedSpikes,
  kImuBiasStep,
  kGyroSaturation,
  kLostSamples,
  kDelayedSamples,
};
const char* to_string(SensorFaultType t);

// The channels a fault can act on, as SensorBit masks (common/frames.hpp):
// ax, ay, r, p are bits 0..3, omega_W bits 4..7.
inline constexpr std::uint32_t kFaultImuChannels = kHasAx | kHasAy | kHasR | kHasP;
inline constexpr std::uint32_t kFaultWheelChannels = omega_bit(0) | omega_bit(1) | omega_bit(2) | omega_bit(3);
inline constexpr int kFaultChannels = 8;
static_assert(kFaultChannels == SensorFrame::kStampedChannels, "every fault channel carries a time stamp");
inline constexpr int kMaxSensorFaults = 32;     // bits of SensorFaultInjector::active()
inline constexpr int kMaxFaultDelaySamples = 127;

struct SensorFault {
  SensorFaultType type = SensorFaultType::kWheelSpeedDropout;
  std::uint32_t channels = 0;  // SensorBit mask of the channels it acts on
  double start = 0.0;          // s, first time it acts
  double end = std::numeric_limits<double>::infinity();  // s, it has cleared from here on
  bool output_zero = false;    // dropout: reading 0 (valid) instead of an invalid sample
  bool has_value = false;      // stuck: at `value` instead of the last reading
  double value = 0.0;          // stuck value, rad/s
  double amplitude = 0.0;      // spikes: A, rad/s
  double probability = 0.0;    // spikes, lost: p per sample
  double bias = 0.0;           // bias step: b, m/s^2 (ax, ay) or rad/s (r, p)
  double limit = 0.0;          // saturation: L, rad/s
  int delay_samples = 0;       // delayed: N
  bool active(double t) const { return t >= start && t < end; }
};

// Parses the array `sensors.faults` (`parent` is the sensors object): each
// element an object with `type` and the keys of that type; an unknown key, a
// key of another type, a bad channel name or value is an InputError naming
// the key ("sensors.faults[1].wheel").
std::vector<SensorFault> parse_sensor_faults(JsonObject& parent, const std::string& key);

class SensorFaultInjector {
 public:
  SensorFaultInjector() = default;
  SensorFaultInjector(const std::vector<SensorFault>& faults, std::uint64_t seed);

  // Applies the faults active at out->t to the channels that are fresh in
  // *out (their valid bit set on entry). Values and valid bits change in place.
  void apply(SensorFrame* out);
  // Bit i set: fault i of the list was active at the last apply().
  std::uint32_t active() const { return active_; }
  const std::vector<SensorFault>& faults() const { return faults_; }
  bool empty() const { return faults_.empty(); }

 private:
  struct History {
    std::array<double, kMaxFaultDelaySamples + 1> value{};
    std::array<bool, kMaxFaultDelaySamples + 1> valid{};
    std::array<double, kMaxFaultDelaySamples + 1> stamp{};  // measurement times (SensorFrame::sample_t)
    int head = 0;   // index of the newest sample
    int count = 0;  // samples held
  };
  struct State {
    std::uint64_t rng = 0;                     // splitmix64 state
    std::array<double, kFaultChannels> last{};  // stuck: last reading before start
    std::array<bool, kFaultChannels> have_last{};
    std::array<History, kFaultChannels> hist{};  // delayed only
  };
  std::vector<SensorFault> faults_;
  std::vector<State> state_;  // one per fault, sized at construction
  std::uint32_t active_ = 0;
};

}  // namespace griplab
