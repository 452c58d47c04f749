#include "experiments/runner.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <sstream>

#include <Eigen/Cholesky>

#include "common/units.hpp"
#include "controllers/controller.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "experiments/log_io.hpp"
#include "experiments/metrics.hpp"
#include "mu_bayes/friction_estimator.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string wname(const char* pre, int w, const char* post) { return std::string(pre) + std::string(kWheelNames[w]) + post; }

// Peaks of the plant's (true) tire against load for each friction value the
// road has, tabulated once for the oracle (a search per step would be slow).
class OraclePeakTable {
 public:
  OraclePeakTable(const MagicFormula& tire, const RoadConfig& road, double fz_max) {
    std::vector<double> mus{road.mu};
    for (const auto& p : road.patches) mus.push_back(p.mu);
    std::sort(mus.begin(), mus.end());
    mus.erase(std::unique(mus.begin(), mus.end()), mus.end());
    mu_ = mus;
    dfz_ = fz_max / (kLoads - 1);
    for (double mu : mu_) {
      std::array<Entry, kLoads> row{};
      for (int i = 0; i < kLoads; ++i) {
        const double fz = std::max(50.0, i * dfz_);
        const auto px = tire.peak_fx(fz, road_for_mu(mu));
        const auto py = tire.peak_fy(fz, road_for_mu(mu));
        row[i] = Entry{px.force / fz, px.slip, py.force / fz, py.slip};
      }
      table_.push_back(row);
    }
  }
  void lookup(double mu, double fz, double* fx_peak, double* kappa_peak, double* fy_peak, double* alpha_peak) const {
    std::size_t m = 0;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < mu_.size(); ++i)
      if (std::abs(mu_[i] - mu) < best) best = std::abs(mu_[i] - mu), m = i;
    const double u = std::clamp(fz / dfz_, 0.0, kLoads - 1.000001);
    const int i = static_cast<int>(u);
    const double s = u - i;
    const Entry& a = table_[m][i];
    const Entry& b = table_[m][i + 1];
    fz = std::max(fz, 0.0);
    *fx_peak = fz * (a.mux + s * (b.mux - a.mux));
    *kappa_peak = a.kappa + s * (b.kappa - a.kappa);
    *fy_peak = fz * (a.muy + s * (b.muy - a.muy));
    *alpha_peak = a.alpha + s * (b.alpha - a.alpha);
  }

 private:
  static constexpr int kLoads = 41;
  struct Entry {
    double mux, kappa, muy, alpha;
  };
  std::vector<double> mu_;
  double dfz_ = 100.0;
  std::vector<std::array<Entry, kLoads>> table_;
};

// Copies the channels that are fresh in `f` into `held` (what a controller
// sees: the latest value of each channel).
void merge_fresh(const SensorFrame& f, SensorFrame* held) {
  held->t = f.t;
  if (f.has(kHasAx)) held->ax = f.ax;
  if (f.has(kHasAy)) held->ay = f.ay;
  if (f.has(kHasR)) held->r = f.r;
  if (f.has(kHasP)) held->p = f.p;
  for (int w = 0; w < kNumWheels; ++w) {
    if (f.has(omega_bit(w))) held->omega[w] = f.omega[w];
  }
  for (int c = 0; c < SensorFrame::kStampedChannels; ++c)
    if (f.has(1u << c)) held->sample_t[c] = f.sample_t[c];
  if (f.has(kHasSteer)) held->steer_sw = f.steer_sw;
  if (f.has(kHasPressure)) held->pbrake = f.pbrake;
  if (f.has(kHasVx)) held->vx = f.vx;
  if (f.has(kHasVy)) held->vy = f.vy;
  if (f.has(kHasTierod)) held->tierod = f.tierod;
  if (f.has(kHasDriveTorque)) held->drive_torque = f.drive_torque;
  held->valid |= f.valid;
}

bool finite_actuation(const Actuation& a) {
  for (double p : a.pressure_cmd)
    if (!std::isfinite(p)) return false;
  return std::isfinite(a.drive_torque_cmd) && std::isfinite(a.steer_sw);
}

