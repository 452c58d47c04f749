// Generic extended Kalman-Bucy filter (EKBF) for a continuous-time model with
// sampled measurements, templated on the model (its sizes are compile-time).
//
//   dx/dt = f(x, u) + w,   E[w w'] = Q delta(t)        (Q: spectral densities)
//   z_k   = h(x(t_k), u) + v_k,  E[v v'] = R (diagonal)
//
// Two propagation forms between samples (inputs held, sub-steps of at most
// max_substep; F = df/dx at the start of each sub-step):
//   kKalmanBucy (the seed's form, Ray 1997 eq. (16)-(17); Gelb 1974 table 6.1-1):
//     x by RK4 on f, P by RK4 on the Riccati equation dP/dt = F P + P F' + Q.
//   kContinuousDiscrete: x by RK4 on f, P <- Phi P Phi' + Q_d with
//     Phi = I + F h + (F h)^2 / 2 and Q_d = Q h + (F Q + Q F') h^2 / 2 + F Q F' h^3 / 3
//     (second-order exp(F h) and Van Loan's integral).
// Measurement update at a sample, over the valid channels only:
//   S = H P H' + R factored as L D L' (no explicit inverse; Eigen's pivoted
//   LDLT when S is not numerically positive definite), K = P H' S^-1,
//   x += K nu, P = (I - K H) P (I - K H)' + K R K' (Joseph form), which for
//   this gain is P - (L^-1 H P)' D^-1 (L^-1 H P), kept exactly symmetric.
// Cost: only the fused channels' rows are formed and factored; F's sparsity
// (its dense rows' nonzeros, the integrator chains) is used in every product;
// h is differentiated only in the update.
// Gating: each channel group's NIS nu_g' S_gg^-1 nu_g is compared with the
// chi-square quantile of gate_probability for its dof; a group over the gate
// is down-weighted (S_gg scaled so that its NIS equals the gate: a bounded
// influence, Huber-like; a gross outlier moves the state little) and flagged
// rejected (a group configured not to be down-weighted is only flagged).
// A group still over the gate max_reject_time after its first
// rejection says the filter, not the sensor, is wrong (a fast transient the
// random walks did not foresee, or the end of a fault): the variances of the
// states that predict it (the states it measures and their drivers in F) are
// inflated by reject_inflation * NIS_g / gate, at most once per
// max_reject_time of continued rejection (the inflation clock restarts; the
// health clock of rejecting_for does not), so that the group is fused at
// a plausible weight (fading memory, limited to those states; states that
// only integrate them, like vx from the forces, keep theirs, so the channel
// cannot throw them through the cross-covariances).
// A channel that is not valid is skipped; P grows meanwhile, so a channel
// coming back after a dropout is fused with the right weight.
//
// Model concept (see EstimationModel): kN, kM, kDenseRows, kGroups, Input,
//   kActive and static active_state(j) (the states f and h depend on),
//   template <class S> evaluate(const Matrix<S,kN,1>& x, const Input&, Matrix<S,kN,1>* xdot, Matrix<S,kM,1>* z) const,
//   static chain_source(i) (rows >= kDenseRows of F are unit rows or zero),
//   static group_of(channel).
// Jacobians F = df/dx and H = dh/dx: from the model's hand-written ones when
// it has them (kAnalyticJacobian = true and
//   f_jacobian(x, u, &xdot, &F): f and the rows 0..kDenseRows-1 of F,
//   h_jacobian(x, u, &z, &H): h and H;
// the propagation then gets f and F from one call, the update h and H from
// another, F at the update being formed only when the gate inflates), else
// (or with Config::analytic_jacobian false) from one forward-mode AutoDiff
// pass over evaluate<AutoDiffScalar>.
// No heap allocation in predict/update (fixed-size Eigen types only).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
// The AVX2 kernels (GCC/Clang on x86-64): compiled for AVX2 by a function
// attribute and chosen at run time (no -march flag; the build runs on any
// x86-64), without FMA so that they do the SSE2 kernels' operations.
#if defined(__SSE2__) && defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define GRIPLAB_EKBF_AVX2 1
#include <immintrin.h>
#define GRIPLAB_TARGET_AVX2 __attribute__((target("avx2")))
#else
#define GRIPLAB_EKBF_AVX2 0
#endif

#include "estimation/estimator_params.hpp"

namespace griplab {

// Model::kAnalyticJacobian, false when the model does not declare it.
template <class Model, class = void>
struct HasAnalyticJacobian : std::false_type {};
template <class Model>
struct HasAnalyticJacobian<Model, std::enable_if_t<Model::kAnalyticJacobian>> : std::true_type {};

template <class Model>
class Ekbf {
 public:
  static constexpr int N = Model::kN;
  static constexpr int M = Model::kM;
  static constexpr int G = Model::kGroups;
  using Input = typename Model::Input;
  using StateVec = Eigen::Matrix<double, N, 1>;
  using StateMat = Eigen::Matrix<double, N, N>;
  using MeasVec = Eigen::Matrix<double, M, 1>;
  using MeasMat = Eigen::Matrix<double, M, M>;
  using MeasJac = Eigen::Matrix<double, M, N>;
  using GainMat = Eigen::Matrix<double, N, M>;

  struct Config {
    FilterForm form = FilterForm::kKalmanBucy;
    double max_substep = 0.002;   // s
    StateVec q = StateVec::Zero();  // diagonal of Q (spectral densities)
    MeasVec r = MeasVec::Ones();    // diagonal of R (variances)
    bool gating = true;
    double gate_probability = 0.9999;
    double max_reject_time = 0.05;  // s
    double reject_inflation = 1.0;
    // Per channel group: down-weight (and inflate) when over the gate (true),
    // or only flag it and fuse it at its nominal weight (false).
    std::array<bool, G> downweight = all_true();
    // The model's analytic Jacobians when it has them; false: AutoDiff.
    bool analytic_jacobian = true;
    // The AVX2 kernels of the vector combinations when the processor has
    // AVX2 (checked at run time); false: the SSE2 ones. Both do the same
    // floating-point operations in the same order (no FMA): bitwise the
    // same results either way.
    bool avx2 = true;
  };
  static constexpr bool kModelHasAnalyticJacobian = HasAnalyticJacobian<Model>::value;
  // The largest covariance inflation factor (times reject_inflation) applied
  // at once to a group persistently over the gate.
  static constexpr double kMaxInflation = 100.0;

  // What the last update did.
  struct UpdateInfo {
    std::uint32_t used = 0;      // channels fused (bit c)
    std::uint32_t rejected = 0;  // channels over the gate (fused down-weighted)
    double nis = 0.0;            // nu' S^-1 nu over the fused channels
    int dof = 0;                 // number of fused channels
    MeasVec innovation = MeasVec::Zero();  // z - h(x^-), 0 where not valid
    MeasVec innovation_var = MeasVec::Zero();  // diag(S)
  };

  static constexpr std::array<bool, G> all_true() {
    std::array<bool, G> a{};
    for (auto& b : a) b = true;
    return a;
  }

  Ekbf(const Model& model, const Config& config) : model_(model), c_(config), avx2_(config.avx2 && cpu_has_avx2()) {
    for (int k = 1; k <= M && k <= 10; ++k) gate_[k] = chi_square_quantile(k, c_.gate_probability);
    chain_rows(&F_);  // the analytic path writes only the dense rows of F_
  }

  void reset(double t, const StateVec& x0, const StateMat& P0) {
    t_ = t;
    x_ = x0;
    P_ = P0;
    p_symmetric_ = false;  // not known to be exactly symmetric until symmetrised
    reject_since_.fill(-1.0);
    reject_last_.fill(-1.0);
    inflate_since_.fill(-1.0);
    rejections_.fill(0);
  }

  // Propagates state and covariance to time t with the input held.
  void predict(double t, const Input& u) {
    const double span = t - t_;
    if (!(span > 0.0)) return;
    const int n = static_cast<int>(std::ceil(span / c_.max_substep - 1e-9));
    const double h = span / n;
    for (int i = 0; i < n; ++i) substep(h, u);
    t_ = t;
  }

