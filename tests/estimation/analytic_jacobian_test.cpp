// The estimation model's hand-written Jacobians (f_jacobian, h_jacobian)
// against forward AutoDiff of evaluate<AutoDiffScalar> (equal to 1e-12 of
// each row's largest entry, the same exact zeros) and against central finite
// differences, at the operating points of estimation_model_test.cpp (cruise,
// low speed near lock, combined braking and cornering with an IMU and a
// ground-speed sensor off the CG), at points on both sides of the brake's
// hold/slide switch, and at random states and parameters; f and h from the
// analytic path are bitwise those of evaluate<double>.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "common/units.hpp"
#include "estimation/ekbf.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"
#include "tests/estimation/operating_points.hpp"

namespace griplab {
namespace {

using Model = EstimationModel;
using Filter = Ekbf<Model>;

EstimatorParams sedan_params() { return test::sedan_estimator_params(); }

// Sensors off the CG and steer compliance, so that every term of F and H is exercised.
EstimatorParams offset_params() {
  EstimatorParams p = sedan_params();
  p.imu_x = 0.3;
  p.imu_y = -0.2;
  p.imu_z = 0.25;
  p.gss_x = -1.0;
  p.gss_y = 0.1;
  p.roll_steer = {0.08, -0.04};
  p.compliance_steer = {2e-6, 1e-6};
  p.wheel_rolling_resistance = true;  // the rolling resistance and the load split (the points' loads)
  p.fy_load_split = true;
  return p;
}

using Point = test::OperatingPoint;

// The shared operating points, and one with held and sliding wheels.
std::vector<Point> points() {
  std::vector<Point> ops = test::operating_points();
  {
    // Wheels fl, rl held by the brake (B inside the capacity: domega/dt =
    // -omega / tau), fr, rr sliding against it (domega/dt from Fx).
    Point o{"held_and_sliding_wheels", Filter::StateVec::Zero(), {}};
    o.x(Model::kVx) = 8.0;
    o.x(Model::kR) = -0.1;
    o.x(Model::kPhi) = -0.01;
    o.x(Model::kFy + 0) = -1500.0;
    o.x(Model::kFy + 1) = -1100.0;
    const double om[4] = {0.5, 20.0, 1.0, 22.0};
    for (int w = 0; w < 4; ++w) {
      o.x(Model::kOmega + w) = om[w];
      o.x(Model::kFx + w) = -3000.0 + 200.0 * w;
    }
    o.u.steer0 = {-0.03, -0.028, 0.0, 0.0};
    o.u.brake_torque = {3000.0, 900.0, 3000.0, 900.0};
    ops.push_back(o);
  }
  return ops;
}

// Random states and inputs over the operating range (fixed seed).
std::vector<Point> random_points(int n) {
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::vector<Point> ops;
  for (int k = 0; k < n; ++k) {
    Point o{"random_" + std::to_string(k), Filter::StateVec::Zero(), {}};
    o.x(Model::kVx) = 15.0 + 14.0 * U(rng);
    o.x(Model::kVy) = 1.0 * U(rng);
    o.x(Model::kR) = 0.5 * U(rng);
    o.x(Model::kP) = 0.2 * U(rng);
    o.x(Model::kPhi) = 0.08 * U(rng);
    for (int w = 0; w < 4; ++w) {
      o.x(Model::kOmega + w) = o.x(Model::kVx) / 0.33 * (1.0 + 0.3 * U(rng));
      o.x(Model::kFx + w) = 5000.0 * U(rng);
      o.x(Model::kDFx + w) = 1e5 * U(rng);
      o.u.brake_torque[w] = k % 3 == 0 ? 0.0 : 1500.0 * (1.0 + U(rng));
      o.u.drive_torque[w] = k % 2 == 0 ? 0.0 : 300.0 * U(rng);
      o.u.omega_lag[w] = 0.005 * (1.0 + U(rng));
      o.u.fz[w] = k % 4 == 0 ? 0.0 : 3500.0 * (1.0 + 0.8 * U(rng));  // loads: the Fy split, the rolling resistance
    }
    if (k % 5 == 1)  // slow wheels, the rolling resistance's tanh in its linear part
      for (int w = 0; w < 4; ++w) o.x(Model::kOmega + w) = 0.4 * U(rng);
    for (int a = 0; a < 2; ++a) {
      o.x(Model::kFy + a) = 8000.0 * U(rng);
      o.x(Model::kDFy + a) = 1e5 * U(rng);
    }
    o.u.steer0 = {0.1 * U(rng), 0.1 * U(rng), 0.0, 0.0};
    ops.push_back(o);
  }
  return ops;
}

double row_scale(const Eigen::Ref<const Eigen::RowVectorXd>& row) { return std::max(row.cwiseAbs().maxCoeff(), 1e-300); }

// Analytic == AutoDiff (1e-12 of the row's largest entry, same zeros), and
// the analytic f, h bitwise those of evaluate<double>.
void expect_analytic_equals_autodiff(const Model& model, const Point& op, double* worst) {
  Filter::Config cfg;
  const Filter filter(model, cfg);
  Filter::StateMat Fa, Fd;
  Filter::MeasJac Ha, Hd;
  Filter::StateVec fa, fd, fe;
  Filter::MeasVec za, zd, ze;
  filter.jacobians(op.x, op.u, &Fa, &Ha, &fa, &za);
  filter.jacobians_autodiff(op.x, op.u, &Fd, &Hd, &fd, &zd);
  model.evaluate(op.x, op.u, &fe, &ze);
  for (int i = 0; i < Model::kN; ++i) {
    EXPECT_EQ(fa(i), fe(i)) << op.name << " f(" << i << ")";
    EXPECT_EQ(fd(i), fe(i)) << op.name << " AutoDiff f(" << i << ")";
  }
  for (int c = 0; c < Model::kM; ++c) EXPECT_EQ(za(c), ze(c)) << op.name << " h(" << c << ")";
  for (int i = 0; i < Model::kN; ++i) {
    const double s = row_scale(Fd.row(i));
    for (int j = 0; j < Model::kN; ++j) {
      EXPECT_LE(std::abs(Fa(i, j) - Fd(i, j)), 1e-12 * s) << op.name << " F(" << i << "," << j << ") " << Fa(i, j) << " vs " << Fd(i, j);
      EXPECT_EQ(Fa(i, j) == 0.0, Fd(i, j) == 0.0) << op.name << " zero pattern F(" << i << "," << j << ")";
      *worst = std::max(*worst, std::abs(Fa(i, j) - Fd(i, j)) / s);
    }
  }
  for (int c = 0; c < Model::kM; ++c) {
    const double s = row_scale(Hd.row(c));
    for (int j = 0; j < Model::kN; ++j) {
      EXPECT_LE(std::abs(Ha(c, j) - Hd(c, j)), 1e-12 * s) << op.name << " H(" << c << "," << j << ") " << Ha(c, j) << " vs " << Hd(c, j);
      EXPECT_EQ(Ha(c, j) == 0.0, Hd(c, j) == 0.0) << op.name << " zero pattern H(" << c << "," << j << ")";
      *worst = std::max(*worst, std::abs(Ha(c, j) - Hd(c, j)) / s);
    }
  }
}

TEST(AnalyticJacobian, ModelProvidesItAndTheFilterUsesIt) {
  static_assert(Filter::kModelHasAnalyticJacobian, "EstimationModel declares kAnalyticJacobian");
  EXPECT_TRUE(Filter::Config{}.analytic_jacobian);
}

TEST(AnalyticJacobian, EqualsAutoDiffAtTheOperatingPoints) {
  double worst = 0.0;
  for (const EstimatorParams& p : {sedan_params(), offset_params()}) {
    const Model model(p);
    for (Point op : points()) {
      expect_analytic_equals_autodiff(model, op, &worst);
      op.u.omega_lag = {0.003, 0.004, 0.005, 0.006};  // the reading lag enters h through domega/dt
      expect_analytic_equals_autodiff(model, op, &worst);
    }
  }
  RecordProperty("worst_relative_difference", std::to_string(worst));
  std::printf("analytic vs AutoDiff, worst |difference| / row max: %.3g\n", worst);
}

TEST(AnalyticJacobian, EqualsAutoDiffAtRandomStatesAndParameters) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  double worst = 0.0;
  const std::vector<Point> ops = random_points(300);
  for (std::size_t k = 0; k < ops.size(); ++k) {
    EstimatorParams p = offset_params();
    p.imu_x = 0.5 * U(rng);
    p.imu_y = 0.5 * U(rng);
    p.imu_z = 0.5 * U(rng);
    p.gss_x = 2.0 * U(rng);
    p.gss_y = 0.5 * U(rng);
    p.roll_steer = {0.1 * U(rng), 0.1 * U(rng)};
    p.compliance_steer = {3e-6 * U(rng), 3e-6 * U(rng)};
    p.pitch_gain = 0.01 * U(rng);
    p.loaded_radius_lever = k % 2 == 0;  // the tire force's lever at the input load (half the points)
    Point op = ops[k];
    // The free-rolling rows on per-wheel radii (free_rolling_loaded_radius),
    // one wheel left on wheel_radius (0), at a third of the points.
    if (k % 3 == 0) op.u.free_radius = {0.30 + 0.01 * U(rng), 0.31 + 0.01 * U(rng), 0.0, 0.32 + 0.01 * U(rng)};
    // The ay lever term on a given yaw acceleration (ay_lever_gyro_rdot) at
    // every fourth point.
    if (k % 4 == 1) {
      op.u.rdot_lever_given = true;
      op.u.rdot_lever = 2.0 * U(rng);
    }
    expect_analytic_equals_autodiff(Model(p), op, &worst);
  }
  std::printf("analytic vs AutoDiff at 300 random points, worst |difference| / row max: %.3g\n", worst);
}

// f, h and their Jacobians at one operating point.
struct ModelAt {
  Filter::StateVec f;
  Filter::MeasVec z;
  Filter::StateMat F;
  Filter::MeasJac H;
};
ModelAt model_at(const Model& model, const Filter& filter, const Point& op) {
  ModelAt m;
  model.evaluate(op.x, op.u, &m.f, &m.z);
  filter.jacobians(op.x, op.u, &m.F, &m.H, nullptr, nullptr);
  return m;
}

// The free-rolling pseudo-measurement on a given per-wheel radius R_w
// (EstInput::free_radius): omega_w R_w - v_wx, so against wheel_radius R it
// moves by omega_w (R_w - R), and its omega column is R_w; 0 keeps R.
TEST(AnalyticJacobian, FreeRollingRowsUseTheInputRadius) {
  const EstimatorParams p = offset_params();
  const Model model(p);
  Filter::Config cfg;
  const Filter filter(model, cfg);
  for (Point op : points()) {
    const Filter::MeasVec z0 = model_at(model, filter, op).z;
    const PerWheel<double> radius{p.wheel_radius * 0.99, p.wheel_radius * 1.004, 0.0, p.wheel_radius * 1.01};
    op.u.free_radius = radius;
    const ModelAt m1 = model_at(model, filter, op);
    const Filter::MeasVec& z1 = m1.z;
    const Filter::MeasJac& H = m1.H;
    for (int w = 0; w < kNumWheels; ++w) {
      const double rw = radius[w] > 0.0 ? radius[w] : p.wheel_radius;
      const int ch = kZFreeFL + w;
      EXPECT_NEAR(z1(ch) - z0(ch), op.x(Model::kOmega + w) * (rw - p.wheel_radius), 1e-12 * (1.0 + std::abs(z0(ch))))
          << op.name << " wheel " << w;
      EXPECT_EQ(H(ch, Model::kOmega + w), rw) << op.name << " wheel " << w;
    }
    for (int c = 0; c < kZFreeFL; ++c) EXPECT_EQ(z1(c), z0(c)) << op.name << " channel " << c;  // only the free rows move
  }
}

// The ay lever term on a given yaw acceleration (EstInput::rdot_lever_given):
// h(ay) moves by (rdot_lever - the model's r-dot) x_imu cos(phi), its force
// columns lose x_imu times the r-dot gradient, and no other channel moves.
TEST(AnalyticJacobian, AyLeverTermOnTheGivenYawAcceleration) {
  EstimatorParams p = offset_params();
  p.imu_x = 0.4;
  p.imu_y = p.imu_z = 0.0;
  const Model model(p);
  Filter::Config cfg;
  const Filter filter(model, cfg);
  for (Point op : points()) {
    const ModelAt m0 = model_at(model, filter, op);
    const Filter::MeasVec& z0 = m0.z;
    const Filter::MeasJac& H0 = m0.H;
    const Filter::StateMat& F = m0.F;  // f does not depend on the given r-dot
    op.u.rdot_lever_given = true;
    op.u.rdot_lever = m0.f(Model::kR) + 1.5;  // the model's r-dot + 1.5 rad/s^2
    const ModelAt m1 = model_at(model, filter, op);
    const Filter::MeasVec& z1 = m1.z;
    const Filter::MeasJac& H1 = m1.H;
    const double cos_phi = std::cos(op.x(Model::kPhi));
    EXPECT_NEAR(z1(kZAy) - z0(kZAy), 1.5 * p.imu_x * cos_phi, 1e-12 * (1.0 + std::abs(z0(kZAy)))) << op.name;
    for (int c = 0; c < Model::kM; ++c) {
      if (c == kZAy) continue;
      EXPECT_EQ(z1(c), z0(c)) << op.name << " channel " << c;
    }
    // d ay / d state = (d ay_cg / d state) cos(phi) once the lever term no
    // longer depends on the states: the r-dot row of F, times x_imu, is what
    // the given yaw acceleration removes from the ay row.
    for (int j = 0; j < Model::kN; ++j) {
      if (j == Model::kPhi) continue;  // also d cos(phi) / d phi of the lever term
      EXPECT_NEAR(H0(kZAy, j) - H1(kZAy, j), p.imu_x * F(Model::kR, j) * cos_phi, 1e-9 * (1.0 + std::abs(H0(kZAy, j))))
          << op.name << " column " << j;
    }
  }
}

// Analytic (and AutoDiff) against central differences of evaluate<double>.
TEST(AnalyticJacobian, MatchesCentralFiniteDifferences) {
  EstimatorParams p = offset_params();
  p.drag = 0.0;  // drag has no derivative by design (a known input)
  const Model model(p);
  Filter::Config cfg;
  const Filter filter(model, cfg);
  const double step = 1e-6, tol = 1e-5;
  std::vector<Point> ops = points();
  for (const Point& o : random_points(20)) ops.push_back(o);
  for (Point op : ops) {
    op.u.omega_lag = {0.003, 0.004, 0.005, 0.006};
    Filter::StateMat F, F_fd;
    Filter::MeasJac H, H_fd;
    filter.jacobians(op.x, op.u, &F, &H, nullptr, nullptr);
    test::central_difference_jacobians(model, op.x, op.u, step, &F_fd, &H_fd);
    double max_diff = 0.0;
    for (int i = 0; i < Model::kN; ++i)
      for (int j = 0; j < Model::kN; ++j) {
        EXPECT_NEAR(F(i, j), F_fd(i, j), tol * row_scale(F.row(i))) << op.name << " F(" << i << "," << j << ")";
        max_diff = std::max(max_diff, std::abs(F(i, j) - F_fd(i, j)));
      }
    for (int c = 0; c < Model::kM; ++c)
      for (int j = 0; j < Model::kN; ++j) {
        EXPECT_NEAR(H(c, j), H_fd(c, j), tol * row_scale(H.row(c))) << op.name << " H(" << c << "," << j << ")";
        max_diff = std::max(max_diff, std::abs(H(c, j) - H_fd(c, j)));
      }
    EXPECT_GT(max_diff, 0.0) << op.name << ": analytic and finite differences are bitwise identical";
  }
}

// The dense rows of F in the filter: the brake's hold/slide switch moves the
// wheel row's entry between the omega and the Fx column.
TEST(AnalyticJacobian, WheelRowFollowsTheBrakeSwitch) {
  const EstimatorParams p = sedan_params();
  const Model model(p);
  const Filter filter(model, Filter::Config{});
  const Point op = points()[3];
  Filter::StateMat F;
  filter.jacobians(op.x, op.u, &F, nullptr, nullptr, nullptr);
  const double k = -(p.wheel_inertia / p.brake_lock_time) / p.wheel_inertia;
  const double rf = -p.wheel_radius / p.wheel_inertia;
  for (int w = 0; w < 4; ++w) {
    const bool held = w == kFL || w == kRL;
    EXPECT_EQ(F(Model::kOmega + w, Model::kOmega + w), held ? k : 0.0) << w;
    EXPECT_EQ(F(Model::kOmega + w, Model::kFx + w), held ? 0.0 : rf) << w;
    EXPECT_NEAR(k, -1.0 / p.brake_lock_time, 1e-9);
  }
}

}  // namespace
}  // namespace griplab
