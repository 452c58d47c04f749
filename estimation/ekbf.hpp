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
//   S = H P H' + R solved by LDLT (no explicit inverse), K = P H' S^-1,
//   x += K nu, P = (I - K H) P (I - K H)' + K R K' (Joseph form), symmetrised.
// Gating: each channel group's NIS nu_g' S_gg^-1 nu_g is compared with the
// chi-square quantile of gate_probability for its dof; a rejected group is
// left out. After max_reject_time of consecutive rejections the group is
// re-accepted and P is inflated by reject_inflation (recovery after a fault).
// A channel that is not valid is skipped; P grows meanwhile, so a channel
// coming back after a dropout is fused with the right weight.
//
// Model concept (see EstimationModel): kN, kM, kDenseRows, kGroups, Input,
//   template <class S> evaluate(const Matrix<S,kN,1>& x, const Input&, Matrix<S,kN,1>* xdot, Matrix<S,kM,1>* z) const,
//   static chain_source(i) (rows >= kDenseRows of F are unit rows or zero),
//   static group_of(channel).
// Jacobians F = df/dx and H = dh/dx come from one forward-mode AutoDiff pass.
// No heap allocation in predict/update (fixed-size Eigen types only).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <array>
#include <cmath>
#include <cstdint>

#include "estimation/estimator_params.hpp"

