#include "experiments/log_io.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"

namespace griplab {

namespace {

const double kNaN = std::nan("");

const char* const kWheelSuffix[4] = {"fl", "fr", "rl", "rr"};

// Every SPEC channel name, with its dimension (for unit checks).
enum class Dim { kTime, kAccel, kRate, kAngle, kSpeed, kWheelSpeed, kPressure, kForce, kTorque, kLength };

const std::map<std::string, Dim>& spec_channels() {
  static const std::map<std::string, Dim> m = [] {
    std::map<std::string, Dim> c{{"ax", Dim::kAccel},   {"ay", Dim::kAccel},      {"r", Dim::kRate},
                                 {"p", Dim::kRate},     {"steer_sw", Dim::kAngle}, {"rack", Dim::kLength},
                                 {"vx", Dim::kSpeed},   {"vy", Dim::kSpeed},      {"tierod_l", Dim::kForce},
                                 {"tierod_r", Dim::kForce}};
    // Optional: the measurement time of a channel's sample (its message's
    // time stamp), NAME_t, when it differs from the row's t (a delayed sample).
    for (const char* n : {"ax_t", "ay_t", "r_t", "p_t"}) c[n] = Dim::kTime;
    for (const char* w : kWheelSuffix) {
      c[std::string("omega_") + w + "_t"] = Dim::kTime;
      c[std::string("omega_") + w] = Dim::kWheelSpeed;
      c[std::string("pbrake_") + w] = Dim::kPressure;
      c[std::string("drive_torque_") + w] = Dim::kTorque;
    }
    return c;
  }();
  return m;
}

// Factor to SI for `unit` on a channel of dimension `d`; 0 when not allowed.
double unit_factor(const std::string& unit, Dim d) {
  static const std::map<std::string, std::pair<Dim, double>> units{
      {"s", {Dim::kTime, 1.0}},           {"ms", {Dim::kTime, 1e-3}},
      {"m/s^2", {Dim::kAccel, 1.0}},      {"g", {Dim::kAccel, 9.80665}},
      {"rad/s", {Dim::kRate, 1.0}},       {"deg/s", {Dim::kRate, kPi / 180.0}},
      {"rad", {Dim::kAngle, 1.0}},        {"deg", {Dim::kAngle, kPi / 180.0}},
      {"m/s", {Dim::kSpeed, 1.0}},        {"km/h", {Dim::kSpeed, 1.0 / 3.6}},
      {"Pa", {Dim::kPressure, 1.0}},      {"kPa", {Dim::kPressure, 1e3}},
      {"bar", {Dim::kPressure, 1e5}},     {"MPa", {Dim::kPressure, 1e6}},
      {"N", {Dim::kForce, 1.0}},          {"N m", {Dim::kTorque, 1.0}},
      {"m", {Dim::kLength, 1.0}}};
  if (unit == "1") return 1.0;
  if (d == Dim::kWheelSpeed) {
    if (unit == "rad/s") return 1.0;
    if (unit == "rpm") return 2.0 * kPi / 60.0;
    Dim sd = Dim::kSpeed;
    auto it = units.find(unit);
    return it != units.end() && it->second.first == sd ? it->second.second : 0.0;  // still / wheel radius
  }
  auto it = units.find(unit);
  return it != units.end() && it->second.first == d ? it->second.second : 0.0;
}

}  // namespace

std::string stamp_column(int c) {
  static const char* const kNames[SensorFrame::kStampedChannels] = {"ax_t", "ay_t", "r_t", "p_t",
                                                                    "omega_fl_t", "omega_fr_t", "omega_rl_t", "omega_rr_t"};
  return kNames[c];
}

namespace {

bool is_linear_speed_unit(const std::string& unit) { return unit == "m/s" || unit == "km/h"; }

// Channels by SPEC name, NaN = absent in that row, and the source line of each row.
struct ChannelTable {
  std::string file;
  std::vector<double> t;
  std::vector<long> line;
  std::map<std::string, std::vector<double>> ch;
  std::vector<std::string> used;
};

SensorLog frames_from_table(ChannelTable& tab) {
  SensorLog log;
  log.file = tab.file;
  log.columns_used = tab.used;
  const std::size_t n = tab.t.size();
  if (n == 0) throw InputError(tab.file + ": no data rows");
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(tab.t[i]))
      throw InputError(tab.file + ":" + std::to_string(tab.line[i]) + ": time 't' is not a number");
    if (i > 0 && !(tab.t[i] > tab.t[i - 1]))
      throw InputError(tab.file + ":" + std::to_string(tab.line[i]) + ": time 't' does not increase (" +
                       std::to_string(tab.t[i - 1]) + " then " + std::to_string(tab.t[i]) + ")");
  }
  auto col = [&](const std::string& name) -> const std::vector<double>* {
    auto it = tab.ch.find(name);
    return it == tab.ch.end() ? nullptr : &it->second;
  };
  const auto *ax = col("ax"), *ay = col("ay"), *r = col("r"), *p = col("p"), *st = col("steer_sw"), *vx = col("vx"),
             *vy = col("vy"), *tl = col("tierod_l"), *tr = col("tierod_r");
  const std::vector<double>*om[4], *pb[4], *dt[4];
  for (int w = 0; w < 4; ++w) {
    om[w] = col(std::string("omega_") + kWheelSuffix[w]);
    pb[w] = col(std::string("pbrake_") + kWheelSuffix[w]);
    dt[w] = col(std::string("drive_torque_") + kWheelSuffix[w]);
  }
  auto ok = [](const std::vector<double>* c, std::size_t i) { return c && std::isfinite((*c)[i]); };
  const std::vector<double>* stamp[SensorFrame::kStampedChannels];
  for (int c = 0; c < SensorFrame::kStampedChannels; ++c) stamp[c] = col(stamp_column(c));
  log.frames.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    SensorFrame& f = log.frames[i];
    f.t = tab.t[i];
    std::uint32_t v = 0;
    auto put = [&](const std::vector<double>* c, std::uint32_t bit, double* dst) {
      if (ok(c, i)) *dst = (*c)[i], v |= bit;
    };
    put(ax, kHasAx, &f.ax);
    put(ay, kHasAy, &f.ay);
    put(r, kHasR, &f.r);
    put(p, kHasP, &f.p);
    for (int w = 0; w < 4; ++w) put(om[w], omega_bit(w), &f.omega[w]);
    put(st, kHasSteer, &f.steer_sw);
    put(vx, kHasVx, &f.vx);
    put(vy, kHasVy, &f.vy);
    bool all = true;
    for (int w = 0; w < 4; ++w) all = all && ok(pb[w], i);
    if (all) {
      for (int w = 0; w < 4; ++w) f.pbrake[w] = (*pb[w])[i];
      v |= kHasPressure;
    }
    if (ok(tl, i) && ok(tr, i)) f.tierod = {(*tl)[i], (*tr)[i]}, v |= kHasTierod;
    all = true;
    for (int w = 0; w < 4; ++w) all = all && ok(dt[w], i);
    if (all) {
      for (int w = 0; w < 4; ++w) f.drive_torque[w] = (*dt[w])[i];
      v |= kHasDriveTorque;
    }
    f.valid = v;
    log.present |= v;
    // Stamps (SensorFrame::sample_t) of the valid stamped channels; an empty
    // cell: the sample was measured at t.
    for (int c = 0; c < SensorFrame::kStampedChannels; ++c)
      if (stamp[c] && (v & (1u << c)) && ok(stamp[c], i)) f.sample_t[c] = (*stamp[c])[i];
  }
  auto miss = [&](std::uint32_t bit, const char* name) {
    if (!(log.present & bit)) log.missing.push_back(name);
  };
  miss(kHasAx, "ax");
  miss(kHasAy, "ay");
  miss(kHasR, "r");
  miss(kHasP, "p");
  for (int w = 0; w < 4; ++w) miss(omega_bit(w), (std::string("omega_") + kWheelSuffix[w]).c_str());
  miss(kHasSteer, "steer_sw");
  miss(kHasPressure, "pbrake_fl..rr");
  miss(kHasVx, "vx");
  miss(kHasVy, "vy");
  miss(kHasTierod, "tierod_l/r");
  miss(kHasDriveTorque, "drive_torque_fl..rr");
  return log;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with_vbo(const std::string& path) {
  const std::string l = lower(path);
  return l.size() >= 4 && l.compare(l.size() - 4, 4, ".vbo") == 0;
}

