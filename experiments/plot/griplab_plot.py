#!/usr/bin/python3
"""griplab plot: PNG plots of a GripLab output directory.

Usage: griplab_plot.py DIR [--recursive]

Detects what DIR holds and writes PNG files into DIR:
  signals.csv                 a run         speeds, slips, pressures, forces, friction, path
  estimates.csv               an estimate   the same plots, from the estimate columns only
  compare.csv                 a comparison  stopping distance per scenario per controller
  runs.csv                    a campaign    histograms and box plots of the main metrics
  extract.json + samples.csv  force-slip data from `griplab extract`
With --recursive, every subdirectory that holds a run is plotted too.
Columns that are missing or all NaN are skipped. Units: SI, except speeds
also in km/h, pressures in bar and angles in degrees on the plots.
Exit codes: 0 written, 2 bad input (message on one stderr line).
"""

import csv
import json
import math
import os
import sys

PROG = "griplab plot"
WHEELS = ("fl", "fr", "rl", "rr")
AXLES = ("f", "r")
WHEEL_TITLES = {"fl": "front left (fl)", "fr": "front right (fr)", "rl": "rear left (rl)", "rr": "rear right (rr)"}
AXLE_TITLES = {"f": "front axle (f)", "r": "rear axle (r)"}
WHEEL_COLORS = {"fl": "tab:blue", "fr": "tab:orange", "rl": "tab:green", "rr": "tab:red",
                "f": "tab:blue", "r": "tab:red"}


class InputError(Exception):
    pass


def die(msg):
    sys.stderr.write(PROG + ": " + " ".join(str(msg).split("\n")) + "\n")
    sys.exit(2)


try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
except ImportError as e:  # pragma: no cover - depends on the machine
    die("%s cannot import matplotlib/numpy (%s): install the Debian package python3-matplotlib "
        "(apt-get install python3-matplotlib)" % (sys.executable, e))

plt.rcParams.update({"figure.dpi": 100, "axes.grid": True, "grid.alpha": 0.3, "legend.fontsize": 8,
                     "axes.titlesize": 10, "axes.labelsize": 9})


# ---------------------------------------------------------------- reading

class Table:
    """A CSV file: numeric columns as float arrays, text columns as lists."""

    def __init__(self, path):
        self.path = path
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
        if not rows:
            raise InputError("%s: empty file, expected a header row" % path)
        self.header = [h.strip() for h in rows[0]]
        body = rows[1:]
        n = len(self.header)
        for i, r in enumerate(body):
            if len(r) != n:
                raise InputError("%s:%d: expected %d fields, got %d" % (path, i + 2, n, len(r)))
        self.n = len(body)
        self.cols = {}
        for c, name in enumerate(self.header):
            cells = [r[c].strip() for r in body]
            vals = []
            numeric = True
            for s in cells:
                if s == "" or s.lower() in ("null", "none", "nan"):
                    vals.append(math.nan)
                    continue
                try:
                    vals.append(float(s))
                except ValueError:
                    numeric = False
                    break
            self.cols[name] = np.array(vals, dtype=float) if numeric else cells

    def has(self, name):
        """A numeric column with at least one finite value."""
        v = self.cols.get(name)
        return isinstance(v, np.ndarray) and v.size > 0 and bool(np.isfinite(v).any())

    def num(self, name):
        return self.cols[name]

    def text(self, name):
        v = self.cols.get(name)
        if v is None:
            return None
        if isinstance(v, np.ndarray):  # numbers used as labels
            return [("%g" % x) if math.isfinite(x) else "" for x in v]
        return v


def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise InputError("%s:%d:%d: invalid JSON: %s" % (path, e.lineno, e.colno, e.msg))


# ---------------------------------------------------------------- helpers

def save(fig, path, written):
    fig.savefig(path)
    plt.close(fig)
    written.append(path)


