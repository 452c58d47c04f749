// The tire-force estimator on the ODE plant as truth (issue 5, "Accuracy on
// the plant"): the plant has pitch, heave, suspension travel, tire
// transients, hydraulic lag and speed-dependent pad friction that the
// 8-DOF estimation model does not, so it never checks the model against
// itself. Default vehicle and default sensor noise.
#include <gtest/gtest.h>

#include "tests/target.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "common/units.hpp"
#include "tests/estimation/estimator_key_errors.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/noise_identification.hpp"
#include "estimation/tire_force_estimator.hpp"
#include "plant/sensor_faults.hpp"
#include "plant/sensors.hpp"
#include "plant/vehicle_plant.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

struct Sample {
  TruthFrame truth;
  SensorFrame sensors;
  std::vector<TireForceEstimate> est;  // one per estimator
  Ekbf<EstimationModel>::UpdateInfo nis_parts;  // the first estimator's last update
};

struct PlantRun {
  double mu = 1.0;
  double v0 = 25.0;
  double duration = 3.0;
  std::function<Actuation(const TruthFrame&)> driver;
  std::function<bool(const TruthFrame&)> stop = [](const TruthFrame&) { return false; };
  SensorConfig sensors;
  std::vector<EstimatorParams> estimators;
  std::uint64_t seed = 1;
};

std::vector<Sample> simulate(const PlantRun& run) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(kSedan);
  pc.road.mu = run.mu;
  pc.initial_speed = run.v0;
  VehiclePlant plant(pc);
  SensorSuite sensors(run.sensors, plant.vehicle(), run.seed);
  std::vector<TireForceEstimator> est;
  for (const EstimatorParams& p : run.estimators) est.emplace_back(p);
  std::vector<Sample> out;
  SensorFrame frame;
  const int steps = static_cast<int>(std::lround(run.duration / plant.dt()));
  for (int i = 0; i < steps; ++i) {
    plant.step(run.driver(plant.truth()));
    const TruthFrame& t = plant.truth();
    if (!sensors.sample(t, &frame)) continue;
    Sample s{t, frame, {}, {}};
    for (TireForceEstimator& e : est) s.est.push_back(e.update(frame));
    if (!est.empty()) s.nis_parts = est[0].filter().last_update();
    out.push_back(s);
    frame.valid = 0;  // channels are fresh only in the frame that sampled them
    if (run.stop(t)) break;
  }
  return out;
}

// The estimator's vehicle as the runner builds it (experiments/scenario.cpp):
// the vehicle file with the .tir defaults (tire vertical stiffness) applied.
VehicleParams vehicle_with_tire(const std::string& file) {
  VehicleParams v = load_vehicle_file(file);
  const TirFile tir = load_tir_file(v.tire_file);
  apply_tire_defaults(v, tir.VERTICAL_STIFFNESS, tir.VERTICAL_DAMPING);
  return v;
}

EstimatorParams nominal() { return estimator_params_from_vehicle(vehicle_with_tire(kSedan)); }

double rms(const std::vector<double>& e) {
  double s = 0.0;
  for (double x : e) s += x * x;
  return std::sqrt(s / std::max<std::size_t>(e.size(), 1));
}

struct FxStats {
  PerWheel<double> rmse{};
  double peak = 0.0;  // the run's largest |Fx_true|
  double worst_ratio() const { return *std::max_element(rmse.begin(), rmse.end()) / peak; }
};

FxStats fx_stats(const std::vector<Sample>& run, int k) {
  FxStats st;
  for (int w = 0; w < kNumWheels; ++w) {
    std::vector<double> e;
    for (const Sample& s : run) {
      if (!s.est[k].valid) continue;  // before the filter started
      e.push_back(s.est[k].fx[w] - s.truth.fx[w]);
      st.peak = std::max(st.peak, std::abs(s.truth.fx[w]));
    }
    st.rmse[w] = rms(e);
  }
  return st;
}

// Straight braking with a pressure ramp until a wheel passes the peak of its
// friction curve (|kappa| beyond 0.25, well past the peak on every road).
PlantRun ramp_brake(double mu, double ramp_bar_per_s) {
  PlantRun r;
  r.mu = mu;
  r.v0 = 25.0;
  r.duration = 4.0;
  r.driver = [ramp_bar_per_s](const TruthFrame& t) {
    Actuation a;
    const double p = bar_to_pa(ramp_bar_per_s * std::max(0.0, t.t - 0.2));
    a.pressure_cmd.fill(p);
    return a;
  };
  r.stop = [](const TruthFrame& t) {
    for (int w = 0; w < kNumWheels; ++w)
      if (t.kappa[w] < -0.25) return true;
    return false;
  };
  r.estimators = {nominal()};
  return r;
}

void print_fx(const char* name, const FxStats& st, const std::vector<Sample>& run) {
  std::printf("%s (%.2f s): Fx RMSE fl %.0f fr %.0f rl %.0f rr %.0f N, peak %.0f N, worst %.2f %%\n", name,
              run.back().truth.t, st.rmse[0], st.rmse[1], st.rmse[2], st.rmse[3], st.peak, 100.0 * st.worst_ratio());
}

// Offline replay of the recorded sensor frames: the same update calls.
std::vector<TireForceEstimate> replay(const std::vector<Sample>& run, const EstimatorParams& p,
                                      const std::function<void(SensorFrame&)>& edit = nullptr) {
  TireForceEstimator e(p);
  std::vector<TireForceEstimate> out;
  for (const Sample& s : run) {
    SensorFrame f = s.sensors;
    if (edit) edit(f);
    out.push_back(e.update(f));
  }
  return out;
}

PlantRun ramp_steer() {
  PlantRun r;
  r.mu = 1.0;
  r.v0 = 22.0;
  r.duration = 4.5;
  const double v0 = r.v0;
  // Steering-wheel ramp of 20 deg/s from 0.5 s; speed held by the drive torque.
  r.driver = [v0](const TruthFrame& t) {
    Actuation a;
    a.steer_sw = deg_to_rad(20.0) * std::max(0.0, t.t - 0.5);
    a.drive_torque_cmd = std::max(0.0, 300.0 + 3000.0 * (v0 - t.vx));
    return a;
  };
  r.estimators = {nominal()};
  return r;
}

const std::vector<Sample>& dry_ramp() {
  static const std::vector<Sample> run = simulate(ramp_brake(1.0, 80.0));
  return run;
}
const std::vector<Sample>& steer_ramp() {
  static const std::vector<Sample> run = simulate(ramp_steer());
  return run;
}

TEST(EstimatorOnPlant, StraightBrakingRampToPeakDry) {
  const auto& run = dry_ramp();
  ASSERT_GT(run.size(), 100u);
  double kmin = 0.0;
  for (const Sample& s : run)
    for (int w = 0; w < kNumWheels; ++w) kmin = std::min(kmin, s.truth.kappa[w]);
  EXPECT_LT(kmin, -0.2);  // the ramp went past the peak of the friction curve
  const FxStats st = fx_stats(run, 0);
  print_fx("dry ramp", st, run);
  EXPECT_LE(st.worst_ratio(), 0.05);
}

TEST(EstimatorOnPlant, StraightBrakingRampToPeakSnow) {
  const auto run = simulate(ramp_brake(0.3, 25.0));
  ASSERT_GT(run.size(), 100u);
  const FxStats st = fx_stats(run, 0);
  print_fx("snow ramp", st, run);
  EXPECT_LE(st.worst_ratio(), 0.05);
}

TEST(EstimatorOnPlant, RampSteerLateralForcesAndNormalLoads) {
  const auto& run = steer_ramp();
  ASSERT_GT(run.size(), 100u);
  PerAxle<std::vector<double>> ea;
  PerWheel<std::vector<double>> ew, ez;
  double fy_axle_max = 0.0, fy_max = 0.0, fz_max = 0.0, ay_max = 0.0;
  for (const Sample& s : run) {
    const TireForceEstimate& e = s.est[0];
    if (!e.valid) continue;
    for (int a = 0; a < kNumAxles; ++a) {
      const double t = s.truth.fy[wheel_of(a, true)] + s.truth.fy[wheel_of(a, false)];
      ea[a].push_back(e.fy_axle[a] - t);
      fy_axle_max = std::max(fy_axle_max, std::abs(t));
    }
    for (int w = 0; w < kNumWheels; ++w) {
      ew[w].push_back(e.fy[w] - s.truth.fy[w]);
      ez[w].push_back(e.fz[w] - s.truth.fz[w]);
      fy_max = std::max(fy_max, std::abs(s.truth.fy[w]));
      fz_max = std::max(fz_max, s.truth.fz[w]);
    }
    ay_max = std::max(ay_max, std::abs(s.truth.ay));
  }
  std::printf("ramp steer (%.2f s, max ay %.1f m/s^2): axle Fy RMSE f %.0f r %.0f N of %.0f; wheel Fy RMSE %.0f %.0f %.0f %.0f of %.0f; "
              "Fz RMSE %.0f %.0f %.0f %.0f of %.0f N\n",
              run.back().truth.t, ay_max, rms(ea[0]), rms(ea[1]), fy_axle_max, rms(ew[0]), rms(ew[1]), rms(ew[2]), rms(ew[3]), fy_max,
              rms(ez[0]), rms(ez[1]), rms(ez[2]), rms(ez[3]), fz_max);
  EXPECT_GT(ay_max, 6.0);  // the ramp reached the nonlinear range of the tires
  // Lateral load transfer per axle (half the right-left difference) over the
  // last 0.5 s, near the largest ay: within 5 % of the plant's.
  PerAxle<double> dfz_est{}, dfz_true{};
  int n_end = 0;
  for (const Sample& s : run) {
    if (!s.est[0].valid || s.truth.t < run.back().truth.t - 0.5) continue;
    ++n_end;
    for (int a = 0; a < kNumAxles; ++a) {
      const int wl = wheel_of(a, true), wr = wheel_of(a, false);
      dfz_est[a] += 0.5 * (s.est[0].fz[wr] - s.est[0].fz[wl]);
      dfz_true[a] += 0.5 * (s.truth.fz[wr] - s.truth.fz[wl]);
    }
  }
  std::printf("ramp steer, last 0.5 s: lateral load transfer f %.0f / %.0f N, r %.0f / %.0f N (estimate / plant)\n", dfz_est[0] / n_end,
              dfz_true[0] / n_end, dfz_est[1] / n_end, dfz_true[1] / n_end);
  for (int a = 0; a < kNumAxles; ++a) EXPECT_NEAR(dfz_est[a] / dfz_true[a], 1.0, 0.05) << kAxleNames[a];
  for (int a = 0; a < kNumAxles; ++a) EXPECT_LE(rms(ea[a]), 0.05 * fy_axle_max) << kAxleNames[a];
  for (int w = 0; w < kNumWheels; ++w) {
    EXPECT_LE(rms(ew[w]), 0.08 * fy_max) << kWheelNames[w];
    EXPECT_LE(rms(ez[w]), 0.05 * fz_max) << kWheelNames[w];
  }
}

