// griplab tire TIRE.tir --fz N --kappa K --alpha RAD [--gamma RAD] [--vx M_PER_S] [--mu-scale S]
//              [--sweep kappa|alpha --from X --to Y --n N]
//
// Evaluates the steady-state Magic Formula of a .tir (tire/magic_formula.hpp)
// in the ISO-W frame of the .tir convention (Fy < 0 for alpha > 0). One point:
// prints {"fx":..,"fy":..,"mz":..} (N, N, N m). With --sweep: CSV with a
// header row, the swept slip from X to Y in N points. --mu-scale S is the
// road friction factor, applied as the plant applies a road of friction S
// (road_for_mu: LMUX, LMUY times S, slip stiffness times sqrt(S)).
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <string>

#include "common/error.hpp"
#include "experiments/cli.hpp"
#include "tire/magic_formula.hpp"

namespace griplab {

namespace {

void require_finite(double v, const char* name) {
  if (!std::isfinite(v)) throw InputError(std::string(name) + ": expected a finite number");
}

}  // namespace

int cmd_tire(int argc, char** argv) {
  CLI::App app{"Evaluate the steady-state Magic Formula of a .tir file (ISO-W frame, Fy < 0 for alpha > 0)",
               "griplab tire"};
  std::string path, sweep;
  double fz = 0.0, kappa = 0.0, alpha = 0.0, gamma = 0.0, vx = 0.0, mu_scale = 1.0, from = 0.0, to = 0.0;
  int n = 0;
  app.add_option("tire", path, "tire property file (.tir)")->required();
  app.add_option("--fz", fz, "normal load, N")->required();
  auto* o_kappa = app.add_option("--kappa", kappa, "longitudinal slip ratio (-)");
  auto* o_alpha = app.add_option("--alpha", alpha, "slip angle, rad");
  app.add_option("--gamma", gamma, "inclination angle, rad [0]");
  auto* o_vx = app.add_option("--vx", vx, "wheel centre speed, m/s [the file's LONGVL]");
  app.add_option("--mu-scale", mu_scale, "road friction factor [1]");
  auto* o_sweep = app.add_option("--sweep", sweep, "sweep kappa or alpha and print CSV")->check(CLI::IsMember({"kappa", "alpha"}));
  auto* o_from = app.add_option("--from", from, "first value of the swept slip");
  auto* o_to = app.add_option("--to", to, "last value of the swept slip");
  auto* o_n = app.add_option("--n", n, "number of points of the sweep (>= 2)");
  o_from->needs(o_sweep);
  o_to->needs(o_sweep);
  o_n->needs(o_sweep);
  parse_args(app, argc, argv);

  const bool sweeping = o_sweep->count() > 0;
  if (sweeping) {
    if (!o_from->count() || !o_to->count() || !o_n->count())
      throw InputError("--sweep needs --from, --to and --n");
    if (n < 2) throw InputError("--n: expected at least 2 points, got " + std::to_string(n));
    require_finite(from, "--from");
    require_finite(to, "--to");
  }
  if (!o_kappa->count() && !(sweeping && sweep == "kappa")) throw InputError("--kappa is required");
  if (!o_alpha->count() && !(sweeping && sweep == "alpha")) throw InputError("--alpha is required");
  require_finite(fz, "--fz");
  require_finite(kappa, "--kappa");
  require_finite(alpha, "--alpha");
  require_finite(gamma, "--gamma");
  require_finite(vx, "--vx");
  if (fz < 0.0) throw InputError("--fz: expected a load >= 0 N");
  if (!(mu_scale >= 0.0) || !std::isfinite(mu_scale)) throw InputError("--mu-scale: expected a friction factor >= 0");

  const MagicFormula mf(load_tir_file(path));
  if (!mf.file().unused_keys.empty()) {
    std::string keys;
    for (const auto& k : mf.file().unused_keys) keys += (keys.empty() ? "" : " ") + k;
    std::fprintf(stderr, "griplab tire: %s: %zu keys not used by the model: %s\n", path.c_str(),
                 mf.file().unused_keys.size(), keys.c_str());
  }
  if (!o_vx->count()) vx = mf.longvl();
  const RoadScale road = road_for_mu(mu_scale);

  if (!sweeping) {
    const auto r = mf.eval_d(fz, kappa, alpha, gamma, vx, road);
    std::printf("{\"fx\":%.17g,\"fy\":%.17g,\"mz\":%.17g}\n", r.fx, r.fy, r.mz);
    return 0;
  }
  std::printf("kappa,alpha,fx,fy,mz,mx,my\n");
  for (int i = 0; i < n; ++i) {
    const double s = from + (to - from) * i / (n - 1);
    if (sweep == "kappa") kappa = s;
    else alpha = s;
    const auto r = mf.eval_d(fz, kappa, alpha, gamma, vx, road);
    std::printf("%.12g,%.12g,%.17g,%.17g,%.17g,%.17g,%.17g\n", kappa, alpha, r.fx, r.fy, r.mz, r.mx, r.my);
  }
  return 0;
}

}  // namespace griplab