def wheel_grid(title):
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    fig.suptitle(title)
    return fig, {w: axes[i // 2][i % 2] for i, w in enumerate(WHEELS)}


def no_data(ax, what):
    ax.text(0.5, 0.5, "no %s logged" % what, ha="center", va="center", transform=ax.transAxes,
            color="gray")


def finish_grid(fig, axes, ylabel):
    for i, w in enumerate(WHEELS):
        ax = axes[w]
        ax.set_title(WHEEL_TITLES[w])
        if i % 2 == 0:
            ax.set_ylabel(ylabel)
        if i >= 2:
            ax.set_xlabel("time t (s)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best")
    fig.tight_layout()


def run_title(d, t):
    name = os.path.basename(os.path.normpath(d))
    sc = os.path.join(d, "scenario.json")
    if os.path.isfile(sc):
        try:
            s = load_json(sc)
            if isinstance(s, dict) and isinstance(s.get("name"), str):
                name = s["name"]
            ctl = s.get("controller") if isinstance(s, dict) else None
            if isinstance(ctl, dict):
                name += "  [" + ", ".join("%s=%s" % (k, v) for k, v in ctl.items() if not isinstance(v, (dict, list))) + "]"
        except (InputError, OSError):
            pass
    return name


def wheel_radius(d, t):
    """Radius to turn omega into a speed: the vehicle file's wheel_radius_m if the
    run's scenario names it, else vx/omega at the first sample that rolls."""
    sc = os.path.join(d, "scenario.json")
    try:
        s = load_json(sc)
        veh = s.get("vehicle")
        if isinstance(veh, dict) and isinstance(veh.get("wheel_radius_m"), (int, float)):
            return float(veh["wheel_radius_m"]), "wheel_radius_m"
        if isinstance(veh, str):
            p = veh if os.path.isabs(veh) else os.path.join(d, veh)
            v = load_json(p)
            if isinstance(v.get("wheel_radius_m"), (int, float)):
                return float(v["wheel_radius_m"]), "wheel_radius_m"
    except (InputError, OSError, AttributeError, ValueError):
        pass
    for vc, oc in (("vx_true", "omega_%s_true"), ("vx_est", "omega_%s_est")):
        if not t.has(vc):
            continue
        vx = t.num(vc)
        for w in WHEELS:
            c = oc % w
            if t.has(c):
                om = t.num(c)
                ok = np.isfinite(vx) & np.isfinite(om) & (om > 1.0)
                if ok.any():
                    i = int(np.argmax(ok))
                    return float(vx[i] / om[i]), "vx/omega at t=%.2f s" % t.num("t")[i] if t.has("t") else ""
    return None, ""


# ---------------------------------------------------------------- a run

def plot_run(d, written, fname="signals.csv"):
    t = Table(os.path.join(d, fname))
    if not t.has("t"):
        raise InputError("%s: missing required column 't'" % t.path)
    time = t.num("t")
    title = run_title(d, t)

    # Speeds: vehicle and wheels; yaw rate below.
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(11, 7), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    fig.suptitle("Vehicle and wheel speeds: " + title)
    drawn = False
    if t.has("vx_true"):
        ax.plot(time, t.num("vx_true"), "k", lw=2, label="vehicle vx (true)")
        drawn = True
    if t.has("vx_est"):
        ax.plot(time, t.num("vx_est"), "k--", lw=1.2, label="vehicle vx (estimated)")
        drawn = True
    R, how = wheel_radius(d, t)
    if R:
        for w in WHEELS:
            for c, lab in (("omega_%s_true" % w, ""), ("omega_%s_est" % w, " (estimated)")):
                if t.has(c):  # the true wheel speed, or the filter's when there is no truth
                    ax.plot(time, t.num(c) * R, color=WHEEL_COLORS[w], lw=1, label="wheel %s: omega R%s" % (w, lab))
                    drawn = True
                    break
    ax.set_ylabel("speed (m/s)")
    if drawn:
        sec = ax.secondary_yaxis("right", functions=(lambda v: v * 3.6, lambda v: v / 3.6))
        sec.set_ylabel("speed (km/h)")
        ax.legend(loc="best", ncol=2)
        if R:
            ax.set_title("wheel speeds use R = %.3f m (%s)" % (R, how), fontsize=8, color="gray")
    else:
        no_data(ax, "speed columns")
    any_r = False
    for c, style, lab in (("r_true", "k", "true"), ("r_est", "k--", "estimated")):
        if t.has(c):
            ax2.plot(time, np.degrees(t.num(c)), style, lw=1.2, label="yaw rate (%s)" % lab)
            any_r = True
    ax2.set_ylabel("yaw rate (deg/s)")
    ax2.set_xlabel("time t (s)")
    if any_r:
        ax2.legend(loc="best")
    else:
        no_data(ax2, "yaw rate")
    fig.tight_layout()
    if drawn or any_r:
        save(fig, os.path.join(d, "speeds.png"), written)
    else:
        plt.close(fig)

    def true_est_grid(fname, title_txt, ylabel, pattern, scale=1.0):
        fig, axes = wheel_grid(title_txt + ": " + title)
        any_data = False
        for w in WHEELS:
            ax = axes[w]
            got = False
            ct, ce = pattern % (w, "true"), pattern % (w, "est")
            if t.has(ct):
                ax.plot(time, t.num(ct) * scale, color="k", lw=1.5, label="true")
                got = True
            if t.has(ce):
                ax.plot(time, t.num(ce) * scale, color=WHEEL_COLORS[w], lw=1.2, ls="--", label="estimated")
                got = True
            if not got:
                no_data(ax, pattern.replace("%s", "W", 1).replace("%s", "*"))
            any_data = any_data or got
        finish_grid(fig, axes, ylabel)
        if any_data:
            save(fig, os.path.join(d, fname), written)
        else:
            plt.close(fig)

    true_est_grid("slips.png", "Longitudinal slip ratio kappa, true against estimated", "slip ratio kappa (-)",
                  "kappa_%s_%s")
    true_est_grid("slip_angles.png", "Slip angle alpha, true against estimated", "slip angle alpha (deg)",
                  "alpha_%s_%s", scale=180.0 / math.pi)
    true_est_grid("forces_x.png", "Longitudinal tire force Fx (wheel frame), true against estimated", "Fx (kN)",
                  "fx_%s_%s", scale=1e-3)

    true_est_grid("forces_y.png", "Lateral tire force Fy (wheel frame), true against estimated", "Fy (kN)",
                  "fy_%s_%s", scale=1e-3)

    # The EKBF estimates lateral force per axle: compare with the sum of the axle's two true forces.
    fig, axs = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    fig.suptitle("Axle lateral force, true (sum of both wheels) against estimated: " + title)
    got_any = False
    for ax, a, (wl, wr) in zip(axs, AXLES, (("fl", "fr"), ("rl", "rr"))):
        got = False
        if t.has("fy_%s_true" % wl) and t.has("fy_%s_true" % wr):
            ax.plot(time, (t.num("fy_%s_true" % wl) + t.num("fy_%s_true" % wr)) * 1e-3, "k", lw=1.5, label="true")
            got = True
        if t.has("fy_%s_est" % a):
            ax.plot(time, t.num("fy_%s_est" % a) * 1e-3, color=WHEEL_COLORS[a], ls="--", lw=1.2,
                    label="estimated fy_%s_est" % a)
            got = True
        ax.set_title(AXLE_TITLES[a])
        ax.set_ylabel("Fy (kN)")
        if got:
            ax.legend(loc="best")
        else:
            no_data(ax, "axle lateral force")
        got_any = got_any or got
    axs[-1].set_xlabel("time t (s)")
    fig.tight_layout()
    if got_any:
        save(fig, os.path.join(d, "forces_y_axle.png"), written)
    else:
        plt.close(fig)
    true_est_grid("forces_z.png", "Normal load Fz, true against estimated", "Fz (kN)", "fz_%s_%s", scale=1e-3)

    # Brake pressures.
    fig, ax = plt.subplots(figsize=(11, 5))
    got = False
    pmax = 0.0
    for w in WHEELS:
        c = "pressure_%s" % w
        if t.has(c):
            ax.plot(time, t.num(c) * 1e-5, color=WHEEL_COLORS[w], lw=1.2, label=w)
            pmax = max(pmax, float(np.nanmax(t.num(c))) * 1e-5)
            got = True
    if got:
        ax.set_ylim(0.0, max(1.0, 1.05 * pmax))  # 0 bar at the bottom, even with no braking
        ax.set_title("Wheel brake pressures: " + title)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("pressure (bar)")
        ax.legend(loc="best")
        fig.tight_layout()
        save(fig, os.path.join(d, "pressures.png"), written)
    else:
        plt.close(fig)

    # Friction belief with its 90 % band against the truth.
    fig, axes = wheel_grid("Road friction under each wheel: belief (90 % credible band) against truth: " + title)
    got_any = False  # only a belief makes the plot: the truth alone is the scenario's road
    for w in WHEELS:
        ax = axes[w]
        got = False
        lo, hi, est, tru = ("mu_%s_%s" % (w, s) for s in ("lo", "hi", "est", "true"))
        if t.has(lo) and t.has(hi):
            ax.fill_between(time, t.num(lo), t.num(hi), color=WHEEL_COLORS[w], alpha=0.25, lw=0,
                            label="90 % credible interval")
            got = True
        if t.has(est):
            ax.plot(time, t.num(est), color=WHEEL_COLORS[w], lw=1.5, label="estimate mu_%s_est" % w)
            got = True
        if got and t.has(tru):
            ax.plot(time, t.num(tru), color="k", lw=1.5, ls="--", label="true mu_%s_true" % w)
        if got:
            ax.set_ylim(bottom=0.0)
        else:
            no_data(ax, "friction belief")
        got_any = got_any or got
    finish_grid(fig, axes, "road friction factor mu (-)")
    if got_any:
        save(fig, os.path.join(d, "friction.png"), written)
    else:
        plt.close(fig)

    # The path.
    if t.has("x") and t.has("y"):
        x, y = t.num("x"), t.num("y")
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(11, 7))
        ax.plot(x, y, "k", lw=1.5, label="CG path")
        ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
        if ok.size:
            ax.plot(x[ok[0]], y[ok[0]], "go", label="start")
            ax.plot(x[ok[-1]], y[ok[-1]], "rs", label="end")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("Path of the CG in the road frame (true scale): " + title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m, left positive)")
        ax.legend(loc="best")
        # The same path with y stretched: a straight stop's drift of a few cm shows here.
        ax2.plot(x, y, "k", lw=1.5)
        if ok.size:
            ax2.plot(x[ok[0]], y[ok[0]], "go")
            ax2.plot(x[ok[-1]], y[ok[-1]], "rs")
            span = float(np.nanmax(np.abs(y[ok] - y[ok[0]])))
            ax2.set_title("lateral position, y axis stretched (largest deviation from the start %.3f m)" % span)
        ax2.set_xlabel("x (m)")
        ax2.set_ylabel("y (m, left positive)")
        fig.tight_layout()
        save(fig, os.path.join(d, "path.png"), written)


# ---------------------------------------------------------------- a comparison

def plot_compare(d, written):
    t = Table(os.path.join(d, "compare.csv"))
    for c in ("scenario", "controller"):
        if c not in t.cols:
            raise InputError("%s: missing required column '%s'" % (t.path, c))
    sc, ctl = t.text("scenario"), t.text("controller")
    err = t.text("error") if "error" in t.cols else None
    failed = set(i for i, e in enumerate(err) if e) if err else set()
    scenarios = list(dict.fromkeys(sc))
    controllers = list(dict.fromkeys(ctl))
    index = {(s, c): i for i, (s, c) in enumerate(zip(sc, ctl))}

    def grouped(ax, metric, ylabel, ideal=None):
        n = len(controllers)
        width = 0.8 / max(n, 1)
        x = np.arange(len(scenarios))
        vals_m = t.num(metric)
        cmap = plt.get_cmap("tab10")
        for k, c in enumerate(controllers):
            v = np.array([vals_m[index[(s, c)]] if (s, c) in index else math.nan for s in scenarios])
            pos = x - 0.4 + width * (k + 0.5)
            bars = ax.bar(pos, np.nan_to_num(v, nan=0.0), width * 0.9, label=c, color=cmap(k % 10))
            for s_name, b, val in zip(scenarios, bars, v):
                if math.isfinite(val):
                    ax.annotate("%.3g" % val, (b.get_x() + b.get_width() / 2, val), ha="center", va="bottom",
                                fontsize=7, xytext=(0, 1), textcoords="offset points")
                else:
                    failed_run = index.get((s_name, c)) in failed
                    ax.annotate("error" if failed_run else "n/a", (b.get_x() + b.get_width() / 2, 0), ha="center",
                                va="bottom", fontsize=7, color="red" if failed_run else "gray")
        if ideal is not None and t.has(ideal):
            iv = t.num(ideal)
            first = True
            for j, s in enumerate(scenarios):
                vals = [iv[index[(s, c)]] for c in controllers if (s, c) in index and math.isfinite(iv[index[(s, c)]])]
                if vals:
                    ax.hlines(np.mean(vals), j - 0.45, j + 0.45, colors="k", linestyles="--", lw=1.5,
                              label="ideal v0^2/(2 mu_peak g)" if first else None)
                    first = False
        ax.set_xticks(x)
        ax.set_xticklabels(scenarios, rotation=20, ha="right")
        ax.set_ylabel(ylabel)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0))  # outside: bars fill the axes

    if t.has("stopping_distance_m"):
        fig, ax = plt.subplots(figsize=(max(8, 1.6 * len(scenarios) * max(1, len(controllers)) / 2), 5.5))
        grouped(ax, "stopping_distance_m", "stopping distance (m)", ideal="ideal_stopping_distance_m")
        ax.set_title("Stopping distance per scenario and controller (dashed: ideal)")
        fig.tight_layout()
        save(fig, os.path.join(d, "stopping_distance.png"), written)

    others = [(m, lab) for m, lab in (("wheel_lock_time_s", "wheel lock time (s)"),
                                      ("lateral_deviation_m", "lateral deviation (m)"),
                                      ("mean_decel_mps2", "mean deceleration (m/s^2)"),
                                      ("max_abs_yaw_rate_error_dps", "max |yaw-rate error| (deg/s)"))
              if t.has(m)]
    if t.has("friction.mu_est_final") and t.has("friction.mu_true_final"):
        t.cols["_mu_err"] = t.num("friction.mu_est_final") - t.num("friction.mu_true_final")
        others.append(("_mu_err", "final friction error mu_est - mu_true (-)"))
    if t.has("estimation.fx_rmse_rel_max"):
        t.cols["_fx_rel"] = 100.0 * t.num("estimation.fx_rmse_rel_max")
        others.append(("_fx_rel", "worst wheel Fx estimate RMSE (% of max |Fx|)"))
    if t.has("stopping_distance_ratio"):
        t.cols["_ratio"] = t.num("stopping_distance_ratio")
    elif t.has("stopping_distance_m") and t.has("ideal_stopping_distance_m"):
        t.cols["_ratio"] = t.num("stopping_distance_m") / t.num("ideal_stopping_distance_m")
    if "_ratio" in t.cols:
        others.insert(0, ("_ratio", "stopping distance / ideal (-)"))
    if others:
        fig, axs = plt.subplots(len(others), 1, figsize=(10, 3.2 * len(others)), squeeze=False)
        for ax, (m, lab) in zip(axs[:, 0], others):
            grouped(ax, m, lab)
            if m == "_ratio":
                ax.axhline(1.0, color="k", ls="--", lw=1)
            ax.set_title(lab.split(" (")[0] + " per scenario and controller")
        fig.tight_layout()
        save(fig, os.path.join(d, "compare_metrics.png"), written)


