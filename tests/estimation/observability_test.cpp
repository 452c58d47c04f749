// Local observability: the linearised Gramian against an empirical Gramian
// of the nonlinear model (central differences of output trajectories), and
// the seed's claims as structural facts of the model.
#include <gtest/gtest.h>

#include "common/error.hpp"
#include "common/vehicle_params.hpp"
#include "estimation/ekbf.hpp"
#include "estimation/observability.hpp"
#include "tire/tir_file.hpp"

namespace griplab {
namespace {

EstimatorParams sedan() {
  VehicleParams v = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  const TirFile t = load_tir_file(v.tire_file);
  apply_tire_defaults(v, t.VERTICAL_STIFFNESS, t.VERTICAL_DAMPING);
  return estimator_params_from_vehicle(v);
}

const GroupObservability& group(const ObservabilityReport& r, const std::string& prefix) {
  for (const auto& g : r.groups)
    if (g.name.rfind(prefix, 0) == 0) return g;
  throw std::runtime_error("no group " + prefix);
}

TEST(Observability, SensorSetNames) {
  EXPECT_EQ(parse_sensor_set("ax,ay,r,p,omega"), kSeedSensorSet);
  EXPECT_EQ(sensor_set_name(kSeedSensorSet), "ax,ay,r,p,omega");
  EXPECT_EQ(parse_sensor_set("omega_rl, vx"), (1u << (kZOmegaFL + 2)) | (1u << kZVx));
  EXPECT_THROW(parse_sensor_set("ax,gyro"), InputError);
}

// W from the linearisation agrees with the empirical Gramian of the
// nonlinear model: W_ij = sum_k dy_k/dx0_i' R^-1 dy_k/dx0_j, the output
// sensitivities by central differences of simulated trajectories.
TEST(Observability, GramianMatchesEmpiricalGramian) {
  const EstimatorParams p = sedan();
  using Model = EstimationModel;
  const Model model(p);
  for (const auto& op : standard_operating_points(p)) {
    ObservabilityOptions opt;
    opt.window = 0.2;
    const std::uint32_t set = kSeedSensorSet | (1u << kZVx);
    const auto W = observability_gramian(p, op, set, opt);
    const int steps = static_cast<int>(std::lround(opt.window / opt.dt));
    using Vec = Eigen::Matrix<double, 21, 1>;
    using Z = EstimationModel::MeasT<double>;
    Eigen::Matrix<double, 21, 1> scale;
    scale << 0.1, 0.1, 0.002, 0.002, 0.002, 0.1, 0.1, 0.1, 0.1, 50, 50, 50, 50, 5000, 5000, 5000, 5000, 50, 50, 5000, 5000;
    auto outputs = [&](Vec x) {
      std::vector<Z> ys;
      const double h = opt.dt;
      for (int k = 0; k <= steps; ++k) {
        Vec d;
        Z z;
        model.evaluate(x, op.u, &d, &z);
        ys.push_back(z);
        Vec k1 = d, k2, k3, k4;
        model.evaluate(Vec(x + 0.5 * h * k1), op.u, &k2, static_cast<Z*>(nullptr));
        model.evaluate(Vec(x + 0.5 * h * k2), op.u, &k3, static_cast<Z*>(nullptr));
        model.evaluate(Vec(x + h * k3), op.u, &k4, static_cast<Z*>(nullptr));
        x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      }
      return ys;
    };
    std::vector<std::vector<Z>> sens(21);
    for (int i = 0; i < 21; ++i) {
      Vec xp = op.x, xm = op.x;
      const double e = 1e-3 * scale(i);
      xp(i) += e;
      xm(i) -= e;
      const auto yp = outputs(xp), ym = outputs(xm);
      for (int k = 0; k <= steps; ++k) sens[i].push_back((yp[k] - ym[k]) / (2.0 * e));
    }
    Z rinv = Z::Zero();  // the pseudo-measurement channels are not in the sensor set
    rinv.head<kEstMeasurements>() << 1 / (p.sigma_ax * p.sigma_ax + p.ax_model_error * p.ax_model_error), 1 / (p.sigma_ay * p.sigma_ay), 1 / (p.sigma_r * p.sigma_r), 1 / (p.sigma_p * p.sigma_p),
        1 / (p.sigma_omega * p.sigma_omega), 1 / (p.sigma_omega * p.sigma_omega), 1 / (p.sigma_omega * p.sigma_omega),
        1 / (p.sigma_omega * p.sigma_omega), 1 / (p.sigma_vx * p.sigma_vx), 0.0;
    double maxw = 0.0, maxerr = 0.0;
    for (int i = 0; i < 21; ++i)
      for (int j = 0; j < 21; ++j) {
        double we = 0.0;
        for (int k = 0; k <= steps; ++k) we += sens[i][k].cwiseProduct(rinv).dot(sens[j][k]);
        const double ws = W(i, j) * scale(i) * scale(j), wes = we * scale(i) * scale(j);
        maxw = std::max(maxw, std::abs(ws));
        maxerr = std::max(maxerr, std::abs(ws - wes));
      }
    EXPECT_LT(maxerr, 1e-4 * maxw) << op.name;
  }
}

// The seed (Ray 1997): tire forces observable from the four wheel speeds, r,
// p, ax and ay; the slips need vx and vy.
TEST(Observability, SeedClaim) {
  const EstimatorParams p = sedan();
  for (const auto& op : standard_operating_points(p)) {
    const auto seed = analyse_observability(p, op, kSeedSensorSet);
    EXPECT_EQ(group(seed, "Fx per wheel").rank, 4) << op.name;
    EXPECT_EQ(group(seed, "Fy per axle").rank, 2) << op.name;
    EXPECT_EQ(group(seed, "wheel speeds").rank, 4) << op.name;
    EXPECT_LT(group(seed, "slip ratios").rank, group(seed, "slip ratios").size) << op.name;
    EXPECT_LT(group(seed, "slip angles").rank, group(seed, "slip angles").size) << op.name;
    EXPECT_LT(group(seed, "motion").rank, 5) << op.name;  // vx, vy not resolved
    const auto full = analyse_observability(p, op, kSeedSensorSet | (1u << kZVx) | (1u << kZVy));
    EXPECT_EQ(group(full, "slip ratios").rank, 4) << op.name;
    EXPECT_GE(group(full, "slip angles").size, 2) << op.name;
    EXPECT_EQ(group(full, "slip angles").rank, group(full, "slip angles").size) << op.name;
    EXPECT_EQ(group(full, "motion").rank, 5) << op.name;
    EXPECT_EQ(full.rank, 21) << op.name;
    // Without wheel speeds the four Fx are not resolved: ax gives their sum,
    // the yaw rate a left/right difference (and, steered, ay another), not all four.
    const auto nowheel = analyse_observability(p, op, kSeedSensorSet & ~(0xFu << kZOmegaFL));
    EXPECT_LT(group(nowheel, "Fx per wheel").rank, 4) << op.name;
    // Without ax the wheel equations still give Fx (with a known brake
    // torque), but no better than with ax.
    const auto noax = analyse_observability(p, op, kSeedSensorSet & ~(1u << kZAx));
    EXPECT_GE(group(noax, "Fx per wheel").worst_std, group(seed, "Fx per wheel").worst_std * (1.0 - 1e-9)) << op.name;
  }
}

TEST(Observability, NoSensorsNoInformation) {
  const EstimatorParams p = sedan();
  const auto op = standard_operating_points(p)[0];
  EXPECT_EQ(observability_gramian(p, op, 0).norm(), 0.0);
  EXPECT_EQ(analyse_observability(p, op, 0).rank, 0);
}

}  // namespace
}  // namespace griplab