// FMVSS 126 characterisation: the steering-wheel angle that gives 0.3 g of
// lateral acceleration in a slowly increasing steer (13.5 deg/s) at the
// scenario's speed, on the scenario's vehicle and road, without controllers.
double steer_for_0_3g(const Scenario& s) {
  PlantConfig pc = s.plant;
  VehiclePlant plant(pc);
  Maneuver m;
  m.type = ManeuverType::kSlowlyIncreasingSteer;
  m.type_name = "slowly_increasing_steer";
  m.start = 0.5;
  m.rate = deg_to_rad(13.5);
  m.steer = deg_to_rad(270.0);
  DriverModel driver(m, plant.vehicle(), s.plant.initial_speed);
  const double dt = plant.dt();
  const int n = static_cast<int>(std::ceil((m.start + m.steer / m.rate) / dt));
  // Least-squares line through (steer, ay) between 0.1 g and 0.375 g (NHTSA's
  // SIS procedure fits the linear range), evaluated at 0.3 g.
  double sxx = 0, sxy = 0, sx = 0, sy = 0;
  int cnt = 0;
  for (int k = 0; k < n; ++k) {
    const TruthFrame& tr = plant.truth();
    DriverCommand c = driver.command(tr.t, dt, tr);
    Actuation act;
    act.steer_sw = c.steer_sw;
    act.drive_torque_cmd = c.throttle * plant.vehicle().max_drive_torque;
    plant.step(act);
    const double ay = std::abs(plant.truth().ay);
    if (ay > 0.375 * kGravity) break;
    if (ay >= 0.1 * kGravity) {
      sx += c.steer_sw, sy += ay, sxx += c.steer_sw * c.steer_sw, sxy += c.steer_sw * ay;
      ++cnt;
    }
  }
  if (cnt < 10) return deg_to_rad(270.0) / 6.5;
  const double slope = (cnt * sxy - sx * sy) / (cnt * sxx - sx * sx);
  const double icpt = (sy - slope * sx) / cnt;
  return (0.3 * kGravity - icpt) / slope;
}

}  // namespace

struct RunCache::Impl {
  std::mutex mutex;
  std::map<std::string, std::shared_ptr<const HypothesisBank>> banks;
};
RunCache::RunCache() : impl_(std::make_unique<Impl>()) {}
RunCache::~RunCache() = default;

std::shared_ptr<const HypothesisBank> RunCache::bank(const std::string& tire_file, const FrictionParams& params, const std::string& key) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  auto& slot = impl_->banks[tire_file + "|" + key];
  if (!slot) {
    MagicFormula tire(load_tir_file(tire_file));
    slot = std::make_shared<const HypothesisBank>(nominal_from_magic_formula(tire), params);
  }
  return slot;
}

std::vector<std::string> estimate_signal_columns() {
  std::vector<std::string> c;
  for (const char* s : {"vx_est", "vy_est", "r_est", "p_est", "phi_est"}) c.push_back(s);
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("omega_", w, "_est"));
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("fx_", w, "_est"));
  c.push_back("fy_f_est");
  c.push_back("fy_r_est");
  for (const char* pre : {"fy_", "fz_", "kappa_", "alpha_"})
    for (int w = 0; w < kNumWheels; ++w) c.push_back(wname(pre, w, "_est"));
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("fx_", w, "_std"));
  c.push_back("fy_f_std");
  c.push_back("fy_r_std");
  c.push_back("mz_fl_est");
  c.push_back("mz_fr_est");
  for (int w = 0; w < kNumWheels; ++w) {
    c.push_back(wname("mu_", w, "_est"));
    c.push_back(wname("mu_", w, "_lo"));
    c.push_back(wname("mu_", w, "_hi"));
  }
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("kappa_peak_", w, "_est"));
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("fx_peak_", w, "_est"));
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("mu_confident_", w, ""));
  return c;
}

double* put_estimate_signals(const TireForceEstimate& e, const FrictionBelief& b, double* out) {
  const bool ev = e.valid;
  auto est = [&](double v) { *out++ = ev ? v : kNaN; };
  est(e.vx), est(e.vy), est(e.r), est(e.p), est(e.phi);
  for (int w = 0; w < 4; ++w) est(e.omega[w]);
  for (int w = 0; w < 4; ++w) est(e.fx[w]);
  est(e.fy_axle[0]), est(e.fy_axle[1]);
  for (int w = 0; w < 4; ++w) est(e.fy[w]);
  for (int w = 0; w < 4; ++w) est(e.fz[w]);
  for (int w = 0; w < 4; ++w) est(e.kappa[w]);
  for (int w = 0; w < 4; ++w) est(e.alpha[w]);
  for (int w = 0; w < 4; ++w) est(std::sqrt(std::max(0.0, e.fx_var[w])));
  est(std::sqrt(std::max(0.0, e.fy_axle_var[0]))), est(std::sqrt(std::max(0.0, e.fy_axle_var[1])));
  est(e.mz_front[0]), est(e.mz_front[1]);
  for (int w = 0; w < 4; ++w) est(b.wheel[w].mu_mean), est(b.wheel[w].mu_lo), est(b.wheel[w].mu_hi);
  for (int w = 0; w < 4; ++w) est(b.wheel[w].kappa_peak);
  for (int w = 0; w < 4; ++w) est(b.wheel[w].fx_peak);
  for (int w = 0; w < 4; ++w) est(b.wheel[w].confident ? 1.0 : 0.0);
  return out;
}