# ---------------------------------------------------------------- a campaign

CAMPAIGN_METRICS = (
    ("stopping_distance_m", "stopping distance (m)"),
    ("_ratio", "stopping distance / ideal (-)"),
    ("wheel_lock_time_s", "wheel lock time (s)"),
    ("lateral_deviation_m", "lateral deviation (m)"),
    ("mean_decel_mps2", "mean deceleration (m/s^2)"),
    ("max_abs_sideslip_deg", "max |sideslip| (deg)"),
    ("estimation.vx_rmse_mps", "vx estimate RMSE (m/s)"),
    ("friction.mu_est_final", "final friction estimate (-)"),
    ("friction.convergence_time_s", "friction convergence time (s)"),
)


def plot_campaign(d, written):
    t = Table(os.path.join(d, "runs.csv"))
    if "controller" not in t.cols:
        raise InputError("%s: missing required column 'controller'" % t.path)
    ctl = t.text("controller")
    ok = np.ones(t.n, dtype=bool)
    if "error" in t.cols:
        err = t.cols["error"]
        ok = np.array([(not s) for s in err]) if not isinstance(err, np.ndarray) else ~np.isfinite(err)
    controllers = list(dict.fromkeys(c for c, k in zip(ctl, ok) if k))
    if t.has("stopping_distance_m") and t.has("ideal_stopping_distance_m"):
        t.cols["_ratio"] = t.num("stopping_distance_m") / t.num("ideal_stopping_distance_m")
    cmap = plt.get_cmap("tab10")
    failed = int((~ok).sum())
    for m, lab in CAMPAIGN_METRICS:
        if not t.has(m):
            continue
        v = t.num(m)
        data = []
        for c in controllers:
            sel = np.array([cc == c for cc in ctl]) & ok & np.isfinite(v)
            data.append(v[sel])
        if not any(x.size for x in data):
            continue
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [3, 2]})
        allv = np.concatenate([x for x in data if x.size])
        lo, hi = float(np.min(allv)), float(np.max(allv))
        bins = np.linspace(lo, hi if hi > lo else lo + 1e-9, 31)
        for k, (c, x) in enumerate(zip(controllers, data)):
            if x.size:
                a1.hist(x, bins=bins, histtype="step", lw=1.8, color=cmap(k % 10),
                        label="%s (n=%d, mean %.3g)" % (c, x.size, np.mean(x)))
        a1.set_xlabel(lab)
        a1.set_ylabel("runs")
        a1.legend(loc="best")
        a1.set_title("distribution per controller")
        keep = [(c, x) for c, x in zip(controllers, data) if x.size]
        a2.boxplot([x for _, x in keep], labels=[c for c, _ in keep], showmeans=True)
        a2.set_ylabel(lab)
        a2.set_title("box: quartiles, whiskers 1.5 IQR, triangle mean")
        fig.suptitle("Campaign %s: %s%s" % (os.path.basename(os.path.normpath(d)), lab,
                                            ("  (%d failed runs left out)" % failed) if failed else ""))
        fig.tight_layout()
        name = "campaign_" + ("stopping_ratio" if m == "_ratio" else m.replace(".", "_")) + ".png"
        save(fig, os.path.join(d, name), written)


