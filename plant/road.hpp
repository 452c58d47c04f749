// Road friction field (SPEC "The scenario file", key "road").
//
// A flat road (the plane z = 0 of the road frame: x along the start heading,
// y to the left). Friction is a field mu(x, y): the uniform `mu`, overridden
// by `patches` (x range [x_from, x_to) and side y > 0 "left", y < 0 "right",
// or both; a later patch overrides an earlier one where they overlap).
// `mu` is the Magic Formula road friction factor (LMUX, LMUY scale, SPEC):
// 1.0 is the surface the .tir was measured on. The curve's shape follows the
// friction through the tire's road family road_for_mu(mu) (the slip
// stiffness falls with mu, so the slip of peak force falls on snow and ice).
// Named surfaces: dry_asphalt 1.0, wet_asphalt 0.7, snow 0.3, ice 0.1.
#pragma once

#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "common/json_io.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

struct RoadPatch {
  enum class Side { kBoth, kLeft, kRight };
  double mu = 1.0;
  double x_from = -std::numeric_limits<double>::infinity();  // m, inclusive
  double x_to = std::numeric_limits<double>::infinity();     // m, exclusive
  Side side = Side::kBoth;
};

struct RoadConfig {
  double mu = 1.0;                 // friction factor of the whole road
  std::vector<RoadPatch> patches;  // later ones override earlier ones
};

// Friction factor of a named surface, or nullopt for an unknown name.
std::optional<double> named_surface_mu(const std::string& name);

// Parses SPEC's "road" object: `mu` and/or `surface` (a named surface sets mu;
// both given must agree within 1e-9, else InputError), `patches` (array of
// objects with `mu` or `surface`, optional `x_from_m`, `x_to_m`,
// `side` = left | right | both). Unknown keys, x_to_m <= x_from_m,
// mu outside (0, 2] -> InputError naming the key.
RoadConfig parse_road(JsonObject& road);

class Road {
 public:
  explicit Road(RoadConfig config);

  // Friction under a point of the road (road-frame x, y in m): no allocation.
  double mu_at(double x, double y) const;
  // The tire's RoadScale there: road_for_mu(mu_at(x, y)).
  RoadScale at(double x, double y) const;

  const RoadConfig& config() const { return config_; }

 private:
  RoadConfig config_;
};

}  // namespace griplab
