#include "plant/vehicle_plant.hpp"

#include <ode/ode.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "common/units.hpp"
#include "plant/actuators.hpp"
#include "plant/tire_transient.hpp"
#include "tire/tir_file.hpp"

namespace griplab {

namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

Vec3 v3(const dReal* p) { return {p[0], p[1], p[2]}; }

// ODE stores a rotation as a 3x4 row-major matrix.
Mat3 rot(const dReal* R) {
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = R[4 * i + j];
  return m;
}

void set_rot(dBodyID b, const Mat3& m) {
  dMatrix3 R;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R[4 * i + j] = m(i, j);
    R[4 * i + 3] = 0.0;
  }
  dBodySetRotation(b, R);
}

void init_ode() {
  static std::once_flag once;
  std::call_once(once, [] { dInitODE2(0); });
  dAllocateODEDataForThread(dAllocateMaskAll);  // per thread, idempotent
}

// Rolling-resistance torque fades in over this rolling speed (m/s), so that
// it has no sign jump at standstill.
constexpr double kRollingResistanceSpeed = 0.05;
// Suspension axis of the hinge-2: free (CFM large: the constraint force is
// (relative speed) / CFM, under 0.1 N at 1 m/s); the explicit spring, damper,
// stops and bars carry the load.
constexpr double kFreeSuspensionCfm = 10.0;

// Moves the equal low and high stops of hinge-2 axis 1 to `angle`, in the
// order that keeps low <= high at every moment.
void set_steer_stops(dJointID j, double angle) {
  if (angle > dJointGetHinge2Param(j, dParamHiStop)) {
    dJointSetHinge2Param(j, dParamHiStop, angle);
    dJointSetHinge2Param(j, dParamLoStop, angle);
  } else {
    dJointSetHinge2Param(j, dParamLoStop, angle);
    dJointSetHinge2Param(j, dParamHiStop, angle);
  }
}

}  // namespace

struct VehiclePlant::Impl {
  explicit Impl(const PlantConfig& c);
  ~Impl();
  void step(const Actuation& act);
  void update_truth(bool first);

  VehicleParams v;
  MagicFormula tire;
  Road road;
  double dt;
  bool quick;
  BrakeHydraulics brakes{v};

  dWorldID world = nullptr;
  // Each world gets its own (self-threaded) job implementation: ODE's default
  // one is shared by all worlds of the process and breaks when runs step in
  // parallel threads (compare, campaign --jobs).
  dThreadingImplementationID threading = nullptr;
  dBodyID chassis = nullptr;
  PerWheel<dBodyID> wheel{};
  PerWheel<dJointID> joint{};

  double R0 = 0.0, kz = 0.0, cz = 0.0;
  Vec3 cg_local = Vec3::Zero();          // total-vehicle CG from the sprung COM, chassis frame
  PerWheel<double> fz_static{}, re_static{}, preload{};
  PerWheel<TireTransientParams> tp{};
  PerWheel<TireTransientState> ts{};
  PerWheel<bool> mirror{};
  struct LoadCache {
    double fz = -1.0, omega = 0.0, re = 0.0, sigma_x = 0.3, sigma_y = 0.5;
  };
  PerWheel<LoadCache> cache{};

  // Actuator and tire state.
  PerWheel<double> pressure{}, steer{}, drive{}, brake_torque{}, pad{};
  double engine_torque = 0.0, steer_sw = 0.0;
  PerAxle<double> fy_axle{};  // lateral force of each axle in the chassis y direction, last step, N
  PerWheel<double> fx{}, fy{}, fz{}, mz{}, kappa{}, alpha{}, mu{}, kscale{}, travel{};

  TruthFrame truth;
  Vec3 prev_vcg = Vec3::Zero(), prev_wb = Vec3::Zero();
  double psi = 0.0;
};

