// Tire characterisation from a run's or an estimate's force, slip and load
// histories (the seed's "flat-track data from vehicle maneuvers"): selection
// of quasi-static samples, Magic Formula fit per axle (lateral) and wheel
// (longitudinal) with tire/mf_fit, the peak friction and slip of the peak
// with confidence intervals, a comparison against a flat-track-style sweep of
// the plant's tire, the front wheels' aligning-moment estimate against truth.
//
// Units: SI (N, N m, rad, slip ratio, s). Forces in each wheel's frame, ISO-W
// signs (Fy < 0 for alpha > 0). See README.md ("Tire characterisation from estimates") for every threshold.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "tire/mf_fit.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

struct ExtractOptions {
  bool use_truth = false;              // fit the plant's true forces, slips and loads (a check of the pipeline)
  double min_speed_mps = 5.0;          // vehicle speed below which no sample is taken
  double rate_window_s = 0.05;         // rates from the means of the +-window halves around a sample
  double max_force_rate_per_s = 1.0;   // |d(F/Fz)/dt| above this: transient, dropped
  double max_alpha_rate_radps = 0.05;  // |d alpha/dt| above this: dropped (lateral)
  double max_kappa_rate_per_s = 0.3;   // |d kappa/dt| above this: dropped (longitudinal)
  double max_cross_kappa = 0.03;       // lateral samples need |kappa| below this on both wheels
  double max_cross_alpha_rad = 0.02;   // longitudinal samples need |alpha| below this
  double excited_mu = 0.3;             // |F|/Fz at least this: an excited sample
  int min_excited_samples = 20;        // fewer excited samples: no fit (null entry)
  int max_samples = 1500;              // per fit, evenly thinned beyond this (fit time)
  // The road friction of the rig sweep the fits are compared with. 0: the
  // median of the series' mu_W_true (a run's signals.csv), else 1 (an
  // offline estimate has no truth: give the road's friction, --road-mu).
  double rig_road_mu = 0.0;
  // Wheel lock (longitudinal): a wheel with |kappa| >= lock_kappa is locked
  // or locking; its Fx is not observable there (no wheel acceleration to
  // read it from). Samples of that wheel within +-lock_guard_s of a locked
  // sample are dropped.
  double lock_kappa = 0.5;
  double lock_guard_s = 0.1;
  // Camber of every wheel from the roll angle (phi_est / phi_true; the
  // plant's wheels incline with the body: gamma = phi), so the fit sees the
  // tire at the camber it ran at and the rig compares at zero camber.
  bool camber_from_roll = true;
  // The 90 % interval of the slip of the peak by profile likelihood
  // (profile_slip_at_peak) instead of the delta method, and the peak counted
  // as reached only when that interval ends inside the excited range. Off:
  // the delta method and "fitted slip of the peak <= largest excited slip"
  // (before 2026-12-18).
  bool profile_slip_at_peak = true;
  // The same for the lateral fits (off by default): on characterise_lateral's
  // estimates the profile, with the held keys free under their priors,
  // follows the EKBF's front-axle Fy bias (+3.5 % on the plateau) to
  // [0.174, open] rad against the rig's 0.119, and would call the front
  // peak not reached; on --truth it gives [0.116, 0.120] (rig 0.119).
  bool profile_slip_at_peak_lateral = false;
};

// The columns the extraction reads, per wheel fl fr rl rr (NaN where absent).
struct ExtractSeries {
  std::vector<double> t, vx;
  std::vector<double> phi;  // roll angle, rad (empty or NaN: zero camber)
  struct Wheel {
    std::vector<double> kappa, alpha, fz, fx, fx_true, fy_true, mz_true, mz_est, mu_true;
  };
  std::array<Wheel, 4> wheel;
  std::array<std::vector<double>, 2> fy_axle, fy_axle_true;  // front, rear axle totals
  bool has_truth = false;
  std::string source;  // the file read
};