// Steady cornering (constant steering-wheel angle, speed held), averaged
// over the last 2 s of 10 s.
// A steering-wheel ramp to sw_deg over 3 s at 22 m/s held by the drive
// torque: the steady corner of the lateral tests.
Actuation steady_corner_command(const TruthFrame& t, double sw_deg) {
  Actuation a;
  a.steer_sw = deg_to_rad(sw_deg) * std::min(1.0, t.t / 3.0);
  a.drive_torque_cmd = std::max(0.0, 300.0 + 3000.0 * (22.0 - t.vx));
  return a;
}

struct SteadyCorner {
  double ay = 0.0, phi_plant = 0.0, phi_est = 0.0;
  PerWheel<double> fz_plant{}, fz_est{};
};

SteadyCorner steady_corner(const VehicleParams& veh, const std::optional<TirFile>& tire, double sw_deg) {
  PlantConfig pc;
  pc.vehicle = veh;
  pc.tire = tire;
  pc.initial_speed = 22.0;
  VehiclePlant plant(pc);
  SensorSuite sensors(SensorConfig{}, plant.vehicle(), 3);
  TireForceEstimator est(estimator_params_from_vehicle(veh));
  SensorFrame frame;
  SteadyCorner out;
  int n = 0;
  for (int i = 0; i < 10000; ++i) {
    plant.step(steady_corner_command(plant.truth(), sw_deg));
    const TruthFrame& t = plant.truth();
    if (!sensors.sample(t, &frame)) continue;
    const TireForceEstimate& e = est.update(frame);
    frame.valid = 0;
    if (t.t < 8.0) continue;
    out.ay += t.ay;
    out.phi_plant += t.phi;
    out.phi_est += e.phi;
    for (int w = 0; w < kNumWheels; ++w) out.fz_plant[w] += t.fz[w], out.fz_est[w] += e.fz[w];
    ++n;
  }
  out.ay /= n, out.phi_plant /= n, out.phi_est /= n;
  for (int w = 0; w < kNumWheels; ++w) out.fz_plant[w] /= n, out.fz_est[w] /= n;
  return out;
}

// On vehicles with different mass, geometry, suspension and tire:
// - the estimator's roll model (roll arm and stiffness derived from the
//   vehicle file, estimator_params.cpp) gives the plant's steady roll
//   gradient, in the linear range (a_y about 4 m/s^2) and with the tires'
//   overturning moment switched off (the estimator has no tire model; the
//   Volvo's book tire has one, QSX*, worth 4 % of its roll);
// - with the real tires, at a moderate and a high a_y, every wheel's
//   estimated normal load is within 5 % of the largest load of the plant's
//   (the normal-load target), the lateral load transfer included.
TEST(EstimatorOnPlant, SteadyCorneringRollAndNormalLoadsOnThreeVehicles) {
  const std::string dir = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/";
  for (const char* name : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    const VehicleParams veh = vehicle_with_tire(dir + name);
    const EstimatorParams p = estimator_params_from_vehicle(veh);
    TirFile no_mx = load_tir_file(veh.tire_file);
    for (double* q : {&no_mx.QSX1, &no_mx.QSX2, &no_mx.QSX3, &no_mx.QSX4, &no_mx.QSX10, &no_mx.QSX12, &no_mx.QSX13, &no_mx.QSX14}) *q = 0.0;
    const SteadyCorner lin = steady_corner(veh, no_mx, 30.0);
    // The model's steady roll, (K_phi - m_s g h') phi = m_s h' a_y, at the plant's a_y.
    const double phi_model = p.sprung_mass * p.roll_arm * lin.ay / (p.roll_stiffness - p.sprung_mass * kGravity * p.roll_arm);
    std::printf("%s, no overturning moment: ay %.2f m/s^2, phi plant %.4f, model steady %.4f\n", name, lin.ay, lin.phi_plant, phi_model);
    EXPECT_GT(lin.ay, 3.0) << name;
    EXPECT_NEAR(phi_model / lin.phi_plant, 1.0, 0.02) << name;
    for (double sw_deg : {30.0, 80.0}) {
      const SteadyCorner c = steady_corner(veh, std::nullopt, sw_deg);
      const double fz_max = *std::max_element(c.fz_plant.begin(), c.fz_plant.end());
      std::printf("%s, steer %.0f deg: ay %.2f m/s^2, phi plant %.4f, estimate %.4f; lateral load transfer f %.0f / %.0f, r %.0f / %.0f N "
                  "(estimate / plant)\n",
                  name, sw_deg, c.ay, c.phi_plant, c.phi_est, 0.5 * (c.fz_est[kFR] - c.fz_est[kFL]), 0.5 * (c.fz_plant[kFR] - c.fz_plant[kFL]),
                  0.5 * (c.fz_est[kRR] - c.fz_est[kRL]), 0.5 * (c.fz_plant[kRR] - c.fz_plant[kRL]));
      EXPECT_GT(c.ay, sw_deg > 50.0 ? 6.0 : 3.0) << name;
      for (int w = 0; w < kNumWheels; ++w)
        EXPECT_NEAR(c.fz_est[w], c.fz_plant[w], 0.05 * fz_max) << name << " " << sw_deg << " " << kWheelNames[w];
    }
  }
}

// NEES over the 15 states with a truth (vx, vy, r, p, phi, omega x4, Fx x4,
// Fy x2) and NIS, each averaged and compared with its two-sided 95 %
// chi-square bounds.
struct Consistency {
  double nees = 0.0, nees_lo = 0.0, nees_hi = 0.0, nis = 0.0, nis_lo = 0.0, nis_hi = 0.0;
};

// Replays the run's sensor frames through an estimator with `p` (the same
// update calls as online) and measures NEES and NIS.
Consistency consistency(const char* name, const std::vector<Sample>& recorded, const EstimatorParams& p) {
  TireForceEstimator est_filter(p);
  std::vector<Sample> run = recorded;
  for (Sample& s : run) {
    s.est = {est_filter.update(s.sensors)};
    s.nis_parts = est_filter.filter().last_update();
  }
  using Model = EstimationModel;
  const int idx[15] = {Model::kVx, Model::kVy, Model::kR, Model::kP, Model::kPhi, Model::kOmega, Model::kOmega + 1,
                       Model::kOmega + 2, Model::kOmega + 3, Model::kFx, Model::kFx + 1, Model::kFx + 2, Model::kFx + 3,
                       Model::kFy, Model::kFy + 1};
  double nees = 0.0, nis = 0.0;
  double diag[15] = {}, chan[kEstMeasurements] = {};
  long chan_n[kEstMeasurements] = {};
  long nis_dof = 0, k_nis = 0, k = 0;
  for (const Sample& s : run) {
    const TireForceEstimate& e = s.est[0];
    if (!e.valid) continue;
    const TruthFrame& t = s.truth;
    Eigen::Matrix<double, 15, 1> err;
    err << e.vx - t.vx, e.vy - t.vy, e.r - t.r, e.p - t.p, e.phi - t.phi, e.omega[0] - t.omega[0], e.omega[1] - t.omega[1],
        e.omega[2] - t.omega[2], e.omega[3] - t.omega[3], e.fx[0] - t.fx[0], e.fx[1] - t.fx[1], e.fx[2] - t.fx[2],
        e.fx[3] - t.fx[3], e.fy_axle[0] - (t.fy[0] + t.fy[1]), e.fy_axle[1] - (t.fy[2] + t.fy[3]);
    Eigen::Matrix<double, 15, 15> P;
    for (int i = 0; i < 15; ++i)
      for (int j = 0; j < 15; ++j) P(i, j) = e.P(idx[i], idx[j]);
    nees += err.dot(P.ldlt().solve(err));
    for (int i = 0; i < 15; ++i) diag[i] += err(i) * err(i) / P(i, i);
    ++k;
    for (int c = 0; c < kEstMeasurements; ++c)
      if (s.nis_parts.innovation_var(c) > 0.0) {
        chan[c] += s.nis_parts.innovation(c) * s.nis_parts.innovation(c) / s.nis_parts.innovation_var(c);
        ++chan_n[c];
      }
    if (e.nis_dof > 0) {
      nis += e.nis;
      nis_dof += e.nis_dof;
      ++k_nis;
    }
  }
  const double nees_lo = chi_square_quantile(15 * k, 0.025) / k, nees_hi = chi_square_quantile(15 * k, 0.975) / k;
  const double nis_lo = chi_square_quantile(nis_dof, 0.025) / k_nis, nis_hi = chi_square_quantile(nis_dof, 0.975) / k_nis;
  std::printf("%s: NEES mean %.2f (95 %% bounds %.2f..%.2f, 15 states); NIS mean %.2f (bounds %.2f..%.2f, mean dof %.2f)\n", name,
              nees / k, nees_lo, nees_hi, nis / k_nis, nis_lo, nis_hi, double(nis_dof) / k_nis);
  std::printf("  per state mean e^2/P_ii:");
  for (int i = 0; i < 15; ++i) std::printf(" %.1f", diag[i] / k);
  std::printf("\n  per channel mean nu^2/S_ii (ax ay r p omega x4 vx vy):");
  for (int c = 0; c < kEstMeasurements; ++c) std::printf(" %.2f", chan_n[c] ? chan[c] / chan_n[c] : 0.0);
  std::printf("\n");
  return {nees / k, nees_lo, nees_hi, nis / k_nis, nis_lo, nis_hi};
}

void expect_consistent(const char* name, const std::vector<Sample>& run, const EstimatorParams& p) {
  const Consistency c = consistency(name, run, p);
  GRIPLAB_TARGET(c.nees >= c.nees_lo && c.nees <= c.nees_hi,
                 name << ": NEES mean " << c.nees << " outside the 95 % bounds " << c.nees_lo << ".." << c.nees_hi);
  GRIPLAB_TARGET(c.nis >= c.nis_lo && c.nis <= c.nis_hi,
                 name << ": NIS mean " << c.nis << " outside the 95 % bounds " << c.nis_lo << ".." << c.nis_hi);
  GRIPLAB_TARGETS_DONE();
}

// The consistent configuration (data/estimator/consistent_noise.json): R from
// the sensor specification the filter is given (the plant's SensorConfig
// defaults: IMU white noise, the tooth wheels' relative noise), process noise
// identified by innovation maximum likelihood (identify_noise with R fixed)
// on seed 2 of the ramp steer, not on the runs tested here (seed 1).
const std::string kConsistentNoise = std::string(GRIPLAB_SOURCE_DIR) + "/data/estimator/consistent_noise.json";

