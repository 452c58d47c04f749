// A frozen copy of estimation/ekbf.hpp as of main f7c82ba (2026-12-17,
// before the analytic Jacobian and the faster step): the reference that
// tests/estimation/ekbf_equivalence_test.cpp compares the current filter
// with over long runs. Do not optimise or fix this file; it is the "before".
// Only the class name (reference::Ekbf) and the namespace differ, and one
// later rule change of the down-weighting, copied here so that the equivalence
// test keeps judging the Jacobian/Riccati rewrite only (2026-12-17, h-sh): the
// covariance inflation of a group over the gate happens at most once per
// max_reject_time (inflate_since_), not on every sample after it, and by at
// most kMaxInflation (which ran P to Inf and the state to NaN on an ax
// outlier of >= 20 m/s^2).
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
// inflated by reject_inflation * NIS_g / gate, so that the group is fused at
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
// Jacobians F = df/dx and H = dh/dx come from one forward-mode AutoDiff pass.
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

#include "estimation/estimator_params.hpp"

namespace griplab {
namespace reference {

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
  };

  // What the last update did.
  // The largest covariance inflation factor (times reject_inflation) applied
  // at once to a group persistently over the gate.
  static constexpr double kMaxInflation = 100.0;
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

  Ekbf(const Model& model, const Config& config) : model_(model), c_(config) {
    for (int k = 1; k <= M && k <= 10; ++k) gate_[k] = chi_square_quantile(k, c_.gate_probability);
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
    jacobians(x_, u, &F_, &H_, nullptr, &zp);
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
            inflate_for(channels, c_.reject_inflation * std::min(nis_g / gate_[n], kMaxInflation));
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

  // F = df/dx, H = dh/dx at (x, u) by forward-mode AutoDiff; also f and h.
  void jacobians(const StateVec& x, const Input& u, StateMat* F, MeasJac* H, StateVec* f, MeasVec* z) const {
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
    for (int i = 0; i < Model::kDenseRows; ++i) {
      F->row(i).setZero();
      for (int j = 0; j < A; ++j) (*F)(i, Model::active_state(j)) = fa(i).derivatives()(j);
    }
    for (int i = Model::kDenseRows; i < N; ++i) {
      F->row(i).setZero();
      const int src = Model::chain_source(i);
      if (src >= 0) (*F)(i, src) = 1.0;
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
  const Config& config() const { return c_; }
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
  using DenseT = Eigen::Matrix<double, N, D>;  // the dense rows of F, transposed

  // T(:, r) = X A(r, :)' for r < rows, skipping the structural zeros of A
  // (the Jacobians are sparse): T = X A' with X (N x N), A (rows x N).
  template <class AType, class TType>
  static void mul_sparse_t(const StateMat& X, const AType& A, int rows, TType* T) {
    for (int r = 0; r < rows; ++r) {
      auto t = T->col(r);
      t.setZero();
      for (int k = 0; k < N; ++k) {
        const double a = A(r, k);
        if (a != 0.0) t += a * X.col(k);
      }
    }
  }

  // The nonzeros of the dense rows of F (row by row, columns ascending), so
  // that the four Riccati/Lyapunov products of a sub-step do not scan F.
  struct SparseRows {
    std::array<int, D + 1> start{};  // row r: entries start[r] .. start[r+1]-1
    std::array<int, D * N> col{};
    std::array<double, D * N> val{};
  };
  static void sparse_rows(const DenseT& Ft, SparseRows* S) {
    int n = 0;
    for (int r = 0; r < D; ++r) {
      S->start[r] = n;
      for (int k = 0; k < N; ++k) {
        const double a = Ft(k, r);
        if (a != 0.0) {
          S->col[n] = k;
          S->val[n] = a;
          ++n;
        }
      }
    }
    S->start[D] = n;
  }
  // Y = X F' for the structured F (as mul_sparse_t and the chain columns;
  // the same operations in the same order).
  static void mul_xft(const SparseRows& F, const StateMat& X, StateMat* Y) {
    for (int r = 0; r < D; ++r) {
      auto t = Y->col(r);
      t.setZero();
      for (int e = F.start[r]; e < F.start[r + 1]; ++e) t += F.val[e] * X.col(F.col[e]);
    }
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      if (src >= 0) Y->col(i) = X.col(src);
      else Y->col(i).setZero();
    }
  }
  // out = Y + Y' (each element one addition: exactly symmetric).
  static void sym_sum(const StateMat& Y, StateMat* out) {
    for (int j = 0; j < N; ++j)
      for (int i = j; i < N; ++i) {
        const double v = Y(i, j) + Y(j, i);
        (*out)(i, j) = v;
        (*out)(j, i) = v;
      }
  }

  // out = F X for the structured Jacobian: dense rows, then the integrator chains.
  static void mul_F(const DenseT& Ft, const StateMat& X, StateMat* out) {
    DenseT T;
    const StateMat Xt = X.transpose();
    mul_sparse_t(Xt, Ft.transpose(), D, &T);  // (F_top X)' = X' F_top'
    out->template topRows<D>() = T.transpose();
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      if (src >= 0) out->row(i) = X.row(src);
      else out->row(i).setZero();
    }
  }

  // Riccati right-hand side F P + P F' + Q for symmetric P: with
  // Y = P F' (its first D columns P F_top', the chains copies of P's
  // columns), dP = Y + Y' + Q.
  void riccati(const SparseRows& F, const StateMat& P, StateMat* dP) const {
    StateMat Y;
    mul_xft(F, P, &Y);
    sym_sum(Y, dP);
    dP->diagonal() += c_.q;
  }

  // F X + X F' for symmetric X (the linear part of the Riccati operator).
  static void lyapunov(const SparseRows& F, const StateMat& X, StateMat* out) {
    StateMat Y;
    mul_xft(F, X, &Y);
    sym_sum(Y, out);
  }

  void substep(double h, const Input& u) {
    StateVec k1, k2, k3, k4;
    jacobians(x_, u, &F_, nullptr, &k1, nullptr);
    const DenseT Ft = F_.template topRows<D>().transpose();
    if (c_.form == FilterForm::kKalmanBucy) {
      // RK4 on dP/dt = L(P) = F P + P F' + Q with F, Q held over the step.
      // For this linear ODE RK4 is exactly the 4th-order Taylor polynomial,
      // evaluated here in Horner form: D1 = L(P), D_k+1 = F D_k + D_k F',
      // P += h (D1 + h/2 (D2 + h/3 (D3 + h/4 D4))).
      // Every D_k is exactly symmetric (sym_sum), so P stays exactly
      // symmetric if it was: the symmetrisation is then the identity.
      SparseRows Fs;
      sparse_rows(Ft, &Fs);
      StateMat D1, D2, D3, D4;
      riccati(Fs, P_, &D1);
      lyapunov(Fs, D1, &D2);
      lyapunov(Fs, D2, &D3);
      lyapunov(Fs, D3, &D4);
      D3 += (0.25 * h) * D4;
      D2 += (h / 3.0) * D3;
      D1 += (0.5 * h) * D2;
      P_ += h * D1;
      if (!p_symmetric_) symmetrise();
    } else {
      // Phi P Phi' = Phi Y' with Y = Phi P, Phi = I + h F + h^2/2 F^2,
      // each Phi-product as X + h F X + h^2/2 F (F X) (structured F).
      StateMat A, B, Y;
      mul_F(Ft, P_, &A);
      mul_F(Ft, A, &B);
      Y = P_ + h * A + (0.5 * h * h) * B;
      const StateMat Yt = Y.transpose();
      mul_F(Ft, Yt, &A);
      mul_F(Ft, A, &B);
      P_ = Yt + h * A + (0.5 * h * h) * B;
      // Q_d = Q h + (F Q + Q F') h^2/2 + F Q F' h^3/3 (Van Loan, to O(h^3)).
      StateMat FQ;
      FQ = F_ * c_.q.asDiagonal();
      P_.diagonal() += h * c_.q;
      P_ += (0.5 * h * h) * (FQ + FQ.transpose());
      P_.noalias() += (h * h * h / 3.0) * (FQ * F_.transpose());
      symmetrise();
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
    // P H' over the nonzeros of H (columns of P), then S = H (P H') likewise.
    Eigen::Matrix<double, N, M> PHt;
    std::array<std::array<int, N>, M> nz;
    std::array<int, M> nnz;
    for (int i = 0; i < m_; ++i) {
      const int c = idx_[i];
      auto t = PHt.col(i);
      t.setZero();
      nnz[i] = 0;
      for (int k = 0; k < N; ++k) {
        const double a = H_(c, k);
        if (a != 0.0) {
          t += a * P_.col(k);
          nz[i][nnz[i]++] = k;
        }
      }
      HP_.row(i) = t.transpose();
    }
    S_.resize(m_, m_);
    for (int i = 0; i < m_; ++i) {
      const int c = idx_[i];
      for (int j = 0; j < m_; ++j) {
        double sij = 0.0;
        for (int e = 0; e < nnz[i]; ++e) sij += H_(c, nz[i][e]) * PHt(nz[i][e], j);
        S_(i, j) = sij;
      }
      S_(i, i) += r_(idx_[i]);
    }
  }

  void symmetrise() {
    for (int j = 0; j < N; ++j)
      for (int i = j + 1; i < N; ++i) {
        const double v = 0.5 * (P_(i, j) + P_(j, i));
        P_(i, j) = v;
        P_(j, i) = v;
      }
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
    Eigen::Matrix<double, M, 1> v;
    double q = 0.0;
    for (int i = 0; i < m; ++i) {
      auto w = W_.row(i);
      w = HP_.row(i);
      double vi = nu_(i);
      for (int k = 0; k < i; ++k) {
        w -= L_(i, k) * W_.row(k);
        vi -= L_(i, k) * v(k);
      }
      v(i) = vi;
      const double ui = vi / d[i];
      q += vi * ui;
      x_ += ui * w.transpose();
    }
    *nis = q;
    if (!p_symmetric_) symmetrise();
    // Element (r, j) gets the same terms (W(i, r) W(i, j)) / d_i subtracted
    // in the same order as (j, r): P stays exactly symmetric.
    for (int j = 0; j < N; ++j) {
      auto col = P_.col(j);
      for (int i = 0; i < m; ++i) col -= (W_.row(i).transpose() * W_(i, j)) * inv_d[i];
    }
    return true;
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
      } else {
        const auto Sg = S_.block(i, i, n, n);
        const auto ng = nu_.segment(i, n);
        nis_g = ng.dot(Sg.ldlt().solve(ng));
      }
      group_[groups_++] = {g, i, n, nis_g};
      i += n;
    }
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
  void inflate_for(std::uint32_t channels, double factor) {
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

}  // namespace reference
}  // namespace griplab