std::string trim_copy(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

// Splits a CSV line on commas, honouring "..." quotes (doubled quotes inside).
std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool q = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (q) {
      if (c == '"') {
        if (i + 1 < line.size() && line[i + 1] == '"') cur += '"', ++i;
        else q = false;
      } else {
        cur += c;
      }
    } else if (c == '"') {
      q = true;
    } else if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

// Makes repeated header names unique: PREV.NAME (PREV the nearest preceding name that occurs once).
std::vector<std::string> unique_names(const std::vector<std::string>& raw) {
  std::map<std::string, int> count;
  for (const auto& n : raw) ++count[n];
  std::vector<std::string> out(raw.size());
  std::string prev;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    if (count[raw[i]] == 1) {
      out[i] = raw[i];
      prev = raw[i];
    } else {
      out[i] = prev.empty() ? raw[i] : prev + "." + raw[i];
    }
  }
  return out;
}

bool parse_number(std::string_view s, double* v) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  if (s.empty()) {
    *v = kNaN;
    return true;
  }
  if (s.front() == '+') s.remove_prefix(1);
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *v);
  // NaN is an absent sample; an infinity is not a measurement.
  return ec == std::errc() && p == s.data() + s.size() && !std::isinf(*v);
}

// A generic table: names and the text rows, numbers parsed on demand.
struct RawTable {
  std::vector<std::string> names;
  std::vector<std::vector<std::string>> rows;
  std::vector<long> line;
  int find(const std::string& n) const {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return static_cast<int>(i);
    return -1;
  }
};

