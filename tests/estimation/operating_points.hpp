// Shared by the estimation-model tests: the sedan's estimator parameters and
// the operating points at which the Jacobians are checked (cruise, low speed
// near wheel lock, combined braking and cornering).
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "estimation/ekbf.hpp"
#include "estimation/estimation_model.hpp"
#include "estimation/estimator_params.hpp"

namespace griplab::test {

inline EstimatorParams sedan_estimator_params() {
  return estimator_params_from_vehicle(load_vehicle_file(std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json"));
}

struct OperatingPoint {
  std::string name;
  Ekbf<EstimationModel>::StateVec x;
  EstInput u;
};

inline std::vector<OperatingPoint> operating_points() {
  std::vector<OperatingPoint> ops;
  {
    OperatingPoint o{"cruise", Ekbf<EstimationModel>::StateVec::Zero(), {}};
    o.x(EstimationModel::kVx) = 25.0;
    for (int w = 0; w < 4; ++w) o.x(EstimationModel::kOmega + w) = 25.0 / 0.344;
    for (int w = 0; w < 4; ++w) o.x(EstimationModel::kFx + w) = -60.0;
    ops.push_back(o);
  }
  {
    OperatingPoint o{"low_speed_near_lock", Ekbf<EstimationModel>::StateVec::Zero(), {}};
    o.x(EstimationModel::kVx) = 1.0;
    o.x(EstimationModel::kVy) = 0.02;
    o.x(EstimationModel::kR) = 0.01;
    for (int w = 0; w < 4; ++w) o.x(EstimationModel::kOmega + w) = 0.3 + 0.2 * w;  // inside tanh's linear part
    for (int w = 0; w < 4; ++w) o.x(EstimationModel::kFx + w) = -2500.0;
    o.u.brake_torque = {1200.0, 1200.0, 600.0, 600.0};
    o.u.fz = {4400.0, 4300.0, 2700.0, 2600.0};  // rolling resistance inside tanh's linear part (omega R / v_rr 2..6)
    ops.push_back(o);
  }
  {
    OperatingPoint o{"braking_and_cornering", Ekbf<EstimationModel>::StateVec::Zero(), {}};
    o.x(EstimationModel::kVx) = 18.0;
    o.x(EstimationModel::kVy) = -0.6;
    o.x(EstimationModel::kR) = 0.35;
    o.x(EstimationModel::kP) = 0.05;
    o.x(EstimationModel::kPhi) = 0.04;
    const double om[4] = {45.0, 50.0, 48.0, 51.0};
    const double fx[4] = {-3500.0, -4200.0, -1500.0, -2100.0};
    for (int w = 0; w < 4; ++w) {
      o.x(EstimationModel::kOmega + w) = om[w];
      o.x(EstimationModel::kFx + w) = fx[w];
      o.x(EstimationModel::kDFx + w) = 2000.0 * (w + 1);
    }
    o.x(EstimationModel::kFy + 0) = 5200.0;
    o.x(EstimationModel::kFy + 1) = 3900.0;
    o.x(EstimationModel::kDFy + 0) = -1000.0;
    o.u.steer0 = {0.06, 0.055, 0.0, 0.0};
    o.u.brake_torque = {1400.0, 1400.0, 700.0, 700.0};
    o.u.drive_torque = {0.0, 0.0, 50.0, 50.0};
    o.u.pitch_offset = 0.012;  // the pitch dynamics' pitch above the quasi-static one
    o.u.fz = {3200.0, 6100.0, 1900.0, 3600.0};  // unequal loads: the Fy split and the rolling resistance
    ops.push_back(o);
  }
  return ops;
}

// F and H by central differences of the model at (x, u), each state's step
// `rel_step` times max(1, |x_j|).
inline void central_difference_jacobians(const EstimationModel& model, const Ekbf<EstimationModel>::StateVec& x,
                                         const EstInput& u, double rel_step, Ekbf<EstimationModel>::StateMat* F,
                                         Ekbf<EstimationModel>::MeasJac* H) {
  using Filter = Ekbf<EstimationModel>;
  for (int j = 0; j < EstimationModel::kN; ++j) {
    const double hj = rel_step * std::max(1.0, std::abs(x(j)));
    Filter::StateVec xp = x, xm = x, fp, fm;
    Filter::MeasVec zp, zm;
    xp(j) += hj;
    xm(j) -= hj;
    model.evaluate(xp, u, &fp, &zp);
    model.evaluate(xm, u, &fm, &zm);
    F->col(j) = (fp - fm) / (2.0 * hj);
    H->col(j) = (zp - zm) / (2.0 * hj);
  }
}

}  // namespace griplab::test