# ---------------------------------------------------------------- an extract

def plot_extract(d, written):
    ex = load_json(os.path.join(d, "extract.json"))
    if not isinstance(ex, dict):
        raise InputError("%s: expected a JSON object" % os.path.join(d, "extract.json"))
    spath = os.path.join(d, "samples.csv")
    t = Table(spath) if os.path.isfile(spath) else None
    for kind, names, xlabel in (("longitudinal", WHEELS, "|slip ratio kappa| (-)"),
                                ("lateral", AXLES, "|slip angle alpha| (deg)")):
        entries = ex.get(kind) if isinstance(ex.get(kind), dict) else {}
        xs = (180.0 / math.pi) if kind == "lateral" else 1.0
        have_samples = t is not None and all(c in t.cols for c in ("wheel", "kind", "slip", "fz", "force"))
        if not entries and not have_samples:
            continue
        ncol = 2
        nrow = (len(names) + 1) // 2
        fig, axs = plt.subplots(nrow, ncol, figsize=(11, 3.6 * nrow + 0.6), squeeze=False, sharex=True, sharey=True)
        fig.suptitle("%s force-slip data: |F|/Fz against |slip|, with the extracted peak (90 %% CI)" %
                     kind.capitalize())
        got_any = False
        for i, w in enumerate(names):
            ax = axs[i // ncol][i % ncol]
            got = False
            if have_samples:
                sel = np.array([(wk == w and kd == kind) for wk, kd in zip(t.text("wheel"), t.text("kind"))])
                if sel.any():
                    slip = np.abs(t.num("slip")[sel]) * xs
                    fz = t.num("fz")[sel]
                    good = fz > 0
                    if t.has("force_true"):
                        ft = np.abs(t.num("force_true")[sel])
                        ax.plot(slip[good], ft[good] / fz[good], ".", ms=2, color="0.6", label="truth")
                    ax.plot(slip[good], np.abs(t.num("force")[sel])[good] / fz[good], ".", ms=3,
                            color=WHEEL_COLORS[w], label="samples (n=%d)" % int(good.sum()))
                    got = True
            e = entries.get(w) if isinstance(entries, dict) else None
            if isinstance(e, dict):
                cur = e.get("curve")
                if isinstance(cur, dict) and isinstance(cur.get("slip"), list) and isinstance(cur.get("mu"), list):
                    ax.plot(np.abs(np.array(cur["slip"], dtype=float)) * xs, np.array(cur["mu"], dtype=float), "k-",
                            lw=1.5, label="fitted curve")
                    got = True
                mp, sp = e.get("mu_peak"), e.get("slip_at_peak")
                if isinstance(mp, (int, float)) and isinstance(sp, (int, float)):
                    ci = e.get("mu_peak_ci")
                    yerr = None
                    if isinstance(ci, list) and len(ci) == 2 and all(isinstance(c, (int, float)) for c in ci):
                        yerr = [[max(0.0, mp - ci[0])], [max(0.0, ci[1] - mp)]]
                    ax.errorbar([abs(sp) * xs], [mp], yerr=yerr, fmt="k*", ms=12, capsize=5,
                                label="peak mu %.3g at %.3g" % (mp, abs(sp) * xs))
                    got = True
            title = WHEEL_TITLES[w] if kind == "longitudinal" else AXLE_TITLES[w]
            if isinstance(e, dict) and isinstance(e.get("samples"), (int, float)):
                title += ", %d samples" % e["samples"]
            ax.set_title(title)
            if got:
                ax.legend(loc="best")
            else:
                ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, color="gray")
            if i // ncol == nrow - 1:
                ax.set_xlabel(xlabel)
            if i % ncol == 0:
                ax.set_ylabel("|F| / Fz (-)")
            got_any = got_any or got
        fig.tight_layout()
        if got_any:
            save(fig, os.path.join(d, "extract_%s.png" % kind), written)
        else:
            plt.close(fig)