EstimatorParams consistent_params() {
  EstimatorParams p = nominal();
  Json j = load_json_file(kConsistentNoise);
  JsonObject o(j, kConsistentNoise, "estimator");
  parse_estimator_keys(o, &p);
  return p;
}

TEST(EstimatorOnPlant, ConsistencyNeesAndNisInsideChiSquareBoundsBraking) { expect_consistent("dry ramp", dry_ramp(), nominal()); }
TEST(EstimatorOnPlant, ConsistencyNeesAndNisInsideChiSquareBoundsRampSteer) { expect_consistent("ramp steer", steer_ramp(), nominal()); }
TEST(EstimatorOnPlant, ConsistencyWithTheIdentifiedNoiseFileBraking) { expect_consistent("dry ramp, noise file", dry_ramp(), consistent_params()); }
TEST(EstimatorOnPlant, ConsistencyWithTheIdentifiedNoiseFileRampSteer) {
  expect_consistent("ramp steer, noise file", steer_ramp(), consistent_params());
}

// The noise file's process noise is what the documented procedure gives:
// identify_noise from the default intensities with the file's (specification)
// R fixed, on seed 2 of the ramp steer, reproduces every q of the file within
// a factor 1.5 (the search is deterministic; the factor allows for a changed
// grid step), and on seed 2 of the braking ramp (a different manoeuvre) within
// a factor 10 (the roll noise is weakly identified without roll excitation).
TEST(EstimatorOnPlant, NoiseFileProcessNoiseIsTheInnovationMaximumLikelihoodOfAnotherSeed) {
  const EstimatorParams file = consistent_params();
  EstimatorParams start = nominal();  // default q, the file's R
  start.sigma_ax = file.sigma_ax;
  start.sigma_ay = file.sigma_ay;
  start.sigma_r = file.sigma_r;
  start.sigma_p = file.sigma_p;
  start.sigma_omega = file.sigma_omega;
  start.sigma_omega_rel = file.sigma_omega_rel;
  for (int which = 0; which < 2; ++which) {
    PlantRun r = which == 0 ? ramp_steer() : ramp_brake(1.0, 80.0);
    r.seed = 2;
    r.estimators.clear();
    const auto run = simulate(r);
    std::vector<SensorFrame> frames;
    for (const Sample& s : run) frames.push_back(s.sensors);
    NoiseIdentOptions opt;
    opt.sensor_noise = false;
    const NoiseIdentResult res = identify_noise(frames, start, opt);
    std::printf("identified on %s seed 2 (R fixed):", which == 0 ? "ramp steer" : "dry ramp");
    for (const auto& [k, v] : res.keys) std::printf(" %s %.17g", k.c_str(), v);
    std::printf("\n");
    EXPECT_EQ(res.keys.size(), 6u);  // only the process-noise keys: R was kept
    EstimatorParams p = start;
    Json j = res.noise_file();
    JsonObject o(j, "identified", "estimator");
    parse_estimator_keys(o, &p);
    const double f = which == 0 ? 1.5 : 10.0;
    for (auto [got, want] : {std::pair{p.q_dfx, file.q_dfx}, {p.q_dfy, file.q_dfy}, {p.q_v, file.q_v}, {p.q_r, file.q_r},
                             {p.q_phi, file.q_phi}, {p.q_omega, file.q_omega}}) {
      EXPECT_LE(got, f * want);
      EXPECT_GE(got, want / f);
    }
  }
}

// Accuracy with the noise file against the default's targets (Fx RMSE 5 %
// dry and snow, 10 % with the wrong model, axle Fy and Fz 5 % in the ramp
// steer).
// The dry ramp replayed with a wrong model: the estimator's mass +10 %, yaw
// inertia -10 % and pad friction x pad; prints and returns the Fx figures.
FxStats wrong_model_fx(const EstimatorParams& base, double pad, const char* name) {
  EstimatorParams p = base;
  Json j = {{"mass_scale", 1.1}, {"yaw_inertia_scale", 0.9}, {"pad_friction_scale", pad}};
  JsonObject o(j, "test", "estimator");
  parse_estimator_keys(o, &p);
  std::vector<Sample> run = dry_ramp();
  const auto est = replay(run, p);
  for (std::size_t i = 0; i < run.size(); ++i) run[i].est = {est[i]};
  const FxStats st = fx_stats(run, 0);
  print_fx(name, st, run);
  return st;
}

TEST(EstimatorOnPlant, AccuracyWithTheIdentifiedNoiseFile) {
  const EstimatorParams p = consistent_params();
  for (int which = 0; which < 2; ++which) {
    std::vector<Sample> run = which == 0 ? dry_ramp() : simulate(ramp_brake(0.3, 25.0));
    const auto est = replay(run, p);
    for (std::size_t i = 0; i < run.size(); ++i) run[i].est = {est[i]};
    const FxStats st = fx_stats(run, 0);
    print_fx(which == 0 ? "dry ramp, noise file" : "snow ramp, noise file", st, run);
    EXPECT_LE(st.worst_ratio(), 0.05);  // the default's target
  }
  for (double pad : {1.2, 0.8})
    EXPECT_LE(wrong_model_fx(p, pad, pad > 1.0 ? "wrong model pad x1.2, noise file" : "wrong model pad x0.8, noise file").worst_ratio(),
              0.10);
  std::vector<Sample> run = steer_ramp();
  const auto est = replay(run, p);
  PerAxle<std::vector<double>> ea;
  PerWheel<std::vector<double>> ez;
  double fy_axle_max = 0.0, fz_max = 0.0;
  for (std::size_t i = 0; i < run.size(); ++i) {
    if (!est[i].valid) continue;
    const TruthFrame& t = run[i].truth;
    for (int a = 0; a < kNumAxles; ++a) {
      const double ft = t.fy[wheel_of(a, true)] + t.fy[wheel_of(a, false)];
      ea[a].push_back(est[i].fy_axle[a] - ft);
      fy_axle_max = std::max(fy_axle_max, std::abs(ft));
    }
    for (int w = 0; w < kNumWheels; ++w) {
      ez[w].push_back(est[i].fz[w] - t.fz[w]);
      fz_max = std::max(fz_max, t.fz[w]);
    }
  }
  std::printf("ramp steer, noise file: axle Fy RMSE f %.0f r %.0f N of %.0f (%.2f / %.2f %%); Fz RMSE %.0f %.0f %.0f %.0f of %.0f N\n",
              rms(ea[0]), rms(ea[1]), fy_axle_max, 100.0 * rms(ea[0]) / fy_axle_max, 100.0 * rms(ea[1]) / fy_axle_max, rms(ez[0]),
              rms(ez[1]), rms(ez[2]), rms(ez[3]), fz_max);
  for (int a = 0; a < kNumAxles; ++a) EXPECT_LE(rms(ea[a]), 0.05 * fy_axle_max);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_LE(rms(ez[w]), 0.05 * fz_max);
}

TEST(EstimatorOnPlant, KalmanBucyAndContinuousDiscreteAgreeAt1kHz) {
  PlantRun r = ramp_brake(1.0, 80.0);
  r.sensors.imu.rate_hz = r.sensors.wheel_speed.rate_hz = r.sensors.steer.rate_hz = r.sensors.pressure.rate_hz =
      r.sensors.drive_torque.rate_hz = 1000.0;
  EstimatorParams cd = nominal();
  cd.form = FilterForm::kContinuousDiscrete;
  r.estimators = {nominal(), cd};
  const auto run = simulate(r);
  double peak = 0.0, dmax = 0.0;
  for (const Sample& s : run)
    for (int w = 0; w < kNumWheels; ++w) {
      if (!s.est[0].valid) continue;
      peak = std::max(peak, std::abs(s.truth.fx[w]));
      dmax = std::max(dmax, std::abs(s.est[0].fx[w] - s.est[1].fx[w]));
    }
  const FxStats st = fx_stats(run, 0);
  std::printf("1 kHz: max |Fx_KB - Fx_CD| %.2f N = %.4f %% of peak %.0f N; KB worst RMSE %.2f %%\n", dmax, 100.0 * dmax / peak, peak,
              100.0 * st.worst_ratio());
  EXPECT_LE(dmax, 0.01 * peak);
  EXPECT_LE(st.worst_ratio(), 0.05);  // and the 1 kHz estimate is as accurate as at 200 Hz
  EXPECT_GT(dmax, 0.0);  // two different computations
}

PlantRun cycling_brake();

// The sub-steps of the 200 Hz Kalman-Bucy form (5 ms split into sub-steps of
// at most max_substep; F re-evaluated and the Riccati equation stepped by RK4
// in each): 3 (the default, 2 ms), 2 and 1 against 10 sub-steps (0.5 ms, the
// discretisation error), and each estimate's Fx RMSE against the truth
// beside the 1 kHz form's (README, cdspeed), on the ramp to the peak and on
// the 4 Hz pressure cycling. The default must stay within the 1 % of
// peak force of the fine sub-steps.
void check_200hz_substeps(const char* name, PlantRun r) {
  const double substeps[] = {0.0005, 0.002, 0.0025, 0.005};
  r.estimators.clear();
  for (double h : substeps) {
    EstimatorParams p = nominal();
    p.max_substep = h;
    r.estimators.push_back(p);
  }
  const auto run = simulate(r);
  double peak = 0.0;
  for (const Sample& s : run)
    for (int w = 0; w < kNumWheels; ++w) peak = std::max(peak, std::abs(s.truth.fx[w]));
  double d_default = 0.0;
  for (int k = 1; k < 4; ++k) {
    double dmax = 0.0;
    bool finite = true;
    for (const Sample& s : run)
      for (int w = 0; w < kNumWheels; ++w) {
        if (!s.est[0].valid || !s.est[k].valid) continue;
        if (!std::isfinite(s.est[k].fx[w])) finite = false;
        dmax = std::max(dmax, std::abs(s.est[0].fx[w] - s.est[k].fx[w]));
      }
    const FxStats st = fx_stats(run, k);
    std::printf("%s, 200 Hz KB, max_substep %.4f s (%d sub-steps): max |Fx - Fx_10| %.2f N = %.4f %% of peak %.0f N, %s; worst RMSE %.2f %%\n",
                name, substeps[k], static_cast<int>(std::ceil(0.005 / substeps[k] - 1e-9)), dmax, 100.0 * dmax / peak, peak,
                finite ? "finite" : "NOT FINITE", 100.0 * st.worst_ratio());
    if (k == 1) d_default = dmax;
  }
  std::printf("%s, 200 Hz KB, 10 sub-steps: worst RMSE %.2f %%\n", name, 100.0 * fx_stats(run, 0).worst_ratio());
  PlantRun fast = r;
  fast.sensors.imu.rate_hz = fast.sensors.wheel_speed.rate_hz = fast.sensors.steer.rate_hz = fast.sensors.pressure.rate_hz =
      fast.sensors.drive_torque.rate_hz = 1000.0;
  fast.estimators = {nominal()};
  std::printf("%s, 1 kHz KB: worst RMSE %.2f %%\n", name, 100.0 * fx_stats(simulate(fast), 0).worst_ratio());
  EXPECT_LE(d_default, 0.01 * peak) << name;
  EXPECT_GT(d_default, 0.0) << name;  // two different computations
}
TEST(EstimatorOnPlant, KalmanBucy200HzSubStepsAgainstFineSubSteps) {
  check_200hz_substeps("ramp", ramp_brake(1.0, 80.0));
  check_200hz_substeps("cycling", cycling_brake());
}

