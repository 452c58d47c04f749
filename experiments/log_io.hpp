// Sensor logs into SensorFrames: the SPEC log format (sensors.csv), CSV logs
// with other names and units through a JSON mapping file, and Racelogic VBOX
// .VBO files (text: [column names] and [data] sections, space-separated).
//
// SPEC log: header row, time `t` (s) first, SI columns (SPEC "The sensor
// log"). An empty cell or NaN means that channel had no fresh sample in that
// row: its valid bit stays clear (the estimator skips it). Grouped channels
// (pbrake_fl..rr, tierod_l/r, drive_torque_fl..rr) are valid in a row only
// when every member is present. Time must increase strictly.
// Optional stamp columns ax_t, ay_t, r_t, p_t, omega_W_t (s): the measurement
// time of that channel's sample in the row (SensorFrame::sample_t) where it
// is not the row's t (a delayed, stale sample); empty: measured at t.
// Missing required column -> InputError naming it (SPEC logs only; a mapped
// log says which channels it has, and the others are simply absent).
//
// Mapping file (JSON, unknown keys are errors):
//   { "format": "csv" | "vbo"            [by extension: .vbo -> vbo]
//     "wheel_radius_m": 0.31             [needed when a wheel speed is in km/h or m/s]
//     "time": { "from": "COLUMN", "unit": "s" | "ms" | "hhmmss", "scale": 1, "offset": 0 },
//     "channels": [ { "from": "COLUMN", "to": "SPEC_NAME", "unit": "...",
//                     "scale": 1, "offset": 0, "max_step": 0 }, ... ] }
// SI value = unit_to_si(scale * raw + offset). A `max_step` > 0 (in the
// channel's SI unit) marks a sample absent when it jumps by more than that
// from the last accepted sample (spikes), instead of inventing a value.
// Units: s, ms, hhmmss; m/s^2, g; rad/s, deg/s; rad, deg; m/s, km/h (for
// omega_* through wheel_radius_m); Pa, kPa, bar, MPa; N; N m; m; "1" (SI).
// A header name that occurs more than once (ADMA: acc_body_hr,x,y,z,...)
// is renamed PREV.NAME, PREV the nearest preceding name that occurs once;
// a data row written as one quoted field ("a,b,c") is unquoted.
// Time is made relative to the first sample (t0 kept in SensorLog::t0).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/frames.hpp"

namespace griplab {

struct LogMapping {
  struct Channel {
    std::string from;     // source column
    std::string to;       // SPEC name (ax, omega_fl, pbrake_rr, steer_sw, ...)
    std::string unit = "1";
    double scale = 1.0, offset = 0.0;
    double max_step = 0.0;  // SI; 0 = no spike rejection
  };
  std::string file;
  std::string format;  // "csv", "vbo" or "" (by extension)
  double wheel_radius = 0.0;  // m
  Channel time{"t", "t", "s", 1.0, 0.0, 0.0};
  std::vector<Channel> channels;
};

LogMapping load_log_mapping(const std::string& path);

struct SensorLog {
  std::string file;
  std::vector<SensorFrame> frames;
  double t0 = 0.0;                 // absolute time of the first row (subtracted)
  std::uint32_t present = 0;       // SensorBit: channels with at least one valid sample
  std::vector<std::string> columns_used;   // source columns read
  std::vector<std::string> missing;        // SPEC channels the log does not have (names)
  long rejected_spikes = 0;
};

// The SPEC format (no mapping).
SensorLog read_spec_log(const std::string& path);
// A log through a mapping (CSV or VBO).
SensorLog read_mapped_log(const std::string& path, const LogMapping& map);
// Dispatch: with a mapping path read_mapped_log, else a .vbo needs a mapping
// (InputError), else read_spec_log.
SensorLog read_sensor_log(const std::string& path, const std::string& mapping_path = "");

// A raw table of a VBO file: column names and numeric data (columns[c][row]).
struct VboTable {
  std::vector<std::string> names;
  std::vector<std::vector<double>> columns;
};
VboTable read_vbo(const std::string& path);

// Name of the stamp column of stamped channel c (SensorFrame::sample_t):
// "ax_t", "ay_t", "r_t", "p_t", "omega_fl_t", ...
std::string stamp_column(int c);

// SensorBit names for messages: "ax", "omega_fl", "pbrake", "steer_sw", ...
std::string describe_channels(std::uint32_t mask);

}  // namespace griplab