VehiclePlant::Impl::Impl(const PlantConfig& c)
    : v(c.vehicle), tire(c.tire ? *c.tire : load_tir_file(c.vehicle.tire_file)), road(c.road), dt(c.dt), quick(c.quick_step) {
  apply_tire_defaults(v, tire.vertical_stiffness(), tire.vertical_damping());
  init_ode();
  R0 = tire.unloaded_radius();
  kz = v.tire_vertical_stiffness;
  cz = v.tire_vertical_damping;
  const double g = kGravity, m = v.mass, ms = v.sprung_mass(), h = v.cg_height;

  // Static equilibrium: loads from the CG position; wheel centres where the
  // tires carry them; the sprung COM where the total CG comes out at (0, 0, h).
  PerWheel<Vec3> wc{};
  Vec3 mom = Vec3::Zero();
  for (int w = 0; w < kNumWheels; ++w) {
    fz_static[w] = v.static_fz(axle_of(w));
    wc[w] = Vec3(v.wheel_x(w), v.wheel_y(w), R0 - fz_static[w] / kz);
    mom += v.unsprung_mass[axle_of(w)] * wc[w];
  }
  const Vec3 cg(0.0, 0.0, h);
  const Vec3 sprung = (m * cg - mom) / ms;
  cg_local = cg - sprung;

  // Inertias: the vehicle file gives yaw and pitch of the whole car and roll
  // of the sprung mass; the unsprung masses' share (parallel axes) comes off.
  double iyy = v.pitch_inertia - ms * (cg_local.x() * cg_local.x() + cg_local.z() * cg_local.z());
  double izz = v.yaw_inertia - ms * cg_local.x() * cg_local.x();
  for (int w = 0; w < kNumWheels; ++w) {
    const double mu_ = v.unsprung_mass[axle_of(w)];
    const Vec3 d = wc[w] - cg;
    iyy -= mu_ * (d.x() * d.x() + d.z() * d.z());
    izz -= mu_ * (d.x() * d.x() + d.y() * d.y());
  }
  iyy = std::max(iyy, 0.3 * v.pitch_inertia);
  izz = std::max(izz, 0.3 * v.yaw_inertia);

  const Mat3 Rz = Eigen::AngleAxisd(c.initial_yaw, Vec3::UnitZ()).toRotationMatrix();
  const Vec3 vel = Rz * Vec3(c.initial_speed, 0.0, 0.0);

  world = dWorldCreate();
  threading = dThreadingAllocateSelfThreadedImplementation();
  dWorldSetStepThreadingImplementation(world, dThreadingImplementationGetFunctions(threading), threading);
  dWorldSetGravity(world, 0.0, 0.0, -g);
  dWorldSetQuickStepNumIterations(world, c.quick_step_iterations);
  chassis = dBodyCreate(world);
  dMass mass;
  dMassSetZero(&mass);
  dMassSetParameters(&mass, ms, 0, 0, 0, v.roll_inertia, iyy, izz, 0, 0, 0);
  dBodySetMass(chassis, &mass);
  const Vec3 ps = Rz * sprung;
  dBodySetPosition(chassis, ps.x(), ps.y(), ps.z());
  set_rot(chassis, Rz);
  dBodySetLinearVel(chassis, vel.x(), vel.y(), vel.z());

  const Vec3 up = Rz * Vec3::UnitZ(), axle = Rz * Vec3::UnitY();
  for (int w = 0; w < kNumWheels; ++w) {
    const int ax = axle_of(w);
    wheel[w] = dBodyCreate(world);
    dMassSetZero(&mass);
    const double iw = v.wheel_inertia;
    dMassSetParameters(&mass, v.unsprung_mass[ax], 0, 0, 0, 0.5 * iw, iw, 0.5 * iw, 0, 0, 0);
    dBodySetMass(wheel[w], &mass);
    const Vec3 p = Rz * wc[w];
    dBodySetPosition(wheel[w], p.x(), p.y(), p.z());
    set_rot(wheel[w], Rz);
    // Free rolling: Omega R_e = V (R_e depends weakly on Omega: two passes).
    double re = tire.effective_rolling_radius(fz_static[w], 0.0);
    re = tire.effective_rolling_radius(fz_static[w], c.initial_speed / re);
    re_static[w] = re;
    const double om = c.initial_speed / re;
    dBodySetLinearVel(wheel[w], vel.x(), vel.y(), vel.z());
    dBodySetAngularVel(wheel[w], om * axle.x(), om * axle.y(), om * axle.z());

    joint[w] = dJointCreateHinge2(world, nullptr);
    dJointAttach(joint[w], chassis, wheel[w]);
    dJointSetHinge2Anchor(joint[w], p.x(), p.y(), p.z());
    const dReal a1[3] = {up.x(), up.y(), up.z()}, a2[3] = {axle.x(), axle.y(), axle.z()};
    dJointSetHinge2Axes(joint[w], a1, a2);
    dJointSetHinge2Param(joint[w], dParamSuspensionERP, 0.0);
    dJointSetHinge2Param(joint[w], dParamSuspensionCFM, kFreeSuspensionCfm);
    dJointSetHinge2Param(joint[w], dParamStopERP, 1.0);
    dJointSetHinge2Param(joint[w], dParamStopCFM, 0.0);
    set_steer_stops(joint[w], 0.0);
    dJointSetHinge2Param(joint[w], dParamVel2, 0.0);
    dJointSetHinge2Param(joint[w], dParamFMax2, 0.0);

    preload[w] = fz_static[w] - v.unsprung_mass[ax] * g;
    mirror[w] = is_left(w) != tire.file().tyreside_left;

    // Transient parameters at the static load (the relaxation lengths are
    // re-evaluated at the actual load each step).
    TireTransientParams& t = tp[w];
    t.sigma_x = std::max(0.01, tire.relaxation_length_x(fz_static[w]));
    t.sigma_y = std::max(0.01, tire.relaxation_length_y(fz_static[w]));
    const double kx = std::max(1.0, tire.kxk(fz_static[w])), ky = std::max(1.0, std::abs(tire.kya(fz_static[w])));
    t.kappa_sat = std::clamp(tire.peak_fx(fz_static[w]).force / kx, 0.01, 0.5);
    t.alpha_sat = std::clamp(tire.peak_fy(fz_static[w]).force / ky, 0.01, 0.5);
    t.v_low = tire.file().VXLOW > 0.0 ? tire.file().VXLOW : 1.0;
    // Critical damping of the standstill mode: contact stiffness K / sigma
    // against the wheel's spin inertia reflected to the contact, I / R_e^2.
    const double k_contact = kx / t.sigma_x, m_reflected = v.wheel_inertia / (re * re);
    t.tau = 2.0 * std::sqrt(m_reflected / k_contact);
    cache[w] = LoadCache{fz_static[w], om, re, t.sigma_x, t.sigma_y};
  }
  fz = fz_static;
  update_truth(true);
}