TEST(EstimatorOnPlant, WrongModelMassInertiaAndPadFriction) {
  for (double pad : {1.2, 0.8}) {
    char name[64];
    std::snprintf(name, sizeof name, "wrong model (m +10 %%, Iz -10 %%, pad x%.1f)", pad);
    EXPECT_LE(wrong_model_fx(nominal(), pad, name).worst_ratio(), 0.10) << "pad " << pad;
  }
}

// The same wrong model with the adaptive force noise, its speed bound and the
// ax exclusion with rejoin on agreement (all off by default; README, falarm2):
// the pad error makes the wheels' common mode alarm, but ax stays inside its
// gate, so the alarm is not taken as ax's and ax stays fused (common_mode_excludes_ax
// alone left it out and went to 10.85 % with pad x0.8).
TEST(EstimatorOnPlant, WrongPadFrictionIsNotTakenAsAnAxFaultWithRejoinOnAgreement) {
  EstimatorParams p = nominal();
  p.adaptive_force_noise = p.force_noise_speed_bound = p.common_mode_excludes_ax = p.ax_rejoin_on_agreement = true;
  for (double pad : {1.2, 0.8}) {
    char name[96];
    std::snprintf(name, sizeof name, "wrong model (m +10 %%, Iz -10 %%, pad x%.1f), ax rejoin on agreement", pad);
    EXPECT_LE(wrong_model_fx(p, pad, name).worst_ratio(), 0.10) << "pad " << pad;
  }
}

// The same with the identified noise file (sigma_omega 0.002 rad/s, q_dfx
// 3e7: the wheels trusted 50 x more, the forces' random walk 300 x slower):
// the pad error makes the wheels alarm from 0.425 s, and ax's innovation
// grows with the pressure ramp until it leaves its gate at 0.755 s, long
// after the alarm went up. That is not ax's step, so ax must stay fused on
// every frame (counting it left ax out on 95 frames and gave 10.31 % with
// pad x0.8; fused, 5.07 %, the figure without the keys; README, keys4).
TEST(EstimatorOnPlant, WrongPadFrictionWithTheNoiseFileIsNotTakenAsAnAxFault) {
  EstimatorParams base = consistent_params();
  base.adaptive_force_noise = base.force_noise_speed_bound = base.common_mode_excludes_ax = base.ax_rejoin_on_agreement = true;
  for (double pad : {1.2, 0.8}) {
    EstimatorParams p = base;
    Json j = {{"mass_scale", 1.1}, {"yaw_inertia_scale", 0.9}, {"pad_friction_scale", pad}};
    JsonObject o(j, "test", "estimator");
    parse_estimator_keys(o, &p);
    std::vector<Sample> run = dry_ramp();
    TireForceEstimator e(p);
    int alarms = 0, excluded = 0;
    for (Sample& s : run) {
      s.est = {e.update(s.sensors)};
      alarms += e.sensor_health().cusum_alarm();
      excluded += e.ax_excluded();
    }
    const FxStats st = fx_stats(run, 0);
    char name[96];
    std::snprintf(name, sizeof name, "wrong model pad x%.1f, noise file, four health keys (%d alarm frames)", pad, alarms);
    print_fx(name, st, run);
    EXPECT_GT(alarms, 0) << "pad " << pad;  // the wheels do disagree: the rule is what keeps ax in
    EXPECT_EQ(excluded, 0) << "pad " << pad;
    EXPECT_LE(st.worst_ratio(), 0.10) << "pad " << pad;
  }
}

TEST(EstimatorOnPlant, CovarianceStaysSymmetricPositiveDefinite) {
  for (const auto* run : {&dry_ramp(), &steer_ramp()})
    for (const Sample& s : *run) {
      if (!s.est[0].valid) continue;
      const auto& P = s.est[0].P;
      ASSERT_EQ((P - P.transpose()).cwiseAbs().maxCoeff(), 0.0);
      Eigen::LLT<Eigen::Matrix<double, kEstimatorStates, kEstimatorStates>> llt(P);
      ASSERT_EQ(llt.info(), Eigen::Success) << "t " << s.truth.t;
      ASSERT_GT(P.diagonal().minCoeff(), 0.0);
    }
}

TEST(EstimatorOnPlant, NormalLoadsSumToTheWeight) {
  const EstimatorParams p = nominal();
  for (const Sample& s : steer_ramp()) {
    if (!s.est[0].valid) continue;
    const auto& fz = s.est[0].fz;
    EXPECT_NEAR(fz[0] + fz[1] + fz[2] + fz[3], p.mass * kGravity, 1e-9 * p.mass * kGravity);
  }
}

// With pitch_dynamics: the lateral transfer moves load within an axle, so the
// four loads sum to the pitch model's two axle loads exactly; those carry the
// weight and the heave inertia of the sprung and unsprung masses
// (pitch_model.hpp), which in a ramp steer at constant speed is a small
// fraction of the weight.
TEST(EstimatorOnPlant, WithPitchDynamicsTheLoadsSumToTheAxleLoadsAndCarryTheWeight) {
  EstimatorParams p = nominal();
  p.pitch_dynamics = true;
  TireForceEstimator est(p);
  double worst = 0.0;
  for (const Sample& s : steer_ramp()) {
    const TireForceEstimate& e = est.update(s.sensors);
    if (!e.valid) continue;
    const double sum = e.fz[0] + e.fz[1] + e.fz[2] + e.fz[3];
    EXPECT_NEAR(sum, est.pitch_model().axle_load(kFront) + est.pitch_model().axle_load(kRear), 1e-9 * p.mass * kGravity);
    worst = std::max(worst, std::abs(sum - p.mass * kGravity));
  }
  std::printf("ramp steer: the loads' sum within %.2f %% of the weight\n", 100.0 * worst / (p.mass * kGravity));
  EXPECT_LE(worst, 0.01 * p.mass * kGravity);
}

TEST(EstimatorOnPlant, GateFlagsAnAccelerometerOutlierAndDownWeightsItOnRequest) {
  const auto& run = dry_ramp();
  const double t_out = 0.7;  // one accelerometer sample 20 m/s^2 off
  EstimatorParams robust_p = nominal();
  robust_p.downweight_outliers = true;
  TireForceEstimator clean(nominal()), plain(nominal()), robust(robust_p);
  bool seen = false;
  for (const Sample& s : run) {
    SensorFrame f = s.sensors;
    const TireForceEstimate a = clean.update(f);
    const bool spiked = s.sensors.has(kHasAx) && f.t >= t_out && f.t < t_out + 0.0049;
    if (spiked) f.ax += 20.0;
    const TireForceEstimate& b = robust.update(f);
    plain.update(f);
    if (spiked) {
      seen = true;
      // Flagged in both modes; a single spike is not a persistent fault.
      EXPECT_TRUE(plain.filter().last_update().rejected & (1u << kZAx));
      EXPECT_TRUE(robust.filter().last_update().rejected & (1u << kZAx));
      EXPECT_TRUE(b.healthy);
      // Down-weighted: the forces barely move (a fused 20 m/s^2 spike would
      // move their sum by m 20 = 30 kN).
      for (int w = 0; w < kNumWheels; ++w) EXPECT_NEAR(b.fx[w], a.fx[w], 50.0);
    }
  }
  EXPECT_TRUE(seen);
  EXPECT_EQ(robust.rejections()[kGroupAccel], 1);
  EXPECT_GE(plain.rejections()[kGroupAccel], 1);
}

// A yaw gyro clipped at L = half the largest |r| of the ramp steer from 1.5 to
// 3.5 s (the reading held at +-L; the range is not configured, so the sensor
// checks see it by its exact repeats). While clipped the estimate is
// unhealthy, and the yaw-rate channel carries the kinematic a_y / vx: the
// yaw-rate error stays below a quarter of the clipping error max(|r| - L),
// which a filter fusing the clipped reading (sensor_checks off) makes nearly
// whole. After the clip the flag is up again within fault_hold and a few
// samples, and the yaw rate is back within 0.01 rad/s from 0.1 s on.
TEST(EstimatorOnPlant, AClippedYawGyroIsExcludedFlaggedAndReplacedByTheKinematicYawRate) {
  const auto& run = steer_ramp();
  double r_max = 0.0;
  for (const Sample& s : run) r_max = std::max(r_max, std::abs(s.truth.r));
  const double L = 0.5 * r_max, t0 = 1.5, t1 = 3.5;
  auto clip = [&](SensorFrame& f) {
    if (f.t >= t0 && f.t < t1 && f.has(kHasR)) f.r = std::clamp(f.r, -L, L);
  };
  EstimatorParams off = nominal();
  off.sensor_checks = false;
  const auto est = replay(run, nominal(), clip);
  const auto fused = replay(run, off, clip);
  double clip_err = 0.0, err = 0.0, fused_err = 0.0, err_after = 0.0, vx_err = 0.0;
  int clipped = 0, flagged = 0, unhealthy_after = 0, run_len = 0;
  for (std::size_t i = 0; i < run.size(); ++i) {
    const double t = run[i].truth.t, r = run[i].truth.r;
    if (!est[i].valid) continue;
    vx_err = std::max(vx_err, std::abs(est[i].vx - run[i].truth.vx));
    const bool held = t >= t0 && t < t1 && std::abs(run[i].sensors.r) > L;
    run_len = held ? run_len + 1 : 0;
    if (run_len > 6) {  // held long enough for the repeat check
      ++clipped;
      flagged += !est[i].healthy;
      clip_err = std::max(clip_err, std::abs(r) - L);
      err = std::max(err, std::abs(est[i].r - r));
      fused_err = std::max(fused_err, std::abs(fused[i].r - r));
    }
    if (t >= t1 + nominal().fault_hold + 0.02) unhealthy_after += !est[i].healthy;
    if (t >= t1 + 0.1) err_after = std::max(err_after, std::abs(est[i].r - r));
  }
  std::printf("clipped gyro: L %.3f rad/s, %d clipped samples, flagged %d; max |r - L| %.3f, yaw-rate error %.4f (clipped "
              "reading fused: %.4f), after %.4f rad/s; vx error %.3f m/s\n",
              L, clipped, flagged, clip_err, err, fused_err, err_after, vx_err);
  ASSERT_GT(clipped, 100);
  EXPECT_EQ(flagged, clipped);
  EXPECT_GT(fused_err, 0.75 * clip_err);
  EXPECT_LT(err, 0.25 * clip_err);
  EXPECT_EQ(unhealthy_after, 0);
  EXPECT_LT(err_after, 0.01);
  EXPECT_LT(vx_err, 0.3);
}