  // Fuses measurement z; bit c of `valid` says channel c carries a sample.
  const UpdateInfo& update(const MeasVec& z, std::uint32_t valid, const Input& u) {
    return update(z, valid, u, c_.r);
  }
  // The same with this sample's measurement variances r (diagonal of R), for
  // channels whose accuracy depends on the operating point.
  const UpdateInfo& update(const MeasVec& z, std::uint32_t valid, const Input& u, const MeasVec& r) {
    r_ = r;
    MeasVec zp;
    measurement_jacobian(u, &zp);
    UpdateInfo& info = info_;
    info = UpdateInfo{};
    for (int c = 0; c < M; ++c)
      if (valid & (1u << c)) info.innovation(c) = z(c) - zp(c);

    // Gate per group on its marginal innovation covariance (channels of a
    // group are contiguous, so S_gg is a diagonal block of the compact S).
    std::uint32_t use = valid;
    compact(use, info.innovation);
    for (int i = 0; i < m_; ++i) info.innovation_var(idx_[i]) = S_(i, i);
    if (c_.gating) {
      // A group without a sample for longer than max_reject_time no longer
      // counts as over the gate (its disagreement is not persistent).
      for (int g = 0; g < G; ++g)
        if (reject_since_[g] >= 0.0 && t_ - reject_last_[g] > c_.max_reject_time) reject_since_[g] = inflate_since_[g] = -1.0;
      // A group over the gate for max_reject_time: the filter, not the
      // sensor, is wrong: inflate what predicts it, then gate again.
      bool inflated = false;
      group_nis();
      for_each_group([&](int g, int i, int n, double nis_g) {
        if (nis_g > gate_[n]) {
          if (reject_since_[g] < 0.0) reject_since_[g] = t_;
          if (inflate_since_[g] < 0.0) inflate_since_[g] = t_;
          reject_last_[g] = t_;
          // Inflate once per max_reject_time of disagreement, then restart
          // this clock (not the health clock reject_since_), and by at most
          // kMaxInflation: inflating on every sample of a long outlier
          // compounds the factor, and one factor NIS / gate of a gross
          // outlier (10^4 for 50 m/s^2 on ax) makes P so ill-conditioned
          // that it loses its positive diagonal; P ran to Inf and the state
          // to NaN (an ax outlier of >= 20 m/s^2 for 0.12 s did). A filter
          // that is really wrong still catches up: its variances grow by up
          // to kMaxInflation per max_reject_time.
          if (c_.downweight[g] && t_ - inflate_since_[g] >= c_.max_reject_time) {
            std::uint32_t channels = 0;
            for (int k = 0; k < n; ++k) channels |= 1u << idx_[k + i];
            inflate_for(channels, c_.reject_inflation * std::min(nis_g / gate_[n], kMaxInflation), u);
            inflate_since_[g] = t_;
            inflated = true;
          }
        } else {
          reject_since_[g] = inflate_since_[g] = -1.0;
        }
      });
      if (inflated) {
        compact(use, info.innovation);
        group_nis();
      }
      // Down-weight a group over the gate: its S_gg is scaled by
      // lambda = NIS_g / gate (R_g += (lambda - 1) S_gg), so that its NIS
      // equals the gate. The update's influence is bounded (K nu shrinks as
      // 1 / |nu| for a gross error) but the filter keeps tracking when its
      // own prediction is what drifted.
      for_each_group([&](int g, int i, int n, double nis_g) {
        if (nis_g > gate_[n]) {
          if (c_.downweight[g]) S_.block(i, i, n, n) *= nis_g / gate_[n];
          for (int k = 0; k < n; ++k) info.rejected |= 1u << idx_[i + k];
          ++rejections_[g];
        }
      });
    }
    if (m_ == 0) return info;
    info.dof = m_;
    info.used = use;
    if (!fuse_ldl(&info.nis)) fuse_ldlt(&info.nis);
    return info;
  }

  // F = df/dx, H = dh/dx at (x, u) (any of the four may be null), as the
  // filter forms them: the model's analytic Jacobians or AutoDiff.
  void jacobians(const StateVec& x, const Input& u, StateMat* F, MeasJac* H, StateVec* f, MeasVec* z) const {
    if (!analytic()) return jacobians_autodiff(x, u, F, H, f, z);
    if constexpr (kModelHasAnalyticJacobian) {
      if (F || f) {
        StateVec fl;
        StateMat Fl;
        model_.f_jacobian(x, u, &fl, &Fl);
        if (F) {
          F->template topRows<Model::kDenseRows>() = Fl.template topRows<Model::kDenseRows>();
          chain_rows(F);
        }
        if (f) *f = fl;
      }
      if (H || z) {
        MeasVec zl;
        MeasJac Hl;
        model_.h_jacobian(x, u, &zl, &Hl);
        if (H) *H = Hl;
        if (z) *z = zl;
      }
    }
  }

  // The same by forward-mode AutoDiff of Model::evaluate (the reference).
  void jacobians_autodiff(const StateVec& x, const Input& u, StateMat* F, MeasJac* H, StateVec* f, MeasVec* z) const {
    // Only the states that f and h depend on (Model::kActive of them) carry a
    // derivative direction; F and H are zero in the other columns.
    constexpr int A = Model::kActive;
    using Deriv = Eigen::Matrix<double, A, 1>;
    using AD = Eigen::AutoDiffScalar<Deriv>;
    Eigen::Matrix<AD, N, 1> xa, fa;
    Eigen::Matrix<AD, M, 1> za;
    for (int i = 0; i < N; ++i) xa(i) = AD(x(i), Deriv::Zero());
    for (int j = 0; j < A; ++j) xa(Model::active_state(j)).derivatives()(j) = 1.0;
    model_.evaluate(xa, u, &fa, (H || z) ? &za : nullptr);  // h only when asked for
    if (F) {
      for (int i = 0; i < Model::kDenseRows; ++i) {
        F->row(i).setZero();
        for (int j = 0; j < A; ++j) (*F)(i, Model::active_state(j)) = fa(i).derivatives()(j);
      }
      chain_rows(F);
    }
    if (H)
      for (int c = 0; c < M; ++c) {
        H->row(c).setZero();
        for (int j = 0; j < A; ++j) (*H)(c, Model::active_state(j)) = za(c).derivatives()(j);
      }
    if (f)
      for (int i = 0; i < N; ++i) (*f)(i) = fa(i).value();
    if (z)
      for (int c = 0; c < M; ++c) (*z)(c) = za(c).value();
  }

  double time() const { return t_; }
  const StateVec& x() const { return x_; }
  const StateMat& P() const { return P_; }
  StateVec& mutable_x() { return x_; }
  StateMat& mutable_P() {
    p_symmetric_ = false;
    return P_;
  }
  const UpdateInfo& last_update() const { return info_; }
  // Takes another filter's time, covariance and gating history, and its state
  // shifted by dx (the model and configuration stay this filter's): a shadow
  // filter that differentiates one step of `o` by a finite difference starts
  // from it, so that the two differ only by dx and their inputs (same P, so
  // the same gains to first order, and the same gating clocks).
  void sync_from(const Ekbf& o, const StateVec& dx) {
    t_ = o.t_;
    x_ = o.x_ + dx;
    P_ = o.P_;
    p_symmetric_ = o.p_symmetric_;
    reject_since_ = o.reject_since_;
    reject_last_ = o.reject_last_;
    inflate_since_ = o.inflate_since_;
  }
  const Config& config() const { return c_; }
  // The AVX2 kernels are in use (Config::avx2 and the processor has AVX2).
  bool uses_avx2() const { return avx2_; }
  static bool cpu_has_avx2() {
#if GRIPLAB_EKBF_AVX2
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
#else
    return false;
#endif
  }
  const Model& model() const { return model_; }
  const std::array<long, G>& rejections() const { return rejections_; }
  // Some group has been over the gate for at least `span` (a persistent
  // disagreement: a fault, or a filter that lost track; not a single spike).
  // A group that has had no sample for longer than max_reject_time does not
  // count.
  bool rejecting_for(double span) const {
    for (int g = 0; g < G; ++g)
      if (reject_since_[g] >= 0.0 && t_ - reject_since_[g] >= span && t_ - reject_last_[g] <= c_.max_reject_time) return true;
    return false;
  }

 private:
  static constexpr int D = Model::kDenseRows;

