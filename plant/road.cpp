#include "plant/road.hpp"

#include <cmath>

#include "common/error.hpp"

namespace griplab {

std::optional<double> named_surface_mu(const std::string& name) {
  if (name == "dry_asphalt") return 1.0;
  if (name == "wet_asphalt") return 0.7;
  if (name == "snow") return 0.3;
  if (name == "ice") return 0.1;
  return std::nullopt;
}

namespace {

// `mu` and/or `surface` of one object; `fallback` when neither is given
// (nullopt: one of them is required).
double read_mu(JsonObject& o, std::optional<double> fallback) {
  std::optional<double> mu, named;
  if (o.has("mu")) {
    mu = o.number("mu");
    if (!(*mu > 0.0 && *mu <= 2.0)) o.fail("mu", "expected a friction factor in (0, 2], got " + Json(*mu).dump());
  }
  if (o.has("surface")) {
    const std::string s = o.string("surface");
    named = named_surface_mu(s);
    if (!named) o.fail("surface", "expected one of dry_asphalt, wet_asphalt, snow, ice, got '" + s + "'");
  }
  if (mu && named && std::abs(*mu - *named) > 1e-9)
    o.fail("mu", "disagrees with surface (" + Json(*named).dump() + "); give one of them");
  if (mu) return *mu;
  if (named) return *named;
  if (fallback) return *fallback;
  o.fail("mu", "missing, expected mu or surface");
}

}  // namespace

RoadConfig parse_road(JsonObject& road) {
  RoadConfig c;
  c.mu = read_mu(road, 1.0);
  if (road.has("patches")) {
    const Json& arr = road.raw("patches");
    if (!arr.is_array()) road.fail("patches", "expected an array of objects, got " + json_type_name(arr));
    for (std::size_t i = 0; i < arr.size(); ++i) {
      JsonObject p(arr[i], road.file(), road.key_path("patches[" + std::to_string(i) + "]"));
      RoadPatch patch;
      patch.mu = read_mu(p, std::nullopt);
      patch.x_from = p.number_or("x_from_m", patch.x_from);
      patch.x_to = p.number_or("x_to_m", patch.x_to);
      if (!(patch.x_to > patch.x_from)) p.fail("x_to_m", "expected x_to_m > x_from_m");
      const std::string side = p.string_or("side", "both");
      if (side == "both") patch.side = RoadPatch::Side::kBoth;
      else if (side == "left") patch.side = RoadPatch::Side::kLeft;
      else if (side == "right") patch.side = RoadPatch::Side::kRight;
      else p.fail("side", "expected one of left, right, both, got '" + side + "'");
      p.finish();
      c.patches.push_back(patch);
    }
  }
  road.finish();
  return c;
}

Road::Road(RoadConfig config) : config_(std::move(config)) {}

double Road::mu_at(double x, double y) const {
  double mu = config_.mu;
  for (const RoadPatch& p : config_.patches) {
    if (x < p.x_from || x >= p.x_to) continue;
    if (p.side == RoadPatch::Side::kLeft && y < 0.0) continue;
    if (p.side == RoadPatch::Side::kRight && y >= 0.0) continue;
    mu = p.mu;
  }
  return mu;
}

RoadScale Road::at(double x, double y) const { return road_for_mu(mu_at(x, y)); }

}  // namespace griplab