TEST(EstimatorOnPlant, RecoversAfterAWheelSpeedDropout) {
  const auto& run = dry_ramp();
  const double t0 = 0.5, t1 = 0.8;
  const auto normal = replay(run, nominal());
  const auto dropped = replay(run, nominal(), [t0, t1](SensorFrame& f) {
    if (f.t >= t0 && f.t < t1) f.valid &= ~omega_bit(kFL);
  });
  double var_before = 0.0, var_end = 0.0, peak = 0.0, err_after = 0.0;
  for (std::size_t i = 0; i < run.size(); ++i) {
    const double t = run[i].truth.t;
    peak = std::max(peak, std::abs(run[i].truth.fx[kFL]));
    if (t < t0) var_before = dropped[i].fx_var[kFL];
    if (t < t1) var_end = dropped[i].fx_var[kFL];
    if (t > t1 + 0.2) err_after = std::max(err_after, std::abs(dropped[i].fx[kFL] - normal[i].fx[kFL]));
  }
  std::printf("dropout: sd(Fx_fl) %.0f N before, %.0f N at the end of a %.1f s dropout; max difference %.3g N after 0.2 s back\n",
              std::sqrt(var_before), std::sqrt(var_end), t1 - t0, err_after);
  // Without its wheel speed, Fx_fl is constrained only through ax, shared by
  // the four wheels: its variance must grow.
  EXPECT_GT(var_end, 1.5 * var_before);
  EXPECT_LT(err_after, 0.01 * peak);
}

TEST(EstimatorOnPlant, OfflineReplayIsBitwiseDeterministic) {
  const auto& run = steer_ramp();
  const auto a = replay(run, nominal()), b = replay(run, nominal());
  for (std::size_t i = 0; i < run.size(); ++i) {
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(a[i].fx[w], b[i].fx[w]);
    ASSERT_TRUE((a[i].P.array() == b[i].P.array()).all());
    // and the online estimate equals the offline one
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(a[i].fx[w], run[i].est[0].fx[w]);
  }
}

// Braking with a pressure cycling at 4 Hz (5..65 bar) from 0.3 s: the wheel
// speeds swing by several rad/s within 50 ms, as in ABS cycling.
PlantRun cycling_brake() {
  PlantRun r;
  r.mu = 1.0;
  r.v0 = 25.0;
  r.duration = 2.0;
  r.driver = [](const TruthFrame& t) {
    Actuation a;
    const double p = t.t < 0.3 ? 0.0 : 35.0 - 30.0 * std::cos(2.0 * kPi * 4.0 * (t.t - 0.3));
    a.pressure_cmd.fill(bar_to_pa(p));
    return a;
  };
  r.estimators = {nominal()};
  return r;
}

// Delayed wheel speeds (all four, 10 samples = 50 ms, 0.8025 .. 1.5025 s)
// with honest time stamps (the fault keeps each sample's measurement time):
// the estimate says which channels are stale, from the first delayed sample
// to the first fresh one; without the stamps (a receiver with neither time
// stamp nor counter) nothing shows it. Stamps equal to t change nothing.
TEST(EstimatorOnPlant, DelayedWheelSpeedsAreReportedStaleFromTheirTimeStamps) {
  static const std::vector<Sample> run = simulate(cycling_brake());
  ASSERT_GT(run.size(), 300u);
  const double t0 = 0.8025, t1 = 1.5025;
  SensorFault f;
  f.type = SensorFaultType::kDelayedSamples;
  f.channels = kFaultWheelChannels;
  f.start = t0;
  f.end = t1;
  f.delay_samples = 10;
  auto delayed = [&](bool stamps) {
    auto inj = std::make_shared<SensorFaultInjector>(std::vector<SensorFault>{f}, 1);
    return replay(run, nominal(), [inj, stamps](SensorFrame& s) {
      inj->apply(&s);
      if (!stamps) s.sample_t.fill(std::nan(""));
    });
  };
  const auto normal = replay(run, nominal());
  const auto unstamped = replay(run, nominal(), [](SensorFrame& s) { s.sample_t.fill(std::nan("")); });
  for (std::size_t i = 0; i < run.size(); ++i) {
    ASSERT_EQ(std::memcmp(&normal[i].vx, &unstamped[i].vx, sizeof(double)), 0) << i;
    for (int w = 0; w < kNumWheels; ++w) ASSERT_EQ(std::memcmp(&normal[i].fx[w], &unstamped[i].fx[w], sizeof(double)), 0) << i;
    ASSERT_EQ(normal[i].stale, 0u) << i;
  }
  const auto stamped = delayed(true), bare = delayed(false);
  int in_window = 0, stale_in_window = 0;
  for (std::size_t i = 0; i < run.size(); ++i) {
    const double t = run[i].truth.t;
    EXPECT_EQ(bare[i].stale, 0u) << t;
    EXPECT_EQ(stamped[i].stale & ~kFaultWheelChannels, 0u) << t;  // the IMU is fresh
    if (t < t0 || t >= t1 + 0.05) {
      EXPECT_EQ(stamped[i].stale, 0u) << t;
    } else if (t >= t0 + 0.01 && t < t1) {
      ++in_window;
      stale_in_window += stamped[i].stale == kFaultWheelChannels;
    }
  }
  EXPECT_GT(in_window, 100);
  EXPECT_EQ(stale_in_window, in_window);
}

TEST(EstimatorOnPlant, ObservabilityNoteNamesTheMissingChannels) {
  const auto& run = dry_ramp();
  TireForceEstimator full(nominal()), no_ax(nominal());
  for (std::size_t i = 0; i < 20; ++i) {
    SensorFrame f = run[i].sensors;
    full.update(f);
    f.valid &= ~kHasAx;
    no_ax.update(f);
  }
  const std::string a = full.observability_note(), b = no_ax.observability_note();
  std::printf("default sensor set:\n%s", a.c_str());
  EXPECT_NE(a.find("no vx"), std::string::npos);
  EXPECT_NE(a.find("no vy"), std::string::npos);
  EXPECT_EQ(a.find("no ax"), std::string::npos);
  EXPECT_EQ(a.find("no wheel speeds"), std::string::npos);
  EXPECT_NE(b.find("no ax"), std::string::npos);
}

// A constant X-force residual injected into the plant: its rolling
// resistance coefficient raised by 0.01 (the estimator, rolling_resistance
// off, models none of it; its wheel equation then puts c_rr Fz r_l / R into
// each Fx, so the X balance is off by about 0.01 m g at the CG), sedan in a
// steady turn at a_y about 4 m/s^2. With the two-stage X-force bias
// (EstimatorParams::x_bias_time) the residual ends in b (its change within
// 20 % of -0.01 m g) and each axle's mean Fy over the last 2 s of 12 s moves
// by less than 1 % of the front axle's; without the bias the same residual
// moves the front axle's error by more than twice that, through
// -Fy_f sin(delta) (the test's premise; measured 2026-12-18: 19 N with the
// bias, 149 N = 3.6 % without).
struct XResidualRun {
  PerAxle<double> fy{};  // mean estimated axle Fy over the last 2 s, N
  PerAxle<double> fy_true{};
  double x_bias = 0.0;  // the estimator's bias at the end, N
};

XResidualRun steady_turn_with_rolling_resistance(const EstimatorParams& p, double extra_c_rr) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(kSedan);
  pc.vehicle.rolling_resistance += extra_c_rr;
  pc.initial_speed = 22.0;
  VehiclePlant plant(pc);
  SensorSuite sensors(SensorConfig{}, plant.vehicle(), 2);
  TireForceEstimator est(p);
  SensorFrame frame;
  XResidualRun out;
  int n = 0;
  for (int i = 0; i < 12000; ++i) {
    plant.step(steady_corner_command(plant.truth(), 60.0));
    const TruthFrame& t = plant.truth();
    if (!sensors.sample(t, &frame)) continue;
    const TireForceEstimate& e = est.update(frame);
    frame.valid = 0;
    if (t.t < 10.0) continue;
    for (int ax = 0; ax < kNumAxles; ++ax) {
      out.fy[ax] += e.fy_axle[ax];
      out.fy_true[ax] += t.fy[wheel_of(ax, true)] + t.fy[wheel_of(ax, false)];
    }
    ++n;
  }
  for (int ax = 0; ax < kNumAxles; ++ax) out.fy[ax] /= n, out.fy_true[ax] /= n;
  out.x_bias = est.x_bias();
  return out;
}

TEST(EstimatorOnPlant, AnUnmodelledXForceEndsInTheXForceBiasNotInTheAxleForces) {
  constexpr double kExtra = 0.01;  // rolling resistance coefficient added in the plant
  EstimatorParams on = nominal();
  on.x_bias_time = 10.0;
  EstimatorParams off = on;
  off.x_bias_time = 0.0;
  const XResidualRun on0 = steady_turn_with_rolling_resistance(on, 0.0), on1 = steady_turn_with_rolling_resistance(on, kExtra);
  const XResidualRun off0 = steady_turn_with_rolling_resistance(off, 0.0), off1 = steady_turn_with_rolling_resistance(off, kExtra);
  const double want = -kExtra * on.mass * kGravity;
  std::printf("plant c_rr +%.3f, steady turn: bias %.1f -> %.1f N (want a change of %.1f); front Fy %.0f -> %.0f N with the bias "
              "(true %.0f -> %.0f), %.0f -> %.0f N without; rear %.0f -> %.0f / %.0f -> %.0f N (true %.0f)\n",
              kExtra, on0.x_bias, on1.x_bias, want, on0.fy[kFront], on1.fy[kFront], on0.fy_true[kFront], on1.fy_true[kFront],
              off0.fy[kFront], off1.fy[kFront], on0.fy[kRear], on1.fy[kRear], off0.fy[kRear], off1.fy[kRear], on0.fy_true[kRear]);
  EXPECT_GT(on0.fy_true[kFront], 3000.0);  // a real turn
  EXPECT_EQ(off0.x_bias, 0.0);
  EXPECT_NEAR(on1.x_bias - on0.x_bias, want, 0.2 * std::abs(want));
  const double tol = 0.01 * on0.fy_true[kFront];
  for (int a = 0; a < kNumAxles; ++a)
    EXPECT_LE(std::abs((on1.fy[a] - on1.fy_true[a]) - (on0.fy[a] - on0.fy_true[a])), tol) << kAxleNames[a];
  EXPECT_GT(std::abs((off1.fy[kFront] - off1.fy_true[kFront]) - (off0.fy[kFront] - off0.fy_true[kFront])), 2.0 * tol);
}