// Reads DIR/signals.csv (a run) or DIR/estimates.csv (an estimate). With
// use_truth the slips, loads and forces are the *_true columns.
ExtractSeries read_extract_series(const std::string& dir, bool use_truth);

// One selected sample. `index`: wheel 0..3 (longitudinal) or axle 0..1 (lateral).
struct ExtractSample {
  double t = 0.0;
  int index = 0;
  MfSample mf;             // what the fit uses (per wheel; two wheels for an axle)
  double slip = 0.0;       // kappa of the wheel, or the axle's mean alpha
  double fz = 0.0;         // wheel load, or the axle's total
  double force = 0.0;      // Fx of the wheel or Fy of the axle
  double force_true = 0.0; // NaN if unknown
};

// Quasi-static samples of one direction (thresholds of ExtractOptions).
// `mirror` gives, per wheel, whether the tire is mirrored (MagicFormula::needs_mirror).
std::vector<ExtractSample> select_samples(const ExtractSeries& s, MfDirection dir, const ExtractOptions& opt,
                                          const std::array<bool, 4>& mirror);

// The PEX1 that puts the braking-side peak of the pure-slip Fx curve of
// `tir` (zero camber, road mu 1) at load fz at |kappa| = slip, every other
// coefficient as in `tir`: at the peak the Magic Formula's argument is
// C atan(phi) = -pi/2, so with u = Bx |kappa - SHx| the curvature is
// E = (u - tan(pi / (2 C))) / (u - atan u) (4.E9-4.E17), and PEX1 follows
// from 4.E14 at that load. NaN when no E gives a peak there (C <= 1, or a
// degenerate B).
double pex1_for_braking_peak(const TirFile& tir, double fz, double slip);

// The same for the lateral curve at alpha > 0 (the side MagicFormula::peak_fy
// searches): PEY1 that puts the peak of -Fy at alpha = slip, with
// u = |By (tan alpha + SHy)| (4.E19-4.E30 at zero camber).
double pey1_for_lateral_peak(const TirFile& tir, double fz, double slip);

// Profile likelihood of the slip of the peak kappa_p (or alpha_p) of a fit
// at load fz. For each kappa_p of a grid, PE*1 is eliminated by
// pex1_for_braking_peak / pey1_for_lateral_peak and the other five
// candidates (PD*1 PD*2 PK*1 PK*2 PC*1) are refitted by Levenberg-Marquardt to
//   chi2(kappa_p) = |r|^2 / (f s^2) + sum over the fit's held keys of ((p - nominal) / prior sigma)^2
// (s^2, f: the fit's residual variance and autocorrelation inflation; the
// held keys are free under their prior, as the fit's interval assumes; every
// key kept in its plausible box). The interval is {kappa_p : chi2 - min chi2
// <= level^2}, linearly interpolated between grid points; a side that is
// still inside at the end of the grid (|kappa| 0.01 .. 0.6, or where no
// curve in the box peaks) is open: the data do not bound it. Unlike the
// delta method, this does not assume that the slip of the peak is linear in
// the coefficients, which fails on a flat top (E and C trade off).
struct SlipAtPeakProfile {
  bool computed = false;
  std::string why_not;
  double best_slip = 0.0;    // grid point of the smallest chi2
  double lo = 0.0, hi = 0.0;  // the interval (an open side: the last grid point inside)
  bool lo_open = false, hi_open = false;
  // The fit's own slip of the peak (held keys at nominal) lies outside the
  // interval: letting the held keys move within their priors fits the data
  // much better, i.e. the samples disagree with the nominal's held values
  // (or carry a systematic error the noise model does not know).
  bool fit_outside = false;
  double chi2_at_fit_slip = 0.0;  // chi2 - min chi2 at the fit's own slip of the peak
  std::vector<std::pair<std::string, double>> best_values;  // the six candidates at the best grid point
  std::vector<double> slip, delta_chi2;  // the profile, by increasing slip
};
SlipAtPeakProfile profile_slip_at_peak(const MfFitResult& fit, MfDirection dir, const TirFile& nominal,
                                       const std::vector<MfSample>& samples, double fz, double level_sigma);