  bool analytic() const {
    if constexpr (kModelHasAnalyticJacobian) return c_.analytic_jacobian;
    else return false;
  }
  // Rows kDenseRows.. of F: unit entries at the chain sources, else zero.
  static void chain_rows(StateMat* F) {
    for (int i = D; i < N; ++i) {
      F->row(i).setZero();
      const int src = Model::chain_source(i);
      if (src >= 0) (*F)(i, src) = 1.0;
    }
  }
  // H_ and h at (x_, u): the model's h_jacobian (F_ is then not formed:
  // inflate_for does when it needs it), or AutoDiff (with F_).
  void measurement_jacobian(const Input& u, MeasVec* z) {
    if constexpr (kModelHasAnalyticJacobian)
      if (c_.analytic_jacobian) {
        model_.h_jacobian(x_, u, z, &H_);
        f_current_ = false;
        return;
      }
    jacobians_autodiff(x_, u, &F_, &H_, nullptr, z);
    f_current_ = true;
  }
  // F_ and f at (x_, u): the model's f_jacobian (dense rows; the chain rows of
  // F_ are constant) or AutoDiff.
  void propagation_jacobian(const Input& u, StateVec* f) {
    if constexpr (kModelHasAnalyticJacobian)
      if (c_.analytic_jacobian) {
        model_.f_jacobian(x_, u, f, &F_);
        return;
      }
    jacobians_autodiff(x_, u, &F_, nullptr, f, nullptr);
  }
  // The nonzeros of the dense rows of F (row by row, columns ascending), so
  // that the four Riccati/Lyapunov products of a sub-step do not scan F.
  // (Not value-initialised: sparse_rows writes what is read.)
  struct SparseRows {
    std::array<int, D + 1> start;  // row r: entries start[r] .. start[r+1]-1
    std::array<int, D * N> col;
    std::array<double, D * N> val;
  };
  static void sparse_rows(const StateMat& F, SparseRows* S) {
    int n = 0;
    for (int r = 0; r < D; ++r) {
      S->start[r] = n;
      n += nonzeros<N>(F.data() + r, S->col.data() + n, S->val.data() + n);
    }
    S->start[D] = n;
  }
  // The nonzeros of the row of N entries at a, a + Stride, ..: their indices
  // (ascending) into idx and values into val; returns their count. For
  // N <= 64 through a bit mask of the row's nonzeros (with SSE2 two entries
  // per compare; NaN counts as nonzero, as for `a != 0.0`), else scanned.
  template <int Stride>
  static int nonzeros(const double* a, int* idx, double* val) {
    int n = 0;
    if constexpr (N <= 64) {
      std::uint64_t mask = 0;
      int k = 0;
#if defined(__SSE2__)
      const __m128d zero = _mm_setzero_pd();
      for (; k + 1 < N; k += 2) {
        const __m128d v = _mm_loadh_pd(_mm_load_sd(a + k * Stride), a + (k + 1) * Stride);
        mask |= static_cast<std::uint64_t>(_mm_movemask_pd(_mm_cmpneq_pd(v, zero))) << k;
      }
#endif
      for (; k < N; ++k) mask |= static_cast<std::uint64_t>(a[k * Stride] != 0.0) << k;
      for (; mask; mask &= mask - 1, ++n) {
        const int j = __builtin_ctzll(mask);
        idx[n] = j;
        val[n] = a[j * Stride];
      }
    } else {
      for (int k = 0; k < N; ++k) {
        const double v = a[k * Stride];
        if (v != 0.0) idx[n] = k, val[n++] = v;
      }
    }
    return n;
  }
  // Linear combinations of Len-vectors, the vector held in registers over
  // all the terms (SSE2 pairs in blocks of at most kCombPairs, the odd last
  // element in the last block): with init,
  //   out[r] = init[r] (+|-) c_0 src(0)[r] (+|-) c_1 src(1)[r] ...  (Sub: -)
  // in this order, else (init null, Sub false) c_0 src(0)[r] + c_1 src(1)[r] + ...
  // (terms >= 1). Each element gets the operations of the scalar loop
  // (a multiplication, then an addition or subtraction, terms ascending), so
  // the result is bitwise that of `out += c * src` term by term. out may be
  // init (each element is read before it is written) but no src.
  static constexpr int kCombPairs = 10;  // 10 accumulators, a splat and a temporary: 12 of 16 xmm registers
  template <int Len, bool Sub, class Src>
  static inline void comb(double* out, const double* init, const Src& src, const double* coef, int terms) {
    comb_block<0, Len, Sub>(out, init, src, coef, terms);
  }
  // Rows R0 .. Len-1 of comb, a block of at most kCombPairs pairs at a time.
  template <int R0, int Len, bool Sub, class Src>
  static inline void comb_block(double* out, const double* init, const Src& src, const double* coef, int terms) {
    constexpr int kLeft = Len - R0;
    if constexpr (kLeft > 0) {
      constexpr int kPairs = kLeft / 2 < kCombPairs ? kLeft / 2 : kCombPairs;
      constexpr bool kTail = kPairs == kLeft / 2 && kLeft % 2 == 1;  // the last, odd element in this block
#if defined(__SSE2__)
      __m128d acc[kPairs > 0 ? kPairs : 1];
#else
      double acc[2 * (kPairs > 0 ? kPairs : 1)];
#endif
      double tail = 0.0;
      int e = 0;
      if (init) {
#pragma GCC unroll 16
        for (int b = 0; b < kPairs; ++b) {
#if defined(__SSE2__)
          acc[b] = _mm_loadu_pd(init + R0 + 2 * b);
#else
          acc[2 * b] = init[R0 + 2 * b];
          acc[2 * b + 1] = init[R0 + 2 * b + 1];
#endif
        }
        if constexpr (kTail) tail = init[Len - 1];
      } else {
        const double* s = src(0) + R0;
        const double c = coef[0];
#if defined(__SSE2__)
        const __m128d cc = _mm_set1_pd(c);
#endif
#pragma GCC unroll 16
        for (int b = 0; b < kPairs; ++b) {
#if defined(__SSE2__)
          acc[b] = _mm_mul_pd(_mm_loadu_pd(s + 2 * b), cc);
#else
          acc[2 * b] = s[2 * b] * c;
          acc[2 * b + 1] = s[2 * b + 1] * c;
#endif
        }
        if constexpr (kTail) tail = s[kLeft - 1] * c;
        e = 1;
      }
      for (; e < terms; ++e) {
        const double* s = src(e) + R0;
        const double c = coef[e];
#if defined(__SSE2__)
        const __m128d cc = _mm_set1_pd(c);
#endif
#pragma GCC unroll 16
        for (int b = 0; b < kPairs; ++b) {
#if defined(__SSE2__)
          const __m128d t = _mm_mul_pd(_mm_loadu_pd(s + 2 * b), cc);
          acc[b] = Sub ? _mm_sub_pd(acc[b], t) : _mm_add_pd(acc[b], t);
#else
          acc[2 * b] = Sub ? acc[2 * b] - s[2 * b] * c : acc[2 * b] + s[2 * b] * c;
          acc[2 * b + 1] = Sub ? acc[2 * b + 1] - s[2 * b + 1] * c : acc[2 * b + 1] + s[2 * b + 1] * c;
#endif
        }
        if constexpr (kTail) tail = Sub ? tail - s[kLeft - 1] * c : tail + s[kLeft - 1] * c;
      }
#pragma GCC unroll 16
      for (int b = 0; b < kPairs; ++b) {
#if defined(__SSE2__)
        _mm_storeu_pd(out + R0 + 2 * b, acc[b]);
#else
        out[R0 + 2 * b] = acc[2 * b];
        out[R0 + 2 * b + 1] = acc[2 * b + 1];
#endif
      }
      if constexpr (kTail) out[Len - 1] = tail;
      comb_block<R0 + 2 * kPairs + (kTail ? 1 : 0), Len, Sub>(out, init, src, coef, terms);
    }
  }

#if GRIPLAB_EKBF_AVX2
  // comb with AVX2 (no FMA): the vector in blocks of at most kCombQuads
  // 4-vectors, the last block's remaining 2 and 1 elements as a pair and a
  // single; each element gets the same multiplication and addition or
  // subtraction, terms ascending, as in comb (bitwise the same result). The
  // source operands are memory operands of vmulpd (no separate loads).
  static constexpr int kCombQuads = 10;  // 10 accumulators, a broadcast and a temporary: 12 of 16 ymm registers
  template <int Len, bool Sub, class Src>
  GRIPLAB_TARGET_AVX2 static inline void comb_avx2(double* out, const double* init, const Src& src, const double* coef, int terms) {
    comb_block_avx2<0, Len, Sub>(out, init, src, coef, terms);
  }
  template <int R0, int Len, bool Sub, class Src>
  GRIPLAB_TARGET_AVX2 static inline void comb_block_avx2(double* out, const double* init, const Src& src, const double* coef, int terms) {
    constexpr int kLeft = Len - R0;
    if constexpr (kLeft > 0) {
      constexpr int kQuads = kLeft / 4 < kCombQuads ? kLeft / 4 : kCombQuads;
      constexpr bool kEnd = kQuads == kLeft / 4;            // this block ends the vector
      constexpr bool kPair = kEnd && kLeft % 4 >= 2;        // then a pair at R0 + 4 kQuads
      constexpr bool kOne = kEnd && kLeft % 2 == 1;         // and the last element
      constexpr int P0 = R0 + 4 * kQuads;
      __m256d acc[kQuads > 0 ? kQuads : 1];
      __m128d pair = _mm_setzero_pd();
      double one = 0.0;
      int e = 0;
      if (init) {
#pragma GCC unroll 16
        for (int b = 0; b < kQuads; ++b) acc[b] = _mm256_loadu_pd(init + R0 + 4 * b);
        if constexpr (kPair) pair = _mm_loadu_pd(init + P0);
        if constexpr (kOne) one = init[Len - 1];
      } else {
        const double* s = src(0);
        const __m256d cc = _mm256_set1_pd(coef[0]);
#pragma GCC unroll 16
        for (int b = 0; b < kQuads; ++b) acc[b] = _mm256_mul_pd(_mm256_loadu_pd(s + R0 + 4 * b), cc);
        if constexpr (kPair) pair = _mm_mul_pd(_mm_loadu_pd(s + P0), _mm256_castpd256_pd128(cc));
        if constexpr (kOne) one = s[Len - 1] * coef[0];
        e = 1;
      }
      for (; e < terms; ++e) {
        const double* s = src(e);
        const double c = coef[e];
        const __m256d cc = _mm256_set1_pd(c);
#pragma GCC unroll 16
        for (int b = 0; b < kQuads; ++b) {
          const __m256d t = _mm256_mul_pd(_mm256_loadu_pd(s + R0 + 4 * b), cc);
          acc[b] = Sub ? _mm256_sub_pd(acc[b], t) : _mm256_add_pd(acc[b], t);
        }
        if constexpr (kPair) {
          const __m128d t = _mm_mul_pd(_mm_loadu_pd(s + P0), _mm256_castpd256_pd128(cc));
          pair = Sub ? _mm_sub_pd(pair, t) : _mm_add_pd(pair, t);
        }
        if constexpr (kOne) one = Sub ? one - s[Len - 1] * c : one + s[Len - 1] * c;
      }
#pragma GCC unroll 16
      for (int b = 0; b < kQuads; ++b) _mm256_storeu_pd(out + R0 + 4 * b, acc[b]);
      if constexpr (kPair) _mm_storeu_pd(out + P0, pair);
      if constexpr (kOne) out[Len - 1] = one;
      comb_block_avx2<kEnd ? Len : P0, Len, Sub>(out, init, src, coef, terms);
    }
  }
#endif
  // comb with the AVX2 kernel when the filter uses it (a call per
  // combination), else the SSE2 one.
  template <int Len, bool Sub, class Src>
  inline void comb_any(double* out, const double* init, const Src& src, const double* coef, int terms) const {
#if GRIPLAB_EKBF_AVX2
    if (avx2_) return comb_avx2<Len, Sub>(out, init, src, coef, terms);
#endif
    comb<Len, Sub>(out, init, src, coef, terms);
  }