RawTable read_raw_csv(const std::string& path) {
  const std::string text = read_text(path);
  RawTable t;
  std::istringstream in(text);
  std::string line;
  long ln = 0;
  bool header = true;
  while (std::getline(in, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (trim_copy(line).empty() || line[0] == '#') continue;
    std::vector<std::string> cells = split_csv(line);
    // A whole row written as one quoted field: unquote it and split again.
    if (cells.size() == 1 && line.size() > 1 && line.front() == '"') cells = split_csv(cells[0]);
    if (header) {
      for (auto& c : cells) c = trim_copy(c);
      t.names = unique_names(cells);
      header = false;
      continue;
    }
    t.rows.push_back(std::move(cells));
    t.line.push_back(ln);
  }
  if (header) throw InputError(path + ": empty file, expected a header row");
  return t;
}

RawTable raw_from_vbo(const std::string& path) {
  VboTable v = read_vbo(path);
  RawTable t;
  t.names = v.names;
  const std::size_t n = v.columns.empty() ? 0 : v.columns[0].size();
  t.rows.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    t.rows[i].reserve(v.names.size());
    for (const auto& c : v.columns) {
      char buf[40];
      auto res = std::to_chars(buf, buf + sizeof buf, c[i]);
      t.rows[i].emplace_back(buf, res.ptr);
    }
    t.line.push_back(static_cast<long>(i) + 1);
  }
  return t;
}

double hhmmss_to_s(double v) {
  const double h = std::floor(v / 10000.0);
  const double m = std::floor((v - h * 10000.0) / 100.0);
  return h * 3600.0 + m * 60.0 + (v - h * 10000.0 - m * 100.0);
}

std::vector<double> column_values(const RawTable& raw, const std::string& file, const std::string& name) {
  const int c = raw.find(name);
  if (c < 0) throw InputError(file + ": no column '" + name + "' (named by the mapping)");
  std::vector<double> out(raw.rows.size());
  for (std::size_t i = 0; i < raw.rows.size(); ++i) {
    const auto& row = raw.rows[i];
    if (static_cast<std::size_t>(c) >= row.size()) {
      out[i] = kNaN;
      continue;
    }
    if (!parse_number(row[c], &out[i]))
      throw InputError(file + ":" + std::to_string(raw.line[i]) + ": expected a number in column '" + name + "', got '" +
                       trim_copy(row[c]) + "'");
  }
  return out;
}

// Marks samples that stand more than max_step away from the median of their
// five neighbours (spikes) as absent; returns how many.
long despike(std::vector<double>& v, double max_step) {
  if (!(max_step > 0.0)) return 0;
  std::vector<double> orig = v;
  long n = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(orig[i])) continue;
    double w[5];
    int k = 0;
    for (long j = static_cast<long>(i) - 2; j <= static_cast<long>(i) + 2; ++j)
      if (j >= 0 && j < static_cast<long>(v.size()) && std::isfinite(orig[j])) w[k++] = orig[j];
    std::sort(w, w + k);
    const double med = w[k / 2];
    if (std::abs(orig[i] - med) > max_step) v[i] = kNaN, ++n;
  }
  return n;
}

}  // namespace