// Fitted curve against the tire rig (the plant's tire swept at a load).
struct RigComparison {
  double fz_N = 0.0;
  double rmse_percent_of_peak = 0.0;  // over |slip| in [0, excited_slip_max]
  double mu_peak_true = 0.0, mu_peak_fit = 0.0, mu_peak_error_percent = 0.0;
  double slip_at_peak_true = 0.0, slip_at_peak_fit = 0.0, slip_at_peak_error_percent = 0.0;
};

struct ExtractEntry {
  std::string name;       // "f", "r" or "fl" ...
  int samples = 0;        // samples selected
  int excited = 0;        // of which excited
  bool fitted = false;
  std::string why_not;    // when not fitted
  double fz_ref_N = 0.0;  // per-tire load of the reported peak (mean of the samples)
  double excited_slip_max = 0.0;
  MfPeakEstimate peak;
  // The data reach the fitted peak: the largest excited |slip| is at least
  // the fitted slip of the peak. When not, the peak is an extrapolation:
  // extract.json reports mu_peak null with the lower bound below.
  // With profile_slip_at_peak: also the profile interval of the slip of the
  // peak must close inside the excited range (the data rule out a peak
  // beyond it).
  bool peak_reached = false;
  SlipAtPeakProfile slip_profile;
  MfCurvePoint mu_at_slip_max;  // fitted curve at excited_slip_max and fz_ref
  double mu_peak_lower_bound = 0.0;  // mu_at_slip_max.mu - level x sigma
  MfFitResult fit;
  std::vector<RigComparison> rig;  // at 0.7, 1.0, 1.3 x fz_ref
};

struct AligningMomentCheck {
  std::string name;  // fl, fr
  bool available = false;
  std::string why_not;
  double rmse_Nm = 0.0, max_abs_true_Nm = 0.0, rmse_percent_of_max = 0.0, correlation = 0.0;
  int samples = 0;
};

struct ExtractResult {
  std::vector<ExtractSample> lateral, longitudinal;
  std::array<ExtractEntry, 2> axle;   // lateral, f r
  std::array<ExtractEntry, 4> wheel;  // longitudinal, fl fr rl rr
  std::array<AligningMomentCheck, 2> mz;
  double road_mu = 1.0;  // the road friction the rig uses (rig_road_mu, else median mu_W_true, else 1)
  bool road_mu_assumed = false;  // neither given nor in the series: 1 assumed
  TirFile fitted;        // nominal with the pooled fits' keys replaced
  std::vector<std::pair<std::string, double>> fitted_values;
};

// `nominal`: the fit's start and the values of the coefficients it holds;
// `rig`: the tire the fit is compared against (the plant's). The first form
// uses the nominal as the rig (the usual case: the vehicle's own tire).
ExtractResult run_extract(const ExtractSeries& s, const TirFile& nominal, const ExtractOptions& opt);
ExtractResult run_extract(const ExtractSeries& s, const TirFile& nominal, const TirFile& rig,
                          const ExtractOptions& opt);

// Writes extract.json, fitted.tir, samples.csv, rig.json, mz.csv into out.
void write_extract(const std::string& out, const ExtractResult& r, const std::string& nominal_tir_path,
                   const ExtractOptions& opt);

// Writes, for the seed's Figure 1 and its twin (griplab plot): paths.csv
// (t, vx and each wheel's alpha, kappa, fz, fx, fy, mz, true and estimated,
// NaN where the source lacks them) from the source table of `dir`, and
// surface_lateral.csv / surface_longitudinal.csv (columns slip, fz, force:
// |Fy| or |Fx| of the pure-slip Magic Formula of `tire` on a road of
// friction road_mu over a grid of |slip| and load).
void write_extract_paths(const std::string& dir, const std::string& out, const TirFile& tire, double road_mu);

}  // namespace griplab