VehiclePlant::Impl::~Impl() {
  if (world) {
    dWorldSetStepThreadingImplementation(world, nullptr, nullptr);
    dWorldDestroy(world);
  }
  if (threading) dThreadingFreeImplementation(threading);
}

void VehiclePlant::Impl::step(const Actuation& act) {
  const Mat3 Rc = rot(dBodyGetRotation(chassis));
  const Vec3 wch = v3(dBodyGetAngularVel(chassis));
  const Vec3 n(0.0, 0.0, 1.0);
  const Vec3 ey_ch = Rc.col(1);

  // Actuators.
  for (int w = 0; w < kNumWheels; ++w) pressure[w] = brakes.step(pressure[w], act.pressure_cmd[w], dt);
  engine_torque = engine_step(v, engine_torque, act.drive_torque_cmd, dt);
  drive = differential_split(v, engine_torque);
  steer = road_wheel_angles(v, act.steer_sw, truth.phi, fy_axle);
  steer_sw = act.steer_sw;

  // Tires.
  PerWheel<Vec3> force{}, contact{};
  PerWheel<double> zdot{};
  PerWheel<Vec3> anchor1{}, axis1{};
  for (int w = 0; w < kNumWheels; ++w) {
    const dBodyID b = wheel[w];
    const Vec3 pc = v3(dBodyGetPosition(b));
    const Vec3 vc = v3(dBodyGetLinearVel(b));
    const Vec3 ww = v3(dBodyGetAngularVel(b));
    const Vec3 a = rot(dBodyGetRotation(b)).col(1);  // spin axis
    const double omega = (ww - wch).dot(a);

    // Suspension travel along the chassis axis (wheel up = positive).
    dVector3 an1, an2, ax1;
    dJointGetHinge2Anchor(joint[w], an1);
    dJointGetHinge2Anchor2(joint[w], an2);
    dJointGetHinge2Axis1(joint[w], ax1);
    anchor1[w] = v3(an1);
    axis1[w] = v3(ax1);
    travel[w] = (v3(an2) - anchor1[w]).dot(axis1[w]);
    dVector3 pv;
    dBodyGetPointVel(chassis, an1[0], an1[1], an1[2], pv);
    zdot[w] = (vc - v3(pv)).dot(axis1[w]);

    // Contact point on the road plane z = 0, below the centre in the wheel plane.
    Vec3 ex = a.cross(n);
    const double exn = ex.norm();
    ex = exn > 1e-9 ? Vec3(ex / exn) : Vec3(Rc.col(0));
    const Vec3 ey = n.cross(ex);
    const double sin_g = std::clamp(a.dot(n), -1.0, 1.0);
    const double cos_g = std::sqrt(std::max(1e-12, 1.0 - sin_g * sin_g));
    const Vec3 down = -(n - sin_g * a) / cos_g;
    const double rl = std::max(0.0, pc.z()) / cos_g;  // loaded radius
    const Vec3 pk = pc + rl * down;
    contact[w] = pk;
    const double rho = R0 - rl;
    const double f_n = rho > 0.0 ? std::max(0.0, kz * rho - cz * vc.z() / cos_g) : 0.0;

    // Contact-patch velocity of the carrier (the wheel without its spin).
    const Vec3 vk = vc + wch.cross(pk - pc);
    const double vx = vk.dot(ex), vy = vk.dot(ey);
    // R_e and the relaxation lengths at the actual load and spin, re-evaluated
    // when the load or spin moved by more than 0.1 % (their change below that
    // is < 1e-5 relative: R_e varies as Fz / (3 Cz), sigma about as Fz).
    LoadCache& lc = cache[w];
    if (f_n > 0.0 && (std::abs(f_n - lc.fz) > 1e-3 * lc.fz || std::abs(omega - lc.omega) > 1e-3 * std::abs(lc.omega) + 1e-2)) {
      lc.fz = f_n;
      lc.omega = omega;
      lc.re = tire.effective_rolling_radius(f_n, omega);
      lc.sigma_x = std::max(0.01, tire.relaxation_length_x(f_n));
      lc.sigma_y = std::max(0.01, tire.relaxation_length_y(f_n));
    }
    const double re = f_n > 0.0 ? lc.re : R0;
    TireTransientParams p = tp[w];
    p.sigma_x = lc.sigma_x;
    p.sigma_y = lc.sigma_y;
    const RoadScale scale = road.at(pk.x(), pk.y());
    p.kappa_sat *= scale.mu / std::max(1e-3, scale.stiffness);
    p.alpha_sat *= scale.mu / std::max(1e-3, scale.stiffness);
    const TireSlip slip = tire_transient_step(p, vx, vy, omega * re - vx, dt, &ts[w]);
    if (f_n <= 0.0) ts[w] = TireTransientState{};  // airborne: the carcass relaxes

    TireInput<double> in;
    in.fz = f_n;
    in.kappa = slip.kappa;
    in.alpha = slip.alpha;
    in.gamma = std::asin(sin_g);
    in.vx = vx;
    const TireOutput<double> out = f_n > 0.0 ? tire.eval(in, scale, mirror[w]) : TireOutput<double>{};
    fx[w] = out.fx;
    fy[w] = out.fy;
    fz[w] = f_n;
    mz[w] = out.mz;
    kappa[w] = slip.kappa;
    alpha[w] = slip.alpha;
    mu[w] = scale.mu;
    kscale[w] = scale.stiffness;
    force[w] = out.fx * ex + out.fy * ey + f_n * n;
    dBodyAddForceAtPos(b, force[w].x(), force[w].y(), force[w].z(), pk.x(), pk.y(), pk.z());
    const Vec3 tq = out.mz * n + out.mx * ex -
                    v.rolling_resistance * f_n * rl * std::tanh(omega * re / kRollingResistanceSpeed) * a +
                    drive[w] * a;
    dBodyAddTorque(b, tq.x(), tq.y(), tq.z());
    dBodyAddTorque(chassis, -drive[w] * a.x(), -drive[w] * a.y(), -drive[w] * a.z());

    // Brake: a motor on the spin axis with target speed 0 and the brake
    // torque as its limit; steering: a servo on the chassis axis.
    pad[w] = brakes.pad_friction(std::abs(omega) * R0);
    brake_torque[w] = brakes.torque(w, pressure[w], std::abs(omega) * R0);
    dJointSetHinge2Param(joint[w], dParamFMax2, brake_torque[w]);
    // Steering: axis 1 held at the road-wheel angle by equal low and high
    // stops (a bilateral constraint row the LCP factors directly, cheaper
    // than a bounded motor row) with stop ERP 1 (the error is removed in
    // one step). ODE's hinge-2 angle 1 is the chassis-relative-to-wheel
    // angle, the negative of the steer angle.
    set_steer_stops(joint[w], -steer[w]);
  }

  // Suspension: spring (preloaded to the static load), damper, bump and
  // rebound stops, anti-roll bar, and the roll-centre jacking force.
  for (int ax = 0; ax < kNumAxles; ++ax) fy_axle[ax] = force[wheel_of(ax, true)].dot(ey_ch) + force[wheel_of(ax, false)].dot(ey_ch);
  for (int w = 0; w < kNumWheels; ++w) {
    const int ax = axle_of(w);
    const double t = v.track[ax];
    const double z = travel[w];
    double f = preload[w] + v.spring[ax] * z + v.damper[ax] * zdot[w];
    if (z > v.suspension_travel) f += v.bump_stop_stiffness * (z - v.suspension_travel);
    if (z < -v.suspension_travel) f += v.bump_stop_stiffness * (z + v.suspension_travel);
    const double zl = travel[wheel_of(ax, true)], zr = travel[wheel_of(ax, false)];
    f += side_sign(w) * v.antiroll[ax] * (zl - zr) / (t * t);
    f += -side_sign(w) * 2.0 * v.roll_center_height[ax] * force[w].dot(ey_ch) / t;
    const Vec3 fv = f * axis1[w];
    dBodyAddForceAtPos(chassis, fv.x(), fv.y(), fv.z(), anchor1[w].x(), anchor1[w].y(), anchor1[w].z());
    dBodyAddForce(wheel[w], -fv.x(), -fv.y(), -fv.z());
  }

  // Aerodynamic drag at the CG, along the heading.
  {
    const Vec3 cgw = v3(dBodyGetPosition(chassis)) + Rc * cg_local;
    dVector3 vcg;
    dBodyGetRelPointVel(chassis, cg_local.x(), cg_local.y(), cg_local.z(), vcg);
    Vec3 hx = Rc.col(0);
    hx.z() = 0.0;
    hx.normalize();
    const double u = v3(vcg).dot(hx);
    const Vec3 fd = -0.5 * v.air_density * v.drag_area * u * std::abs(u) * hx;
    dBodyAddForceAtPos(chassis, fd.x(), fd.y(), fd.z(), cgw.x(), cgw.y(), cgw.z());
  }

  if (quick) dWorldQuickStep(world, dt);
  else dWorldStep(world, dt);
  update_truth(false);
}

