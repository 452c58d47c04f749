// The truth plant against independent closed forms (issue 3): static loads,
// free rolling and coast-down, locked-wheel deceleration, steady cornering
// (linear bicycle model and lateral load transfer), straight braking, a
// stopped car, and a random property test.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "common/units.hpp"
#include "plant/vehicle_plant.hpp"

namespace griplab {
namespace {

const std::string kSedan = std::string(GRIPLAB_SOURCE_DIR) + "/data/vehicles/sedan.json";

PlantConfig sedan(double speed, double mu = 1.0) {
  PlantConfig c;
  c.vehicle = load_vehicle_file(kSedan);
  c.road.mu = mu;
  c.initial_speed = speed;
  return c;
}

Actuation brake_all(double pressure) {
  Actuation a;
  a.pressure_cmd.fill(pressure);
  return a;
}

double sum(const PerWheel<double>& x) { return x[0] + x[1] + x[2] + x[3]; }

TEST(VehiclePlant, StaticLoadsSumToWeightAndSplitByCgPosition) {
  VehiclePlant plant(sedan(0.0));
  for (int i = 0; i < 2000; ++i) plant.step(Actuation{});
  const TruthFrame& t = plant.truth();
  const VehicleParams& v = plant.vehicle();
  const double mg = v.mass * kGravity, L = v.wheelbase();
  EXPECT_NEAR(sum(t.fz) / mg, 1.0, 0.005);
  EXPECT_NEAR((t.fz[kFL] + t.fz[kFR]) / mg, v.b / L, 0.01 * v.b / L);
  EXPECT_NEAR((t.fz[kRL] + t.fz[kRR]) / mg, v.a / L, 0.01 * v.a / L);
  EXPECT_NEAR(t.fz[kFL], t.fz[kFR], 1e-6 * mg);
}

TEST(VehiclePlant, FreeRollingWheelSpeedsAndCoastDown) {
  const double v0 = 30.0;
  VehiclePlant plant(sedan(v0));
  const VehicleParams& v = plant.vehicle();
  const MagicFormula& tire = plant.tire();
  for (int i = 0; i < 500; ++i) plant.step(Actuation{});
  // Wheel speed against V / R_e at the static load (the tire's own R_e).
  const TruthFrame& t = plant.truth();
  for (int w = 0; w < kNumWheels; ++w) {
    const double fz = v.static_fz(axle_of(w));
    const double re = tire.effective_rolling_radius(fz, t.vx / tire.unloaded_radius());
    EXPECT_NEAR(t.omega[w] * re / t.vx, 1.0, 0.005) << kWheelNames[w];
  }
  // Coast-down: (m + sum I / R_e^2) dv/dt = -rho CdA v^2 / 2 - f_r m g,
  // integrated in closed form (tan) over 5 s.
  const double re = tire.effective_rolling_radius(v.static_fz(kFront), t.vx / tire.unloaded_radius());
  const double meff = v.mass + 4.0 * v.wheel_inertia / (re * re);
  const double ka = 0.5 * v.air_density * v.drag_area / meff, kr = v.rolling_resistance * v.mass * kGravity / meff;
  const double s = std::sqrt(ka * kr), u0 = t.vx;
  const double T = 5.0;
  const double u_pred = std::sqrt(kr / ka) * std::tan(std::atan(u0 * std::sqrt(ka / kr)) - s * T);
  for (int i = 0; i < 5000; ++i) plant.step(Actuation{});
  const double dv_sim = u0 - plant.truth().vx, dv_pred = u0 - u_pred;
  EXPECT_NEAR(dv_sim / dv_pred, 1.0, 0.03) << "sim " << dv_sim << " pred " << dv_pred;
  std::printf("coast-down 5 s: speed loss sim %.4f closed form %.4f m/s (ratio %.4f)\n", dv_sim, dv_pred, dv_sim / dv_pred);
  EXPECT_NEAR(plant.truth().y, 0.0, 0.02);
}

// Locked-wheel deceleration: each wheel slides at kappa = -1 with the tire's
// sliding force at its load, the loads shifted forward by m a h / L.
double locked_decel_closed_form(const VehiclePlant& plant, double v_mid, const RoadScale& road) {
  const VehicleParams& v = plant.vehicle();
  double a = 0.7 * road.mu * kGravity;
  for (int it = 0; it < 50; ++it) {
    const double dfz = 0.5 * v.mass * a * v.cg_height / v.wheelbase();
    double f = 0.0;
    for (int w = 0; w < kNumWheels; ++w) {
      const double fz = v.static_fz(axle_of(w)) + (axle_of(w) == kFront ? dfz : -dfz);
      f += std::abs(plant.tire().eval_d(fz, -1.0, 0.0, 0.0, v_mid, road, false).fx);
    }
    f += 0.5 * v.air_density * v.drag_area * v_mid * v_mid;
    a = f / v.mass;
  }
  return a;
}

void check_locked_wheels(double mu, double dt = 1e-3) {
  PlantConfig c = sedan(25.0, mu);
  c.dt = dt;
  VehiclePlant plant(c);
  const Actuation a = brake_all(plant.vehicle().max_pressure);
  double t20 = -1, t8 = -1;
  bool locked_exactly = true;
  while (plant.truth().vx > 5.0 && plant.truth().t < 20.0) {
    plant.step(a);
    const TruthFrame& t = plant.truth();
    if (t20 < 0 && t.vx <= 20.0) t20 = t.t;
    if (t8 < 0 && t.vx <= 8.0) t8 = t.t;
    if (t20 > 0 && t8 < 0)
      for (int w = 0; w < kNumWheels; ++w) locked_exactly = locked_exactly && std::abs(t.omega[w]) < 1e-6;
  }
  ASSERT_GT(t20, 0.0);
  ASSERT_GT(t8, t20);
  EXPECT_TRUE(locked_exactly) << "a wheel turned while the brake torque exceeded the tire's";
  const double a_sim = 12.0 / (t8 - t20);
  const double a_pred = locked_decel_closed_form(plant, 14.0, road_for_mu(mu));
  EXPECT_NEAR(a_sim / a_pred, 1.0, 0.05) << "mu " << mu << " sim " << a_sim << " pred " << a_pred;
  std::printf("locked wheels mu %.2f dt %g: decel sim %.4f closed form %.4f m/s^2 (ratio %.4f)\n", mu, dt, a_sim, a_pred, a_sim / a_pred);
}

TEST(VehiclePlant, LockedWheelsDecelerateAtTheSlidingFriction) {
  check_locked_wheels(1.0);
  check_locked_wheels(0.3);
  check_locked_wheels(0.7, 2e-3);  // another plant step
}

TEST(VehiclePlant, StraightBrakingKeepsYawRateBelowATenthOfADegreePerSecond) {
  VehiclePlant plant(sedan(25.0));
  const Actuation a = brake_all(bar_to_pa(40.0));
  double rmax = 0.0;
  while (plant.truth().vx > 2.0 && plant.truth().t < 10.0) {
    plant.step(a);
    rmax = std::max(rmax, std::abs(plant.truth().r));
  }
  EXPECT_LT(plant.truth().t, 10.0);
  EXPECT_LT(rad_to_deg(rmax), 0.1);
  EXPECT_LT(std::abs(plant.truth().y), 0.05);
}

TEST(VehiclePlant, StoppedCarWithBrakesOnStaysPut) {
  VehiclePlant plant(sedan(10.0));
  const Actuation a = brake_all(bar_to_pa(60.0));
  while (std::abs(plant.truth().vx) > 1e-3 && plant.truth().t < 10.0) plant.step(a);
  for (int i = 0; i < 1000; ++i) plant.step(a);  // settle (pitch, carcass)
  const double x0 = plant.truth().x, y0 = plant.truth().y;
  for (int i = 0; i < 5000; ++i) plant.step(a);
  EXPECT_LT(std::hypot(plant.truth().x - x0, plant.truth().y - y0), 1e-3);
  for (int w = 0; w < kNumWheels; ++w) EXPECT_LT(std::abs(plant.truth().omega[w]), 1e-6) << kWheelNames[w];
}

TEST(VehiclePlant, StandingCarWithoutBrakesDoesNotCreepOrChatter) {
  VehiclePlant plant(sedan(0.0));
  for (int i = 0; i < 1000; ++i) plant.step(Actuation{});
  const double x0 = plant.truth().x;
  double fx_max = 0.0;
  for (int i = 0; i < 5000; ++i) {
    plant.step(Actuation{});
    for (int w = 0; w < kNumWheels; ++w) fx_max = std::max(fx_max, std::abs(plant.truth().fx[w]));
  }
  EXPECT_LT(std::abs(plant.truth().x - x0), 1e-3);
  EXPECT_LT(fx_max, 5.0);  // N: no residual force oscillation at standstill
}

// Steady cornering on a constant radius at ay < 2 m/s^2, roll and compliance
// steer switched off (the bicycle model has neither). The closed forms are
// the linear ones (Milliken & Milliken, Race Car Vehicle Dynamics, ch. 5 and
// 18) with the plant's linear second-order terms written out:
// - roll gradient phi / ay = ms h' / (K_f + K_r - ms g h' - sum(Fz) R_l),
//   K = suspension (springs + bar) in series with the tires, h' = sprung CG
//   above the roll axis, the last term the lateral shift of the contact points
//   of wheels that roll with the body (rigid-disc contact, ISO C point);
// - per axle Fy = C alpha + K_gamma phi (camber thrust of wheels that roll
//   with the body) and the aligning moments Mz = -t_p Fy in the yaw balance;
// - load transfer dFz t = share of the elastic roll moment (ms ay h' +
//   ms g h' phi) by roll stiffness + ms_axle ay h_rc + 2 mu ay z_w + sum(Fz) R_l phi.
// Every stiffness comes from the tire model at the static loads (slopes by
// central differences), every geometry from the vehicle file.
struct CorneringClosedForm {
  double gain = 0.0;              // r / delta
  double roll_gradient = 0.0;     // rad per m/s^2
  PerAxle<double> dfz{};          // per-wheel load transfer of each axle, N
};

CorneringClosedForm cornering_closed_form(const VehiclePlant& plant, double V, double ay) {
  const VehicleParams& v = plant.vehicle();
  const MagicFormula& tire = plant.tire();
  const double L = v.wheelbase(), g = kGravity, R0 = tire.unloaded_radius(), eps = 1e-3;
  const double ms = v.sprung_mass();
  PerAxle<double> zw{}, kphi{}, C{}, Kg{}, tp{};
  double mz = 0.0, fz_rl = 0.0;
  for (int ax = 0; ax < kNumAxles; ++ax) {
    const double fz = v.static_fz(ax);
    zw[ax] = R0 - fz / v.tire_vertical_stiffness;
    mz += 2.0 * v.unsprung_mass[ax] * zw[ax];
    fz_rl += 2.0 * fz * zw[ax];
    const double t2 = v.track[ax] * v.track[ax];
    const double ksusp = 0.5 * v.spring[ax] * t2 + v.antiroll[ax], ktire = 0.5 * v.tire_vertical_stiffness * t2;
    kphi[ax] = 1.0 / (1.0 / ksusp + 1.0 / ktire);
    for (bool mirror : {false, true}) {
      const double cy = -(tire.eval_d(fz, 0, eps, 0, V, {}, mirror).fy - tire.eval_d(fz, 0, -eps, 0, V, {}, mirror).fy) / (2 * eps);
      const double cm = (tire.eval_d(fz, 0, eps, 0, V, {}, mirror).mz - tire.eval_d(fz, 0, -eps, 0, V, {}, mirror).mz) / (2 * eps);
      const double kg = (tire.eval_d(fz, 0, 0, eps, V, {}, mirror).fy - tire.eval_d(fz, 0, 0, -eps, V, {}, mirror).fy) / (2 * eps);
      C[ax] += cy;
      Kg[ax] += kg;
      tp[ax] += 0.5 * cm / cy;
    }
  }
  const double hs = (v.mass * v.cg_height - mz) / ms;
  const double xs = -(2.0 * v.unsprung_mass[kFront] * v.a - 2.0 * v.unsprung_mass[kRear] * v.b) / ms;
  const double bs = v.b + xs;  // sprung COM to the rear axle
  const double hra = v.roll_center_height[kRear] + (v.roll_center_height[kFront] - v.roll_center_height[kRear]) * bs / L;
  const double hp = hs - hra;
  CorneringClosedForm out;
  out.roll_gradient = ms * hp / (kphi[kFront] + kphi[kRear] - ms * g * hp - fz_rl);
  const double phi = out.roll_gradient * ay;
  // Axle forces with the aligning moments in the yaw balance, then slip angles.
  const double den = L + tp[kRear] - tp[kFront];
  const double fyf = v.mass * ay * (v.b + tp[kRear]) / den, fyr = v.mass * ay * (v.a - tp[kFront]) / den;
  const double af = (fyf - Kg[kFront] * phi) / C[kFront], ar = (fyr - Kg[kRear] * phi) / C[kRear];
  const double r = ay / V;
  // Roll steer and compliance steer move the axles' steer angles.
  const double steer_f = v.roll_steer[kFront] * phi + v.compliance_steer[kFront] * fyf;
  const double steer_r = v.roll_steer[kRear] * phi + v.compliance_steer[kRear] * fyr;
  out.gain = r / (L * r / V + af - ar - steer_f + steer_r);
  const double m_el = ms * ay * hp + ms * g * hp * phi;
  for (int ax = 0; ax < kNumAxles; ++ax) {
    const double share = kphi[ax] / (kphi[kFront] + kphi[kRear]);
    const double mass_axle = ms * (ax == kFront ? bs : L - bs) / L;
    const double moment = m_el * share + mass_axle * ay * v.roll_center_height[ax] + 2.0 * v.unsprung_mass[ax] * ay * zw[ax] +
                          2.0 * v.static_fz(ax) * zw[ax] * phi;
    out.dfz[ax] = moment / v.track[ax];
  }
  return out;
}

TEST(VehiclePlant, SteadyCorneringMatchesBicycleModelAndLoadTransfer) {
  PlantConfig c = sedan(20.0);
  c.vehicle.roll_steer = {0.0, 0.0};
  c.vehicle.compliance_steer = {0.0, 0.0};
  VehiclePlant plant(c);
  const VehicleParams& v = plant.vehicle();
  const double V = 20.0, L = v.wheelbase();
  const double delta = 0.010;  // road-wheel angle, rad
  Actuation a;
  a.steer_sw = delta * v.steering_ratio;
  double r_sum = 0, ay_sum = 0, vx_sum = 0, phi_sum = 0;
  PerWheel<double> fz_sum{};
  int n = 0;
  for (int i = 0; i < 8000; ++i) {
    const TruthFrame& t = plant.truth();
    // Speed hold: drag and rolling resistance as feed-forward plus a P term.
    a.drive_torque_cmd = (0.5 * v.air_density * v.drag_area * V * V + v.rolling_resistance * v.mass * kGravity) *
                             v.wheel_radius + 3000.0 * (V - t.vx);
    plant.step(a);
    if (i >= 6000) {
      r_sum += plant.truth().r;
      ay_sum += plant.truth().ay;
      vx_sum += plant.truth().vx;
      phi_sum += plant.truth().phi;
      for (int w = 0; w < kNumWheels; ++w) fz_sum[w] += plant.truth().fz[w];
      ++n;
    }
  }
  const double r = r_sum / n, ay = ay_sum / n, vx = vx_sum / n, phi = phi_sum / n;
  ASSERT_GT(ay, 0.5);
  ASSERT_LT(ay, 2.0);
  const CorneringClosedForm cf = cornering_closed_form(plant, vx, ay);
  EXPECT_NEAR((r / delta) / cf.gain, 1.0, 0.05) << "r/delta " << r / delta << " closed form " << cf.gain;
  // The plain linear bicycle model (no trail, no camber) for the record: the
  // refinements above are a few per cent.
  const MagicFormula& tire = plant.tire();
  const double cf0 = 2.0 * std::abs(tire.kya(v.static_fz(kFront))), cr0 = 2.0 * std::abs(tire.kya(v.static_fz(kRear)));
  const double K = v.mass * (v.b / cf0 - v.a / cr0) / L;
  EXPECT_NEAR((r / delta) / (vx / (L + K * vx * vx)), 1.0, 0.10);
  EXPECT_NEAR(phi / ay / cf.roll_gradient, 1.0, 0.10) << "roll gradient " << phi / ay << " closed form " << cf.roll_gradient;

  for (int ax = 0; ax < kNumAxles; ++ax) {
    const int wl = wheel_of(ax, true), wr = wheel_of(ax, false);
    const double dfz_sim = 0.5 * (fz_sum[wr] - fz_sum[wl]) / n;  // right is outside in a left turn
    EXPECT_NEAR(dfz_sim / cf.dfz[ax], 1.0, 0.10) << kAxleNames[ax] << " sim " << dfz_sim << " closed form " << cf.dfz[ax];
  }
  // Statics: sum over axles of dFz t = m ay h + the roll-induced moments.
  const double total_sim = 0.5 * ((fz_sum[kFR] - fz_sum[kFL]) * v.track[kFront] + (fz_sum[kRR] - fz_sum[kRL]) * v.track[kRear]) / n;
  const double total_cf = cf.dfz[kFront] * v.track[kFront] + cf.dfz[kRear] * v.track[kRear];
  EXPECT_NEAR(total_sim / total_cf, 1.0, 0.05);
  EXPECT_GT(total_sim, v.mass * ay * v.cg_height);  // roll adds to m ay h, never takes away
  std::printf("cornering ay %.3f: gain sim/cf %.4f (plain bicycle %.4f), roll gradient %.4f, dFz f %.4f r %.4f, total %.4f\n", ay,
              (r / delta) / cf.gain, (r / delta) / (vx / (L + K * vx * vx)), phi / ay / cf.roll_gradient,
              0.5 * (fz_sum[kFR] - fz_sum[kFL]) / n / cf.dfz[kFront], 0.5 * (fz_sum[kRR] - fz_sum[kRL]) / n / cf.dfz[kRear],
              total_sim / total_cf);
}

// The same closed form with the sedan's roll steer and compliance steer on:
// both understeer, and the closed form accounts for them.
TEST(VehiclePlant, SteadyCorneringWithRollAndComplianceSteer) {
  VehiclePlant plant(sedan(20.0));
  const VehicleParams& v = plant.vehicle();
  const double V = 20.0, delta = 0.012;
  Actuation a;
  a.steer_sw = delta * v.steering_ratio;
  double r_sum = 0, ay_sum = 0, vx_sum = 0;
  int n = 0;
  for (int i = 0; i < 8000; ++i) {
    a.drive_torque_cmd = (0.5 * v.air_density * v.drag_area * V * V + v.rolling_resistance * v.mass * kGravity) *
                             v.wheel_radius + 3000.0 * (V - plant.truth().vx);
    plant.step(a);
    if (i >= 6000) {
      r_sum += plant.truth().r;
      ay_sum += plant.truth().ay;
      vx_sum += plant.truth().vx;
      ++n;
    }
  }
  const double r = r_sum / n, ay = ay_sum / n, vx = vx_sum / n;
  ASSERT_GT(ay, 0.5);
  ASSERT_LT(ay, 2.0);
  const CorneringClosedForm cf = cornering_closed_form(plant, vx, ay);
  EXPECT_NEAR((r / delta) / cf.gain, 1.0, 0.05) << "r/delta " << r / delta << " closed form " << cf.gain;
  std::printf("cornering with roll/compliance steer, ay %.3f: gain sim/cf %.4f\n", ay, (r / delta) / cf.gain);
}

// Split friction: braking with locked wheels on a low-mu left side yaws the
// car towards the high-mu right side (r < 0), and the friction under each
// wheel is the patch's.
TEST(VehiclePlant, SplitFrictionBrakingYawsTowardsTheHighFrictionSide) {
  PlantConfig c = sedan(20.0);
  RoadPatch left;
  left.mu = 0.2;
  left.side = RoadPatch::Side::kLeft;
  c.road.patches.push_back(left);
  VehiclePlant plant(c);
  const Actuation a = brake_all(bar_to_pa(100.0));
  for (int i = 0; i < 500; ++i) plant.step(a);
  const TruthFrame& t = plant.truth();
  EXPECT_EQ(t.mu[kFL], 0.2);
  EXPECT_EQ(t.mu[kRL], 0.2);
  EXPECT_EQ(t.mu[kFR], 1.0);
  EXPECT_LT(t.r, -0.05);
  EXPECT_GT(std::abs(t.fx[kFR]), 2.0 * std::abs(t.fx[kFL]));
}

// A friction jump: the front wheels meet the new surface a wheelbase before
// the rear wheels.
TEST(VehiclePlant, FrictionJumpReachesFrontWheelsFirst) {
  PlantConfig c = sedan(10.0);
  RoadPatch ice;
  ice.mu = 0.1;
  ice.x_from = 5.0;
  c.road.patches.push_back(ice);
  VehiclePlant plant(c);
  const VehicleParams& v = plant.vehicle();
  double x_front = -1, x_rear = -1;
  for (int i = 0; i < 2000; ++i) {
    plant.step(Actuation{});
    const TruthFrame& t = plant.truth();
    if (x_front < 0 && t.mu[kFL] == 0.1) x_front = t.x;
    if (x_rear < 0 && t.mu[kRL] == 0.1) x_rear = t.x;
  }
  EXPECT_NEAR(x_front, 5.0 - v.a, 0.02);
  EXPECT_NEAR(x_rear, 5.0 + v.b, 0.02);
}

TEST(VehiclePlant, SteeringLeftTurnsLeftAndAckermannSteersTheInnerWheelMore) {
  VehiclePlant plant(sedan(10.0));
  Actuation a;
  a.steer_sw = 1.0;
  for (int i = 0; i < 1000; ++i) plant.step(a);
  const TruthFrame& t = plant.truth();
  EXPECT_GT(t.r, 0.0);
  EXPECT_GT(t.ay, 0.0);
  EXPECT_GT(t.steer[kFL], t.steer[kFR]);
  EXPECT_GT(t.phi, 0.0);  // rolls to the outside: right side down
  EXPECT_GT(t.fz[kFR], t.fz[kFL]);
}

TEST(VehiclePlant, DriveTorqueThroughOpenDifferentialAccelerates) {
  VehiclePlant plant(sedan(10.0));
  Actuation a;
  a.drive_torque_cmd = 1000.0;
  for (int i = 0; i < 1000; ++i) plant.step(a);
  const TruthFrame& t = plant.truth();
  const VehicleParams& v = plant.vehicle();
  // After the engine lag, ax ~ (T / R - resistances) / (m + sum I / R^2).
  const double R = plant.static_rolling_radius()[kRL];
  const double resist = 0.5 * v.air_density * v.drag_area * t.vx * t.vx + v.rolling_resistance * v.mass * kGravity;
  const double ax_pred = (1000.0 / R - resist) / (v.mass + 4.0 * v.wheel_inertia / (R * R));
  EXPECT_NEAR(t.ax / ax_pred, 1.0, 0.05);
  EXPECT_DOUBLE_EQ(t.drive_torque[kRL], t.drive_torque[kRR]);
  EXPECT_EQ(t.drive_torque[kFL], 0.0);
}

TEST(VehiclePlant, DeterministicStepByStep) {
  Actuation a;
  a.steer_sw = 0.8;
  a.pressure_cmd.fill(bar_to_pa(30.0));
  VehiclePlant p1(sedan(20.0)), p2(sedan(20.0));
  for (int i = 0; i < 2000; ++i) {
    p1.step(a);
    p2.step(a);
  }
  EXPECT_EQ(p1.truth().x, p2.truth().x);
  EXPECT_EQ(p1.truth().r, p2.truth().r);
  EXPECT_EQ(p1.truth().fy[kFL], p2.truth().fy[kFL]);
}

bool all_finite(const TruthFrame& t) {
  bool ok = std::isfinite(t.x) && std::isfinite(t.y) && std::isfinite(t.psi) && std::isfinite(t.vx) && std::isfinite(t.vy) &&
            std::isfinite(t.ax) && std::isfinite(t.ay) && std::isfinite(t.r) && std::isfinite(t.p) && std::isfinite(t.q) &&
            std::isfinite(t.phi) && std::isfinite(t.theta) && std::isfinite(t.z) && std::isfinite(t.az) && std::isfinite(t.rdot);
  for (int w = 0; w < kNumWheels; ++w)
    ok = ok && std::isfinite(t.omega[w]) && std::isfinite(t.fx[w]) && std::isfinite(t.fy[w]) && std::isfinite(t.fz[w]) &&
         std::isfinite(t.mz[w]) && std::isfinite(t.kappa[w]) && std::isfinite(t.alpha[w]) && std::isfinite(t.steer[w]) &&
         std::isfinite(t.pressure[w]) && std::isfinite(t.brake_torque[w]) && t.fz[w] >= 0.0;
  // Finite is not enough: an unstable integration can stay finite for a while.
  ok = ok && t.z > 0.1 && t.z < 1.5 && std::hypot(t.vx, t.vy) < 60.0 && std::abs(t.phi) < 0.5 && std::abs(t.theta) < 0.5;
  for (int w = 0; w < kNumWheels; ++w) ok = ok && std::abs(t.omega[w]) < 300.0 && t.fz[w] < 40000.0;
  return ok;
}

// Property: 2000 short random runs inside the documented ranges (README.md, "The truth plant":
// dt 0.5, 1 or 2 ms, mu 0.05..1.2 with random patches, speed 0..50 m/s, mass 0.8..1.4 x, steering
// wheel +-8 rad, pressures 0..max, drive torque -0.3..1 x max, held for random
// 20..80 ms) never produce NaN, Inf or a negative normal load.
TEST(VehiclePlant, PropertyRandomRunsStayFinite) {
  const VehicleParams base = load_vehicle_file(kSedan);
  const TirFile tir = load_tir_file(base.tire_file);
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int bad = 0;
  for (int run = 0; run < 2000; ++run) {
    PlantConfig c;
    c.vehicle = base;
    c.tire = tir;
    c.vehicle.mass *= 0.8 + 0.6 * U(rng);
    c.road.mu = 0.05 + 1.15 * U(rng);
    if (U(rng) < 0.5) {
      RoadPatch p;
      p.mu = 0.05 + 1.15 * U(rng);
      p.x_from = 5.0 * U(rng);
      p.side = U(rng) < 0.5 ? RoadPatch::Side::kLeft : RoadPatch::Side::kBoth;
      c.road.patches.push_back(p);
    }
    c.initial_speed = U(rng) < 0.1 ? 0.0 : 50.0 * U(rng);
    const double dts[3] = {5e-4, 1e-3, 2e-3};
    c.dt = dts[run % 3];
    VehiclePlant plant(c);
    Actuation a;
    bool ok = all_finite(plant.truth());
    int hold = 0;
    for (int i = 0; i < 150 && ok; ++i) {
      if (hold-- <= 0) {
        hold = 20 + static_cast<int>(60 * U(rng));
        a.steer_sw = 16.0 * (U(rng) - 0.5);
        for (auto& p : a.pressure_cmd) p = U(rng) < 0.4 ? 0.0 : c.vehicle.max_pressure * U(rng);
        a.drive_torque_cmd = c.vehicle.max_drive_torque * (1.3 * U(rng) - 0.3);
      }
      plant.step(a);
      ok = all_finite(plant.truth());
    }
    if (!ok) ++bad;
  }
  EXPECT_EQ(bad, 0);
}

}  // namespace
}  // namespace griplab
