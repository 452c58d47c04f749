// Bayesian road-friction identification from EKBF tire-force estimates
// (Ray, "Real-time estimation of road coefficient of friction", ACC 1995;
// Ray, Automatica 33(10) 1997, section 5): a bank of road-friction hypotheses
// mu_h; under each, the nominal Magic Formula tire on the road road_for_mu(mu_h)
// predicts the force at the estimated slip, slip angle and normal load; the
// residual against the EKBF force is scored by a Gaussian likelihood and the
// posterior over the bank is updated recursively, per wheel.
//
//   r_h  = F_est - F_h(kappa, alpha, Fz)                      (x and y, per wheel)
//   a_h  = var(F_est) + sigma_floor^2 + (F_h/Fz)^2 var(Fz)     (white noise)
//   b_h  = (dF_h/dslip)^2 (var(slip) + (e_stiff slip)^2)       (slip noise)
//   m_h  = n_mem (e_offset Fz)^2 + (e_model F_h)^2             (model error)
//   q_h  = a_h + m_h,  s2_h = (a_h + b_h) q_h / a_h
//   l_h  = -1/2 (r_h^2 / s2_h + ln q_h)
//   log p_h(t) = g log p_h(t-dt) + w l_h,  g = exp(-dt / memory_s),
//                w = min(1, dt / correlation_time_s)            (tempered, forgetting)
//   p_h >= floor = transition_rate_hz dt / N                    (surface changes)
//
// w is an effective-sample exponent: the EKBF forces at 200 Hz are correlated
// over about correlation_time_s, so a plain product of likelihoods would count
// the same information many times and give intervals far too narrow. g bounds
// the memory (at most memory_s / correlation_time_s effective samples), which
// bounds the confidence a persistent model error can build and lets the
// posterior follow a change of surface. Where all hypotheses predict the same
// force within s2 (linear region, coasting) the l_h are equal and the
// posterior does not sharpen. README.md, "Bayesian road-friction
// identification", gives the derivation, every key and its default, and
// measured figures.
//
// Units: N, rad, s; mu is the road friction factor (SPEC: 1.0 = the road the
// tire file was measured on). Lateral: per wheel with the EKBF's normal-load
// partition of the axle force (so split-friction sides stay independent).
// Per-step path (update): fixed-size arrays, no allocation, no I/O, no virtual
// calls; the nominal tire is only evaluated in the constructor (tables).
#pragma once

#include <array>
#include <functional>
#include <memory>
#include <vector>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

// Largest number of friction hypotheses (mu_min..mu_max by mu_step).
inline constexpr int kMaxFrictionHypotheses = 128;