std::vector<std::string> signal_columns() {
  std::vector<std::string> c{"t", "x", "y", "psi", "vx_true", "vy_true", "r_true", "p_true", "phi_true", "ax_true", "ay_true"};
  const char* truth_w[] = {"omega_", "fx_", "fy_", "fz_", "mz_", "kappa_", "alpha_", "mu_"};
  for (const char* pre : truth_w)
    for (int w = 0; w < kNumWheels; ++w) c.push_back(wname(pre, w, "_true"));
  for (auto& name : estimate_signal_columns()) c.push_back(name);
  for (const char* pre : {"pressure_", "pressure_cmd_", "steer_", "drive_torque_"})
    for (int w = 0; w < kNumWheels; ++w) c.push_back(wname(pre, w, ""));
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("abs_active_", w, ""));
  for (const char* s : {"v_ref", "steer_sw", "brake_pedal", "throttle", "nis", "nis_dof", "est_healthy"}) c.push_back(s);
  c.push_back("fault_active");  // bit i: sensors.faults[i] active (0: none)
  return c;
}

std::vector<std::string> sensor_columns() {
  std::vector<std::string> c{"t", "ax", "ay", "r", "p"};
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("omega_", w, ""));
  c.push_back("steer_sw");
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("pbrake_", w, ""));
  c.push_back("vx");
  c.push_back("vy");
  c.push_back("tierod_l");
  c.push_back("tierod_r");
  for (int w = 0; w < kNumWheels; ++w) c.push_back(wname("drive_torque_", w, ""));
  for (int ch = 0; ch < SensorFrame::kStampedChannels; ++ch) c.push_back(stamp_column(ch));
  return c;
}

