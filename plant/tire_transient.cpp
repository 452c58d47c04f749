#include "plant/tire_transient.hpp"

#include <algorithm>
#include <cmath>

namespace griplab {

namespace {

// x(dt) of dx/dt = s - lambda x: x e^{-lambda dt} + s (1 - e^{-lambda dt}) / lambda.
double relax(double x, double s, double lambda, double dt) {
  const double ld = lambda * dt;
  if (ld < 1e-9) return x + s * dt;
  const double e = -std::expm1(-ld);  // 1 - e^{-lambda dt}
  return x * (1.0 - e) + s * e / lambda;
}

}  // namespace

TireSlip tire_transient_step(const TireTransientParams& p, double vx, double vy, double sx, double dt,
                             TireTransientState* st) {
  const double speed = std::abs(vx);
  const double w = std::max(0.0, 1.0 - speed / p.v_low);
  const double lx = speed / p.sigma_x + w * std::abs(sx) / (p.sigma_x * p.kappa_sat);
  const double ly = speed / p.sigma_y + w * std::abs(vy) / (p.sigma_y * p.alpha_sat);
  const double u0 = st->u, v0 = st->v;
  st->u = relax(u0, sx, lx, dt);
  st->v = relax(v0, vy, ly, dt);
  if (w > 0.0) {
    // Below v_low the deflection is a carcass spring, bounded by what the
    // friction can hold: the bound closes from sigma (|kappa'| = 1) at v_low
    // to sigma kappa_sat at rest, so a wheel that locks down to standstill
    // does not keep a sliding-size deflection.
    const double ux = p.sigma_x * (p.kappa_sat + (1.0 - p.kappa_sat) * (1.0 - w));
    const double uy = p.sigma_y * (p.alpha_sat + (1.0 - p.alpha_sat) * (1.0 - w));
    st->u = std::clamp(st->u, -ux, ux);
    st->v = std::clamp(st->v, -uy, uy);
  }
  const double damp = p.tau * w / dt;
  TireSlip s;
  s.kappa = (st->u + damp * (st->u - u0)) / p.sigma_x;
  s.alpha = std::atan((st->v + damp * (st->v - v0)) / p.sigma_y);
  return s;
}

}  // namespace griplab