struct FrictionParams {
  // Hypothesis grid (dimensionless road friction factors).
  double mu_min = 0.05;
  double mu_max = 1.30;
  double mu_step = 0.05;
  // Recursion.
  double memory_s = 1.0;             // forgetting time constant of the log posterior; 0 = none
  double correlation_time_s = 0.05;  // correlation time of the EKBF force errors (tempering)
  double transition_rate_hz = 0.5;   // rate of surface changes: probability floor rate*dt/N; 0 = none
  // Likelihood variance terms.
  double model_error_rel = 0.08;     // relative error of the nominal force (peak friction, load model)
  double stiffness_error_rel = 0.30; // relative error of the nominal slip stiffness
  double force_sigma_floor_n = 50.0; // smallest force standard deviation, N
  double offset_error_rel = 0.02;    // force offset of the nominal vs the real tire at zero slip
                                     // (rolling resistance, SHx/SVx, conicity, ply-steer), / Fz;
                                     // persistent: counted once per memory
  double min_load_n = 300.0;         // below this normal load a wheel gives no evidence, N
  // Below this |vx| (the estimate's), m/s, the slip is not observable: no
  // wheel gives evidence (flat likelihood: the posterior only forgets) and
  // no belief is confident (nor lent to a rear wheel). The EKBF's slip is
  // (omega R - v) / max(|v|, v_floor), v_floor = 0.5 m/s; its error is the
  // wheel-speed error over |v|. The wheel speed is read once per tooth edge
  // (48 teeth: 4.4 cm of travel, 22 ms at 2 m/s) and reads 0 below 2 rad/s,
  // so at launch speed the filter predicts omega for several samples between
  // edges: measured at launch, the error of omega R - v is 0.2-0.5 m/s
  // (rms) below 2 m/s, a slip error of 0.1-0.5, beyond the peak slips of
  // every low-friction hypothesis; there the likelihood's first-order
  // slip-noise term (slope times slip sd) does not hold, and a free-rolling
  // wheel's near-zero force at a wrongly large slip reads as ice. Default
  // 4 v_floor = 2 m/s: a wheel braked or driven to |kappa| = 0.5 (past every
  // peak of the grid) still turns above the sensor's 2 rad/s, and the EKBF's
  // own slip sd has halved from its value at 1.5 m/s (README, "The low-speed
  // gate", with the effect of 1.5 to 3 m/s). 0: off.
  double min_speed_mps = 2.0;
  bool use_longitudinal = true;
  bool use_lateral = true;
  // Locked wheels (TireForceEstimate::locked, held by their brake): their
  // own Fx is not observable, the sum over them is; each is scored on its
  // share of that sum by the nominal sliding forces of one road (the
  // locked wheels taken to be on one road). false: on the EKBF's own Fx.
  bool pool_locked_wheels = true;
  // Slip-sign gate: a direction whose force and slip have opposite signs,
  // each beyond three of its standard deviations (the force's with the
  // floor and the zero-slip offset of the likelihood), gives no evidence.
  // No hypothesis explains a braking force at a positive slip (Fx and kappa
  // have one sign on every Magic Formula curve; Fy is against alpha), yet
  // the normalised likelihood moves the posterior on it, to wherever the
  // likelihood's variances make the residual least unlikely. It happens
  // where the kinematic slip is not the contact patch's: a wheel spinning up
  // after an ABS dump turns at +0.14..+0.18 kinematic slip while its carcass
  // still brakes at -4 kN (brake_in_turn on dry: the belief fell 1.26 ->
  // 0.18 in 10 ms; docs/friction-journal.md, "The slip-sign gate")
  // [slip_sign_gate].
  bool slip_sign_gate = false;
  // Output.
  double confident_width = 0.15;     // 90 % interval narrower than this ...
  double min_excitation = 3.0;       // ... and recent evidence (nats) above this -> confident
  // One-sided belief: when the interval is wider than confident_width but its
  // lower bound is established (mu_lo >= (1 - lower_bound_loss) mu_mean, with
  // the same recent evidence), the belief is also confident and its peaks
  // (fx_peak, kappa_peak, fy_peak, alpha_peak) are those of mu_lo: a
  // controller acting on them gives up at most this fraction of the peak
  // force of the posterior mean, and the truth is below mu_lo with only 5 %
  // posterior probability. 0: off.
  double lower_bound_loss = 0.15;
  // Same track: in straight running a rear wheel rolls over the road its
  // front wheel on the same side has just rolled over, so the front's
  // evidence is evidence about the rear's road too. The rear's reported
  // posterior is its own times a mixture: with probability 1 - this the
  // road is the one the front's own posterior describes, with this
  // probability another one (uniform prior):
  //   q_rear(h) ~ p_rear(h) [(1 - e) p_front(h) + e / N].
  // Where the two agree the rear's belief sharpens; where the rear's own
  // evidence contradicts the front's (another road under it, a jump the
  // rear has not reached yet), the e / N term keeps the rear's own. 1: off
  // (rear wheels use only their own evidence). Fronts never use the rears.
  // Only a front that is confident on its own evidence (the rule of
  // `confident`) lends it: a free-rolling front's posterior may have drifted
  // in the linear region.
  // Default 0.1 (on) since the low-speed gate (min_speed_mps): without it a
  // free-rolling front at launch speed (accel_ice on snow, vx < 2 m/s) was
  // confident on a wrong low friction and pulled the driven rears' belief
  // down (estimator-aware TCS 86 % of the oracle, target 90 %).
  double track_mismatch_prob = 0.1;
  // Wheelbase of the car, m: the rear wheel uses its front's own posterior
  // from when the car was this far back along its path (the distance
  // integrated from the estimate's |vx|), i.e. at the spot the rear rolls
  // over now, so a change of surface reaches the rear's belief when the rear
  // reaches it. 0: the front's current posterior (no delay). A delay longer
  // than the history kept (kTrackHistory samples) uses the oldest kept.
  double wheelbase_m = 0.0;
};