namespace griplab {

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
    double reject_inflation = 10.0;
  };

  // What the last update did.
  struct UpdateInfo {
    std::uint32_t used = 0;      // channels fused (bit c)
    std::uint32_t rejected = 0;  // channels valid but rejected by the gate
    double nis = 0.0;            // nu' S^-1 nu over the fused channels
    int dof = 0;                 // number of fused channels
    MeasVec innovation = MeasVec::Zero();  // z - h(x^-), 0 where not valid
    MeasVec innovation_var = MeasVec::Zero();  // diag(S)
  };

  Ekbf(const Model& model, const Config& config) : model_(model), c_(config) {
    for (int k = 1; k <= M && k <= 10; ++k) gate_[k] = chi_square_quantile(k, c_.gate_probability);
  }

  void reset(double t, const StateVec& x0, const StateMat& P0) {
    t_ = t;
    x_ = x0;
    P_ = P0;
    reject_since_.fill(-1.0);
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
    MeasVec zp;
    jacobians(x_, u, &F_, &H_, nullptr, &zp);
    UpdateInfo& info = info_;
    info = UpdateInfo{};
    info.innovation = MeasVec::Zero();
    for (int c = 0; c < M; ++c)
      if (valid & (1u << c)) info.innovation(c) = z(c) - zp(c);

    // Gate per group on its marginal innovation covariance.
    std::uint32_t use = valid;
    bool inflated = false;
    compute_s(use);
    for (int c = 0; c < M; ++c) info.innovation_var(c) = (use & (1u << c)) ? S_(c, c) : 0.0;
    if (c_.gating) {
      for (int g = 0; g < G; ++g) {
        std::uint32_t gmask = 0;
        for (int c = 0; c < M; ++c)
          if (Model::group_of(c) == g && (use & (1u << c))) gmask |= 1u << c;
        if (!gmask) continue;
        const double nis_g = masked_nis(gmask, info.innovation);
        const int dof = __builtin_popcount(gmask);
        if (nis_g > gate_[dof]) {
          if (reject_since_[g] < 0.0) reject_since_[g] = t_;
          if (t_ - reject_since_[g] < c_.max_reject_time) {
            use &= ~gmask;
            info.rejected |= gmask;
            ++rejections_[g];
          } else {
            // Rejected for too long: the filter, not the sensor, is wrong.
            reject_since_[g] = -1.0;
            if (!inflated) P_ *= c_.reject_inflation;
            inflated = true;
          }
        } else {
          reject_since_[g] = -1.0;
        }
      }
      if (use != valid || inflated) compute_s(use);
    }
    if (!use) return info;

    // K' = S^-1 (H P), fused channels only (the others have zero rows in H).
    Eigen::LDLT<MeasMat> ldlt(S_);
    const Eigen::Matrix<double, M, N> Kt = ldlt.solve(HP_);
    MeasVec nu = info.innovation;
    for (int c = 0; c < M; ++c)
      if (!(use & (1u << c))) nu(c) = 0.0;
    x_.noalias() += Kt.transpose() * nu;
    info.nis = nu.dot(ldlt.solve(nu));
    info.dof = __builtin_popcount(use);
    info.used = use;

    // Joseph form: P = (I - K H) P (I - K H)' + K R K'.
    StateMat A = StateMat::Identity();
    A.noalias() -= Kt.transpose() * Hm_;
    StateMat AP;
    AP.noalias() = A * P_;
    P_.noalias() = AP * A.transpose();
    GainMat KR = Kt.transpose();
    for (int c = 0; c < M; ++c) KR.col(c) *= Rm_(c);
    P_.noalias() += KR * Kt;
    symmetrise();
    return info;
  }

  // F = df/dx, H = dh/dx at (x, u) by forward-mode AutoDiff; also f and h.
  void jacobians(const StateVec& x, const Input& u, StateMat* F, MeasJac* H, StateVec* f, MeasVec* z) const {
    using Deriv = Eigen::Matrix<double, N, 1>;
    using AD = Eigen::AutoDiffScalar<Deriv>;
    Eigen::Matrix<AD, N, 1> xa, fa;
    Eigen::Matrix<AD, M, 1> za;
    for (int i = 0; i < N; ++i) xa(i) = AD(x(i), N, i);
    model_.evaluate(xa, u, &fa, &za);
    for (int i = 0; i < Model::kDenseRows; ++i) F->row(i) = fa(i).derivatives().transpose();
    for (int i = Model::kDenseRows; i < N; ++i) {
      F->row(i).setZero();
      const int src = Model::chain_source(i);
      if (src >= 0) (*F)(i, src) = 1.0;
    }
    if (H)
      for (int c = 0; c < M; ++c) H->row(c) = za(c).derivatives().transpose();
    if (f)
      for (int i = 0; i < N; ++i) (*f)(i) = fa(i).value();
    if (z)
      for (int c = 0; c < M; ++c) (*z)(c) = za(c).value();
  }

  double time() const { return t_; }
  const StateVec& x() const { return x_; }
  const StateMat& P() const { return P_; }
  StateVec& mutable_x() { return x_; }
  StateMat& mutable_P() { return P_; }
  const UpdateInfo& last_update() const { return info_; }
  const Config& config() const { return c_; }
  const Model& model() const { return model_; }
  const std::array<long, G>& rejections() const { return rejections_; }
  bool rejecting() const {
    for (double s : reject_since_)
      if (s >= 0.0) return true;
    return false;
  }

 private:
  // F X for the structured Jacobian: dense rows, then the integrator chains.
  void mul_F(const StateMat& F, const StateMat& X, StateMat* out) const {
    constexpr int D = Model::kDenseRows;
    out->template topRows<D>().noalias() = F.template topRows<D>() * X;
    for (int i = D; i < N; ++i) {
      const int src = Model::chain_source(i);
      if (src >= 0) out->row(i) = X.row(src);
      else out->row(i).setZero();
    }
  }

  // Riccati right-hand side F P + P F' + Q (P symmetric).
  void riccati(const StateMat& F, const StateMat& P, StateMat* dP) const {
    mul_F(F, P, dP);
    *dP += dP->transpose().eval();
    dP->diagonal() += c_.q;
  }

  void substep(double h, const Input& u) {
    StateVec k1, k2, k3, k4;
    jacobians(x_, u, &F_, nullptr, &k1, nullptr);
    if (c_.form == FilterForm::kKalmanBucy) {
      StateMat d1, d2, d3, d4, Pt;
      riccati(F_, P_, &d1);
      Pt = P_ + 0.5 * h * d1;
      riccati(F_, Pt, &d2);
      Pt = P_ + 0.5 * h * d2;
      riccati(F_, Pt, &d3);
      Pt = P_ + h * d3;
      riccati(F_, Pt, &d4);
      P_ += (h / 6.0) * (d1 + 2.0 * d2 + 2.0 * d3 + d4);
    } else {
      StateMat F2, Phi, FQ, PhiP;
      mul_F(F_, F_, &F2);
      Phi = StateMat::Identity() + h * F_ + (0.5 * h * h) * F2;
      FQ = F_ * c_.q.asDiagonal();
      PhiP.noalias() = Phi * P_;
      P_.noalias() = PhiP * Phi.transpose();
      P_.diagonal() += h * c_.q;
      P_ += (0.5 * h * h) * (FQ + FQ.transpose());
      P_.noalias() += (h * h * h / 3.0) * (FQ * F_.transpose());
    }
    symmetrise();
    StateVec xt;
    xt = x_ + 0.5 * h * k1;
    model_.evaluate(xt, u, &k2, static_cast<MeasVec*>(nullptr));
    xt = x_ + 0.5 * h * k2;
    model_.evaluate(xt, u, &k3, static_cast<MeasVec*>(nullptr));
    xt = x_ + h * k3;
    model_.evaluate(xt, u, &k4, static_cast<MeasVec*>(nullptr));
    x_ += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }

  // S = H P H' + R with the rows of channels not in `use` zeroed (their S
  // block becomes the identity, so they drop out of the solve).
  void compute_s(std::uint32_t use) {
    Hm_ = H_;
    for (int c = 0; c < M; ++c) {
      Rm_(c) = c_.r(c);
      if (!(use & (1u << c))) {
        Hm_.row(c).setZero();
        Rm_(c) = 1.0;
      }
    }
    HP_.noalias() = Hm_ * P_;
    S_.noalias() = HP_ * Hm_.transpose();
    S_.diagonal() += Rm_;
  }

  // nu_g' S_gg^-1 nu_g for the channels in gmask (S_ from compute_s).
  double masked_nis(std::uint32_t gmask, const MeasVec& nu) const {
    MeasMat Sg = MeasMat::Identity();
    MeasVec ng = MeasVec::Zero();
    for (int i = 0; i < M; ++i) {
      if (!(gmask & (1u << i))) continue;
      ng(i) = nu(i);
      for (int j = 0; j < M; ++j)
        if (gmask & (1u << j)) Sg(i, j) = S_(i, j);
    }
    return ng.dot(Sg.ldlt().solve(ng));
  }

  void symmetrise() { P_ = 0.5 * (P_ + P_.transpose()).eval(); }

  Model model_;  // held by value: the filter is copyable
  Config c_;
  double t_ = 0.0;
  StateVec x_ = StateVec::Zero();
  StateMat P_ = StateMat::Identity();
  StateMat F_ = StateMat::Zero();
  MeasJac H_ = MeasJac::Zero(), Hm_ = MeasJac::Zero(), HP_ = MeasJac::Zero();
  MeasMat S_ = MeasMat::Identity();
  MeasVec Rm_ = MeasVec::Ones();
  std::array<double, 11> gate_{};
  std::array<double, G> reject_since_{};
  std::array<long, G> rejections_{};
  UpdateInfo info_{};
};

}  // namespace griplab
