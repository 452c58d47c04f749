// Noise identification from a sensor log (a sequence of SensorFrames).
//
// Sensor noise: the log is cut into windows of `window_s`; the steadiest
// window is the one whose ax, ay, r (and wheel speeds) have the smallest sum
// of second-difference spread normalised by the whole log's. In it, each
// channel's white-noise standard deviation comes from its second differences
// d_k = y_{k+1} - 2 y_k + y_{k-1} of consecutive fresh samples (var d = 6
// sigma^2 for white noise; linear trends and a constant bias cancel), robustly
// sigma = 1.4826 MAD(d) / sqrt(6). Quantisation adds q^2/12 (not removed).
// Wheel speeds: noise proportional to speed in a tooth-wheel sensor, so the
// value is for the segment's speed (README.md, "Noise identification").
//
// Process noise: innovation-based maximum likelihood. With the identified R
// (or, with sensor_noise = false, the R of `base`: the sensor specification),
// the estimator (TireForceEstimator) runs over the log for multipliers m_j of
// the intensity groups (q_dfx, q_dfy, q_v, q_r, q_phi, q_omega); the score is the
// innovation log-likelihood
//   L = -1/2 sum_k [ nu_k' S_k^-1 nu_k + sum_i ln S_k,ii ]
// (ln det S_k replaced by the sum of the logs of its diagonal, which the
// filter reports; exact when the fused channels' innovations are
// uncorrelated). Coordinate search over a log grid, `sweeps` passes.
// Units: SI; the result is in the keys of parse_estimator_keys.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "common/frames.hpp"
#include "common/json_io.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

struct NoiseIdentOptions {
  double window_s = 1.0;
  bool process_noise = true;
  // false: keep base's measurement noise (the sensor specification the
  // filter is given) and identify only the process noise against it.
  bool sensor_noise = true;
  std::vector<double> grid = {0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0};
  int sweeps = 2;
};

struct SensorNoiseEstimate {
  double t_from = 0.0, t_to = 0.0;  // the steady segment, s
  // Standard deviations (SI); NaN when the channel had too few samples.
  double sigma_ax = 0.0, sigma_ay = 0.0, sigma_r = 0.0, sigma_p = 0.0, sigma_omega = 0.0, sigma_vx = 0.0, sigma_vy = 0.0;
  double mean_speed = 0.0;  // mean wheel-speed x radius in the segment, m/s (0 if none)
};

struct NoiseIdentResult {
  SensorNoiseEstimate sensor;
  // Estimator keys (parse_estimator_keys) with their identified values.
  std::vector<std::pair<std::string, double>> keys;
  double log_likelihood = 0.0;  // at the optimum (0 when process noise was not identified)
  std::vector<std::string> notes;
  Json noise_file() const;      // {"sigma_ax_mps2": .., "q_dfx_N2_per_s3": .., ...}
};

// Sensor noise from the steadiest window.
SensorNoiseEstimate identify_sensor_noise(const std::vector<SensorFrame>& frames, double window_s, double wheel_radius);

// Both; `base` gives the model and the starting intensities.
NoiseIdentResult identify_noise(const std::vector<SensorFrame>& frames, const EstimatorParams& base,
                                const NoiseIdentOptions& opt = {});

// The innovation log-likelihood of a pass of the estimator over the frames.
double innovation_log_likelihood(const std::vector<SensorFrame>& frames, const EstimatorParams& p);

}  // namespace griplab