RunResult run_scenario(const Scenario& scenario, const RunOptions& opt) {
  const auto wall0 = std::chrono::steady_clock::now();
  Scenario s = scenario;
  if (s.maneuver.type == ManeuverType::kSineWithDwell && s.maneuver.amplitude_factor > 0.0)
    s.maneuver.steer = std::min(deg_to_rad(270.0), s.maneuver.amplitude_factor * steer_for_0_3g(s));

  VehiclePlant plant(s.plant);
  const VehicleParams& veh = plant.vehicle();
  SensorSuite sensors(s.sensors, veh, s.seed);
  TireForceEstimator estimator(s.estimator);
  const std::string friction_key = s.resolved.contains("friction") ? s.resolved["friction"].dump() : std::string();
  FrictionEstimator friction = opt.cache ? FrictionEstimator(opt.cache->bank(s.nominal_tire_file, s.friction, friction_key), s.friction)
                                         : FrictionEstimator(MagicFormula(load_tir_file(s.nominal_tire_file)), s.friction);
  ControlStack control(s.est_vehicle, s.controller);
  DriverModel driver(s.maneuver, veh, s.plant.initial_speed);
  // The driver knows his car's understeer gradient (its tire's cornering
  // stiffness at the static loads, as the yaw-rate-error metric takes it).
  driver.set_understeer_gradient(plant_understeer_gradient(plant));
  const bool oracle = is_oracle(s.controller.abs) || is_oracle(s.controller.tcs) || is_oracle(s.controller.esc);
  std::unique_ptr<OraclePeakTable> oracle_peaks;
  if (oracle) oracle_peaks = std::make_unique<OraclePeakTable>(plant.tire(), s.plant.road, 4.0 * plant.tire().fz_nominal());

  const double dt = plant.dt();
  const long n_steps = static_cast<long>(std::ceil(s.duration / dt - 1e-9));
  const long ctl_every = std::max(1L, std::lround(1.0 / (s.control_rate_hz * dt)));
  const long log_every = std::max(1L, std::lround(1.0 / (s.log_rate_hz * dt)));

  RunResult res;
  const auto sig_cols = signal_columns();
  const auto sen_cols = sensor_columns();
  const std::size_t nsig = sig_cols.size(), nsen = sen_cols.size();
  std::vector<double> sig_buf, sen_buf, row(nsig), srow(nsen);
  if (opt.log_signals) {
    sig_buf.reserve((n_steps / log_every + 2) * nsig);
    sen_buf.reserve((n_steps / ctl_every + 2) * nsen * 2);
  }

  MetricsRecorder rec(s, plant, driver, n_steps);

  SensorFrame frame, held;
  Actuation act{};
  act.steer_sw = 0.0;
  DriverCommand cmd{};
  TireForceEstimate oracle_est;
  FrictionBelief oracle_belief;
  OracleTruth otruth;
  double last_friction_t = 0.0;
  bool have_friction_t = false;
  long stopped_steps = 0;
  const double brake_onset = driver.brake_onset();

  for (long k = 0; k < n_steps; ++k) {
    const TruthFrame& tr = plant.truth();
    const double t = tr.t;
    cmd = driver.command(t, dt, tr, &held);

    if (sensors.sample(tr, &frame)) {
      merge_fresh(frame, &held);
      if (s.estimator_enabled) {
        const TireForceEstimate& e = estimator.update(frame);
        if (e.valid) {
          const double fdt = have_friction_t ? t - last_friction_t : 0.0;
          friction.update(e, fdt);
          last_friction_t = t;
          have_friction_t = true;
        }
        rec.on_estimate(tr, e, friction.belief());
      }
      if (opt.log_signals) {
        srow[0] = t;
        srow[1] = frame.has(kHasAx) ? frame.ax : kNaN;
        srow[2] = frame.has(kHasAy) ? frame.ay : kNaN;
        srow[3] = frame.has(kHasR) ? frame.r : kNaN;
        srow[4] = frame.has(kHasP) ? frame.p : kNaN;
        for (int w = 0; w < 4; ++w) srow[5 + w] = frame.has(omega_bit(w)) ? frame.omega[w] : kNaN;
        srow[9] = frame.has(kHasSteer) ? frame.steer_sw : kNaN;
        for (int w = 0; w < 4; ++w) srow[10 + w] = frame.has(kHasPressure) ? frame.pbrake[w] : kNaN;
        srow[14] = frame.has(kHasVx) ? frame.vx : kNaN;
        srow[15] = frame.has(kHasVy) ? frame.vy : kNaN;
        srow[16] = frame.has(kHasTierod) ? frame.tierod[0] : kNaN;
        srow[17] = frame.has(kHasTierod) ? frame.tierod[1] : kNaN;
        for (int w = 0; w < 4; ++w) srow[18 + w] = frame.has(kHasDriveTorque) ? frame.drive_torque[w] : kNaN;
        // A sample's stamp only where it is not the row's time (a stale sample).
        for (int c = 0; c < SensorFrame::kStampedChannels; ++c)
          srow[22 + c] = frame.has(1u << c) && frame.sample_time(c) != t ? frame.sample_time(c) : kNaN;
        sen_buf.insert(sen_buf.end(), srow.begin(), srow.end());
      }
    }

    if (k % ctl_every == 0) {
      ControlInputs in;
      in.sensors = &held;
      in.estimate = &estimator.estimate();
      in.belief = &friction.belief();
      in.driver = cmd;
      in.t = t;
      in.dt = ctl_every * dt;
      if (oracle) {
        otruth.t = t;
        otruth.vx = tr.vx;
        otruth.vy = tr.vy;
        otruth.r = tr.r;
        for (int w = 0; w < 4; ++w) {
          otruth.omega[w] = tr.omega[w];
          otruth.mu[w] = tr.mu[w];
          otruth.fz[w] = tr.fz[w];
          otruth.fx[w] = tr.fx[w];
          otruth.fy[w] = tr.fy[w];
          otruth.kappa[w] = tr.kappa[w];
          otruth.alpha[w] = tr.alpha[w];
          oracle_peaks->lookup(tr.mu[w], tr.fz[w], &otruth.fx_peak[w], &otruth.kappa_peak[w], &otruth.fy_peak[w], &otruth.alpha_peak[w]);
        }
        make_oracle_inputs(otruth, &oracle_est, &oracle_belief);
        in.oracle_estimate = &oracle_est;
        in.oracle_belief = &oracle_belief;
      }
      act = control.step(in);
      if (!finite_actuation(act)) {
        res.finite = false;
        for (double& p : act.pressure_cmd) p = std::isfinite(p) ? p : 0.0;
        if (!std::isfinite(act.drive_torque_cmd)) act.drive_torque_cmd = 0.0;
        if (!std::isfinite(act.steer_sw)) act.steer_sw = cmd.steer_sw;
      }
    }

    plant.step(act);
    const TruthFrame& tn = plant.truth();
    rec.on_step(tn, cmd);

    if (opt.log_signals && (k + 1) % log_every == 0) {
      const TireForceEstimate& e = estimator.estimate();
      const FrictionBelief& b = friction.belief();
      const ControlStatus& cs = control.status();
      std::size_t i = 0;
      auto put = [&](double v) { row[i++] = v; };
      const bool ev = e.valid;
      auto est = [&](double v) { put(ev ? v : kNaN); };
      put(tn.t), put(tn.x), put(tn.y), put(tn.psi), put(tn.vx), put(tn.vy), put(tn.r), put(tn.p), put(tn.phi), put(tn.ax), put(tn.ay);
      for (int w = 0; w < 4; ++w) put(tn.omega[w]);
      for (int w = 0; w < 4; ++w) put(tn.fx[w]);
      for (int w = 0; w < 4; ++w) put(tn.fy[w]);
      for (int w = 0; w < 4; ++w) put(tn.fz[w]);
      for (int w = 0; w < 4; ++w) put(tn.mz[w]);
      for (int w = 0; w < 4; ++w) put(tn.kappa[w]);
      for (int w = 0; w < 4; ++w) put(tn.alpha[w]);
      for (int w = 0; w < 4; ++w) put(tn.mu[w]);
      i = static_cast<std::size_t>(put_estimate_signals(e, b, row.data() + i) - row.data());
      for (int w = 0; w < 4; ++w) put(tn.pressure[w]);
      for (int w = 0; w < 4; ++w) put(act.pressure_cmd[w]);
      for (int w = 0; w < 4; ++w) put(tn.steer[w]);
      for (int w = 0; w < 4; ++w) put(tn.drive_torque[w]);
      for (int w = 0; w < 4; ++w) put(cs.abs_active[w] ? 1.0 : 0.0);
      put(cs.v_ref), put(cmd.steer_sw), put(cmd.brake_pressure), put(cmd.throttle);
      est(e.nis), est(e.nis_dof), est(e.healthy ? 1.0 : 0.0);
      put(static_cast<double>(sensors.faults_active()));
      sig_buf.insert(sig_buf.end(), row.begin(), row.end());
    }

    // A braking run ends half a second after the car has stopped.
    const double speed = std::hypot(tn.vx, tn.vy);
    if (std::isfinite(brake_onset) && tn.t > brake_onset && speed < s.stop_speed) {
      if (++stopped_steps * dt >= 0.5) break;
    } else {
      stopped_steps = 0;
    }
  }

  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  res.metrics = rec.finish(wall);
  res.summary = rec.summary();
  if (opt.log_signals) {
    res.signals = CsvWriter(sig_cols);
    res.signals.reserve_rows(sig_buf.size() / nsig);
    for (std::size_t r = 0; r < sig_buf.size(); r += nsig) res.signals.row(sig_buf.data() + r, nsig);
    res.sensors = CsvWriter(sen_cols);
    res.sensors.set_nan_text("");
    res.sensors.reserve_rows(sen_buf.size() / nsen);
    for (std::size_t r = 0; r < sen_buf.size(); r += nsen) res.sensors.row(sen_buf.data() + r, nsen);
  }
  return res;
}

void write_run_outputs(const Scenario& s, const RunResult& r, const std::string& dir) {
  namespace fs = std::filesystem;
  const bool existed = fs::exists(dir);
  const std::string target = existed ? dir : dir + ".tmp." + std::to_string(::getpid());
  fs::create_directories(target);
  write_file_atomic(target + "/scenario.json", s.resolved.dump(2) + "\n");
  write_file_atomic(target + "/metrics.json", r.metrics.dump(2) + "\n");
  r.signals.write(target + "/signals.csv");
  r.sensors.write(target + "/sensors.csv");
  if (!existed) fs::rename(target, dir);
}

}  // namespace griplab