// Front-wheel posteriors kept for the same-track delay (samples of update()).
inline constexpr int kTrackHistory = 256;

// Reads the scenario's "friction" object (keys as in README.md, "Bayesian
// road-friction identification", e.g. "mu_step", "memory_s"); keys not given keep their defaults; an unknown key
// or an inconsistent value is an InputError naming the key.
void parse_friction_keys(JsonObject& j, FrictionParams* p);
// Checks a FrictionParams (grid size within kMaxFrictionHypotheses, positive
// terms); throws InputError naming the field.
void validate_friction_params(const FrictionParams& p);

// The nominal tire model the bank tabulates, as plain functions of
// (mu, Fz, slip). Only called while the tables are built.
struct NominalModel {
  double fz_nominal = 4000.0;  // N, centre of the load grid
  // Pure-slip forces on a road of friction factor mu, N (ISO-W, kappa < 0 braking).
  std::function<double(double mu, double fz, double kappa)> fx0;
  std::function<double(double mu, double fz, double alpha, bool mirror)> fy0;
  // Combined-slip weights Fx/Fx0 and Fy/Fy0 (Pacejka 4.E50-4.E67: their
  // coefficients carry no friction factor, so one table serves every mu).
  std::function<double(double fz, double kappa, double alpha)> gxa;
  std::function<double(double fz, double kappa, double alpha)> gyk;
  // Peaks of the pure-slip curves: force N, |kappa| or |alpha| rad.
  std::function<MagicFormula::Peak(double mu, double fz)> peak_fx;
  std::function<MagicFormula::Peak(double mu, double fz)> peak_fy;
  bool tyreside_left = true;  // the file's TYRESIDE: right wheels use the mirrored curve
};

// The road family of the plant: hypothesis mu uses RoadScale road_for_mu(mu).
NominalModel nominal_from_magic_formula(const MagicFormula& tire);

// Precomputed tables of the hypothesis bank (constant; share between runs).
// Normalised pure-slip curves F/Fz per hypothesis on a grid of loads and of
// slips u = s / (|s| + s0) (dense near zero slip, where the peaks of
// low-friction roads are), stored [load][slip][hypothesis] so that one wheel's
// update reads contiguous rows.
class HypothesisBank {
 public:
  HypothesisBank(const NominalModel& model, const FrictionParams& p);

  int size() const { return n_; }                   // number of hypotheses
  double mu(int h) const { return mu_[h]; }
  double mu_step() const { return step_; }

  // Pure-slip normalised force F/Fz of hypothesis h and its slope d(F/Fz)/dslip
  // (bilinear in load and slip). Longitudinal: side ignored; lateral: side
  // 0 = left wheel, 1 = right wheel.
  void fx_row(double fz, double kappa, float* f, float* dfds) const;     // (size() x 1) each
  void fy_row(int side, double fz, double alpha, float* f, float* dfds) const;
  double gxa(double kappa, double alpha) const;
  double gyk(double kappa, double alpha) const;
  // Peak force (N) and slip of peak at friction mu (interpolated between
  // hypotheses) and load fz.
  MagicFormula::Peak peak_fx(double mu, double fz) const;
  MagicFormula::Peak peak_fy(double mu, double fz) const;