LogMapping load_log_mapping(const std::string& path) {
  const Json j = load_json_file(path);
  JsonObject o(j, path, "");
  LogMapping m;
  m.file = path;
  m.format = o.string_or("format", "");
  if (!m.format.empty() && m.format != "csv" && m.format != "vbo") o.fail("format", "expected \"csv\" or \"vbo\", got \"" + m.format + "\"");
  m.wheel_radius = o.nonnegative_or("wheel_radius_m", 0.0);
  auto channel = [&](JsonObject& c, bool is_time) {
    LogMapping::Channel ch;
    ch.from = c.string("from");
    ch.to = is_time ? "t" : c.string("to");
    ch.unit = c.string_or("unit", is_time ? "s" : "1");
    ch.scale = c.number_or("scale", 1.0);
    ch.offset = c.number_or("offset", 0.0);
    ch.max_step = is_time ? 0.0 : c.nonnegative_or("max_step", 0.0);
    if (is_time) {
      if (ch.unit != "s" && ch.unit != "ms" && ch.unit != "hhmmss")
        c.fail("unit", "expected \"s\", \"ms\" or \"hhmmss\" for time, got \"" + ch.unit + "\"");
    } else {
      auto it = spec_channels().find(ch.to);
      if (it == spec_channels().end()) c.fail("to", "unknown SPEC channel '" + ch.to + "' (ax, ay, r, p, omega_fl.., steer_sw, pbrake_fl.., vx, vy, tierod_l/r, drive_torque_fl..)");
      if (unit_factor(ch.unit, it->second) == 0.0) c.fail("unit", "unit '" + ch.unit + "' does not fit channel '" + ch.to + "'");
      if (it->second == Dim::kWheelSpeed && is_linear_speed_unit(ch.unit) && !(m.wheel_radius > 0.0))
        throw_input_error(path, "wheel_radius_m", "needed (> 0) for wheel speed '" + ch.to + "' in " + ch.unit);
    }
    c.finish();
    return ch;
  };
  if (o.has("time")) {
    JsonObject t = o.object("time");
    m.time = channel(t, true);
  }
  const Json& arr = o.raw("channels");
  if (!arr.is_array()) o.fail("channels", "expected an array of channel objects, got " + json_type_name(arr));
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string key = "channels[" + std::to_string(i) + "]";
    if (!arr[i].is_object()) throw_input_error(path, key, "expected an object, got " + json_type_name(arr[i]));
    JsonObject c(arr[i], path, key);
    m.channels.push_back(channel(c, false));
  }
  o.finish();
  return m;
}

VboTable read_vbo(const std::string& path) {
  const std::string text = read_text(path);
  std::istringstream in(text);
  std::string line, section;
  VboTable t;
  long ln = 0;
  bool have_names = false;
  while (std::getline(in, line)) {
    ++ln;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string s = trim_copy(line);
    if (s.empty()) continue;
    if (s.front() == '[' && s.back() == ']') {
      section = lower(s);
      continue;
    }
    if (section == "[column names]") {
      std::istringstream ns(s);
      std::string n;
      while (ns >> n) t.names.push_back(n);
      have_names = true;
      t.columns.assign(t.names.size(), {});
    } else if (section == "[data]") {
      if (!have_names) throw InputError(path + ":" + std::to_string(ln) + ": [data] before [column names]");
      std::istringstream ds(s);
      std::string cell;
      std::size_t c = 0;
      while (ds >> cell) {
        if (c >= t.names.size())
          throw InputError(path + ":" + std::to_string(ln) + ": more fields than the " + std::to_string(t.names.size()) + " column names");
        double v;
        if (!parse_number(cell, &v))
          throw InputError(path + ":" + std::to_string(ln) + ": expected a number in column '" + t.names[c] + "', got '" + cell + "'");
        t.columns[c++].push_back(v);
      }
      if (c != t.names.size())
        throw InputError(path + ":" + std::to_string(ln) + ": expected " + std::to_string(t.names.size()) + " fields, got " + std::to_string(c));
    }
  }
  if (!have_names) throw InputError(path + ": no [column names] section (not a VBO file?)");
  if (t.columns.empty() || t.columns[0].empty()) throw InputError(path + ": no [data] rows");
  return t;
}