TEST(EstimatorParams, ScenarioKeysApplyAndUnknownKeysAreErrors) {
  const EstimatorParams base = nominal();
  EstimatorParams p = base;
  Json j = {{"form", "continuous_discrete"}, {"mass_scale", 1.1}, {"pad_friction_scale", 0.8}, {"sigma_ax_mps2", 0.1}};
  JsonObject o(j, "s.json", "estimator");
  parse_estimator_keys(o, &p);
  EXPECT_EQ(p.form, FilterForm::kContinuousDiscrete);
  EXPECT_DOUBLE_EQ(p.mass, 1.1 * base.mass);
  EXPECT_DOUBLE_EQ(p.brake_gain[kRear], 0.8 * base.brake_gain[kRear]);
  EXPECT_EQ(p.sigma_ax, 0.1);
  EXPECT_GT(base.rolling_resistance, 0.0);  // the vehicle file's coefficient, used when switched on
  EXPECT_FALSE(base.wheel_rolling_resistance);
  EXPECT_FALSE(base.fy_load_split);
  EXPECT_EQ(base.ax_model_error, 0.0);
  EXPECT_EQ(base.x_bias_time, 0.0);  // off
  {
    EstimatorParams q = base;
    Json k = {{"rolling_resistance", true}, {"fy_load_split", true}, {"ax_model_error_mps2", 0.5}, {"x_bias_time_constant_s", 3.0},
              {"x_bias_sd_mps2", 0.2}, {"x_bias_drift_mps2", 0.02}, {"x_bias_max_mps2", 0.3}};
    JsonObject ok(k, "s.json", "estimator");
    parse_estimator_keys(ok, &q);
    EXPECT_TRUE(q.wheel_rolling_resistance);
    EXPECT_EQ(q.rolling_resistance, base.rolling_resistance);
    EXPECT_TRUE(q.fy_load_split);
    EXPECT_EQ(q.ax_model_error, 0.5);
    EXPECT_EQ(q.x_bias_time, 3.0);
    EXPECT_EQ(q.x_bias_sd, 0.2);
    EXPECT_EQ(q.x_bias_drift, 0.02);
    EXPECT_EQ(q.x_bias_max, 0.3);
  }
  expect_estimator_key_errors(base, {Json{{"bogus", 1}}, Json{{"form", "ekf"}}, Json{{"mass_scale", -1.0}}, Json{{"gate_probability", 1.5}},
                          Json{{"rolling_resistance", 0.01}}, Json{{"ax_model_error_mps2", -0.1}}, Json{{"sigma_omega_rel", -0.001}},
                          Json{{"sigma_omega_rel", 0.2}}, Json{{"x_bias_time_constant_s", -1.0}}, Json{{"x_bias_max_mps2", 6.0}},
                          Json{{"x_bias_sd_mps2", 0.0}}});
}

// sigma_omega_rel adds (sigma_omega_rel omega_read)^2 to a wheel reading's
// variance and nothing else: on the first update (same P0, same state) the
// innovation variances differ by exactly that on the wheel channels, 0 on
// the others; and 0 is bitwise the estimator without the key.
TEST(EstimatorParams, RelativeWheelSpeedNoiseAddsItsVarianceToTheReading) {
  const auto& run = dry_ramp();
  EstimatorParams rel = nominal();
  rel.sigma_omega_rel = 0.001;
  TireForceEstimator a(nominal()), b(rel);
  std::size_t i = 0;
  for (; i < run.size(); ++i) {
    a.update(run[i].sensors);
    b.update(run[i].sensors);
    if (a.filter().last_update().dof > 0) break;
  }
  ASSERT_LT(i, run.size());
  const auto& ia = a.filter().last_update();
  const auto& ib = b.filter().last_update();
  int wheels = 0;
  for (int c = 0; c < kEstMeasurements; ++c) {
    const bool wheel = c >= kZOmegaFL && c < kZOmegaFL + kNumWheels && (ia.used & (1u << c));
    const double om = wheel ? run[i].sensors.omega[c - kZOmegaFL] : 0.0;
    const double want = wheel ? 1e-6 * om * om : 0.0;
    EXPECT_NEAR(ib.innovation_var(c) - ia.innovation_var(c), want, 1e-9 * (1.0 + ia.innovation_var(c))) << c;
    wheels += wheel && om > 10.0;
  }
  EXPECT_EQ(wheels, 4);
  rel.sigma_omega_rel = 0.0;
  const auto x = replay(run, rel), y = replay(run, nominal());
  for (std::size_t k = 0; k < run.size(); ++k) ASSERT_EQ(std::memcmp(&x[k].fx, &y[k].fx, sizeof x[k].fx), 0) << k;
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// Straight braking with a pressure ramp into lock (mu 0.5, no ABS, default
// sensors): a wheel is marked locked only while it really is slow (true
// omega below 5 rad/s: the sensor's 2 rad/s plus the reading lag), every
// wheel is marked once all four have been at rest for 0.1 s, and then the
// published sum of the locked wheels' Fx (the observable combination) is
// the plant's total within 5 % + 100 N, its variance positive and finite.
TEST(EstimatorOnPlant, LockedWheelsAreMarkedAndTheirForceSumFollowsTheTruth) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  pc.road.mu = 0.5;
  pc.initial_speed = 100.0 / 3.6;
  VehiclePlant plant(pc);
  SensorSuite sensors(SensorConfig{}, plant.vehicle(), 5);
  TireForceEstimator est(estimator_params_from_vehicle(plant.vehicle()));
  SensorFrame frame;
  double rest_since = -1.0;
  long all_rest = 0, all_marked = 0, wrong_mark = 0;
  double worst_sum = 0.0;
  for (double t = 0.0; t < 8.0; t += plant.dt()) {
    Actuation a;
    for (int w = 0; w < kNumWheels; ++w) a.pressure_cmd[w] = t < 1.0 ? 0.0 : 40e5 * (t - 1.0);
    plant.step(a);
    const TruthFrame& tr = plant.truth();
    if (tr.vx < 5.0) break;
    if (!sensors.sample(tr, &frame)) continue;
    const TireForceEstimate& e = est.update(frame);
    bool rest = true;
    double sum = 0.0;
    for (int w = 0; w < kNumWheels; ++w) {
      rest = rest && std::abs(tr.omega[w]) < 1e-3;
      sum += tr.fx[w];
      if (e.locked[w] && !(std::abs(tr.omega[w]) < 5.0)) ++wrong_mark;
    }
    rest_since = rest ? (rest_since < 0.0 ? t : rest_since) : -1.0;
    if (rest_since < 0.0 || t - rest_since < 0.1) continue;
    ++all_rest;
    const bool marked = e.locked[kFL] && e.locked[kFR] && e.locked[kRL] && e.locked[kRR];
    all_marked += marked;
    if (!marked) continue;
    ASSERT_TRUE(std::isfinite(e.fx_locked_sum_var) && e.fx_locked_sum_var > 0.0) << t;
    worst_sum = std::max(worst_sum, std::abs(e.fx_locked_sum - sum) / (0.05 * std::abs(sum) + 100.0));
  }
  std::printf("all wheels at rest: %ld samples, all marked locked %ld; wrongly marked %ld; worst sum error / (5 %% + 100 N) %.2f\n",
              all_rest, all_marked, wrong_mark, worst_sum);
  ASSERT_GT(all_rest, 200);
  EXPECT_EQ(wrong_mark, 0);
  EXPECT_GE(all_marked, 0.95 * all_rest);
  EXPECT_LE(worst_sum, 1.0);
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// The estimator's wheel radius (issues 5, 8): the nominal tire's effective
// rolling radius at the static loads and LONGVL (estimator_params.cpp), what
// the plant rolls on, not the vehicle file's wheel_radius_m; the file radius
// without a tire file.
TEST(EstimatorParams, WheelRadiusIsTheTiresEffectiveRollingRadius) {
  const std::string dir = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/";
  for (const char* name : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    const VehicleParams veh = vehicle_with_tire(dir + name);
    const MagicFormula mf(load_tir_file(veh.tire_file));
    double sum = 0.0;
    for (int a = 0; a < kNumAxles; ++a) {
      double re = mf.effective_rolling_radius(veh.static_fz(a), mf.longvl() / mf.unloaded_radius());
      sum += mf.effective_rolling_radius(veh.static_fz(a), mf.longvl() / re);
    }
    const EstimatorParams p = estimator_params_from_vehicle(veh);
    EXPECT_NEAR(p.wheel_radius, 0.5 * sum, 1e-12) << name;
    EXPECT_NEAR(p.wheel_radius, mf.unloaded_radius(), 0.05 * mf.unloaded_radius()) << name;  // a loaded tire
    EXPECT_LT(p.wheel_radius, mf.unloaded_radius()) << name;
    VehicleParams no_tire = veh;
    no_tire.tire_file.clear();
    EXPECT_EQ(estimator_params_from_vehicle(no_tire).wheel_radius, veh.wheel_radius) << name;
  }
}

// Coasting straight (no torque, no brake) on the three vehicles, two of whose
// files give a wheel_radius_m 2 % (volvo_v40) and 5 % (uahl_vehicle) off the
// tire's effective rolling radius (after the first 1.5 s; the mean over the
// rest of 4 s):
// - the estimated speed, which rolling wheels tie to omega R, is within 0.2 %
//   of the truth (main: +2 % and -5 %);
// - the free-rolling slip the estimator's radius implies on each wheel,
//   omega R / v_x - 1 against the plant's, is the closed form of one radius
//   for four wheels, R / R_e(static load of the axle, omega) - 1, to 5e-4.
//   That is within 0.002 on the sedan and uahl_vehicle at 15 and 30 m/s and
//   on volvo_v40 at 15 m/s, but NOT on volvo_v40's rear wheels at 30 m/s
//   (-0.0028: its axle loads differ by 1200 N and its tire grows with speed,
//   Q_V1), which only a radius per axle and speed would remove.
TEST(EstimatorOnPlant, FreeRollingSlipAndSpeedUnbiasedOnThreeVehicles) {
  const std::string dir = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/";
  for (const char* name : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    const VehicleParams veh = vehicle_with_tire(dir + name);
    const EstimatorParams p = estimator_params_from_vehicle(veh);
    const MagicFormula mf(load_tir_file(veh.tire_file));
    for (double v0 : {15.0, 30.0}) {
      PlantConfig pc;
      pc.vehicle = veh;
      pc.initial_speed = v0;
      VehiclePlant plant(pc);
      SensorSuite sensors(SensorConfig{}, plant.vehicle(), 5);
      TireForceEstimator est(p);
      SensorFrame frame;
      double dv = 0.0;
      PerWheel<double> dk{}, closed{};
      int n = 0;
      const int steps = static_cast<int>(std::lround(4.0 / plant.dt()));
      for (int i = 0; i < steps; ++i) {
        plant.step(Actuation{});
        const TruthFrame& t = plant.truth();
        if (!sensors.sample(t, &frame)) continue;
        const TireForceEstimate& e = est.update(frame);
        frame.valid = 0;
        if (t.t < 1.5 || !e.valid) continue;
        dv += (e.vx - t.vx) / t.vx;
        for (int w = 0; w < kNumWheels; ++w) {
          dk[w] += t.omega[w] * p.wheel_radius / t.vx - 1.0 - t.kappa[w];
          closed[w] += p.wheel_radius / mf.effective_rolling_radius(veh.static_fz(axle_of(w)), t.omega[w]) - 1.0;
        }
        ++n;
      }
      ASSERT_GT(n, 100) << name;
      std::printf("%s, coasting from %.0f m/s: speed bias %+.5f, free-rolling slip offset fl %+.5f fr %+.5f rl %+.5f rr %+.5f\n", name, v0,
                  dv / n, dk[kFL] / n, dk[kFR] / n, dk[kRL] / n, dk[kRR] / n);
      EXPECT_LT(std::abs(dv / n), 0.002) << name << " " << v0;
      for (int w = 0; w < kNumWheels; ++w) EXPECT_NEAR(dk[w] / n, closed[w] / n, 5e-4) << name << " " << v0 << " " << kWheelNames[w];
    }
  }
}

}  // namespace
}  // namespace griplab

