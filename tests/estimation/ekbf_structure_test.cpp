// The structured passes of the generic EKBF (F X' products over F's
// nonzeros and integrator chains, the symmetric passes in 2 x 2 blocks with a
// scalar tail, the Joseph update on the lower triangle in row pairs, the
// sparse Phi P Phi' and F Q F') on small models of odd and even size with
// chain rows: the filter against the frozen reference filter (dense
// formulation, tests/estimation/reference_ekbf.hpp) in both forms, P exactly
// symmetric after every predict and update.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "estimation/ekbf.hpp"
#include "estimation/estimator_params.hpp"
#include "tests/estimation/reference_ekbf.hpp"

namespace griplab {
namespace {

// kN states: rows 0..2 general (dense, mildly nonlinear), then pairs
// (value, derivative) as integrator chains (dx_i/dt = x_{i+1}, d x_{i+1}/dt
// = 0), and when kN - 3 is odd a last random-walk state with dx/dt = 0.
// Three channels: x0, x1 + x3, x2 x3 (two groups).
template <int Size>
struct ChainModel {
  static constexpr int kN = Size, kM = 3, kDenseRows = 3, kGroups = 2;
  static constexpr int kPairs = (Size - 3) / 2;
  // f and h depend on the dense states, the pair values and the last state.
  static constexpr int kActive = 3 + kPairs + (Size - 3) % 2;
  static constexpr int active_state(int j) { return j < 3 ? j : j < 3 + kPairs ? 3 + 2 * (j - 3) : kN - 1; }
  static constexpr int chain_source(int i) { return i < 3 + 2 * kPairs && (i - 3) % 2 == 0 ? i + 1 : -1; }
  static constexpr int group_of(int c) { return c == 0 ? 0 : 1; }
  struct Input {};
  static constexpr int kB = Size > 35 ? 32 : Size > 19 ? 16 : 8;  // coupling coefficients per dense row (at least kActive - 3)
  static_assert(kActive - 3 <= kB, "ChainModel: too many coupled states");
  std::array<double, 3 * 3> a{};     // dense part of the dense rows
  std::array<double, 3 * kB> b{};    // coupling of the dense rows to the pair values and the last state
  template <class S>
  void evaluate(const Eigen::Matrix<S, kN, 1>& x, const Input&, Eigen::Matrix<S, kN, 1>* xdot, Eigen::Matrix<S, kM, 1>* z) const {
    using std::sin;
    for (int r = 0; r < 3; ++r) {
      S v = S(0.1) * sin(x(r));
      for (int k = 0; k < 3; ++k) v += a[3 * r + k] * x(k);
      for (int j = 3; j < kActive; ++j) v += b[kB * r + (j - 3)] * x(active_state(j));
      (*xdot)(r) = v;
    }
    for (int i = 3; i < kN; ++i) {
      const int src = chain_source(i);
      (*xdot)(i) = src >= 0 ? x(src) : S(0.0);
    }
    if (z) {
      (*z)(0) = x(0);
      (*z)(1) = x(1) + x(3);
      (*z)(2) = x(2) * x(3);
    }
  }
};

// A random start: P0 = A A' + I (symmetric positive definite) and x0, both
// from uniform draws in [-1, 1] (A's entries first, then x0's).
template <int N>
void random_start(std::mt19937& rng, Eigen::Matrix<double, N, N>* P0, Eigen::Matrix<double, N, 1>* x0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix<double, N, N> A;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) A(i, j) = u(rng);
  *P0 = A * A.transpose() + Eigen::Matrix<double, N, N>::Identity();
  for (int i = 0; i < N; ++i) (*x0)(i) = u(rng);
}

template <class Model>
void check_against_reference(FilterForm form) {
  using Filter = Ekbf<Model>;
  using Reference = reference::Ekbf<Model>;
  constexpr int N = Model::kN;
  std::mt19937 rng(17 + N);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Model m;
  for (double& v : m.a) v = 3.0 * u(rng);
  for (int r = 0; r < 3; ++r) m.a[3 * r + r] = -5.0;  // damped
  for (double& v : m.b) v = u(rng);
  typename Filter::Config fc;
  typename Reference::Config rc;
  fc.form = rc.form = form;
  fc.max_substep = rc.max_substep = 0.002;
  for (int i = 0; i < N; ++i) fc.q(i) = rc.q(i) = 0.5 + 0.1 * i;
  fc.r = rc.r = Eigen::Vector3d(0.01, 0.02, 0.05);
  Filter f(m, fc);
  Reference ref(m, rc);
  Eigen::Matrix<double, N, N> P0;
  Eigen::Matrix<double, N, 1> x0;
  random_start(rng, &P0, &x0);
  f.reset(0.0, x0, P0);
  ref.reset(0.0, x0, P0);
  double worst_x = 0.0, worst_P = 0.0;
  bool symmetric = true;
  for (int k = 1; k <= 400; ++k) {
    const double t = 0.005 * k;  // 3 sub-steps of 1.67 ms
    f.predict(t, {});
    ref.predict(t, {});
    symmetric = symmetric && f.P() == f.P().transpose();
    const Eigen::Vector3d z(std::sin(t), std::cos(3.0 * t), 0.5 * u(rng));
    const std::uint32_t valid = k % 7 == 0 ? 0b001u : 0b111u;  // now and then one channel only
    f.update(z, valid, {});
    ref.update(z, valid, {});
    symmetric = symmetric && f.P() == f.P().transpose();
    for (int i = 0; i < N; ++i) {
      const double si = std::sqrt(ref.P()(i, i));
      worst_x = std::max(worst_x, std::abs(f.x()(i) - ref.x()(i)) / std::max(std::abs(ref.x()(i)), si));
      for (int j = 0; j < N; ++j)
        worst_P = std::max(worst_P, std::abs(f.P()(i, j) - ref.P()(i, j)) / (si * std::sqrt(ref.P()(j, j))));
    }
    ASSERT_GT(f.P().diagonal().minCoeff(), 0.0);
  }
  std::printf("N %d %s: worst relative x %.3g, P %.3g\n", N, form == FilterForm::kKalmanBucy ? "KB" : "CD", worst_x, worst_P);
  // Rounding only (the reference sums the same products in another order).
  EXPECT_LT(worst_x, 1e-12);
  EXPECT_LT(worst_P, 1e-12);
  EXPECT_TRUE(symmetric);
  EXPECT_GT(ref.P().norm(), 0.0);
}

TEST(EkbfStructure, OddSizeWithChainsMatchesTheReference) {
  check_against_reference<ChainModel<7>>(FilterForm::kKalmanBucy);
  check_against_reference<ChainModel<7>>(FilterForm::kContinuousDiscrete);
}
TEST(EkbfStructure, EvenSizeWithChainsMatchesTheReference) {
  check_against_reference<ChainModel<8>>(FilterForm::kKalmanBucy);
  check_against_reference<ChainModel<8>>(FilterForm::kContinuousDiscrete);
}
// Larger than one register block of the filter's combinations (10 SSE2
// pairs): 25 states are formed in two blocks, the second with the odd last
// element; the Joseph columns run through every length from 1 to 25.
TEST(EkbfStructure, SizeTwentyFiveInTwoBlocksMatchesTheReference) {
  check_against_reference<ChainModel<25>>(FilterForm::kKalmanBucy);
  check_against_reference<ChainModel<25>>(FilterForm::kContinuousDiscrete);
}
TEST(EkbfStructure, SizeFiveWithAnOddTailMatchesTheReference) {
  check_against_reference<ChainModel<5>>(FilterForm::kKalmanBucy);
  check_against_reference<ChainModel<5>>(FilterForm::kContinuousDiscrete);
}

// Bit for bit (memcmp: also the signs of zeros, which == does not see).
template <class A>
bool same_bits(const A& a, const A& b) {
  return std::memcmp(&a, &b, sizeof(A)) == 0;
}
// The AVX2 kernels (Config::avx2) against the SSE2 ones: bitwise the same x
// and P after every predict and update, both forms, for sizes that end in
// every way (4-vectors only, a pair, a single, both) and for 45..47 states,
// longer than one block of 10 AVX2 4-vectors (the second block 1 4-vector
// and the rest); the continuous-discrete form's fused AVX2 covariance step
// against the SSE2 form's Eigen expressions, for sizes with no, 1, 2 and 3
// rows beyond the last 4 x 4 block. Bit for bit: memcmp. Skipped without AVX2.
template <class Model>
void check_avx2_bits(FilterForm form) {
  using Filter = Ekbf<Model>;
  constexpr int N = Model::kN;
  if (!Filter::cpu_has_avx2()) GTEST_SKIP() << "no AVX2 on this processor";
  std::mt19937 rng(29 + N);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Model m;
  for (double& v : m.a) v = 3.0 * u(rng);
  for (int r = 0; r < 3; ++r) m.a[3 * r + r] = -5.0;
  for (double& v : m.b) v = u(rng);
  typename Filter::Config fc;
  fc.form = form;
  for (int i = 0; i < N; ++i) fc.q(i) = 0.5 + 0.1 * i;
  fc.r = Eigen::Vector3d(0.01, 0.02, 0.05);
  typename Filter::Config fs = fc;
  fs.avx2 = false;
  Filter a(m, fc), b(m, fs);
  ASSERT_TRUE(a.uses_avx2());
  ASSERT_FALSE(b.uses_avx2());
  Eigen::Matrix<double, N, N> P0;
  Eigen::Matrix<double, N, 1> x0;
  random_start(rng, &P0, &x0);
  a.reset(0.0, x0, P0);
  b.reset(0.0, x0, P0);
  int differing = 0;
  for (int k = 1; k <= 200; ++k) {
    const double t = 0.005 * k;
    a.predict(t, {});
    b.predict(t, {});
    differing += same_bits(a.P(), b.P()) && same_bits(a.x(), b.x()) ? 0 : 1;
    const Eigen::Vector3d z(std::sin(t), std::cos(3.0 * t), 0.5 * u(rng));
    const std::uint32_t valid = k % 7 == 0 ? 0b001u : 0b111u;
    a.update(z, valid, {});
    b.update(z, valid, {});
    differing += same_bits(a.P(), b.P()) && same_bits(a.x(), b.x()) && same_bits(a.last_update().nis, b.last_update().nis) ? 0 : 1;
  }
  EXPECT_EQ(differing, 0) << "N " << N;
  EXPECT_GT(a.P().norm(), 0.0);
}
template <int... Sizes>
void check_avx2_sizes() {
  for (FilterForm form : {FilterForm::kKalmanBucy, FilterForm::kContinuousDiscrete}) (check_avx2_bits<ChainModel<Sizes>>(form), ...);
}
TEST(EkbfStructure, Avx2KernelsGiveTheSse2Bits) { check_avx2_sizes<5, 6, 7, 8, 9, 21, 25, 44, 45, 46, 47>(); }
// The reference check for more than one block of AVX2 4-vectors (the
// filter's default kernels on an AVX2 processor).
TEST(EkbfStructure, SizeFortySevenMatchesTheReference) {
  check_against_reference<ChainModel<47>>(FilterForm::kKalmanBucy);
  check_against_reference<ChainModel<47>>(FilterForm::kContinuousDiscrete);
}

}  // namespace
}  // namespace griplab