SensorLog read_spec_log(const std::string& path) {
  CsvReadOptions opt;
  opt.allow_empty_cells = true;
  const CsvTable csv = read_csv(path, opt);
  if (csv.header.empty() || csv.header[0] != "t") throw InputError(path + ":1: expected time 't' as the first column");
  for (const char* req : {"ax", "ay", "r", "p", "omega_fl", "omega_fr", "omega_rl", "omega_rr", "pbrake_fl", "pbrake_fr", "pbrake_rl", "pbrake_rr"})
    if (csv.find(req) < 0) throw InputError(path + ":1: missing required column '" + std::string(req) + "'");
  if (csv.find("steer_sw") < 0 && csv.find("rack") < 0) throw InputError(path + ":1: missing required column 'steer_sw' (or 'rack')");
  ChannelTable tab;
  tab.file = path;
  tab.t = csv.columns[0];
  tab.line.resize(tab.t.size());
  // Data rows are on lines 2.. (comment lines are rare in a sensor log; the
  // line numbers then count data rows).
  for (std::size_t i = 0; i < tab.line.size(); ++i) tab.line[i] = static_cast<long>(i) + 2;
  for (std::size_t c = 1; c < csv.header.size(); ++c) {
    const std::string& n = csv.header[c];
    if (spec_channels().count(n) == 0)
      throw InputError(path + ":1: unknown column '" + n + "' (not a SPEC sensor-log channel)");
    // NaN (or an empty cell) is an absent sample; an infinity is not a measurement.
    for (std::size_t i = 0; i < csv.columns[c].size(); ++i)
      if (std::isinf(csv.columns[c][i]))
        throw InputError(path + ":" + std::to_string(tab.line[i]) + ": expected a finite number in column '" + n + "', got " +
                         (csv.columns[c][i] > 0 ? "inf" : "-inf"));
    tab.ch[n] = csv.columns[c];
    tab.used.push_back(n);
  }
  return frames_from_table(tab);
}

SensorLog read_mapped_log(const std::string& path, const LogMapping& map) {
  const bool vbo = map.format == "vbo" || (map.format.empty() && ends_with_vbo(path));
  const RawTable raw = vbo ? raw_from_vbo(path) : read_raw_csv(path);
  ChannelTable tab;
  tab.file = path;
  tab.line = raw.line;
  std::vector<double> t = column_values(raw, path, map.time.from);
  for (double& v : t) {
    v = map.time.scale * v + map.time.offset;
    v = map.time.unit == "hhmmss" ? hhmmss_to_s(v) : map.time.unit == "ms" ? v * 1e-3 : v;
  }
  tab.used.push_back(map.time.from);
  long spikes = 0;
  for (const auto& ch : map.channels) {
    std::vector<double> v = column_values(raw, path, ch.from);
    const Dim d = spec_channels().at(ch.to);
    const double f = unit_factor(ch.unit, d);
    const double rad = d == Dim::kWheelSpeed && is_linear_speed_unit(ch.unit) ? map.wheel_radius : 1.0;
    for (double& x : v) x = (ch.scale * x + ch.offset) * f / rad;
    spikes += despike(v, ch.max_step);
    if (tab.ch.count(ch.to)) throw InputError(map.file + ": channel '" + ch.to + "' mapped twice");
    tab.ch[ch.to] = std::move(v);
    tab.used.push_back(ch.from);
  }
  // Rows without a time stamp carry nothing usable: drop them; then relative time.
  ChannelTable kept;
  kept.file = path;
  kept.used = tab.used;
  for (auto& [k, v] : tab.ch) kept.ch[k].reserve(v.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) continue;
    kept.t.push_back(t[i]);
    kept.line.push_back(tab.line[i]);
    for (auto& [k, v] : tab.ch) kept.ch[k].push_back(v[i]);
  }
  const double t0 = kept.t.empty() ? 0.0 : kept.t.front();
  for (double& x : kept.t) x -= t0;
  for (auto& [k, v] : kept.ch)  // sample stamps are times on the same clock
    if (spec_channels().at(k) == Dim::kTime)
      for (double& x : v) x -= t0;
  SensorLog log = frames_from_table(kept);
  log.t0 = t0;
  log.rejected_spikes = spikes;
  return log;
}

SensorLog read_sensor_log(const std::string& path, const std::string& mapping_path) {
  if (!mapping_path.empty()) return read_mapped_log(path, load_log_mapping(mapping_path));
  if (ends_with_vbo(path)) throw InputError(path + ": a VBO log needs --mapping MAP.json (which VBO columns are which SPEC channels)");
  return read_spec_log(path);
}

std::string describe_channels(std::uint32_t m) {
  std::string s;
  auto add = [&](std::uint32_t bit, const char* n) {
    if (m & bit) s += (s.empty() ? "" : ", ") + std::string(n);
  };
  add(kHasAx, "ax");
  add(kHasAy, "ay");
  add(kHasR, "r");
  add(kHasP, "p");
  for (int w = 0; w < 4; ++w) add(omega_bit(w), (std::string("omega_") + kWheelSuffix[w]).c_str());
  add(kHasSteer, "steer_sw");
  add(kHasPressure, "pbrake");
  add(kHasVx, "vx");
  add(kHasVy, "vy");
  add(kHasTierod, "tierod");
  add(kHasDriveTorque, "drive_torque");
  return s.empty() ? "none" : s;
}

}  // namespace griplab