def plot_extract_figure1(d, written):
    """The seed's Figure 1 (lateral) and its longitudinal twin: each wheel's
    path (|slip|, Fz, |F|), true and EKBF, over the Magic Formula surface of
    the plant's tire (paths.csv, surface_*.csv from griplab extract)."""
    ppath = os.path.join(d, "paths.csv")
    if not os.path.isfile(ppath):
        return
    p = Table(ppath)
    vx = p.num("vx_true") if p.has("vx_true") else (p.num("vx_est") if p.has("vx_est") else None)
    moving = (np.abs(vx) > 1.0) if vx is not None else np.ones(p.n, dtype=bool)
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)
    for kind, slip_name, force_name, spath, xs, xlabel, zlabel in (
            ("lateral", "alpha", "fy", "surface_lateral.csv", 180.0 / math.pi, "|slip angle| (deg)", "|Fy| (kN)"),
            ("longitudinal", "kappa", "fx", "surface_longitudinal.csv", 1.0, "|slip ratio| (-)", "|Fx| (kN)")):
        sfile = os.path.join(d, spath)
        fig = plt.figure(figsize=(11, 8))
        ax = fig.add_subplot(111, projection="3d")
        got = False
        smax = 0.0
        # Axes limits from the truth (an estimate that diverges would hide it):
        # points of an estimate beyond 1.5 x the truth's range are not drawn, and counted.
        lim_s, lim_f = None, None
        for w in WHEELS:
            a, f = slip_name + "_" + w + "_true", force_name + "_" + w + "_true"
            if p.has(a) and p.has(f):
                ms = float(np.nanmax(np.abs(p.num(a))[moving])) if moving.any() else 0.0
                mf = float(np.nanmax(np.abs(p.num(f))[moving])) if moving.any() else 0.0
                lim_s = max(lim_s or 0.0, 1.5 * ms)
                lim_f = max(lim_f or 0.0, 1.5 * mf)
        hidden = 0
        for w in WHEELS:
            for sfx, style, lab in (("_true", "-", "true"), ("_est", "--", "EKBF")):
                a, z, f = slip_name + "_" + w + sfx, "fz_" + w + sfx, force_name + "_" + w + sfx
                if not (p.has(a) and p.has(z) and p.has(f)):
                    continue
                sl, fz, fo = np.abs(p.num(a)), p.num(z), np.abs(p.num(f))
                ok = moving & np.isfinite(sl) & np.isfinite(fz) & np.isfinite(fo) & (fz > 0)
                if lim_s and lim_f:
                    inside = (sl <= lim_s) & (fo <= lim_f)
                    hidden += int((ok & ~inside).sum())
                    ok = ok & inside
                if not ok.any():
                    continue
                ax.plot(sl[ok] * xs, fz[ok] / 1000.0, fo[ok] / 1000.0, style, color=WHEEL_COLORS[w], lw=1.4,
                        label="%s %s" % (w, lab))
                smax = max(smax, float(np.nanmax(sl[ok])))
                got = True
        if not got:
            plt.close(fig)
            continue
        if os.path.isfile(sfile):
            s = Table(sfile)
            sl, fz, fo = s.num("slip"), s.num("fz"), s.num("force")
            keep = sl <= max(smax * 1.15, 1e-6)
            nfz = len(np.unique(fz[keep]))
            if nfz >= 2 and keep.sum() >= 4:
                nsl = int(keep.sum() // nfz)
                X = (sl[keep] * xs).reshape(nfz, nsl)
                Y = (fz[keep] / 1000.0).reshape(nfz, nsl)
                Z = (fo[keep] / 1000.0).reshape(nfz, nsl)
                ax.plot_wireframe(X, Y, Z, color="0.55", lw=0.5, rstride=2, cstride=3,
                                  label="Magic Formula of the plant's tire")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normal load Fz (kN)")
        ax.set_zlabel(zlabel)
        ax.view_init(elev=22, azim=-60)
        ax.legend(loc="upper left", ncol=2)
        ax.set_title("%s force against slip and normal load: the four wheels' paths, true (solid) and EKBF "
                     "(dashed),\nover the Magic Formula surface of the plant's tire (%s)" %
                     (kind.capitalize(), os.path.basename(os.path.normpath(d))) +
                     ("; %d EKBF samples beyond 1.5 x the truth's range not drawn" % hidden if hidden else ""))
        fig.tight_layout()
        save(fig, os.path.join(d, "figure1_%s.png" % kind), written)
    # Aligning moment of the front wheels, EKBF / tie-rod estimate against truth.
    if any(p.has("mz_%s_est" % w) and p.has("mz_%s_true" % w) for w in ("fl", "fr")):
        fig, axs = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
        t = p.num("t")
        for ax, w in zip(axs, ("fl", "fr")):
            if p.has("mz_%s_true" % w):
                ax.plot(t, p.num("mz_%s_true" % w), "k-", lw=1.2, label="truth")
            if p.has("mz_%s_est" % w):
                ax.plot(t, p.num("mz_%s_est" % w), "--", color=WHEEL_COLORS[w], lw=1.2, label="estimate (tie rod)")
            ax.set_title("aligning moment Mz, " + WHEEL_TITLES[w])
            ax.set_xlabel("time (s)")
            ax.legend(loc="best")
        axs[0].set_ylabel("Mz (N m)")
        fig.tight_layout()
        save(fig, os.path.join(d, "aligning_moment.png"), written)


def plot_replay(d, written):
    """griplab replay: measured (black) against simulated (dashed) responses
    for the log's inputs, with RMSE and correlation from replay.json."""
    t = Table(os.path.join(d, "replay.csv"))
    info = {}
    jp = os.path.join(d, "replay.json")
    if os.path.isfile(jp):
        j = load_json(jp)
        info = j.get("channels", {}) if isinstance(j, dict) else {}
    chans = [c for c in ("r", "ay", "vx", "omega_fl", "omega_fr", "omega_rl", "omega_rr")
             if t.has(c + "_meas") and t.has(c + "_sim")]
    labels = {"r": "yaw rate (deg/s)", "ay": "lateral acceleration (m/s^2)", "vx": "speed (m/s)"}
    panels = ["steer"] + chans
    fig, axs = plt.subplots(len(panels), 1, figsize=(10, 2.4 * len(panels) + 0.6), sharex=True, squeeze=False)
    tt = t.num("t")
    for ax, c in zip(axs[:, 0], panels):
        if c == "steer":
            ax.plot(tt, t.num("steer_sw_deg"), "k-", lw=1.0, label="replayed input (spikes removed, median filtered)")
            ax.set_ylabel("steering wheel (deg)")
        else:
            ax.plot(tt, t.num(c + "_meas"), "k-", lw=1.2, label="measured")
            ax.plot(tt, t.num(c + "_sim"), "--", color="tab:red", lw=1.2, label="simulated")
            e = info.get(c, {}) if isinstance(info, dict) else {}
            if isinstance(e.get("rmse"), (int, float)):
                ax.set_title("%s: RMSE %.3g, correlation %s" % (c, e["rmse"], ("%.3f" % e["correlation"])
                             if isinstance(e.get("correlation"), (int, float)) else "n/a"))
            ax.set_ylabel(labels.get(c, c + " (rad/s)"))
        ax.legend(loc="best")
    axs[-1, 0].set_xlabel("time from the replay window's start (s)")
    fig.suptitle("Replay of %s: measured against simulated for the same inputs" % os.path.basename(os.path.normpath(d)))
    fig.tight_layout()
    save(fig, os.path.join(d, "replay.png"), written)


# ---------------------------------------------------------------- main

def plot_dir(d, written, recursive):
    found = False
    if os.path.isfile(os.path.join(d, "signals.csv")):
        plot_run(d, written)
        found = True
    elif os.path.isfile(os.path.join(d, "estimates.csv")):  # griplab estimate: the same columns, no truth
        plot_run(d, written, "estimates.csv")
        found = True
    if os.path.isfile(os.path.join(d, "compare.csv")):
        plot_compare(d, written)
        found = True
    if os.path.isfile(os.path.join(d, "runs.csv")):
        plot_campaign(d, written)
        found = True
    if os.path.isfile(os.path.join(d, "extract.json")):
        plot_extract(d, written)
        plot_extract_figure1(d, written)
        found = True
    if os.path.isfile(os.path.join(d, "replay.csv")):
        plot_replay(d, written)
        found = True
    if recursive:
        for root, dirs, files in sorted(os.walk(d)):
            if root != d and "signals.csv" in files:
                plot_run(root, written)
                found = True
    return found


def main(argv):
    args = [a for a in argv[1:] if a != "--recursive"]
    recursive = "--recursive" in argv[1:]
    if len(args) != 1:
        die("usage: griplab_plot.py DIR [--recursive]")
    d = args[0]
    if not os.path.isdir(d):
        die("%s: no such directory" % d)
    written = []
    try:
        if not plot_dir(d, written, recursive):
            die("%s: nothing to plot: expected signals.csv (a run), estimates.csv (an estimate), compare.csv "
                "(a comparison), runs.csv (a campaign) or extract.json (an extract)" % d)
    except InputError as e:
        die(e)
    except OSError as e:
        die("%s: %s" % (getattr(e, "filename", d) or d, e.strerror or e))
    for p in written:
        print("wrote " + p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