  // Y = X F' for the structured F: column r < kDenseRows is the combination
  // of X's columns at row r's nonzeros (ascending), a chain column a copy.
  // (The AVX2 forms: the same loops with the AVX2 kernel, compiled for AVX2.)
  static void mul_xft(const SparseRows& F, const StateMat& X, StateMat* Y) { mul_xft_t<false>(F, X, Y); }
#if GRIPLAB_EKBF_AVX2
  GRIPLAB_TARGET_AVX2 static void mul_xft_avx2(const SparseRows& F, const StateMat& X, StateMat* Y) { mul_xft_t<true>(F, X, Y); }
#endif
  void mul_xft_any(const SparseRows& F, const StateMat& X, StateMat* Y) const {
#if GRIPLAB_EKBF_AVX2
    if (avx2_) return mul_xft_avx2(F, X, Y);
#endif
    mul_xft(F, X, Y);
  }
  // comb or (Avx) comb_avx2.
  template <bool Avx, int Len, bool Sub, class Src>
  __attribute__((always_inline)) static inline void comb_isa(double* out, const double* init, const Src& src, const double* coef, int terms) {
#if GRIPLAB_EKBF_AVX2
    if constexpr (Avx) return comb_avx2<Len, Sub>(out, init, src, coef, terms);
#endif
    comb<Len, Sub>(out, init, src, coef, terms);
  }
  // The dense columns r < D of Y = X F' (F's rows r: sparse combinations of X's columns).
  template <bool Avx>
  __attribute__((always_inline)) static inline void xft_dense_rows(const SparseRows& F, const StateMat& X, StateMat* Y) {
    const double* x = X.data();
    for (int r = 0; r < D; ++r) {
      const int e0 = F.start[r], e1 = F.start[r + 1];
      if (e0 == e1) {
        Y->col(r).setZero();
        continue;
      }
      const int* col = F.col.data() + e0;
      comb_isa<Avx, N, false>(Y->col(r).data(), nullptr, [x, col](int e) { return x + N * col[e]; }, F.val.data() + e0, e1 - e0);
    }
  }
  template <bool Avx>
  __attribute__((always_inline)) static inline void mul_xft_t(const SparseRows& F, const StateMat& X, StateMat* Y) {
    xft_dense_rows<Avx>(F, X, Y);
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      if (src >= 0) Y->col(i) = X.col(src);
      else Y->col(i).setZero();
    }
  }
  // A matrix given by the pointers to its columns (column j: N entries).
  using Cols = std::array<const double*, N>;
  // Y = X F' as its columns: the dense ones formed in *Y (as mul_xft), a
  // chain column X's column at its source, or zero (no copies).
  static Cols mul_xft_cols(const SparseRows& F, const StateMat& X, StateMat* Y) { return mul_xft_cols_t<false>(F, X, Y); }
#if GRIPLAB_EKBF_AVX2
  GRIPLAB_TARGET_AVX2 static Cols mul_xft_cols_avx2(const SparseRows& F, const StateMat& X, StateMat* Y) {
    return mul_xft_cols_t<true>(F, X, Y);
  }
#endif
  Cols mul_xft_cols_any(const SparseRows& F, const StateMat& X, StateMat* Y) const {
#if GRIPLAB_EKBF_AVX2
    if (avx2_) return mul_xft_cols_avx2(F, X, Y);
#endif
    return mul_xft_cols(F, X, Y);
  }
  template <bool Avx>
  __attribute__((always_inline)) static inline Cols mul_xft_cols_t(const SparseRows& F, const StateMat& X, StateMat* Y) {
    const double* x = X.data();
    Cols c;
    xft_dense_rows<Avx>(F, X, Y);
    for (int r = 0; r < D; ++r) c[r] = Y->col(r).data();
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      c[i] = src >= 0 ? x + N * src : kZero.data();
    }
    return c;
  }
  // Lanes of the symmetric passes: one double, or an SSE2 pair (baseline
  // x86-64; the vector extension's + and * on __m128d are addpd / mulpd).
  struct Lane1 {
    using V = double;
    static V load(const double* p) { return *p; }
    static V splat(double c) { return c; }
  };
#if defined(__SSE2__)
  struct Lane2 {
    using V = __m128d;
    static V load(const double* p) { return _mm_loadu_pd(p); }
    static V splat(double c) { return _mm_set1_pd(c); }
  };
#endif

  // For every element of the lower triangle (i >= j) with v = Y(i, j) + Y(j, i):
  // out(i, j) = out(j, i) = fn(lane, v, i + N j), fn computing from v (and
  // from matrices it reads at that column-major offset, lower triangle) the
  // element, with the lane's type (Lane1: doubles; Lane2: pairs of rows).
  // Each element is computed once and stored twice: out is exactly
  // symmetric, and the operations per element are those of the scalar loop
  // whichever lanes compute it (bitwise the same results). With SSE2 in
  // 2 x 2 blocks (two column pairs; the transposed block by unpacking).
  // out may be Y or a matrix fn reads (each block is read before it is
  // written; a matrix fn reads must be exactly symmetric).
  static Cols columns(const StateMat& Y) {
    Cols c;
    for (int j = 0; j < N; ++j) c[j] = Y.data() + N * j;
    return c;
  }
  template <class Fn>
  static void sym_pass(const StateMat& Y, StateMat* out, Fn&& fn) {
    sym_pass(columns(Y), out, fn);
  }
  template <class Fn>
  static void sym_pass(const Cols& y, StateMat* out, Fn&& fn) {
    double* o = out->data();
    int j0 = 0;
#if defined(__SSE2__)
    constexpr int E = N & ~1;  // rows / columns in 2 x 2 blocks
    for (int j = 0; j < E; j += 2)
      for (int i = j; i < E; i += 2) {
        const int o0 = i + N * j, o1 = o0 + N;  // (i, j), (i, j + 1)
        const int t0 = j + N * i, t1 = t0 + N;  // (j, i), (j, i + 1)
        const __m128d b0 = _mm_loadu_pd(y[i] + j), b1 = _mm_loadu_pd(y[i + 1] + j);
        const __m128d v0 = _mm_add_pd(_mm_loadu_pd(y[j] + i), _mm_unpacklo_pd(b0, b1));
        const __m128d v1 = _mm_add_pd(_mm_loadu_pd(y[j + 1] + i), _mm_unpackhi_pd(b0, b1));
        const __m128d s0 = fn(Lane2{}, v0, o0), s1 = fn(Lane2{}, v1, o1);
        _mm_storeu_pd(o + o0, s0);
        _mm_storeu_pd(o + o1, s1);
        _mm_storeu_pd(o + t0, _mm_unpacklo_pd(s0, s1));
        _mm_storeu_pd(o + t1, _mm_unpackhi_pd(s0, s1));
      }
    j0 = E;
#endif
    for (int j = 0; j < N; ++j)
      for (int i = std::max(j, j0); i < N; ++i) {
        const double v = y[j][i] + y[i][j];
        const double s = fn(Lane1{}, v, i + N * j);
        o[i + N * j] = s;
        o[j + N * i] = s;
      }
  }
