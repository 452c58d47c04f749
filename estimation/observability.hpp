// Local observability of the 21-state estimation model (estimation_model.hpp)
// for a named sensor set, at an operating point.
//
// Method: the observability Gramian of the model linearised along its own
// trajectory from the operating point (inputs held), over a window T:
//   Phi_0 = I, Phi_{k+1} = exp(F(x_k) h) Phi_k,   x_{k+1} = RK4(f, x_k, h)
//   W = sum_k Phi_k' H_k' R^-1 H_k Phi_k            (H_k, F at x_k; R of the params)
// W is the Fisher information about x(0) from noise-free dynamics and the
// sensor noise R; its null space is the locally unobservable subspace
// (equivalently the null space of the observability matrix [H; H F; ...]).
// States are scaled by a resolution s_i (0.1 m/s, 2 mrad/s, 2 mrad, 0.1 rad/s,
// 50 N, 5 kN/s) and a weak prior (100 s_i)^-2 keeps W invertible. For a group
// G of states (or derived quantities g = G x, the slips by their kinematic
// gradients), the information is the Schur complement I_G = (G C G')^-1 with
// C = (W + prior)^-1, in scaled units. Its rank is the number of directions
// resolved to better than the scale (eigenvalue >= 1) and its condition number
// sqrt(lambda_max / lambda_min). Units SI.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "common/json_io.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab {

// A sensor set: bit c = measurement channel c (EstChannel) is present.
// Names: ax, ay, r, p, omega (all four), omega_fl..omega_rr, vx, vy.
std::uint32_t parse_sensor_set(const std::string& comma_list);  // InputError on an unknown name
std::string sensor_set_name(std::uint32_t channels);
inline constexpr std::uint32_t kSeedSensorSet = 0xFFu;  // ax, ay, r, p, four wheel speeds

struct OperatingPoint {
  std::string name;
  Eigen::Matrix<double, kEstimatorStates, 1> x = Eigen::Matrix<double, kEstimatorStates, 1>::Zero();
  EstInput u{};
};

// Straight braking (25 m/s, 0.6 g, brake torque balancing the wheels) and
// steady cornering (20 m/s, 4 m/s^2, forces in equilibrium), for the vehicle.
std::vector<OperatingPoint> standard_operating_points(const EstimatorParams& p);

struct ObservabilityOptions {
  double window = 1.0;  // s
  double dt = 0.005;    // s (sample interval of every channel)
};

struct GroupObservability {
  std::string name;       // "motion (vx vy r p phi)", ...
  int size = 0;
  int rank = 0;           // directions resolved to better than their scale
  double condition = 0.0; // sqrt(lambda_max / lambda_min) of the scaled group information
  std::string worst;      // the member with the largest standard deviation
  double worst_std = 0.0; // its standard deviation, SI
  bool derived = false;   // slips: functions of the states
};

struct ObservabilityReport {
  std::string point;
  std::uint32_t sensors = 0;
  int rank = 0;  // of the whole 21-state information (scaled, eigenvalue >= 1)
  std::vector<GroupObservability> groups;
};

ObservabilityReport analyse_observability(const EstimatorParams& p, const OperatingPoint& op, std::uint32_t sensors,
                                          const ObservabilityOptions& opt = {});

// The Gramian itself (unscaled, SI), for tests.
Eigen::Matrix<double, kEstimatorStates, kEstimatorStates> observability_gramian(const EstimatorParams& p,
                                                                                const OperatingPoint& op,
                                                                                std::uint32_t sensors,
                                                                                const ObservabilityOptions& opt = {});

Json observability_json(const std::vector<ObservabilityReport>& reports);

}  // namespace griplab