void VehiclePlant::Impl::update_truth(bool first) {
  TruthFrame& T = truth;
  if (!first) T.t += dt;
  const Mat3 Rc = rot(dBodyGetRotation(chassis));
  const Vec3 pcg = v3(dBodyGetPosition(chassis)) + Rc * cg_local;
  dVector3 vv;
  dBodyGetRelPointVel(chassis, cg_local.x(), cg_local.y(), cg_local.z(), vv);
  const Vec3 vcg = v3(vv);
  const Vec3 wb = Rc.transpose() * v3(dBodyGetAngularVel(chassis));

  // Z-Y-X (yaw, pitch, roll) angles of the chassis; yaw unwrapped.
  const double theta = -std::asin(std::clamp(Rc(2, 0), -1.0, 1.0));
  const double phi = std::atan2(Rc(2, 1), Rc(2, 2));
  const double psi_w = std::atan2(Rc(1, 0), Rc(0, 0));
  if (first) psi = psi_w;
  else psi += std::remainder(psi_w - psi, 2.0 * kPi);
  const double c = std::cos(psi), s = std::sin(psi);

  const Vec3 acc = first ? Vec3::Zero() : Vec3((vcg - prev_vcg) / dt);
  const Vec3 wdot = first ? Vec3::Zero() : Vec3((wb - prev_wb) / dt);
  prev_vcg = vcg;
  prev_wb = wb;

  T.x = pcg.x();
  T.y = pcg.y();
  T.z = pcg.z();
  T.psi = psi;
  T.vx = c * vcg.x() + s * vcg.y();
  T.vy = -s * vcg.x() + c * vcg.y();
  T.vz = vcg.z();
  T.ax = c * acc.x() + s * acc.y();
  T.ay = -s * acc.x() + c * acc.y();
  T.az = acc.z();
  T.p = wb.x();
  T.q = wb.y();
  T.r = wb.z();
  T.pdot = wdot.x();
  T.qdot = wdot.y();
  T.rdot = wdot.z();
  T.phi = phi;
  T.theta = theta;
  T.steer_sw = steer_sw;
  const Vec3 wch = v3(dBodyGetAngularVel(chassis));
  for (int w = 0; w < kNumWheels; ++w) {
    const Vec3 a = rot(dBodyGetRotation(wheel[w])).col(1);
    T.omega[w] = (v3(dBodyGetAngularVel(wheel[w])) - wch).dot(a);
    T.fx[w] = fx[w];
    T.fy[w] = fy[w];
    T.fz[w] = fz[w];
    T.mz[w] = mz[w];
    T.kappa[w] = kappa[w];
    T.alpha[w] = alpha[w];
    T.mu[w] = first ? road.mu_at(0.0, 0.0) : mu[w];
    T.stiffness_scale[w] = first ? road.at(0.0, 0.0).stiffness : kscale[w];
    T.steer[w] = steer[w];
    T.pressure[w] = pressure[w];
    T.brake_torque[w] = brake_torque[w];
    T.drive_torque[w] = drive[w];
    T.suspension_travel[w] = travel[w];
    T.pad_friction[w] = first ? 1.0 : pad[w];
  }
}

VehiclePlant::VehiclePlant(const PlantConfig& config) : impl_(std::make_unique<Impl>(config)) {}
VehiclePlant::~VehiclePlant() = default;
void VehiclePlant::step(const Actuation& act) { impl_->step(act); }
const TruthFrame& VehiclePlant::truth() const { return impl_->truth; }
const MagicFormula& VehiclePlant::tire() const { return impl_->tire; }
const VehicleParams& VehiclePlant::vehicle() const { return impl_->v; }
const Road& VehiclePlant::road() const { return impl_->road; }
double VehiclePlant::dt() const { return impl_->dt; }
const PerWheel<double>& VehiclePlant::static_fz() const { return impl_->fz_static; }
const PerWheel<double>& VehiclePlant::static_rolling_radius() const { return impl_->re_static; }

}  // namespace griplab
