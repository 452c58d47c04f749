// The 8-DOF estimation model: AutoDiff Jacobians F = df/dx and H = dh/dx
// against central finite differences at several operating points (cruise,
// low speed near wheel lock, combined braking and cornering with an IMU off
// the CG), and closed forms of the model at rest and in steady cornering.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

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

using test::OperatingPoint;
using test::operating_points;

TEST(EstimationModel, JacobiansMatchCentralFiniteDifferences) {
  EstimatorParams p = sedan_params();
  // An IMU and a ground-speed sensor off the CG exercise the lever-arm terms.
  p.imu_x = 0.3;
  p.imu_y = -0.2;
  p.imu_z = 0.25;
  p.gss_x = -1.0;
  p.gss_y = 0.1;
  // Drag enters as a known input (no vx derivative, see the next test), so
  // the finite differences are taken without it.
  p.drag = 0.0;
  const Model model(p);
  Filter::Config cfg;
  const Filter filter(model, cfg);
  const double step = 1e-6, tol = 1e-5;  // relative FD step, relative tolerance
  for (OperatingPoint op : operating_points()) {
    op.u.omega_lag = {0.003, 0.004, 0.005, 0.006};  // the reading lag enters h through domega/dt
    Filter::StateMat F;
    Filter::MeasJac H;
    filter.jacobians(op.x, op.u, &F, &H, nullptr, nullptr);
    Filter::StateMat F_fd;
    Filter::MeasJac H_fd;
    test::central_difference_jacobians(model, op.x, op.u, step, &F_fd, &H_fd);
    double max_diff = 0.0;
    for (int i = 0; i < Model::kN; ++i) {
      const double row_scale = std::max(F.row(i).cwiseAbs().maxCoeff(), 1e-12);
      for (int j = 0; j < Model::kN; ++j) {
        EXPECT_NEAR(F(i, j), F_fd(i, j), tol * row_scale) << op.name << " F(" << i << "," << j << ")";
        max_diff = std::max(max_diff, std::abs(F(i, j) - F_fd(i, j)));
      }
    }
    for (int i = 0; i < Model::kM; ++i) {
      const double row_scale = std::max(H.row(i).cwiseAbs().maxCoeff(), 1e-12);
      for (int j = 0; j < Model::kN; ++j) {
        EXPECT_NEAR(H(i, j), H_fd(i, j), tol * row_scale) << op.name << " H(" << i << "," << j << ")";
        max_diff = std::max(max_diff, std::abs(H(i, j) - H_fd(i, j)));
      }
    }
    EXPECT_GT(max_diff, 0.0) << op.name << ": AutoDiff and finite differences are bitwise identical";
    // The structural rows: dFx/dt = dFx, d(dFx)/dt = 0.
    EXPECT_EQ(F(Model::kFx, Model::kDFx), 1.0);
    EXPECT_EQ(F.row(Model::kDFx).cwiseAbs().sum(), 0.0);
  }
}

TEST(EstimationModel, DragIsAKnownInputNotAnObservationOfVx) {
  // With drag, f changes by -c_d vx |vx| / m in dvx/dt, but the Jacobian's
  // vx column is the drag-free one: the accelerometer must not "observe" vx
  // through the drag coefficient (any ax bias would move vx).
  EstimatorParams p = sedan_params();
  ASSERT_GT(p.drag, 0.0);
  EstimatorParams q = p;
  q.drag = 0.0;
  const Model with(p), without(q);
  Filter::Config cfg;
  const Filter fw(with, cfg), fo(without, cfg);
  for (const OperatingPoint& op : operating_points()) {
    Filter::StateMat Fw, Fo;
    Filter::MeasJac Hw, Ho;
    Filter::StateVec xw, xo;
    fw.jacobians(op.x, op.u, &Fw, &Hw, &xw, nullptr);
    fo.jacobians(op.x, op.u, &Fo, &Ho, &xo, nullptr);
    const double vx = op.x(Model::kVx);
    EXPECT_NEAR(xw(Model::kVx) - xo(Model::kVx), -p.drag * vx * std::abs(vx) / p.mass, 1e-9) << op.name;
    EXPECT_EQ(Fw.col(Model::kVx), Fo.col(Model::kVx)) << op.name;
    EXPECT_EQ(Hw.col(Model::kVx), Ho.col(Model::kVx)) << op.name;
  }
}

TEST(EstimationModel, AtRestTheAccelerometerReadsGravityThroughRoll) {
  const EstimatorParams p = sedan_params();
  const Model model(p);
  Filter::StateVec x = Filter::StateVec::Zero(), xdot;
  Filter::MeasVec z;
  const double phi = 0.02;
  x(Model::kPhi) = phi;
  model.evaluate(x, EstInput{}, &xdot, &z);
  // No forces: a_y = m_s h' pdot / m with pdot from the roll moment alone.
  const double ms = p.sprung_mass, h = p.roll_arm, m = p.mass;
  const double moment = ms * kGravity * h * std::sin(phi) - p.roll_stiffness * phi;
  const double pdot = moment / (p.roll_inertia + ms * h * h - ms * ms * h * h / m);
  EXPECT_NEAR(xdot(Model::kP), pdot, 1e-12 * std::abs(pdot));
  EXPECT_NEAR(z(kZAy), ms * h * pdot / m * std::cos(phi) + kGravity * std::sin(phi), 1e-12);
  EXPECT_NEAR(z(kZAx), 0.0, 1e-15);
}

TEST(EstimationModel, SteadyCorneringBalancesForcesAndMoments) {
  const EstimatorParams p = sedan_params();
  const Model model(p);
  // Axle forces of a steady turn at ay: Fy_f = m ay b / L, Fy_r = m ay a / L,
  // roll angle where K_phi phi = m_s h' (ay + g phi) (small angle).
  const double ay = 4.0, vx = 20.0, L = p.a + p.b;
  const double phi_ss = p.sprung_mass * p.roll_arm * ay / (p.roll_stiffness - p.sprung_mass * kGravity * p.roll_arm);
  Filter::StateVec x = Filter::StateVec::Zero(), xdot;
  x(Model::kVx) = vx;
  x(Model::kR) = ay / vx;
  x(Model::kPhi) = std::asin(std::sin(phi_ss));  // small-angle consistent below
  x(Model::kFy + 0) = p.mass * ay * p.b / L;
  x(Model::kFy + 1) = p.mass * ay * p.a / L;
  EstimatorParams q = p;
  q.roll_steer = {0.0, 0.0};
  q.compliance_steer = {0.0, 0.0};
  q.drag = 0.0;
  const Model m2(q);
  m2.evaluate(x, EstInput{}, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  EXPECT_NEAR(xdot(Model::kR), 0.0, 1e-12);
  EXPECT_NEAR(xdot(Model::kVy), 0.0, 2e-3);  // sin phi vs phi in the roll balance
  EXPECT_NEAR(xdot(Model::kP), 0.0, 1e-3);
  EXPECT_NEAR(xdot(Model::kVx), 0.0, 1e-12);
}

}  // namespace
}  // namespace griplab
