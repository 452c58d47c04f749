#include "estimation/observability.hpp"

#include <Eigen/Eigenvalues>
#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <cmath>

#include "common/error.hpp"
#include "common/units.hpp"
#include "estimation/ekbf.hpp"

namespace griplab {

namespace {

using Model = EstimationModel;
using Filter = Ekbf<EstimationModel>;
using Vec = Eigen::Matrix<double, kEstimatorStates, 1>;
using Mat = Eigen::Matrix<double, kEstimatorStates, kEstimatorStates>;
constexpr int N = kEstimatorStates;

const char* const kChannelNames[kEstMeasurements] = {"ax", "ay", "r", "p", "omega_fl", "omega_fr", "omega_rl", "omega_rr", "vx", "vy"};

// Resolution of each state: a direction counts as observable when its
// standard deviation from the window is below this.
Vec state_scale() {
  Vec s;
  s << 0.1, 0.1, 0.002, 0.002, 0.002, 0.1, 0.1, 0.1, 0.1, 50, 50, 50, 50, 5000, 5000, 5000, 5000, 50, 50, 5000, 5000;
  return s;
}
constexpr double kKappaScale = 0.01, kAlphaScale = 0.005;  // slip ratio, slip angle (rad)
constexpr double kPrior = 1e-4;                              // (100 scales)^-2

const char* const kStateNames[N] = {"vx", "vy", "r", "p", "phi", "omega_fl", "omega_fr", "omega_rl", "omega_rr",
                                    "fx_fl", "fx_fr", "fx_rl", "fx_rr", "dfx_fl", "dfx_fr", "dfx_rl", "dfx_rr",
                                    "fy_f", "fy_r", "dfy_f", "dfy_r"};

// Slip ratio (kind 0) or slip angle (kind 1) of wheel w, the estimator's kinematics.
double slip(const Model& m, const Vec& x, const EstInput& u, int w, int kind) {
  const EstimatorParams& p = m.params();
  PerWheel<double> delta;
  m.steer(x, u, &delta);
  const int a = axle_of(w);
  const double xw = a == kFront ? p.a : -p.b, yw = side_sign(w) * 0.5 * p.track[a];
  const double c = std::cos(delta[w]), s = std::sin(delta[w]);
  const double vxw = x(Model::kVx) - x(Model::kR) * yw, vyw = x(Model::kVy) + x(Model::kR) * xw;
  const double vl = vxw * c + vyw * s, vt = -vxw * s + vyw * c;
  const double den = std::max(std::abs(vl), 0.5);
  return kind == 0 ? (x(Model::kOmega + w) * p.wheel_radius - vl) / den : std::atan(vt / den);
}

Filter::Config config_of(const EstimatorParams& p) {
  Filter::Config c;
  c.r(kZAx) = p.sigma_ax * p.sigma_ax + p.ax_model_error * p.ax_model_error;
  c.r(kZAy) = p.sigma_ay * p.sigma_ay;
  c.r(kZR) = p.sigma_r * p.sigma_r;
  c.r(kZP) = p.sigma_p * p.sigma_p;
  for (int w = 0; w < 4; ++w) c.r(kZOmegaFL + w) = p.sigma_omega * p.sigma_omega;
  c.r(kZVx) = p.sigma_vx * p.sigma_vx;
  c.r(kZVy) = p.sigma_vy * p.sigma_vy;
  return c;
}

}  // namespace

std::uint32_t parse_sensor_set(const std::string& list) {
  std::uint32_t m = 0;
  std::size_t a = 0;
  while (a <= list.size()) {
    std::size_t b = list.find(',', a);
    if (b == std::string::npos) b = list.size();
    std::string n = list.substr(a, b - a);
    n.erase(0, n.find_first_not_of(' '));
    n.erase(n.find_last_not_of(' ') + 1);
    if (!n.empty()) {
      bool found = false;
      if (n == "omega") m |= 0xFu << kZOmegaFL, found = true;
      for (int c = 0; c < kEstMeasurements && !found; ++c)
        if (n == kChannelNames[c]) m |= 1u << c, found = true;
      if (!found)
        throw InputError("--sensors: unknown sensor '" + n + "', expected ax, ay, r, p, omega, omega_fl..omega_rr, vx, vy");
    }
    a = b + 1;
  }
  return m;
}

std::string sensor_set_name(std::uint32_t m) {
  std::string s;
  auto add = [&](const std::string& n) { s += (s.empty() ? "" : ",") + n; };
  for (int c = 0; c < kEstMeasurements; ++c) {
    if (c == kZOmegaFL && ((m >> kZOmegaFL) & 0xFu) == 0xFu) {
      add("omega");
      c += 3;
      continue;
    }
    if (m & (1u << c)) add(kChannelNames[c]);
  }
  return s.empty() ? "none" : s;
}

std::vector<OperatingPoint> standard_operating_points(const EstimatorParams& p) {
  std::vector<OperatingPoint> ops;
  const double m = p.mass, g = kGravity, L = p.a + p.b, R = p.wheel_radius;
  {
    OperatingPoint op;
    op.name = "straight braking 25 m/s, 0.6 g";
    const double vx = 25.0, dec = 0.6 * g, kappa = -0.05;
    op.x(Model::kVx) = vx;
    const double fz_front = 0.5 * (m * g * p.b / L + m * dec * p.cg_height / L);
    const double fz_rear = 0.5 * (m * g * p.a / L - m * dec * p.cg_height / L);
    for (int w = 0; w < 4; ++w) {
      const double fz = axle_of(w) == kFront ? fz_front : fz_rear;
      const double fx = -0.6 * fz;
      const double omega = (1.0 + kappa) * vx / R;
      op.x(Model::kOmega + w) = omega;
      op.x(Model::kFx + w) = fx;
      const double domega = -(1.0 + kappa) * dec / R;  // wheels decelerate with the car
      op.u.brake_torque[w] = -R * fx - p.wheel_inertia * domega;  // spinning: the full capacity acts
    }
    ops.push_back(op);
  }
  {
    OperatingPoint op;
    op.name = "steady cornering 20 m/s, 4 m/s^2";
    const double vx = 20.0, ay = 4.0, r = ay / vx;
    op.x(Model::kVx) = vx;
    op.x(Model::kR) = r;
    const double ms = p.sprung_mass, h = p.roll_arm;
    op.x(Model::kPhi) = ms * h * ay / (p.roll_stiffness - ms * g * h);
    op.x(Model::kFy + kFront) = m * ay * p.b / L;
    op.x(Model::kFy + kRear) = m * ay * p.a / L;
    const double fx = 0.25 * p.drag * vx * vx;
    for (int w = 0; w < 4; ++w) {
      const int a = axle_of(w);
      const double yw = side_sign(w) * 0.5 * p.track[a];
      op.x(Model::kOmega + w) = (vx - r * yw) / R;
      op.x(Model::kFx + w) = fx;
      op.u.drive_torque[w] = R * fx;
    }
    const double d = L * ay / (vx * vx);
    op.u.steer0[kFL] = op.u.steer0[kFR] = d;
    ops.push_back(op);
  }
  return ops;
}

Mat observability_gramian(const EstimatorParams& p, const OperatingPoint& op, std::uint32_t sensors,
                          const ObservabilityOptions& opt) {
  const Model model(p);
  const Filter filt(model, config_of(p));
  const auto& rvar = filt.config().r;
  Mat W = Mat::Zero(), Phi = Mat::Identity(), F;
  Filter::MeasJac H;
  Vec x = op.x;
  const int steps = std::max(1, static_cast<int>(std::lround(opt.window / opt.dt)));
  const double h = opt.dt;
  for (int k = 0; k <= steps; ++k) {
    filt.jacobians(x, op.u, &F, &H, nullptr, nullptr);
    for (int c = 0; c < kEstMeasurements; ++c) {
      if (!(sensors & (1u << c))) continue;
      const Eigen::Matrix<double, 1, N> hp = H.row(c) * Phi;
      W.noalias() += hp.transpose() * hp / rvar(c);
    }
    if (k == steps) break;
    const Mat step = (F * h).exp();
    Phi = step * Phi;
    Vec k1, k2, k3, k4, xt;
    model.evaluate(x, op.u, &k1, static_cast<Filter::MeasVec*>(nullptr));
    xt = x + 0.5 * h * k1;
    model.evaluate(xt, op.u, &k2, static_cast<Filter::MeasVec*>(nullptr));
    xt = x + 0.5 * h * k2;
    model.evaluate(xt, op.u, &k3, static_cast<Filter::MeasVec*>(nullptr));
    xt = x + h * k3;
    model.evaluate(xt, op.u, &k4, static_cast<Filter::MeasVec*>(nullptr));
    x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  return W;
}

ObservabilityReport analyse_observability(const EstimatorParams& p, const OperatingPoint& op, std::uint32_t sensors,
                                          const ObservabilityOptions& opt) {
  ObservabilityReport rep;
  rep.point = op.name;
  rep.sensors = sensors;
  const Vec sc = state_scale();
  const Mat W = observability_gramian(p, op, sensors, opt);
  const Mat Ws = sc.asDiagonal() * W * sc.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Mat> es(Ws + kPrior * Mat::Identity());
  rep.rank = 0;
  for (int i = 0; i < N; ++i)
    if (es.eigenvalues()(i) - kPrior >= 1.0) ++rep.rank;
  // Covariance of x(0) in scaled units.
  const Mat C = es.eigenvectors() * es.eigenvalues().cwiseInverse().asDiagonal() * es.eigenvectors().transpose();

  auto group = [&](const std::string& name, const Eigen::MatrixXd& G, const std::vector<std::string>& members,
                   const std::vector<double>& scales, bool derived) {
    GroupObservability g;
    g.name = name;
    g.derived = derived;
    const Eigen::MatrixXd Cg = G * C * G.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eg(Cg);
    // Information eigenvalues are the inverse covariance eigenvalues. Derived
    // quantities may be dependent (alpha_rl = alpha_rr when straight): a
    // direction of (near) zero covariance is a dependency, not information,
    // and is left out of the group's size.
    const double cmax = eg.eigenvalues().maxCoeff();
    double lmax = 0.0, lmin = 0.0;
    g.rank = 0;
    g.size = 0;
    for (int i = 0; i < eg.eigenvalues().size(); ++i) {
      const double c = eg.eigenvalues()(i);
      if (derived && !(c > 1e-9 * cmax)) continue;
      const double l = 1.0 / std::max(c, 1e-300);
      ++g.size;
      if (l >= 1.0) ++g.rank;
      lmax = g.size == 1 ? l : std::max(lmax, l);
      lmin = g.size == 1 ? l : std::min(lmin, l);
    }
    g.condition = std::sqrt(lmax / lmin);
    int worst = 0;
    for (int i = 1; i < g.size; ++i)
      if (Cg(i, i) > Cg(worst, worst)) worst = i;
    g.worst = members[worst];
    g.worst_std = std::sqrt(Cg(worst, worst)) * scales[worst];
    rep.groups.push_back(g);
  };
  auto states = [&](const std::string& name, std::initializer_list<int> idx) {
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(static_cast<int>(idx.size()), N);
    std::vector<std::string> mem;
    std::vector<double> s;
    int r = 0;
    for (int i : idx) {
      G(r++, i) = 1.0;
      mem.push_back(kStateNames[i]);
      s.push_back(sc(i));
    }
    group(name, G, mem, s, false);
  };
  states("motion (vx vy r p phi)", {0, 1, 2, 3, 4});
  states("wheel speeds", {5, 6, 7, 8});
  states("Fx per wheel", {9, 10, 11, 12});
  states("Fy per axle", {17, 18});
  // Slips: gradients (central differences) in scaled state units over the slip's scale.
  const Model model(p);
  for (int kind = 0; kind < 2; ++kind) {
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(4, N);
    std::vector<std::string> mem;
    std::vector<double> s;
    const double ds = kind == 0 ? kKappaScale : kAlphaScale;
    for (int w = 0; w < 4; ++w) {
      for (int i = 0; i < N; ++i) {
        const double e = 1e-4 * sc(i);
        Vec xp = op.x, xm = op.x;
        xp(i) += e;
        xm(i) -= e;
        G(w, i) = (slip(model, xp, op.u, w, kind) - slip(model, xm, op.u, w, kind)) / (2.0 * e) * sc(i) / ds;
      }
      mem.push_back(std::string(kind == 0 ? "kappa_" : "alpha_") + std::string(kWheelNames[w]));
      s.push_back(ds);
    }
    group(kind == 0 ? "slip ratios (derived)" : "slip angles (derived)", G, mem, s, true);
  }
  return rep;
}

Json observability_json(const std::vector<ObservabilityReport>& reports) {
  Json out = Json::array();
  for (const auto& r : reports) {
    Json g = Json::array();
    for (const auto& x : r.groups)
      g.push_back({{"group", x.name}, {"size", x.size}, {"rank", x.rank}, {"condition", x.condition},
                   {"worst", x.worst}, {"worst_std", x.worst_std}, {"derived", x.derived}});
    out.push_back({{"point", r.point}, {"sensors", sensor_set_name(r.sensors)}, {"rank", r.rank}, {"states", N}, {"groups", g}});
  }
  return out;
}

}  // namespace griplab
