// The 8-DOF estimation model: AutoDiff Jacobians F = df/dx and H = dh/dx
// against central finite differences at several operating points (cruise,
// low speed near wheel lock, combined braking and cornering with an IMU off
// the CG), and closed forms of the model at rest and in steady cornering.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "common/units.hpp"
#include "common/json_io.hpp"
#include "common/vehicle_params.hpp"
#include "tire/tir_file.hpp"
#include "estimation/ekbf.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"
#include "estimation/tire_force_estimator.hpp"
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

// Rolling resistance (the plant's form c_rr Fz R tanh(omega R / v_rr)): a
// wheel with no brake or drive torque is in equilibrium at Fx = -c_rr Fz
// (rolling forward, tanh saturated), +c_rr Fz rolling backwards, and its
// torque is linear in omega near 0; none without loads or with c_rr = 0.
TEST(EstimationModel, RollingResistanceTorqueInTheWheelEquation) {
  EstimatorParams p = sedan_params();
  ASSERT_GT(p.rolling_resistance, 0.0);  // from the vehicle file
  EXPECT_FALSE(p.wheel_rolling_resistance);  // off by default
  p.wheel_rolling_resistance = true;
  const Model model(p);
  EstInput u;
  u.fz = {4100.0, 3900.0, 2900.0, 3100.0};
  Filter::StateVec x = Filter::StateVec::Zero(), xdot;
  x(Model::kVx) = 20.0;
  const double om[4] = {58.0, -58.0, 0.02, -0.01};
  for (int w = 0; w < 4; ++w) {
    x(Model::kOmega + w) = om[w];
    x(Model::kFx + w) = w < 2 ? -(w == 0 ? 1.0 : -1.0) * p.rolling_resistance * u.fz[w] : 0.0;
  }
  model.evaluate(x, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  EXPECT_NEAR(xdot(Model::kOmega + 0), 0.0, 1e-12);  // -R Fx = c_rr Fz R
  EXPECT_NEAR(xdot(Model::kOmega + 1), 0.0, 1e-12);
  for (int w = 2; w < 4; ++w) {
    // Near omega = 0: tanh(z) = z - z^3 / 3 + ..., z = omega R / v_rr.
    const double z = om[w] * p.wheel_radius / p.rolling_resistance_speed;
    const double expect = -p.rolling_resistance * u.fz[w] * p.wheel_radius * (z - z * z * z / 3.0) / p.wheel_inertia;
    EXPECT_NEAR(xdot(Model::kOmega + w), expect, 1e-3 * std::abs(expect)) << w;
    EXPECT_LT(xdot(Model::kOmega + w) * om[w], 0.0) << w;  // against the spin
  }
  // No loads, no coefficient, or off: no rolling resistance (free wheel at Fx = 0).
  Filter::StateVec x0 = x;
  for (int w = 0; w < 4; ++w) x0(Model::kFx + w) = 0.0;
  model.evaluate(x0, EstInput{}, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  for (int w = 0; w < 4; ++w) EXPECT_EQ(xdot(Model::kOmega + w), 0.0) << w;
  EstimatorParams q = p;
  q.rolling_resistance = 0.0;
  Model(q).evaluate(x0, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  for (int w = 0; w < 4; ++w) EXPECT_EQ(xdot(Model::kOmega + w), 0.0) << w;
  q = p;
  q.wheel_rolling_resistance = false;
  Model(q).evaluate(x0, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  for (int w = 0; w < 4; ++w) EXPECT_EQ(xdot(Model::kOmega + w), 0.0) << w;
}

// The tire force's lever arm in the wheel equation (loaded_radius_lever): the
// loaded radius R0 - Fz_w / k_t at the input load, the plant's contact depth,
// in f and in the Jacobian's wheel row (closed form); R, bitwise, when the
// key is off, without a load or without the tire's unloaded radius.
TEST(EstimationModel, LoadedRadiusIsTheTireForceLeverInTheWheelEquation) {
  EstimatorParams p = sedan_params();
  const VehicleParams veh = load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json");
  EXPECT_EQ(p.unloaded_radius, load_tir_file(veh.tire_file).UNLOADED_RADIUS);  // from the vehicle's tire file
  EXPECT_GT(p.unloaded_radius, p.wheel_radius);
  EXPECT_FALSE(p.loaded_radius_lever);  // off by default
  EstInput u;
  u.fz = {6200.0, 5800.0, 2400.0, 2600.0};  // braking: loaded fronts, unloaded rears
  u.brake_torque = {900.0, 900.0, 300.0, 300.0};
  u.drive_torque = {0.0, 25.0, 0.0, -10.0};
  Filter::StateVec x = Filter::StateVec::Zero(), xdot, xdot_off;
  x(Model::kVx) = 15.0;
  const double fx[4] = {-5200.0, -4700.0, -1900.0, -2100.0};
  for (int w = 0; w < 4; ++w) x(Model::kOmega + w) = 40.0, x(Model::kFx + w) = fx[w];
  EstimatorParams on = p;
  on.loaded_radius_lever = true;
  const Model model(on), model_off(p);
  model.evaluate(x, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  model_off.evaluate(x, u, &xdot_off, static_cast<Filter::MeasVec*>(nullptr));
  Filter::StateVec f;
  Eigen::Matrix<double, Model::kN, Model::kN> F;
  F.setZero();
  model.f_jacobian(x, u, &f, &F);
  for (int w = 0; w < 4; ++w) {
    const double rl = p.unloaded_radius - u.fz[w] / p.tire_vertical_stiffness;
    // Sliding against the brake (B at the capacity): Iw domega/dt = -R_l Fx + T_d - T_b.
    const double expect = (-rl * fx[w] + u.drive_torque[w] - u.brake_torque[w]) / p.wheel_inertia;
    EXPECT_NEAR(xdot(Model::kOmega + w), expect, 1e-12 * std::abs(expect)) << w;
    EXPECT_EQ(f(Model::kOmega + w), xdot(Model::kOmega + w)) << w;
    EXPECT_NEAR(F(Model::kOmega + w, Model::kFx + w), -rl / p.wheel_inertia, 1e-15) << w;
    const double expect_off = (-p.wheel_radius * fx[w] + u.drive_torque[w] - u.brake_torque[w]) / p.wheel_inertia;
    EXPECT_NEAR(xdot_off(Model::kOmega + w), expect_off, 1e-12 * std::abs(expect_off)) << w;
  }
  // The loaded fronts' lever is shorter than R and than the unloaded rears'.
  EXPECT_LT(p.unloaded_radius - u.fz[0] / p.tire_vertical_stiffness, p.wheel_radius);
  EXPECT_LT(p.unloaded_radius - u.fz[0] / p.tire_vertical_stiffness, p.unloaded_radius - u.fz[2] / p.tire_vertical_stiffness);
  // No loads or no unloaded radius: the lever is R, bitwise the model without the key.
  EstInput u0 = u;
  u0.fz = {};
  model.evaluate(x, u0, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  model_off.evaluate(x, u0, &xdot_off, static_cast<Filter::MeasVec*>(nullptr));
  for (int w = 0; w < 4; ++w) EXPECT_EQ(xdot(Model::kOmega + w), xdot_off(Model::kOmega + w)) << w;
  EstimatorParams no_r0 = on;
  no_r0.unloaded_radius = 0.0;
  Model(no_r0).evaluate(x, u, &xdot, static_cast<Filter::MeasVec*>(nullptr));
  model_off.evaluate(x, u, &xdot_off, static_cast<Filter::MeasVec*>(nullptr));
  for (int i = 0; i < Model::kN; ++i) EXPECT_EQ(xdot(i), xdot_off(i)) << i;
  // The key is parsed.
  EstimatorParams q = p;
  Json j = {{"loaded_radius_lever", true}};
  JsonObject ob(j, "s.json", "estimator");
  parse_estimator_keys(ob, &q);
  EXPECT_TRUE(q.loaded_radius_lever);
}

// The axle Fy split by the input loads: with loads 3:1 on the front axle
// the yaw moment and the X force are those of Fy_fl = 3/4 Fy_f, Fy_fr =
// 1/4 Fy_f (closed form by hand); equal loads (or none, or fy_load_split
// off) give the equal split.
TEST(EstimationModel, AxleLateralForceSplitByTheNormalLoads) {
  EstimatorParams p = sedan_params();
  p.roll_steer = {0.0, 0.0};
  p.compliance_steer = {0.0, 0.0};
  p.drag = 0.0;
  p.rolling_resistance = 0.0;
  EXPECT_FALSE(p.fy_load_split);  // off by default
  p.fy_load_split = true;
  const double d = 0.1, fyf = 4000.0;
  Filter::StateVec x = Filter::StateVec::Zero(), xdot;
  x(Model::kVx) = 20.0;
  x(Model::kFy + 0) = fyf;
  EstInput u;
  u.steer0 = {d, d, 0.0, 0.0};
  auto moments = [&](const EstimatorParams& q, const EstInput& in, double* X, double* N) {
    Model(q).evaluate(x, in, &xdot, static_cast<Filter::MeasVec*>(nullptr));
    *X = xdot(Model::kVx) * q.mass;  // r = vy = 0
    *N = xdot(Model::kR) * q.yaw_inertia;
  };
  auto by_hand = [&](double sl, double* X, double* N) {
    const double t = p.track[kFront];
    const double fl = sl * fyf, fr = (1.0 - sl) * fyf;
    *X = -(fl + fr) * std::sin(d);
    // N = sum x_w Y_w - y_w X_w, y_fl = +t/2, y_fr = -t/2.
    *N = p.a * (fl + fr) * std::cos(d) - 0.5 * t * (-fl * std::sin(d)) + 0.5 * t * (-fr * std::sin(d));
  };
  double X, N, Xh, Nh;
  u.fz = {6000.0, 2000.0, 3000.0, 3000.0};
  moments(p, u, &X, &N);
  by_hand(0.75, &Xh, &Nh);
  EXPECT_NEAR(X, Xh, 1e-9 * std::abs(Xh));
  EXPECT_NEAR(N, Nh, 1e-9 * std::abs(Nh));
  double N_equal;
  by_hand(0.5, &Xh, &N_equal);
  EXPECT_GT(std::abs(N - N_equal), 10.0);  // the split matters: t sin(d) Fy_f / 4, about 80 N m here
  for (const EstInput& in : {EstInput{u.steer0}, [&] { EstInput e = u; e.fz = {3000.0, 3000.0, 3000.0, 3000.0}; return e; }()}) {
    moments(p, in, &X, &N);
    EXPECT_NEAR(N, N_equal, 1e-9 * std::abs(N_equal));
  }
  EstimatorParams off = p;
  off.fy_load_split = false;
  moments(off, u, &X, &N);
  EXPECT_NEAR(N, N_equal, 1e-9 * std::abs(N_equal));
}

// The longitudinal force bias input (EstInput::x_bias) is a force at the CG
// along body x: dvx/dt and the ax measurement move by exactly b / m (a
// centred IMU, no pitch), nothing else in f or h moves, and the Jacobians
// F, H (hand-written and AutoDiff) do not depend on it.
TEST(EstimationModel, LongitudinalForceBiasInputMovesOnlyTheXBalance) {
  EstimatorParams p = sedan_params();
  p.pitch_gain = 0.0;
  p.imu_x = p.imu_y = p.imu_z = 0.0;
  const Model model(p);
  Filter::Config cfg;
  const Filter filter(model, cfg);
  const double b = -180.0;  // N
  for (const OperatingPoint& op : operating_points()) {
    EstInput ub = op.u;
    ub.x_bias = b;
    Filter::StateVec f0, f1;
    Filter::MeasVec z0, z1;
    model.evaluate(op.x, op.u, &f0, &z0);
    model.evaluate(op.x, ub, &f1, &z1);
    const double scale = std::max(1.0, std::abs(f0(Model::kVx)));
    EXPECT_NEAR(f1(Model::kVx) - f0(Model::kVx), b / p.mass, 1e-12 * scale) << op.name;
    EXPECT_NEAR(z1(kZAx) - z0(kZAx), b / p.mass, 1e-12 * std::max(1.0, std::abs(z0(kZAx)))) << op.name;
    for (int i = 0; i < Model::kN; ++i) {
      if (i != Model::kVx) {
        EXPECT_EQ(f1(i), f0(i)) << op.name << " f(" << i << ")";
      }
    }
    for (int i = 0; i < Model::kM; ++i) {
      if (i != kZAx) {
        EXPECT_EQ(z1(i), z0(i)) << op.name << " h(" << i << ")";
      }
    }
    Filter::StateMat F0, F1, Fa;
    Filter::MeasJac H0, H1, Ha;
    filter.jacobians(op.x, op.u, &F0, &H0, nullptr, nullptr);
    filter.jacobians(op.x, ub, &F1, &H1, nullptr, nullptr);
    EXPECT_EQ((F1 - F0).cwiseAbs().maxCoeff(), 0.0) << op.name;
    EXPECT_EQ((H1 - H0).cwiseAbs().maxCoeff(), 0.0) << op.name;
    filter.jacobians_autodiff(op.x, ub, &Fa, &Ha, nullptr, nullptr);
    EXPECT_LE((Fa - F1).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, F1.cwiseAbs().maxCoeff())) << op.name;
    EXPECT_LE((Ha - H1).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, H1.cwiseAbs().maxCoeff())) << op.name;
  }
}

// The two-stage bias filter's sensitivity (TireForceEstimator, EstimatorParams::
// x_bias_time): a shadow filter started each step from the filter at
// x + delta V (Ekbf::sync_from: same P and gating clocks) and run with
// b + delta gives V = dx/db one step at a time, Friedland's recursion
// V <- (I - K H)(Phi V + G). Over 300 steps of 1 ms from each operating point
// (noise-free measurements of the model's own trajectory from the point,
// the filter started on it, so that the innovations stay small) V must
// match the finite difference of two filters run independently through the
// whole sequence with b and b + delta, within 2 % of V's largest entry, and
// so must the channels' S_c = d h_c(x^-)/db (within 2 % of ax's direct
// 1 / m); V is not zero (b moves vx and the forces) and not the open-loop
// G t alone. (The reference also carries the EKF's dK/db nu, which
// Friedland's recursion leaves out: with the filter started 0.3 m/s and
// 200 N of front Fy off the point and constant measurements, the two differ
// by up to 7 % of V on the braking-and-cornering point; with small
// innovations, as here, it is second order.)
TEST(EstimationModel, TwoStageBiasSensitivityMatchesTwoFiltersAtBAndBPlusDelta) {
  const EstimatorParams p = sedan_params();
  const Model model(p);
  Filter::Config cfg = estimator_filter_config(p);
  cfg.gating = false;  // the reference's two filters must fuse alike
  const double delta = 0.01 * p.mass;  // N, the estimator's step
  std::uint32_t valid = 0;
  for (int c = 0; c < kEstMeasurements; ++c) valid |= 1u << c;
  for (const OperatingPoint& op : operating_points()) {
    Filter::StateVec fz;
    Filter::MeasVec z;
    const Filter::StateVec x0 = op.x;
    Filter::StateVec sd = Filter::StateVec::Constant(100.0);
    sd.head<Model::kOmega>().setConstant(0.5);
    sd.segment<kNumWheels>(Model::kOmega).setConstant(1.0);
    const Filter::StateMat P0 = sd.cwiseProduct(sd).asDiagonal();
    Filter a(model, cfg), b(model, cfg), shadow(model, cfg), truth(model, cfg);
    truth.reset(0.0, x0, P0);
    a.reset(0.0, x0, P0);
    b.reset(0.0, x0, P0);
    EstInput ub = op.u;
    ub.x_bias += delta;
    Filter::StateVec V = Filter::StateVec::Zero();
    Filter::MeasVec S = Filter::MeasVec::Zero(), S_ref = Filter::MeasVec::Zero();
    for (int k = 1; k <= 300; ++k) {
      const double t = 0.001 * k;
      truth.predict(t, op.u);  // the model's own trajectory (RK4, as the filters)
      model.evaluate(truth.x(), op.u, &fz, &z);
      shadow.sync_from(a, delta * V);
      shadow.predict(t, ub);
      a.predict(t, op.u);
      b.predict(t, ub);
      shadow.update(z, valid, ub);
      const auto& ia = a.update(z, valid, op.u);
      const auto& ib = b.update(z, valid, ub);
      S = (ia.innovation - shadow.last_update().innovation) / delta;
      S_ref = (ia.innovation - ib.innovation) / delta;
      V = (shadow.x() - a.x()) / delta;
    }
    const Filter::StateVec V_ref = (b.x() - a.x()) / delta;
    const double vmax = V_ref.cwiseAbs().maxCoeff();
    EXPECT_GT(vmax, 1e-3) << op.name;
    EXPECT_LE((V - V_ref).cwiseAbs().maxCoeff(), 0.02 * vmax) << op.name << "\nV  " << V.transpose() << "\nref " << V_ref.transpose();
    EXPECT_LE((S - S_ref).cwiseAbs().maxCoeff(), 0.02 / p.mass) << op.name << "\nS  " << S.transpose() << "\nref " << S_ref.transpose();
    // Not the open-loop response alone: the filter's states took part of b
    // (dvx/db after 0.3 s open loop would be 0.3 / m).
    EXPECT_LT(std::abs(V(Model::kVx)), 0.5 * 0.3 / p.mass) << op.name;
  }
}

}  // namespace
}  // namespace griplab
