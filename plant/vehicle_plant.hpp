// The truth plant: an ODE multibody vehicle with Magic Formula tires.
//
// Bodies: the sprung mass (chassis) and four wheels. Each wheel hangs from the
// chassis by an ODE hinge-2 joint: axis 1 fixed in the chassis (vertical),
// free to slide along it (the suspension travel, with explicit spring,
// damper, bump stops and anti-roll bar forces) and held at the road-wheel
// steer angle about it; axis 2 is the spin axis. Roll centre: a vertical
// slider puts the kinematic roll centre on the ground; a jacking force pair
// 2 Fy h_rc / t between chassis and wheel (the force line from the contact
// patch through the roll centre) moves it to roll_center_height.
// Brakes act through the spin axis as an ODE joint motor (target speed 0,
// force limit = brake torque), so a wheel can lock exactly and a stopped car
// stays stopped. Drive torque acts on the spin axis through an open
// differential (equal torque) after a first-order engine lag.
// Tires are not ODE contacts: each step the contact point on the road plane,
// the contact-patch velocity in the wheel frame, transient slip through the
// deflection (relaxation-length) states, the normal load from the tire's
// vertical stiffness and damping (>= 0), and Magic Formula forces and moments
// at the contact point with the road friction under that wheel.
// Equations: README.md ("The truth plant"). Units SI; frames as in common/frames.hpp.
#pragma once

#include <memory>
#include <optional>

#include "common/frames.hpp"
#include "common/vehicle_params.hpp"
#include "plant/road.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

struct PlantConfig {
  VehicleParams vehicle;   // tire-dependent defaults are filled from the .tir
  // The tire's property file; empty: loaded from vehicle.tire_file. Lets a
  // caller hand over an already parsed (or modified) .tir.
  std::optional<TirFile> tire;
  RoadConfig road;
  double dt = 1e-3;            // plant step, s
  double initial_speed = 0.0;  // m/s along +x: wheels rolling freely, suspension at static equilibrium
  double initial_yaw = 0.0;    // rad
  bool quick_step = false;     // dWorldQuickStep instead of dWorldStep
  int quick_step_iterations = 20;
};

class VehiclePlant {
 public:
  explicit VehiclePlant(const PlantConfig& config);
  ~VehiclePlant();
  VehiclePlant(const VehiclePlant&) = delete;
  VehiclePlant& operator=(const VehiclePlant&) = delete;

  // Advances one dt: brake hydraulics, steering, powertrain, tires, ODE step.
  // No allocation.
  void step(const Actuation& act);

  const TruthFrame& truth() const;  // after the last step (and after construction)
  const MagicFormula& tire() const;
  const VehicleParams& vehicle() const;  // with the tire defaults applied
  const Road& road() const;
  double dt() const;

  // Static normal load of each wheel at the initial equilibrium, N.
  const PerWheel<double>& static_fz() const;
  // Effective rolling radius of each wheel at its static load, m.
  const PerWheel<double>& static_rolling_radius() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace griplab