  // The per-step path's view of the same tables (the functions above give
  // the same numbers): a wheel locates its load, kappa and alpha once (Cell)
  // and reads the rows of all hypotheses, the combined-slip weights and the
  // peaks from them.
  struct Cell {
    int i = 0;       // grid node (load or slip)
    double t = 0.0;  // position between node i and i + 1, in [0, 1]
  };
  Cell load_cell(double fz) const;
  Cell kappa_cell(double kappa) const;
  Cell alpha_cell(double alpha) const;
  // The four table rows around (load, slip), each size() entries (padded to
  // a multiple of 8), and the float weights that interpolate them:
  // F/Fz = wl0 (ws0 a0 + ws1 a1) + wl1 (ws0 b0 + ws1 b1),
  // d(F/Fz)/dslip = (wl0 (a1 - a0) + wl1 (b1 - b0)) inv_ds.
  struct Rows {
    const float* a0 = nullptr;  // load l, slip i
    const float* a1 = nullptr;  // load l, slip i + 1
    const float* b0 = nullptr;  // load l + 1, slip i
    const float* b1 = nullptr;  // load l + 1, slip i + 1
    float wl0 = 1.0f, wl1 = 0.0f, ws0 = 1.0f, ws1 = 0.0f, inv_ds = 0.0f;
  };
  Rows fx_rows(Cell load, Cell kappa) const;
  Rows fy_rows(int side, Cell load, Cell alpha) const;
  double gxa(Cell kappa, Cell alpha) const;
  double gyk(Cell kappa, Cell alpha) const;
  struct Peaks {
    MagicFormula::Peak fx, fy;
  };
  Peaks peaks(double mu, double fz) const;  // peak_fx and peak_fy with one lookup

  static constexpr int kLoads = 12;    // load grid nodes
  static constexpr int kSlips = 97;    // slip grid nodes (kappa and alpha)
  static constexpr double kKappaMax = 1.0, kKappa0 = 0.08;  // kappa grid: |kappa| <= 1
  static constexpr double kAlphaMax = 0.6, kAlpha0 = 0.06;  // alpha grid, rad

 private:
  struct Axis {  // u-grid of one slip variable
    double s0 = 0.1, umax = 0.9, du = 0.01;
    std::array<double, kSlips> node{};  // slip at each node
    void locate(double s, int* i, double* t) const;
  };
  void locate_load(double fz, int* l, double* t) const;
  Rows rows(const std::vector<float>& tab, const Axis& ax, Cell load, Cell slip) const;
  void row(const std::vector<float>& tab, const Axis& ax, double fz, double s, float* f,
           float* dfds) const;
  static double weight(const std::vector<float>& tab, Cell kappa, Cell alpha);

  int n_ = 0;      // hypotheses
  int stride_ = 0; // padded row length
  double step_ = 0.05;
  std::array<double, kMaxFrictionHypotheses> mu_{};
  double fz0_ = 0.0, dfz_ = 0.0;
  Axis kx_, ay_;
  std::vector<float> fx_;              // [load][kappa][h]
  std::array<std::vector<float>, 2> fy_;  // [side][load][alpha][h]
  std::vector<float> gxa_, gyk_;       // [kappa][alpha]
  std::vector<float> pfx_, pkx_, pfy_, pay_;  // peaks per [load][h]: F/Fz and slip
};

class FrictionEstimator {
 public:
  // Builds the tables for this tire (a few tens of ms).
  FrictionEstimator(const MagicFormula& nominal_tire, const FrictionParams& p);
  // Shares prebuilt tables (campaigns: build once, run many).
  FrictionEstimator(std::shared_ptr<const HypothesisBank> bank, const FrictionParams& p);

