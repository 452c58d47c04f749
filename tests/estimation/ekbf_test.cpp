// The generic EKBF on linear models with closed forms: covariance
// propagation of both forms against the matrix exponential (Van Loan), the
// scalar Kalman update, gating and recovery, and the chi-square quantile.
#include <gtest/gtest.h>

#include <unsupported/Eigen/MatrixFunctions>

#include <cmath>

#include "estimation/ekbf.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {
namespace {

// Damped oscillator x = (position, velocity): dx/dt = F x, position measured.
struct Oscillator {
  static constexpr int kN = 2, kM = 1, kDenseRows = 2, kGroups = 1, kActive = 2;
  static constexpr int active_state(int j) { return j; }
  struct Input {};
  double k = 100.0, c = 2.0;  // stiffness and damping per unit mass
  template <class S>
  void evaluate(const Eigen::Matrix<S, 2, 1>& x, const Input&, Eigen::Matrix<S, 2, 1>* xdot, Eigen::Matrix<S, 1, 1>* z) const {
    (*xdot)(0) = x(1);
    (*xdot)(1) = -k * x(0) - c * x(1);
    if (z) (*z)(0) = x(0);
  }
  static constexpr int chain_source(int) { return -1; }
  static constexpr int group_of(int) { return 0; }
};

// A constant scalar: dx/dt = 0, z = x.
struct Constant {
  static constexpr int kN = 1, kM = 1, kDenseRows = 1, kGroups = 1, kActive = 1;
  static constexpr int active_state(int j) { return j; }
  struct Input {};
  template <class S>
  void evaluate(const Eigen::Matrix<S, 1, 1>& x, const Input&, Eigen::Matrix<S, 1, 1>* xdot, Eigen::Matrix<S, 1, 1>* z) const {
    (*xdot)(0) = S(0.0) * x(0);
    if (z) (*z)(0) = x(0);
  }
  static constexpr int chain_source(int) { return -1; }
  static constexpr int group_of(int) { return 0; }
};

// Two constant scalars, each measured by its own channel group.
struct TwoConstants {
  static constexpr int kN = 2, kM = 2, kDenseRows = 2, kGroups = 2, kActive = 2;
  static constexpr int active_state(int j) { return j; }
  struct Input {};
  template <class S>
  void evaluate(const Eigen::Matrix<S, 2, 1>& x, const Input&, Eigen::Matrix<S, 2, 1>* xdot, Eigen::Matrix<S, 2, 1>* z) const {
    (*xdot)(0) = S(0.0) * x(0);
    (*xdot)(1) = S(0.0) * x(1);
    if (z) *z = x;
  }
  static constexpr int chain_source(int) { return -1; }
  static constexpr int group_of(int c) { return c; }
};

Ekbf<TwoConstants>::Config two_constants_config() {
  Ekbf<TwoConstants>::Config c;
  c.q.setConstant(1e-4);
  c.r.setConstant(1.0);
  c.gate_probability = 0.999;  // gate 10.83 for 1 dof
  c.max_reject_time = 0.045;
  c.downweight = {false, false};  // flag only, as the tire-force estimator's default
  return c;
}

// Exact discrete covariance after time T in steps of h (Van Loan 1978).
Eigen::Matrix2d exact_propagation(const Oscillator& o, const Eigen::Matrix2d& P0, const Eigen::Vector2d& q, double h, int steps) {
  Eigen::Matrix2d F;
  F << 0, 1, -o.k, -o.c;
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  A.topLeftCorner<2, 2>() = -F;
  A.topRightCorner<2, 2>() = q.asDiagonal();
  A.bottomRightCorner<2, 2>() = F.transpose();
  const Eigen::Matrix4d B = (A * h).exp();
  const Eigen::Matrix2d Phi = B.bottomRightCorner<2, 2>().transpose();
  const Eigen::Matrix2d Qd = Phi * B.topRightCorner<2, 2>();
  Eigen::Matrix2d P = P0;
  for (int i = 0; i < steps; ++i) P = Phi * P * Phi.transpose() + Qd;
  return P;
}

TEST(Ekbf, BothFormsPropagateTheCovarianceLikeTheMatrixExponential) {
  Oscillator o;
  const double h = 1e-3;
  const int steps = 1000;
  Eigen::Matrix2d P0;
  P0 << 0.5, 0.1, 0.1, 2.0;
  Eigen::Vector2d q(0.0, 3.0);
  const Eigen::Matrix2d exact = exact_propagation(o, P0, q, h, steps);
  for (FilterForm form : {FilterForm::kKalmanBucy, FilterForm::kContinuousDiscrete}) {
    Ekbf<Oscillator>::Config c;
    c.form = form;
    c.max_substep = h;
    c.q = q;
    Ekbf<Oscillator> f(o, c);
    f.reset(0.0, Eigen::Vector2d(1.0, 0.0), P0);
    for (int i = 1; i <= steps; ++i) f.predict(i * h, {});
    const double rel = (f.P() - exact).norm() / exact.norm();
    // RK4 on the Riccati equation: local error O((F h)^5); the second-order
    // Phi and Q_d: O((F h)^3), here ||F h|| = 0.1, so 1000 steps give ~1e-4.
    const double tol = form == FilterForm::kKalmanBucy ? 1e-7 : 1e-3;
    EXPECT_LT(rel, tol) << (form == FilterForm::kKalmanBucy ? "kalman_bucy" : "continuous_discrete");
    EXPECT_GT(rel, 0.0);  // not compared with itself
    // The state follows the free oscillation x(t) = e^{-t} (cos w t + sin(w t) / w), w = sqrt(99).
    const double w = std::sqrt(o.k - 0.25 * o.c * o.c), T = steps * h;
    const double x_exact = std::exp(-0.5 * o.c * T) * (std::cos(w * T) + 0.5 * o.c / w * std::sin(w * T));
    EXPECT_NEAR(f.x()(0), x_exact, 1e-9);
  }
}

TEST(Ekbf, KalmanBucyAndContinuousDiscreteAgreeAsTheStepShrinks) {
  Oscillator o;
  Eigen::Matrix2d P0 = Eigen::Matrix2d::Identity();
  Eigen::Vector2d q(0.1, 3.0);
  double prev = 0.0;
  for (double h : {4e-3, 2e-3, 1e-3}) {
    Eigen::Matrix2d P[2];
    int i = 0;
    for (FilterForm form : {FilterForm::kKalmanBucy, FilterForm::kContinuousDiscrete}) {
      Ekbf<Oscillator>::Config c;
      c.form = form;
      c.max_substep = h;
      c.q = q;
      Ekbf<Oscillator> f(o, c);
      f.reset(0.0, Eigen::Vector2d::Zero(), P0);
      f.predict(0.5, {});
      P[i++] = f.P();
    }
    const double d = (P[0] - P[1]).norm() / P[0].norm();
    if (prev > 0.0) {
      EXPECT_NEAR(prev / d, 4.0, 1.0);  // second-order convergence of the CD form
    }
    prev = d;
  }
}

TEST(Ekbf, ScalarUpdateMatchesTheClosedForm) {
  Constant m;
  Ekbf<Constant>::Config c;
  c.q.setZero();
  c.r(0) = 1.0;
  c.gating = false;
  Ekbf<Constant> f(m, c);
  f.reset(0.0, Eigen::Matrix<double, 1, 1>(0.0), Eigen::Matrix<double, 1, 1>(4.0));
  const auto& info = f.update(Eigen::Matrix<double, 1, 1>(2.0), 1u, {});
  // K = 4 / 5; x = 1.6; P = (1 - K)^2 4 + K^2 1 = 0.8; NIS = 2^2 / 5.
  EXPECT_NEAR(f.x()(0), 1.6, 1e-15);
  EXPECT_NEAR(f.P()(0, 0), 0.8, 1e-15);
  EXPECT_NEAR(info.nis, 0.8, 1e-15);
  EXPECT_EQ(info.dof, 1);
  // An invalid channel is skipped.
  const auto& skip = f.update(Eigen::Matrix<double, 1, 1>(100.0), 0u, {});
  EXPECT_EQ(skip.dof, 0);
  EXPECT_EQ(f.x()(0), 1.6);
}

TEST(Ekbf, GateDownWeightsAnOutlierThenInflatesAfterMaxRejectTime) {
  Constant m;
  Ekbf<Constant>::Config c;
  c.q(0) = 0.0;
  c.r(0) = 1.0;
  c.gate_probability = 0.999;  // gate 10.83 for 1 dof
  c.max_reject_time = 0.045;
  c.reject_inflation = 1.0;
  Ekbf<Constant> f(m, c);
  const double gate = chi_square_quantile(1, 0.999);
  f.reset(0.0, Eigen::Matrix<double, 1, 1>(0.0), Eigen::Matrix<double, 1, 1>(1.0));
  // S = 2; an innovation of 10 gives NIS 50 > gate: flagged, fused with S
  // scaled by lambda = 50 / gate, so x = P nu / (lambda S) = 10 gate / 100.
  f.predict(0.01, {});
  const auto& a = f.update(Eigen::Matrix<double, 1, 1>(10.0), 1u, {});
  EXPECT_EQ(a.rejected, 1u);
  EXPECT_EQ(a.dof, 1);
  EXPECT_NEAR(f.x()(0), 10.0 * gate / 100.0, 1e-12);
  EXPECT_NEAR(a.nis, gate, 1e-9);  // the down-weighted NIS sits on the gate
  // Bounded influence: a gross outlier moves the state less than a moderate one.
  Ekbf<Constant> g(m, c);
  g.reset(0.0, Eigen::Matrix<double, 1, 1>(0.0), Eigen::Matrix<double, 1, 1>(1.0));
  g.predict(0.01, {});
  g.update(Eigen::Matrix<double, 1, 1>(1000.0), 1u, {});
  EXPECT_LT(g.x()(0), f.x()(0));
  EXPECT_NEAR(g.x()(0), 1000.0 * gate / (2.0 * 1000.0 * 1000.0 / 2.0), 1e-12);
  // A persistent step of 50: down-weighted (each step below 50 gate / 50^2 /
  // ... of the way) until max_reject_time after the first rejection, then P
  // is inflated by NIS / gate and the state jumps most of the way.
  Ekbf<Constant> h(m, c);
  h.reset(0.0, Eigen::Matrix<double, 1, 1>(0.0), Eigen::Matrix<double, 1, 1>(1.0));
  double t = 0.0, x_before = 0.0;
  int flagged = 0;
  for (int i = 0; i < 20; ++i) {
    t += 0.01;
    h.predict(t, {});
    const double x0 = h.x()(0);
    const auto& info = h.update(Eigen::Matrix<double, 1, 1>(50.0), 1u, {});
    if (!info.rejected) break;
    ++flagged;
    if (t < 0.05) {
      EXPECT_LT(h.x()(0) - x0, 0.5) << "t " << t;  // down-weighted: small steps
    }
    x_before = h.x()(0);
  }
  // Rejections at 0.01 .. 0.05 s; the one at 0.06 s (0.05 >= 0.045 after the
  // first) inflates P, after which the step is fused normally.
  EXPECT_GE(flagged, 5);
  EXPECT_LE(flagged, 8);  // the inflating sample and the next may still sit a little over the gate
  EXPECT_LT(x_before, 50.0);
  EXPECT_GT(h.x()(0), 40.0);
}

// The health test (rejecting_for) says "persistently over the gate": a group
// over the gate that then gives no samples (a wheel-speed channel gone
// invalid, a pseudo-measurement no longer applied) stops counting once it has
// been silent for max_reject_time, and a group that comes back is judged anew.
TEST(Ekbf, AGroupWithoutSamplesStopsCountingAsRejecting) {
  Ekbf<TwoConstants> f(TwoConstants{}, two_constants_config());
  f.reset(0.0, Eigen::Vector2d::Zero(), Eigen::Matrix2d::Identity());
  double t = 0.0;
  auto step = [&](double z1, std::uint32_t valid) {
    t += 0.005;
    f.predict(t, {});
    return f.update(Eigen::Vector2d(0.0, z1), valid, {}).rejected;
  };
  // Channel 1 far off for 0.1 s: rejected at every sample, persistently.
  for (int i = 0; i < 20; ++i) EXPECT_EQ(step(i % 2 ? 40.0 : -40.0, 3u), 2u) << i;
  EXPECT_TRUE(f.rejecting_for(0.05));
  // Then only channel 0 (consistent): within max_reject_time the group still
  // counts (a lost sample or two do not clear a fault), then not.
  step(0.0, 1u);
  EXPECT_TRUE(f.rejecting_for(0.05));
  for (int i = 0; i < 10; ++i) step(0.0, 1u);
  EXPECT_FALSE(f.rejecting_for(0.05));
  // Channel 1 over the gate again: a new disagreement, not persistent yet.
  step(40.0, 3u);
  EXPECT_FALSE(f.rejecting_for(0.05));
}

TEST(ChiSquare, QuantilesMatchTables) {
  EXPECT_NEAR(chi_square_quantile(1, 0.95), 3.841459, 1e-5);
  EXPECT_NEAR(chi_square_quantile(2, 0.99), 9.210340, 1e-5);
  EXPECT_NEAR(chi_square_quantile(4, 0.9999), 23.51274, 1e-4);
  EXPECT_NEAR(chi_square_quantile(10, 0.95), 18.30704, 1e-5);
  EXPECT_NEAR(chi_square_quantile(8, 0.025), 2.179731, 1e-5);
  EXPECT_NEAR(chi_square_quantile(4800, 0.975), 4993.92, 0.1);  // large dof (NIS consistency bounds)
}

}  // namespace
}  // namespace griplab