namespace griplab {
namespace {

// The largest |vx error| of an estimate against the truth, and the largest
// in units of the estimate's own sd, over the samples added.
struct VxErrorMax {
  double abs = 0.0, sd = 0.0;
  void add(const TireForceEstimate& e, double vx_true) {
    const double err = std::abs(e.vx - vx_true);
    abs = std::max(abs, err);
    sd = std::max(sd, err / std::sqrt(e.vx_var));
  }
};

// Released wheels on ice (icevx): a wheel dumped from deep slip recovers
// under its tire's force alone, which on mu 0.1 is a few hundred newtons, so
// 0.2 s after its release (kFreeSettle) it can still be far from free
// rolling (closed loop, brake_ice seed 1: slip -0.074, R Fx = 85 N m). Fused
// then as free rolling, it pulls vx low by about its slip velocity. Sedan on
// mu 0.1 from 27 m/s, all four wheels pulsed (35 bar for 0.1 s, then 0.5 s
// released: kFreeSettle passes while the wheels still spin up). Asserted with
// free_rolling_settled: vx within 3 of its own sd at every sample and within
// 0.15 m/s, and still within 0.1 m/s while coasting (the settled wheels are
// still fused). Without the key the figures are printed.
TEST(EstimatorOnPlant, ReleasedWheelOnIceIsNotTakenAsFreeRolling) {
  PlantRun run;
  run.mu = 0.1;
  run.v0 = 27.0;
  run.duration = 5.0;
  run.driver = [](const TruthFrame& t) {
    Actuation a;
    const double c = std::fmod(t.t - 1.0, 0.6);
    a.pressure_cmd.fill(t.t >= 1.0 && t.t < 4.6 && c < 0.1 ? bar_to_pa(35.0) : 0.0);
    return a;
  };
  EstimatorParams settled = nominal();
  settled.free_rolling_settled = true;
  run.estimators = {nominal(), settled};
  const std::vector<Sample> out = simulate(run);
  VxErrorMax worst[2], coast[2];
  double deepest = 0.0;
  for (const Sample& s : out) {
    for (int w = 0; w < kNumWheels; ++w) deepest = std::min(deepest, s.truth.kappa[w]);
    for (int k = 0; k < 2; ++k) {
      if (!s.est[k].valid) continue;
      if (s.truth.t < 0.8) coast[k].add(s.est[k], s.truth.vx);
      if (s.truth.t >= 1.0) worst[k].add(s.est[k], s.truth.vx);
    }
  }
  std::printf("released wheels on ice (deepest slip %.3f): max |vx error| %.3f m/s (%.1f sd) without, %.3f m/s (%.1f sd) with "
              "free_rolling_settled; coasting %.3f / %.3f m/s\n",
              deepest, worst[0].abs, worst[0].sd, worst[1].abs, worst[1].sd, coast[0].abs, coast[1].abs);
  ASSERT_LT(deepest, -0.1);  // the pulses take the wheels past the peak
  EXPECT_LT(worst[1].abs, 0.15);
  EXPECT_LT(worst[1].sd, 3.0);
  EXPECT_LT(coast[1].abs, 0.1);
}

// A released wheel overshoots (free_rolling_settle_s; docs/estimation-journal.md,
// "free_rolling_settled with a settling hold"): after a lock the wheel spins up under its tire's force, runs
// past the car's speed and is pulled back, so its force crosses zero on the
// way, and for that one sample the road's torque R |Fx_w| is below
// free_rolling_torque while the tire still carries hundreds of newtons (the
// double lane change on mu 0.3, ESC on: the front-right released at 2.72 s,
// Fx_true +532 N at the crossing, fused as free, vx 0.34 m/s high in one
// update, a 45 ms false alarm). Here no other wheel is free: the rears are
// driven at a constant speed, the front-left is braked lightly, and the
// front-right is locked for 0.3 s and released, on mu 0.3 at 13 m/s.
// Asserted with the key and its default hold: vx within 0.15 m/s and 3 of its
// own sd from the release on. With no hold (free_rolling_settle_s 0) the
// figures are printed.
TEST(EstimatorOnPlant, AnOvershootingReleasedWheelIsNotTakenAsFreeRolling) {
  PlantRun run;
  run.mu = 0.3;
  run.v0 = 13.0;
  run.duration = 2.5;
  run.driver = [](const TruthFrame& t) {
    Actuation a;
    a.drive_torque_cmd = std::max(0.0, 300.0 + 3000.0 * (13.0 - t.vx));
    a.pressure_cmd[kFL] = t.t >= 0.5 ? bar_to_pa(10.0) : 0.0;
    a.pressure_cmd[kFR] = t.t >= 1.0 && t.t < 1.3 ? bar_to_pa(80.0) : 0.0;
    return a;
  };
  EstimatorParams hold = nominal();
  hold.free_rolling_settled = true;
  EstimatorParams no_hold = hold;
  no_hold.free_rolling_settle = 0.0;
  ASSERT_GT(hold.free_rolling_settle, 0.0);
  run.estimators = {no_hold, hold};
  const std::vector<Sample> out = simulate(run);
  VxErrorMax worst[2];
  double deepest = 0.0, overshoot = 0.0;
  for (const Sample& s : out) {
    if (s.truth.t < 1.3) {
      deepest = std::min(deepest, s.truth.kappa[kFR]);
      continue;
    }
    overshoot = std::max(overshoot, s.truth.kappa[kFR]);
    for (int k = 0; k < 2; ++k)
      if (s.est[k].valid) worst[k].add(s.est[k], s.truth.vx);
  }
  std::printf("overshooting released wheel (slip %.3f at the lock, %+.3f after the release): max |vx error| %.3f m/s (%.1f sd) "
              "with no hold, %.3f m/s (%.1f sd) with the %.3f s hold\n",
              deepest, overshoot, worst[0].abs, worst[0].sd, worst[1].abs, worst[1].sd, hold.free_rolling_settle);
  ASSERT_LT(deepest, -0.5);   // locked
  ASSERT_GT(overshoot, 0.01);  // and past the car's speed after the release
  EXPECT_LT(worst[1].abs, 0.15);
  EXPECT_LT(worst[1].sd, 3.0);
}

// The quasi-static pitch of the ax channel (EstimatorParams::pitch_gain:
// theta = -m_s h a_x / K_theta, springs only; the model without
// pitch_dynamics) against the plant's body pitch in steady braking (50 bar,
// no wheel near its peak), as the change from rolling, on three vehicles.
// Measured 2026-12-18 (unblock): the model gives 0.77 / 0.70 / 0.71 of the
// plant's pitch at 0.65 g (sedan / volvo_v40 / uahl_vehicle), and 0.87 on the
// sedan at 1.17 g (brake_dry, from the ax sensor's gravity share): the ax
// channel reads more deceleration than the tire forces make (sedan 1.2 g:
// 0.07 m/s^2, 80 N), which sum Fx and vx take up. It is what the
// loaded_radius_lever's vx cost uncovers (tests/experiments/abs_fx_rmse_test.cpp).
// Left out of the gain: the sprung mass's own CG height (h_s, above h by the
// unsprung masses at the wheel centres) and the tires' vertical compliance in
// series (a diagnostic gain -m_s h_s / K_theta - m h / (k_t L^2), not kept:
// 0.87 / 0.85 / 0.84 at 0.65 g, and still low-friction runs worse in the
// compare), and the pitch's nonlinearity (the plant's pitch per a_x is 14 %
// lower at 1.17 g than at 0.65 g on the sedan), which a constant gain cannot
// follow. A target, not met: the pitch model's work (README, pitch2).
TEST(EstimatorParams, QuasiStaticPitchIsThePlantsSteadyBrakingPitchOnThreeVehicles) {
  const std::string dir = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/";
  for (const char* name : {"sedan.json", "volvo_v40.json", "uahl_vehicle.json"}) {
    PlantConfig pc;
    pc.vehicle = vehicle_with_tire(dir + name);
    pc.road.mu = 1.0;
    pc.initial_speed = 25.0;
    const EstimatorParams p = estimator_params_from_vehicle(pc.vehicle);
    VehiclePlant plant(pc);
    // Rolling (0.1-0.3 s: the static pitch and the drag's), then 50 bar
    // from 0.3 s; steady from 1.3 s.
    double theta0 = 0.0, ax0 = 0.0, theta = 0.0, ax = 0.0, kappa = 0.0;
    int n0 = 0, n = 0;
    const int steps = static_cast<int>(std::lround(2.3 / plant.dt()));
    for (int i = 0; i < steps; ++i) {
      Actuation a;
      a.pressure_cmd.fill(bar_to_pa(std::clamp(200.0 * (plant.truth().t - 0.3), 0.0, 50.0)));
      plant.step(a);
      const TruthFrame& t = plant.truth();
      if (t.t >= 0.1 && t.t < 0.3) theta0 += t.theta, ax0 += t.ax, ++n0;
      if (t.t < 1.3) continue;
      theta += t.theta;
      ax += t.ax;
      for (int w = 0; w < kNumWheels; ++w) kappa = std::max(kappa, std::abs(t.kappa[w]));
      ++n;
    }
    theta = theta / n - theta0 / n0;
    ax = ax / n - ax0 / n0;
    const double model = p.pitch_gain * ax;
    std::printf("%s: a_x change %.2f m/s^2, largest |kappa| %.3f, pitch change plant %.5f rad, quasi-static model %.5f rad (ratio %.3f)\n", name,
                ax, kappa, theta, model, model / theta);
    ASSERT_LT(ax, -3.0) << name;  // braking, and steady: no wheel past its peak
    ASSERT_LT(kappa, 0.1) << name;
    EXPECT_GT(theta, 0.0) << name;  // nose down, as the model's sign
    EXPECT_GT(model, 0.0) << name;
    GRIPLAB_TARGET(std::abs(model / theta - 1.0) <= 0.05,
                   name << ": quasi-static pitch " << model / theta << " of the plant's in steady braking (target within 5 %)");
  }
  GRIPLAB_TARGETS_DONE();
}

// While every wheel is braked nothing observes vx but the integral of the
// modelled X force, which the accelerometer pins: a constant accelerometer
// bias b therefore goes into vx as b t (icevx2: the ice stops of seeds 1-4
// drift high with free_rolling_settled because the default sensors' initial
// ax biases of those seeds are +0.026 / +0.030 / +0.018 / +0.010 m/s^2, not
// through a missing force). Same noise streams, bias 0 and b; ice, all four
// wheels at a constant pressure below their lock (no wheel is free after the
// onset): the difference of the vx errors is b (t - onset).
TEST(EstimatorOnPlant, AnAccelerometerBiasGoesIntoVxWhileEveryWheelIsBraked) {
  const double b = 0.03, onset = 1.0;
  auto run_with_bias = [&](double bias) {
    PlantRun run;
    run.mu = 0.1;
    run.v0 = 27.0;
    run.duration = 9.0;
    // 3.5 / 5.5 bar: 60 N m / 48 N m of brake torque, about 0.6 of what locks
    // each axle on mu 0.1 (above free_rolling_torque, so no wheel is free).
    run.driver = [onset](const TruthFrame& t) {
      Actuation a;
      if (t.t >= onset)
        for (int w = 0; w < kNumWheels; ++w) a.pressure_cmd[w] = bar_to_pa(axle_of(w) == kFront ? 3.5 : 5.5);
      return a;
    };
    run.sensors.imu.ax.bias = bias;
    run.sensors.imu.ax.bias_sd = 0.0;
    run.sensors.imu.ax.bias_walk = 0.0;
    run.estimators = {nominal()};
    return simulate(run);
  };
  const std::vector<Sample> zero = run_with_bias(0.0), biased = run_with_bias(b);
  ASSERT_EQ(zero.size(), biased.size());
  double worst_rel = 0.0, end0 = 0.0, end1 = 0.0, deepest = 0.0;
  for (std::size_t i = 0; i < zero.size(); ++i) {
    const Sample &s0 = zero[i], &s1 = biased[i];
    for (int w = 0; w < kNumWheels; ++w) deepest = std::min(deepest, s1.truth.kappa[w]);
    if (!s0.est[0].valid || !s1.est[0].valid) continue;
    end0 = s0.est[0].vx - s0.truth.vx;
    end1 = s1.est[0].vx - s1.truth.vx;
    const double dt = s1.truth.t - onset;
    if (dt < 2.0) continue;
    worst_rel = std::max(worst_rel, std::abs((end1 - end0) / (b * dt) - 1.0));
  }
  const double span = biased.back().truth.t - onset;
  std::printf("ax bias %.3f m/s^2 over %.1f s of braking (deepest slip %.3f): vx error %+.3f m/s with it, %+.3f without; "
              "difference %.3f m/s against b t = %.3f; worst relative departure from b t after 2 s %.3f\n",
              b, span, deepest, end1, end0, end1 - end0, b * span, worst_rel);
  ASSERT_GT(deepest, -0.1);  // below the peak: the wheels are braked, not locked
  ASSERT_LT(deepest, -0.005);
  EXPECT_LT(worst_rel, 0.2);
}

// With a ground-speed sensor the filter starts at the first frame, t = 0,
// before the tooth wheels have completed a period: their readings are 0
// ("below the minimum"), not the wheels' speed. Started at omega = 0 the next
// reading's jump of 49 rad/s went into the forces, up to 14 kN through the
// rolling resistance's tanh (its slope at 0 is c_rr Fz R^2 / v_rr);
// characterise_lateral's "untraced start-up transient" (twostage). The
// wheels start at vx / R and the zero readings are not fused then: the forces
// stay inside their prior sd (p0_force) from the start.
TEST(EstimatorOnPlant, AStartBeforeTheFirstToothPeriodTakesTheWheelsAtTheCarsSpeed) {
  PlantConfig pc;
  pc.vehicle = load_vehicle_file(kSedan);
  pc.road.mu = 0.5;
  pc.initial_speed = 16.67;
  SensorConfig sc;
  sc.ground_speed.enabled = true;
  for (bool rr : {false, true}) {
    EstimatorParams p = nominal();
    p.wheel_rolling_resistance = rr;
    TireForceEstimator est(p);
    VehiclePlant pl(pc);
    SensorSuite sn(sc, pl.vehicle(), 1);
    SensorFrame fr;
    double worst_fx = 0.0, first_omega_err = -1.0, first_reading = -1.0;
    for (int i = 0; i < 100; ++i) {  // the first 0.1 s, sampled before each plant step (as the runner)
      const TruthFrame& t = pl.truth();
      if (sn.sample(t, &fr)) {
        if (first_reading < 0.0) first_reading = fr.omega[kFL];
        const TireForceEstimate& e = est.update(fr);
        if (e.valid) {
          if (first_omega_err < 0.0) first_omega_err = std::abs(e.omega[kFL] - t.omega[kFL]);
          for (int w = 0; w < kNumWheels; ++w) worst_fx = std::max(worst_fx, std::abs(e.fx[w] - t.fx[w]));
        }
        fr.valid = 0;
      }
      pl.step(Actuation{});
    }
    std::printf("start with a ground-speed sensor, rolling_resistance %d: first fl reading %.1f rad/s, fl omega error after "
                "the first update %.3f rad/s, worst |Fx error| in 0.1 s %.0f N (p0_force %.0f N)\n",
                rr, first_reading, first_omega_err, worst_fx, p.p0_force);
    ASSERT_EQ(first_reading, 0.0);  // the case: the first frame's reading is 0
    ASSERT_GE(first_omega_err, 0.0);
    EXPECT_LT(first_omega_err, 1.0);
    EXPECT_LT(worst_fx, 0.5 * p.p0_force);
  }
}

TEST(EstimatorParams, FreeRollingSettledKeysParse) {
  EXPECT_FALSE(EstimatorParams{}.free_rolling_settled);
  EXPECT_EQ(EstimatorParams{}.free_rolling_settle, 0.005);
  Json j = {{"free_rolling_settled", true}, {"free_rolling_settle_s", 0.02}};
  JsonObject on(j, "s.json", "estimator");
  EstimatorParams p = nominal();
  parse_estimator_keys(on, &p);
  EXPECT_TRUE(p.free_rolling_settled);
  EXPECT_EQ(p.free_rolling_settle, 0.02);
  expect_estimator_key_errors(nominal(), {Json{{"free_rolling_settled", 1.0}}, Json{{"free_rolling_settle_s", -0.1}},
                                          Json{{"free_rolling_settle_s", 11.0}}, Json{{"free_rolling_settle_s", "x"}}});
}

// free_rolling_loaded_radius: the slope dR_e/dFz comes from the tire file by
// a central difference about the mean static load (+-20 %); it agrees with
// the secant between the axles' static loads, and the linear radius with the
// tire's R_e at each axle's load. The key parses; a non-boolean is an error.
TEST(EstimatorParams, FreeRollingLoadedRadiusFromTheTireFile) {
  const VehicleParams v = vehicle_with_tire(kSedan);
  const EstimatorParams p = estimator_params_from_vehicle(v);
  const MagicFormula tire(load_tir_file(v.tire_file));
  const double fz0 = 0.5 * (v.static_fz(kFront) + v.static_fz(kRear));
  EXPECT_DOUBLE_EQ(p.rolling_radius_static_fz, fz0);
  EXPECT_LT(p.rolling_radius_load_slope, 0.0);  // a loaded tire rolls on a smaller radius
  // The axles' secant (their R_e at 2958 and 2404 N differ by 0.34 mm)
  // within 5 % of the slope, and the linear radius at each axle's load
  // within 1e-5 m (3 % of that difference; wheel_radius is the mean of the
  // axles' R_e, not R_e at the mean load: 2.7e-6 m of curvature).
  const double rf = rolling_radius_at(tire, v.static_fz(kFront)), rr = rolling_radius_at(tire, v.static_fz(kRear));
  const double secant = (rf - rr) / (v.static_fz(kFront) - v.static_fz(kRear));
  EXPECT_NEAR(p.rolling_radius_load_slope, secant, 0.05 * std::abs(secant));
  for (int a = 0; a < kNumAxles; ++a) {
    const double linear = p.wheel_radius + p.rolling_radius_load_slope * (v.static_fz(a) - fz0);
    EXPECT_NEAR(linear, rolling_radius_at(tire, v.static_fz(a)), 1e-5) << "axle " << a;
  }
  std::printf("sedan tire: dR_e/dFz %.3g m/N, R_e %.5f / %.5f m (front / rear static)\n", p.rolling_radius_load_slope,
              rolling_radius_at(tire, v.static_fz(kFront)), rolling_radius_at(tire, v.static_fz(kRear)));
  EXPECT_FALSE(EstimatorParams{}.free_rolling_loaded_radius);
  Json j = {{"free_rolling_loaded_radius", true}};
  JsonObject on(j, "s.json", "estimator");
  EstimatorParams q = nominal();
  parse_estimator_keys(on, &q);
  EXPECT_TRUE(q.free_rolling_loaded_radius);
  expect_estimator_key_errors(nominal(), {Json{{"free_rolling_loaded_radius", 1.0}}});
}

TEST(EstimatorParams, AyLeverGyroRdotKeysParse) {
  EXPECT_FALSE(EstimatorParams{}.ay_lever_gyro_rdot);
  EXPECT_EQ(EstimatorParams{}.gyro_rdot_filter, 0.05);
  Json j = {{"ay_lever_gyro_rdot", true}, {"gyro_rdot_filter_s", 0.1}};
  JsonObject on(j, "s.json", "estimator");
  EstimatorParams p = nominal();
  parse_estimator_keys(on, &p);
  EXPECT_TRUE(p.ay_lever_gyro_rdot);
  EXPECT_EQ(p.gyro_rdot_filter, 0.1);
  expect_estimator_key_errors(nominal(), {Json{{"ay_lever_gyro_rdot", 1.0}}, Json{{"gyro_rdot_filter_s", -0.1}},
                                          Json{{"gyro_rdot_filter_s", 2.0}}});
}

}  // namespace
}  // namespace griplab