  // One recursive Bayes step of all four wheels with the estimate at est.t;
  // dt is the time since the previous update, s. An estimate that is not
  // valid, or not healthy, gives no evidence (the posterior only forgets).
  const FrictionBelief& update(const TireForceEstimate& est, double dt);
  const FrictionBelief& belief() const { return belief_; }
  // Back to the uniform prior.
  void reset();

  // Posterior probabilities of wheel w over the bank (size() entries): the
  // reported one (the belief's; for a rear wheel with the same-track
  // evidence of its front wheel) and the one from the wheel's own evidence.
  const double* posterior(int wheel) const { return q_[wheel].data(); }
  const double* own_posterior(int wheel) const { return p_[wheel].data(); }
  // Recent evidence of wheel w (nats, forgotten with memory_s).
  double excitation(int wheel) const { return excitation_[wheel]; }
  const HypothesisBank& bank() const { return *bank_; }
  const FrictionParams& params() const { return params_; }

  // The per-step loops (likelihood, recursion, summaries) have an AVX2
  // version, chosen at run time where the CPU has AVX2 (x86-64; no FMA, no
  // -march): the same IEEE operations in the same order per wheel and
  // hypothesis, so the same bits as the SSE2 / scalar version
  // (tests/mu_bayes checks it). On by default where available.
  static bool avx2_available();
  void use_avx2(bool on) { avx2_ = on && avx2_available(); }
  bool uses_avx2() const { return avx2_; }

 private:
  struct Summary {  // of one posterior
    double mean = 0.0, map = 0.0, lo = 0.0, hi = 0.0;
  };
  bool likelihood(int w, const TireForceEstimate& est, bool evidence, double fx, double fx_var, float* ll) const;
  void pool_locked(const TireForceEstimate& est, PerWheel<double>* fx, PerWheel<double>* fx_var);
  void fill_wheel(int w, double fz, const Summary& rep, const Summary& own);
  bool report_posterior(int w, double floor_p);
  bool mixes(int w) const;                   // w's reported posterior is the same-track mixture
  const float* front_history(int w) const;   // the kept own posterior of w's same-side front
  void record_fronts(const PerWheel<Summary>& own);
  bool own_confident(int w, const Summary& own) const;
  void publish(const PerWheel<double>& fz, double floor_p, const PerWheel<Summary>& own);

  std::shared_ptr<const HypothesisBank> bank_;
  FrictionParams params_;
  // Log posterior (normalised), [h][wheel]: the per-step recursion runs over
  // the four wheels at once (each wheel's sums keep their order).
  alignas(32) std::array<PerWheel<double>, kMaxFrictionHypotheses> lp_{};
  PerWheel<std::array<double, kMaxFrictionHypotheses>> p_{};   // posterior from the wheel's own evidence
  PerWheel<std::array<double, kMaxFrictionHypotheses>> q_{};   // reported posterior (rears: with the front's)
  PerWheel<double> excitation_{};
  FrictionBelief belief_{};
  // Same-track history: the fronts' own posteriors (float) and the distance
  // travelled at each of the last kTrackHistory updates (ring buffer).
  std::vector<float> hist_p_;            // [slot][side][h], allocated once
  std::array<double, kTrackHistory> hist_s_{};
  std::array<std::array<bool, 2>, kTrackHistory> hist_conf_{};  // the front was confident on its own
  int hist_head_ = 0, hist_count_ = 0;
  double distance_ = 0.0;               // m, integral of |vx| dt
  int delayed_slot_ = 0;                // the slot the rears use (an index: copies stay valid)
  bool observable_ = false;             // the last update's |vx| was at least min_speed_mps
  PerWheel<bool> pooled_{};             // the last update scored this locked wheel on its share (pool_locked)
  struct StepConstants {                // of the last dt (update)
    bool valid = false;
    double dt = 0.0, gamma = 1.0, w_eff = 0.0, floor_p = 0.0, log_floor = -1e300;
  };
  StepConstants step_;
  bool avx2_ = false;                   // use the AVX2 loops (use_avx2)
};

}  // namespace griplab