#if GRIPLAB_EKBF_AVX2
  // sym_pass with AVX2 in 4 x 4 blocks (the transposed block by unpacking
  // and lane permutes), the rows from N rounded down to a multiple of 4 by
  // `fn` one element at a time; `op` computes four rows of a column at once
  // with the operations `fn` does for each element (op.quad(v, off), the
  // element at off and the three below it). A diagonal block is symmetric
  // (its inputs are), so it is stored once.
  template <class Op, class Fn>
  GRIPLAB_TARGET_AVX2 static void sym_pass_avx2(const Cols& y, StateMat* out, const Op& op, Fn&& fn) {
    double* o = out->data();
    constexpr int E = N & ~3;
    for (int j = 0; j < E; j += 4)
      for (int i = j; i < E; i += 4) {
        __m256d v[4], s[4];
        {
          const __m256d b0 = _mm256_loadu_pd(y[i] + j), b1 = _mm256_loadu_pd(y[i + 1] + j);
          const __m256d b2 = _mm256_loadu_pd(y[i + 2] + j), b3 = _mm256_loadu_pd(y[i + 3] + j);
          const __m256d t0 = _mm256_unpacklo_pd(b0, b1), t1 = _mm256_unpackhi_pd(b0, b1);
          const __m256d t2 = _mm256_unpacklo_pd(b2, b3), t3 = _mm256_unpackhi_pd(b2, b3);
          v[0] = _mm256_add_pd(_mm256_loadu_pd(y[j] + i), _mm256_permute2f128_pd(t0, t2, 0x20));
          v[1] = _mm256_add_pd(_mm256_loadu_pd(y[j + 1] + i), _mm256_permute2f128_pd(t1, t3, 0x20));
          v[2] = _mm256_add_pd(_mm256_loadu_pd(y[j + 2] + i), _mm256_permute2f128_pd(t0, t2, 0x31));
          v[3] = _mm256_add_pd(_mm256_loadu_pd(y[j + 3] + i), _mm256_permute2f128_pd(t1, t3, 0x31));
        }
        for (int k = 0; k < 4; ++k) s[k] = op.quad(v[k], i + N * (j + k));
        for (int k = 0; k < 4; ++k) _mm256_storeu_pd(o + i + N * (j + k), s[k]);
        if (i != j) {
          const __m256d t0 = _mm256_unpacklo_pd(s[0], s[1]), t1 = _mm256_unpackhi_pd(s[0], s[1]);
          const __m256d t2 = _mm256_unpacklo_pd(s[2], s[3]), t3 = _mm256_unpackhi_pd(s[2], s[3]);
          _mm256_storeu_pd(o + j + N * i, _mm256_permute2f128_pd(t0, t2, 0x20));
          _mm256_storeu_pd(o + j + N * (i + 1), _mm256_permute2f128_pd(t1, t3, 0x20));
          _mm256_storeu_pd(o + j + N * (i + 2), _mm256_permute2f128_pd(t0, t2, 0x31));
          _mm256_storeu_pd(o + j + N * (i + 3), _mm256_permute2f128_pd(t1, t3, 0x31));
        }
      }
    for (int j = 0; j < N; ++j)
      for (int i = std::max(j, E); i < N; ++i) {
        const double v = y[j][i] + y[i][j];
        const double s = fn(Lane1{}, v, i + N * j);
        o[i + N * j] = s;
        o[j + N * i] = s;
      }
  }
#endif
  // The four-row forms of the symmetric passes' element functions for
  // sym_pass_avx2 (the same operations in the same order as the lambdas at
  // their call sites).
  struct SymSum4 {  // v
#if GRIPLAB_EKBF_AVX2
    GRIPLAB_TARGET_AVX2 __m256d quad(__m256d v, int) const { return v; }
#endif
  };
  struct SymHalf4 {  // 0.5 v
#if GRIPLAB_EKBF_AVX2
    GRIPLAB_TARGET_AVX2 __m256d quad(__m256d v, int) const { return _mm256_mul_pd(_mm256_set1_pd(0.5), v); }
#endif
  };
  struct SymNest4 {  // d1 + c v
    const double* d1;
    double c;
#if GRIPLAB_EKBF_AVX2
    GRIPLAB_TARGET_AVX2 __m256d quad(__m256d v, int off) const {
      return _mm256_add_pd(_mm256_loadu_pd(d1 + off), _mm256_mul_pd(_mm256_set1_pd(c), v));
    }
#endif
  };
  struct SymStep4 {  // p + h (d1 + half_h v)
    const double* p;
    const double* d1;
    double h, half_h;
#if GRIPLAB_EKBF_AVX2
    GRIPLAB_TARGET_AVX2 __m256d quad(__m256d v, int off) const {
      const __m256d inner = _mm256_add_pd(_mm256_loadu_pd(d1 + off), _mm256_mul_pd(_mm256_set1_pd(half_h), v));
      return _mm256_add_pd(_mm256_loadu_pd(p + off), _mm256_mul_pd(_mm256_set1_pd(h), inner));
    }
#endif
  };
  // sym_pass with the AVX2 form when the filter uses it.
  template <class Op, class Fn>
  void sym_pass_any(const Cols& y, StateMat* out, const Op& op, Fn&& fn) const {
#if GRIPLAB_EKBF_AVX2
    if (avx2_) return sym_pass_avx2(y, out, op, fn);
#endif
    (void)op;
    sym_pass(y, out, fn);
  }
#if defined(__SSE2__)
  // The 2 x 2 block of column-major src at rows i, i+1 and columns j, j+1,
  // transposed into dst at rows j, j+1 and columns i, i+1 (dst may be src
  // when the blocks do not overlap).
  static void transpose_block(const double* src, double* dst, int i, int j) {
    const __m128d a0 = _mm_loadu_pd(src + i + N * j), a1 = _mm_loadu_pd(src + i + N * (j + 1));
    _mm_storeu_pd(dst + j + N * i, _mm_unpacklo_pd(a0, a1));
    _mm_storeu_pd(dst + j + N * (i + 1), _mm_unpackhi_pd(a0, a1));
  }
#endif
  // P(j, i) = P(i, j) for i > j (the lower triangle mirrored).
  static void mirror_lower(StateMat* P) {
    double* p = P->data();
    int j0 = 0;
#if defined(__SSE2__)
    constexpr int E = N & ~1;
    for (int j = 0; j < E; j += 2) {
      p[j + N * (j + 1)] = p[j + 1 + N * j];
      for (int i = j + 2; i < E; i += 2) transpose_block(p, p, i, j);
    }
    j0 = E;
#endif
    for (int j = 0; j < N; ++j)
      for (int i = std::max(j + 1, j0); i < N; ++i) p[j + N * i] = p[i + N * j];
  }
  // out = A' (out not A), in 2 x 2 blocks with SSE2.
  static void transpose(const StateMat& A, StateMat* out) {
    const double* a = A.data();
    double* o = out->data();
    int j0 = 0;
#if defined(__SSE2__)
    constexpr int E = N & ~1;
    for (int j = 0; j < E; j += 2)
      for (int i = 0; i < E; i += 2) transpose_block(a, o, i, j);
    j0 = E;
#endif
    for (int j = 0; j < N; ++j)
      for (int i = j < j0 ? j0 : 0; i < N; ++i) o[j + N * i] = a[i + N * j];
  }

