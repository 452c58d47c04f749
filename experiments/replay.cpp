// Replay of a measured log through the plant (see replay.hpp).
#include "experiments/replay.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "common/json_io.hpp"
#include "common/units.hpp"
#include "experiments/log_io.hpp"
#include "experiments/runner.hpp"

namespace griplab {

namespace {

// Running median over 2h+1 samples (the ends use what is there).
std::vector<double> running_median(const std::vector<double>& x, int h) {
  std::vector<double> out(x.size());
  std::vector<double> w;
  for (std::size_t i = 0; i < x.size(); ++i) {
    w.clear();
    for (long k = static_cast<long>(i) - h; k <= static_cast<long>(i) + h; ++k)
      if (k >= 0 && k < static_cast<long>(x.size())) w.push_back(x[static_cast<std::size_t>(k)]);
    std::nth_element(w.begin(), w.begin() + static_cast<long>(w.size() / 2), w.end());
    out[i] = w[w.size() / 2];
  }
  return out;
}

double interp(const std::vector<double>& t, const std::vector<double>& y, double x) {
  if (t.empty()) return std::nan("");
  if (x <= t.front()) return y.front();
  if (x >= t.back()) return y.back();
  const auto it = std::upper_bound(t.begin(), t.end(), x);
  const std::size_t j = static_cast<std::size_t>(it - t.begin());
  const double a = (x - t[j - 1]) / (t[j] - t[j - 1]);
  return y[j - 1] + a * (y[j] - y[j - 1]);
}

}  // namespace

ReplayProfiles load_replay_profiles(const std::string& log, const std::string& mapping, double t_from, double t_to) {
  const SensorLog sl = read_sensor_log(log, mapping);
  ReplayProfiles rp;
  rp.rejected_spikes = sl.rejected_spikes;
  std::vector<double> ts, st, tv, vv, tp, pp;
  for (const SensorFrame& f : sl.frames) {
    if (f.t < t_from || (t_to >= 0.0 && f.t > t_to)) continue;
    const double t = f.t - t_from;
    // A steering-wheel angle beyond two turns is a logging spike, not an input.
    if (f.has(kHasSteer) && std::abs(f.steer_sw) <= 4.0 * kPi) {
      ts.push_back(t);
      st.push_back(f.steer_sw);
    }
    if (f.has(kHasVx)) {
      tv.push_back(t);
      vv.push_back(f.vx);
    }
    if (f.has(kHasPressure)) {
      tp.push_back(t);
      pp.push_back(0.25 * (f.pbrake[0] + f.pbrake[1] + f.pbrake[2] + f.pbrake[3]));
    }
    rp.duration = std::max(rp.duration, t);
  }
  if (ts.size() < 2) throw InputError(log + ": replay: the log has no steering-wheel angle (steer_sw) in the window");
  if (tv.size() < 2) throw InputError(log + ": replay: the log has no speed (vx) in the window");
  st = running_median(st, 10);
  std::vector<std::pair<double, double>> k;
  for (std::size_t i = 0; i < ts.size(); ++i) k.emplace_back(ts[i], st[i]);
  rp.steer_sw = Profile(k);
  k.clear();
  for (std::size_t i = 0; i < tv.size(); ++i) k.emplace_back(tv[i], vv[i]);
  rp.speed = Profile(k);
  rp.initial_speed = vv.front();
  k.clear();
  rp.has_pressure = tp.size() >= 2;
  if (rp.has_pressure) {
    for (std::size_t i = 0; i < tp.size(); ++i) k.emplace_back(tp[i], pp[i]);
  } else {
    k = {{0.0, 0.0}};
  }
  rp.pressure = Profile(k);
  return rp;
}

ReplayComparison run_replay(const std::string& scenario_path, const std::string& out) {
  Scenario s = load_scenario(scenario_path);
  if (s.maneuver.type != ManeuverType::kReplay)
    throw InputError(scenario_path + ": maneuver.type: expected \"replay\"");
  s.plant.initial_speed = s.maneuver.replay_initial_speed;
  const RunResult r = run_scenario(s);
  write_run_outputs(s, r, out);

  namespace fs = std::filesystem;
  CsvReadOptions ro;
  ro.allow_empty_cells = true;
  const CsvTable sim = read_csv((fs::path(out) / "signals.csv").string(), ro);
  const SensorLog sl = read_sensor_log(s.maneuver.replay_log, s.maneuver.replay_mapping);
  const std::vector<double>& ts = sim.col("t");
  const double t_end = ts.back();

  struct Def {
    const char* name;
    const char* unit;
    std::uint32_t bit;
    const char* sim_col;
    double scale;
    int wheel;
  };
  const Def defs[] = {{"r", "deg/s", kHasR, "r_true", 180.0 / kPi, -1},
                      {"ay", "m/s^2", kHasAy, "ay_true", 1.0, -1},
                      {"vx", "m/s", kHasVx, "vx_true", 1.0, -1},
                      {"omega_fl", "rad/s", omega_bit(0), "omega_fl_true", 1.0, 0},
                      {"omega_fr", "rad/s", omega_bit(1), "omega_fr_true", 1.0, 1},
                      {"omega_rl", "rad/s", omega_bit(2), "omega_rl_true", 1.0, 2},
                      {"omega_rr", "rad/s", omega_bit(3), "omega_rr_true", 1.0, 3}};
  ReplayComparison cmp;
  std::vector<std::string> head = {"t", "steer_sw_deg"};
  std::vector<std::vector<double>> cols(2);
  std::vector<double> tt;
  for (const SensorFrame& f : sl.frames) {
    const double t = f.t - s.maneuver.replay_t_from;
    if (t < 0.0 || t > t_end) continue;
    tt.push_back(t);
    cols[0].push_back(t);
    cols[1].push_back(s.maneuver.steer_profile(t) * 180.0 / kPi);  // what the plant was given (filtered)
  }
  for (const Def& d : defs) {
    if (!(sl.present & d.bit) || sim.find(d.sim_col) < 0) continue;
    const std::vector<double>& y = sim.col(d.sim_col);
    std::vector<double> meas, simv;
    double se = 0, sm = 0, ss = 0, smm = 0, sss = 0, sms = 0;
    int n = 0;
    for (const SensorFrame& f : sl.frames) {
      const double t = f.t - s.maneuver.replay_t_from;
      if (t < 0.0 || t > t_end) continue;
      double mv = std::nan("");
      if (f.has(d.bit)) {
        mv = d.name[0] == 'r' ? f.r : d.name[0] == 'a' ? f.ay : d.name[0] == 'v' ? f.vx : f.omega[d.wheel];
        mv *= d.scale;
      }
      const double sv = interp(ts, y, t) * d.scale;
      meas.push_back(mv);
      simv.push_back(sv);
      if (!std::isfinite(mv) || !std::isfinite(sv)) continue;
      ++n;
      se += (sv - mv) * (sv - mv);
      sm += mv;
      ss += sv;
      smm += mv * mv;
      sss += sv * sv;
      sms += mv * sv;
    }
    ReplayChannel c;
    c.name = d.name;
    c.unit = d.unit;
    c.samples = n;
    if (n > 1) {
      c.rmse = std::sqrt(se / n);
      c.measured_rms = std::sqrt(smm / n);
      const double vm = smm - sm * sm / n, vs = sss - ss * ss / n, cv = sms - sm * ss / n;
      c.correlation = vm > 0 && vs > 0 ? cv / std::sqrt(vm * vs) : std::nan("");
    }
    cmp.channels.push_back(c);
    head.push_back(std::string(d.name) + "_meas");
    head.push_back(std::string(d.name) + "_sim");
    cols.push_back(meas);
    cols.push_back(simv);
  }
  CsvWriter w(head);
  for (std::size_t i = 0; i < tt.size(); ++i) {
    std::vector<double> row;
    for (const auto& c : cols) row.push_back(c[i]);
    w.row(row);
  }
  w.write((fs::path(out) / "replay.csv").string());
  Json j;
  j["log"] = s.maneuver.replay_log;
  j["initial_speed_mps"] = s.maneuver.replay_initial_speed;
  for (const auto& c : cmp.channels)
    j["channels"][c.name] = {{"unit", c.unit}, {"samples", c.samples}, {"rmse", c.rmse},
                             {"correlation", std::isfinite(c.correlation) ? Json(c.correlation) : Json(nullptr)},
                             {"measured_rms", c.measured_rms}};
  write_file_atomic((fs::path(out) / "replay.json").string(), j.dump(2) + "\n");
  return cmp;
}

}  // namespace griplab