#if GRIPLAB_EKBF_AVX2
  // The columns of Y = X F' from X given by its columns (as mul_xft_cols:
  // the dense ones formed in *Y, a chain column X's column at its source).
  GRIPLAB_TARGET_AVX2 static Cols mul_xft_cols_of_avx2(const SparseRows& F, const Cols& x, StateMat* Y) {
    Cols c;
    for (int r = 0; r < D; ++r) {
      const int e0 = F.start[r], e1 = F.start[r + 1];
      double* y = Y->col(r).data();
      c[r] = y;
      if (e0 == e1) {
        Y->col(r).setZero();
        continue;
      }
      const int* col = F.col.data() + e0;
      comb_avx2<N, false>(y, nullptr, [&x, col](int e) { return x[col[e]]; }, F.val.data() + e0, e1 - e0);
    }
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      c[i] = src >= 0 ? x[src] : kZero.data();
    }
    return c;
  }
  // The 4 x 4 block given by its columns b[0..3] (4 rows each), transposed:
  // t[k] is row k of the block.
  GRIPLAB_TARGET_AVX2 static inline void transpose4(const __m256d* b, __m256d* t) {
    const __m256d t0 = _mm256_unpacklo_pd(b[0], b[1]), t1 = _mm256_unpackhi_pd(b[0], b[1]);
    const __m256d t2 = _mm256_unpacklo_pd(b[2], b[3]), t3 = _mm256_unpackhi_pd(b[2], b[3]);
    t[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
    t[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
    t[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
    t[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
  }
  // The terms of the continuous-discrete step's last pass (cd_covariance_avx2).
  struct CdTerms {
    const double* zt;
    const double* const* u2;
    const double* const* v2;
    const double* const* uq;
    const double* q;
    __m256d h, h2, c3;  // h, h^2/2 (the V and the Q_d terms share it), h^3/3
  };
  // The A block of cd_covariance_avx2 at rows i.., columns j.. (a[k]:
  // column j + k), with s[k] the block of Zq + Zq' there.
  GRIPLAB_TARGET_AVX2 static inline void cd_a_block(const CdTerms& t, int i, int j, const __m256d* s, __m256d* a) {
    for (int k = 0; k < 4; ++k)
      a[k] = _mm256_add_pd(_mm256_add_pd(_mm256_loadu_pd(t.zt + i + N * (j + k)), _mm256_mul_pd(t.h, _mm256_loadu_pd(t.u2[j + k] + i))),
                           _mm256_mul_pd(t.h2, _mm256_loadu_pd(t.v2[j + k] + i)));
    if (i == j) {  // + h q_i on the diagonal only
      const __m256d hq = _mm256_mul_pd(t.h, _mm256_loadu_pd(t.q + i));
      a[0] = _mm256_blend_pd(a[0], _mm256_add_pd(a[0], hq), 1);
      a[1] = _mm256_blend_pd(a[1], _mm256_add_pd(a[1], hq), 2);
      a[2] = _mm256_blend_pd(a[2], _mm256_add_pd(a[2], hq), 4);
      a[3] = _mm256_blend_pd(a[3], _mm256_add_pd(a[3], hq), 8);
    }
    for (int k = 0; k < 4; ++k) {
      a[k] = _mm256_add_pd(a[k], _mm256_mul_pd(t.h2, s[k]));
      a[k] = _mm256_add_pd(a[k], _mm256_mul_pd(t.c3, _mm256_loadu_pd(t.uq[j + k] + i)));
    }
  }
  // The continuous-discrete covariance step with AVX2, fused: the same
  // floating-point operations, per element and in the same order, as the
  // Eigen expressions of the SSE2 form in substep (bitwise its results):
  //   U = P F', V = U F' (columns, no chain copies),
  //   Zt = (P + h U + h^2/2 V)' in one pass (4 x 4 blocks transposed on
  //   the way; P exactly symmetric),
  //   U2 = Zt F', V2 = U2 F', Zq = F Q (Q diagonal), Uq = Zq F',
  //   then one pass over the lower triangle's blocks forming, for (i, j) and
  //   (j, i), A = Zt + h U2 + h^2/2 V2 (+ h q_i on the diagonal)
  //   + h^2/2 (Zq + Zq') + h^3/3 Uq and P = (A + A') / 2, stored twice.
  GRIPLAB_TARGET_AVX2 void cd_covariance_avx2(const SparseRows& Fs, double h) {
    constexpr int E = N & ~3;
    const double h2 = 0.5 * h * h;
    const double c3 = h * h * h / 3.0;
    StateMat Ub, Vb, Zt, Zq, Uqb;
    const double* p = P_.data();
    const Cols u = mul_xft_cols_t<true>(Fs, P_, &Ub);
    const Cols v = mul_xft_cols_of_avx2(Fs, u, &Vb);
    // Zt(c, r) = Z(r, c) = (P(r, c) + h U(r, c)) + h2 V(r, c).
    double* zt = Zt.data();
    {
      const __m256d hv = _mm256_set1_pd(h), h2v = _mm256_set1_pd(h2);
      for (int c = 0; c < E; c += 4)
        for (int r = 0; r < E; r += 4) {
          __m256d z[4], t[4];
          for (int k = 0; k < 4; ++k)
            z[k] = _mm256_add_pd(_mm256_add_pd(_mm256_loadu_pd(p + r + N * (c + k)), _mm256_mul_pd(hv, _mm256_loadu_pd(u[c + k] + r))),
                                 _mm256_mul_pd(h2v, _mm256_loadu_pd(v[c + k] + r)));
          transpose4(z, t);
          for (int k = 0; k < 4; ++k) _mm256_storeu_pd(zt + c + N * (r + k), t[k]);
        }
      for (int c = 0; c < N; ++c)
        for (int r = c < E ? E : 0; r < N; ++r) zt[c + N * r] = (p[r + N * c] + h * u[c][r]) + h2 * v[c][r];
    }
    const Cols zc = columns(Zt);
    const Cols u2 = mul_xft_cols_of_avx2(Fs, zc, &Ub);
    const Cols v2 = mul_xft_cols_of_avx2(Fs, u2, &Vb);
    // Zq = F Q: column k of F times q_k.
    const double* f = F_.data();
    const double* q = c_.q.data();
    double* zq = Zq.data();
    for (int k = 0; k < N; ++k) {
      const __m256d qk = _mm256_set1_pd(q[k]);
      int i = 0;
      for (; i < E; i += 4) _mm256_storeu_pd(zq + i + N * k, _mm256_mul_pd(_mm256_loadu_pd(f + i + N * k), qk));
      for (; i < N; ++i) zq[i + N * k] = f[i + N * k] * q[k];
    }
    const Cols uq = mul_xft_cols_of_avx2(Fs, columns(Zq), &Uqb);
    // A(i, j), one element.
    auto a_at = [&](int i, int j) {
      double a = (zt[i + N * j] + h * u2[j][i]) + h2 * v2[j][i];
      if (i == j) a = a + h * q[i];
      a = a + h2 * (zq[i + N * j] + zq[j + N * i]);
      return a + c3 * uq[j][i];
    };
    double* o = P_.data();
    const __m256d hv = _mm256_set1_pd(h), h2v = _mm256_set1_pd(h2), c3v = _mm256_set1_pd(c3);
    const __m256d half = _mm256_set1_pd(0.5);
    const CdTerms ct{zt, u2.data(), v2.data(), uq.data(), q, hv, h2v, c3v};
    for (int j = 0; j < E; j += 4)
      for (int i = j; i < E; i += 4) {
        __m256d b[4], t[4], s[4], st[4], a[4], at[4], w[4];
        for (int k = 0; k < 4; ++k) b[k] = _mm256_loadu_pd(zq + j + N * (i + k));
        transpose4(b, t);  // Zq(j + k, i..)
        for (int k = 0; k < 4; ++k) s[k] = _mm256_add_pd(_mm256_loadu_pd(zq + i + N * (j + k)), t[k]);
        cd_a_block(ct, i, j, s, a);
        if (i == j) {
          transpose4(a, at);
        } else {
          transpose4(s, st);  // Zq + Zq' at rows j.., columns i..
          cd_a_block(ct, j, i, st, w);
          transpose4(w, at);
        }
        for (int k = 0; k < 4; ++k) a[k] = _mm256_mul_pd(half, _mm256_add_pd(a[k], at[k]));
        for (int k = 0; k < 4; ++k) _mm256_storeu_pd(o + i + N * (j + k), a[k]);
        if (i != j) {
          transpose4(a, t);
          for (int k = 0; k < 4; ++k) _mm256_storeu_pd(o + j + N * (i + k), t[k]);
        }
      }
    for (int j = 0; j < N; ++j)
      for (int i = std::max(j, E); i < N; ++i) {
        const double s = 0.5 * (a_at(i, j) + a_at(j, i));
        o[i + N * j] = s;
        o[j + N * i] = s;
      }
    p_symmetric_ = true;
  }
#endif

  // The continuous-discrete covariance step (the SSE2 form, Eigen
  // expressions over the full matrices).
  void cd_covariance(const SparseRows& Fs, double h) {
    const double h2 = 0.5 * h * h;
    StateMat U, V, Z;
    mul_xft_any(Fs, P_, &U);
    mul_xft_any(Fs, U, &V);
    Z = P_ + h * U + h2 * V;
    transpose(Z, &P_);
    mul_xft_any(Fs, P_, &U);
    mul_xft_any(Fs, U, &V);
    P_ = P_ + h * U + h2 * V;
    // Q_d = Q h + (F Q + Q F') h^2/2 + F Q F' h^3/3 (Van Loan, to O(h^3)),
    // F Q F' = (F Q) F' again over F's nonzeros.
    Z = F_ * c_.q.asDiagonal();
    mul_xft_any(Fs, Z, &U);
    P_.diagonal() += h * c_.q;
    P_ += (0.5 * h * h) * (Z + Z.transpose());
    P_ += (h * h * h / 3.0) * U;
    symmetrise();
  }

  void substep(double h, const Input& u) {
    StateVec k1, k2, k3, k4;
    propagation_jacobian(u, &k1);
    if (c_.form == FilterForm::kKalmanBucy) {
      // RK4 on dP/dt = L(P) = F P + P F' + Q with F, Q held over the step.
      // For this linear ODE RK4 is exactly the 4th-order Taylor polynomial
      // P + h D1 + h^2/2 L0(D1) + h^3/6 L0^2(D1) + h^4/24 L0^3(D1)
      // (D1 = L(P), L0(X) = F X + X F'), evaluated nested on the operator:
      //   A = D1 + h/4 L0(D1),  B = D1 + h/3 L0(A),  P += h (D1 + h/2 L0(B)),
      // each L0 one product Y = X F' over F's nonzeros and one symmetric pass
      // over the lower triangle that forms Y + Y' and the combination at
      // once (no separate Horner pass over four matrices). Every matrix is
      // exactly symmetric, so P stays exactly symmetric.
      if (!p_symmetric_) symmetrise();
      SparseRows Fs;
      sparse_rows(F_, &Fs);
      // (Y's chain columns are those of the product's X, so no pass writes
      // the matrix its product read: A, B, then P.)
      StateMat Y, D1, A, B;
      // (D1 = Y + Y': each element one addition, exactly symmetric.)
      sym_pass_any(mul_xft_cols_any(Fs, P_, &Y), &D1, SymSum4{}, [](auto, auto v, int) { return v; });
      D1.diagonal() += c_.q;
      const double* d1 = D1.data();
      auto nest = [d1](double c) {
        return [d1, c](auto lane, auto v, int off) {
          using L = decltype(lane);
          return L::load(d1 + off) + L::splat(c) * v;
        };
      };
      const double c_a = 0.25 * h, c_b = h / 3.0;
      sym_pass_any(mul_xft_cols_any(Fs, D1, &Y), &A, SymNest4{d1, c_a}, nest(c_a));
      sym_pass_any(mul_xft_cols_any(Fs, A, &Y), &B, SymNest4{d1, c_b}, nest(c_b));
      const Cols yb = mul_xft_cols_any(Fs, B, &Y);
      const double* p = P_.data();
      const double half_h = 0.5 * h;
      sym_pass_any(yb, &P_, SymStep4{p, d1, h, half_h}, [d1, p, h, half_h](auto lane, auto v, int off) {
        using L = decltype(lane);
        return L::load(p + off) + L::splat(h) * (L::load(d1 + off) + L::splat(half_h) * v);
      });
    } else {
      // Phi P Phi' with Phi = I + h F + h^2/2 F^2, by products X F' over F's
      // nonzeros only: Z = P Phi' = P + h U + h^2/2 U F' (U = P F'), then
      // Phi P Phi' = (Z' Phi')' with Z' Phi' = Z' + h V + h^2/2 V F' (V = Z' F').
      // (The same operations as Phi (Phi P)' formed row-wise, transposed.)
      // With AVX2 the whole step is cd_covariance_avx2 (three fused passes
      // instead of the Eigen expressions of cd_covariance; bitwise the same).
      if (!p_symmetric_) symmetrise();
      SparseRows Fs;
      sparse_rows(F_, &Fs);
#if GRIPLAB_EKBF_AVX2
      if (avx2_)
        cd_covariance_avx2(Fs, h);
      else
#endif
        cd_covariance(Fs, h);
    }
    StateVec xt;
    xt = x_ + 0.5 * h * k1;
    model_.evaluate(xt, u, &k2, static_cast<MeasVec*>(nullptr));
    xt = x_ + 0.5 * h * k2;
    model_.evaluate(xt, u, &k3, static_cast<MeasVec*>(nullptr));
    xt = x_ + h * k3;
    model_.evaluate(xt, u, &k4, static_cast<MeasVec*>(nullptr));
    x_ += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }

  // The fused channels in order: idx_, H (m x N), H P, S = H P H' + R, nu.
  void compact(std::uint32_t use, const MeasVec& innovation) {
    m_ = 0;
    for (int c = 0; c < M; ++c)
      if (use & (1u << c)) idx_[m_++] = c;
    nu_.resize(m_);
    for (int i = 0; i < m_; ++i) nu_(i) = innovation(idx_[i]);
    // H P row by row over the nonzeros of H (H P's row i is the combination
    // of P's columns k, as P H' was formed), then S = H (H P)' likewise.
    // (Each row from zero, the nonzeros ascending, as `row += a P.col(k)'`.)
    std::array<std::array<int, N>, M> nz;
    std::array<std::array<double, N>, M> hv;
    std::array<int, M> nnz;
    const double* p = P_.data();
    for (int i = 0; i < m_; ++i) {
      const int n = nonzeros<M>(H_.data() + idx_[i], nz[i].data(), hv[i].data());
      nnz[i] = n;
      double* t = &HP_(i, 0);
      if (n == 0) {
        HP_.row(i).setZero();
        continue;
      }
      const int* k = nz[i].data();
      comb_any<N, false>(t, kZero.data(), [p, k](int e) { return p + N * k[e]; }, hv[i].data(), n);
    }
    // S on its lower triangle, mirrored (exactly symmetric).
    S_.resize(m_, m_);
    for (int i = 0; i < m_; ++i) {
      const int* k = nz[i].data();
      const double* a = hv[i].data();
      for (int j = 0; j <= i; ++j) {
        const double* hp = &HP_(j, 0);
        double sij = 0.0;
        for (int e = 0; e < nnz[i]; ++e) sij += a[e] * hp[k[e]];
        S_(i, j) = sij;
        S_(j, i) = sij;
      }
      S_(i, i) += r_(idx_[i]);
    }
  }
  static constexpr std::array<double, N> kZero{};

  // P = (P + P') / 2 (the diagonal unchanged: 0.5 (2 a) = a exactly).
  void symmetrise() {
    sym_pass_any(columns(P_), &P_, SymHalf4{}, [](auto lane, auto v, int) {
      using L = decltype(lane);
      return L::splat(0.5) * v;
    });
    p_symmetric_ = true;
  }

  // Fuses the compact channels (S_, HP_, nu_) with S = L D L' (L unit lower
  // triangular, no pivoting): with W = L^-1 (H P) and v = L^-1 nu,
  // K nu = W' D^-1 v, the NIS is v' D^-1 v, and the Joseph form with the
  // optimal gain for this S (also a down-weighted one: R_eff = S - H P H'),
  // P - K (H P) - (H P)' K' + K S K', is P - W' D^-1 W.
  // False (nothing changed) if S is not numerically positive definite.
  bool fuse_ldl(double* nis) {
    const int m = m_;
    std::array<double, M> d{}, inv_d{}, ld{};
    for (int j = 0; j < m; ++j) {
      double dj = S_(j, j);
      for (int k = 0; k < j; ++k) {
        ld[k] = L_(j, k) * d[k];
        dj -= ld[k] * L_(j, k);
      }
      if (!(dj > 0.0) || !std::isfinite(dj)) return false;
      d[j] = dj;
      inv_d[j] = 1.0 / dj;
      for (int i = j + 1; i < m; ++i) {
        double a = S_(i, j);
        for (int k = 0; k < j; ++k) a -= L_(i, k) * ld[k];
        L_(i, j) = a / dj;
      }
    }
    // W = L^-1 (H P) row by row (row i: H P's row less L(i, k) W's row k,
    // k ascending), v = L^-1 nu, and x += sum_i (v_i / d_i) W's row i.
    Eigen::Matrix<double, M, 1> v;
    std::array<double, M> lrow{}, u{};
    double q = 0.0;
    double* w = W_.data();  // row-major: W(i, r) at i N + r
    auto wrow = [w](int k) { return w + N * k; };
    for (int i = 0; i < m; ++i) {
      double vi = nu_(i);
      for (int k = 0; k < i; ++k) {
        lrow[k] = L_(i, k);
        vi -= lrow[k] * v(k);
      }
      comb_any<N, true>(wrow(i), &HP_(i, 0), wrow, lrow.data(), i);
      v(i) = vi;
      u[i] = vi / d[i];
      q += vi * u[i];
    }
    comb_any<N, false>(x_.data(), x_.data(), wrow, u.data(), m);
    *nis = q;
    if (!p_symmetric_) symmetrise();
    // P -= W' D^-1 W on the lower triangle, then mirrored (P stays exactly
    // symmetric): column j gets, for i = 0..m-1 in this order,
    // W(i, r) c_ij subtracted in row r, with c_ij = W(i, j) / d_i (as
    // W(i, j) inv_d_i, formed once per column), for the rows r >= j rounded
    // down to even (the pair's element above the diagonal is overwritten by
    // the mirror), the column's rows held in registers over the m terms
    // (joseph_column). With N odd the last row is not formed column by
    // column: the last column is formed whole and mirrored into it.
#if GRIPLAB_EKBF_AVX2
    if (avx2_) joseph_avx2(w, inv_d.data(), m);
    else
#endif
      joseph(w, inv_d.data(), m);
    constexpr int R = N & ~1;
    if constexpr (R < N)
      for (int j = 0; j < N - 1; ++j) P_(N - 1, j) = P_(j, N - 1);
    mirror_lower(&P_);
    return true;
  }

  // The Joseph update's columns (SSE2 or AVX2 kernel).
  void joseph(const double* w, const double* inv_d, int m) { joseph_column<0, false>(w, inv_d, m); }
#if GRIPLAB_EKBF_AVX2
  GRIPLAB_TARGET_AVX2 void joseph_avx2(const double* w, const double* inv_d, int m) { joseph_column<0, true>(w, inv_d, m); }
#endif
  // Column J of the Joseph update P -= W' D^-1 W (fuse_ldl), then the next.
  template <int J, bool Avx>
  __attribute__((always_inline)) inline void joseph_column(const double* w, const double* inv_d, int m) {
    if constexpr (J < N) {
      constexpr int R = N & ~1;  // rows formed column by column (all but the last of an odd N)
      constexpr int r0 = (R < N && J == N - 1) ? 0 : (J & ~1);
      constexpr int end = J == N - 1 ? N : R;
      std::array<double, M> cj{};  // (zeroed: GCC cannot see that comb reads only the m set)
      for (int i = 0; i < m; ++i) cj[i] = w[i * N + J] * inv_d[i];
      double* pj = P_.col(J).data() + r0;
      comb_isa<Avx, end - r0, true>(pj, pj, [w](int i) { return w + i * N + r0; }, cj.data(), m);
      joseph_column<J + 1, Avx>(w, inv_d, m);
    }
  }

  // The general fusion (LDLT with pivoting; S semi-definite or worse):
  // K' = S^-1 (H P) and the expanded Joseph form
  //   P - K (H P) - (H P)' K' + K S K' = P + K G + (K G)',  G = S K'/2 - H P.
  void fuse_ldlt(double* nis) {
    const auto HP = HP_.topRows(m_);
    ldlt_.compute(S_);
    Kt_.noalias() = ldlt_.solve(HP);
    x_.noalias() += Kt_.transpose() * nu_;
    *nis = nu_.dot(ldlt_.solve(nu_));
    SKt_.noalias() = S_ * Kt_;
    const CRows Gm = 0.5 * SKt_ - HP;
    const Eigen::Matrix<double, N, Eigen::Dynamic, 0, N, M> K = Kt_.transpose();
    StateMat KG = StateMat::Zero();
    for (int j = 0; j < N; ++j) {
      auto col = KG.col(j);
      for (int i = 0; i < m_; ++i) col += Gm(i, j) * K.col(i);
    }
    P_ += KG + KG.transpose();
    symmetrise();
  }

  // The NIS nu_g' S_gg^-1 nu_g of each channel group among the fused channels.
  void group_nis() {
    groups_ = 0;
    for (int i = 0; i < m_;) {
      const int g = Model::group_of(idx_[i]);
      int n = 0;
      while (i + n < m_ && Model::group_of(idx_[i + n]) == g) ++n;
      double nis_g;
      if (n == 1) {
        // What the LDLT below gives for one channel (pseudo-inverse of a 0 pivot).
        const double s = S_(i, i), e = nu_(i);
        nis_g = std::abs(s) > std::numeric_limits<double>::min() ? e * (e / s) : 0.0;
      } else if (!ldl_nis(i, n, &nis_g)) {
        const auto Sg = S_.block(i, i, n, n);
        const auto ng = nu_.segment(i, n);
        nis_g = ng.dot(Sg.ldlt().solve(ng));
      }
      group_[groups_++] = {g, i, n, nis_g};
      i += n;
    }
  }

  // nu_g' S_gg^-1 nu_g for the block of n channels from compact index i0 by
  // S_gg = L D L' without pivoting (sum of v_k^2 / d_k, v = L^-1 nu_g);
  // false when a pivot is not positive (the caller then uses Eigen's LDLT).
  bool ldl_nis(int i0, int n, double* nis) const {
    if (n > M) return false;  // never (a group has at most M channels); tells the compiler so
    Eigen::Matrix<double, M, M> l;
    std::array<double, M> d{}, v{};
    double q = 0.0;
    for (int j = 0; j < n; ++j) {
      double dj = S_(i0 + j, i0 + j), vj = nu_(i0 + j);
      for (int k = 0; k < j; ++k) {
        dj -= l(j, k) * l(j, k) * d[k];
        vj -= l(j, k) * v[k];
      }
      if (!(dj > 0.0) || !std::isfinite(dj)) return false;
      d[j] = dj;
      v[j] = vj;
      q += vj * (vj / dj);
      for (int r = j + 1; r < n; ++r) {
        double a = S_(i0 + r, i0 + j);
        for (int k = 0; k < j; ++k) a -= l(r, k) * l(j, k) * d[k];
        l(r, j) = a / dj;
      }
    }
    *nis = q;
    return true;
  }

  // Calls fn(group, first compact index, channels, NIS of the group) for each
  // channel group among the fused channels (as of the last group_nis()).
  template <class Fn>
  void for_each_group(Fn&& fn) {
    for (int k = 0; k < groups_; ++k) fn(group_[k].g, group_[k].i, group_[k].n, group_[k].nis);
  }

  // Inflates P by `factor` in the rows and columns of the states that predict
  // the channels in `channels`: the states they measure (those carrying at
  // least 1 % of the channel's predicted innovation variance) and their
  // drivers in F, one level deep (omega_w <- Fx_w; two levels, into dFx_w,
  // let the rates run away in ABS cycling), by P <- D P D
  // with D = sqrt(factor) on those states and 1 elsewhere (positive
  // semi-definite, correlations kept). States that only integrate them (vx
  // from the forces) keep their variances.
  static constexpr int kInflateLevels = 1;
  void inflate_for(std::uint32_t channels, double factor, const Input& u) {
    if (!f_current_) {
      StateVec f;
      propagation_jacobian(u, &f);  // F at this update's x (x_ not yet updated)
      f_current_ = true;
    }
    std::array<bool, N> in{};
    for (int i = 0; i < m_; ++i) {
      const int c = idx_[i];
      if (channels & (1u << c))
        for (int k = 0; k < N; ++k) in[k] = in[k] || H_(c, k) * H_(c, k) * P_(k, k) >= 0.01 * S_(i, i);
    }
    for (int level = 0; level < kInflateLevels; ++level) {
      std::array<bool, N> next = in;
      for (int j = 0; j < N; ++j)
        if (in[j])
          for (int k = 0; k < N; ++k) next[k] = next[k] || F_(j, k) != 0.0;
      in = next;
    }
    StateVec d;
    const double s = std::sqrt(factor);
    for (int k = 0; k < N; ++k) d(k) = in[k] ? s : 1.0;
    P_ = (d.asDiagonal() * P_ * d.asDiagonal()).eval();
    p_symmetric_ = false;
  }

  Model model_;  // held by value: the filter is copyable
  Config c_;
  bool avx2_ = false;  // the AVX2 kernels (Config::avx2 on an AVX2 processor)
  MeasVec r_ = MeasVec::Ones();  // this update's measurement variances
  double t_ = 0.0;
  StateVec x_ = StateVec::Zero();
  StateMat P_ = StateMat::Identity();
  StateMat F_ = StateMat::Zero();
  MeasJac H_ = MeasJac::Zero();
  // Compact (fused channels only) matrices: fixed maximum sizes, no heap.
  using CRows = Eigen::Matrix<double, Eigen::Dynamic, N, (M == 1 && N != 1) ? Eigen::RowMajor : Eigen::ColMajor, M, N>;
  using CMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, M, M>;
  using CVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, M, 1>;
  int m_ = 0;
  std::array<int, M> idx_{};
  CRows Kt_, SKt_;
  Eigen::Matrix<double, M, N, (N == 1 && M != 1) ? Eigen::ColMajor : Eigen::RowMajor> HP_, W_;  // rows 0..m-1
  Eigen::Matrix<double, M, M> L_;  // unit lower factor of S = L D L' (m x m)
  bool p_symmetric_ = false;       // P_ is exactly symmetric
  bool f_current_ = false;         // F_ is the Jacobian at x_ (this update's)
  struct GroupNis {
    int g, i, n;
    double nis;
  };
  std::array<GroupNis, M> group_{};
  int groups_ = 0;
  CMat S_;
  CVec nu_;
  Eigen::LDLT<CMat> ldlt_;
  std::array<double, 11> gate_{};
  std::array<double, G> reject_since_{};
  std::array<double, G> reject_last_{};  // the last update at which the group was over the gate
  std::array<double, G> inflate_since_{};  // over the gate since (restarted at each inflation)
  std::array<long, G> rejections_{};
  UpdateInfo info_{};
};

}  // namespace griplab
