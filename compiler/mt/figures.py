"""The paper's figures (Figs 16-26) from the runs of a study, as PNG files (matplotlib, Agg)."""
from __future__ import annotations

import os

import numpy as np

from . import cases as C
from .metrics import arms, firing_frequency, spectrum

COLORS = {"BC": "tab:red", "TCRL": "tab:orange", "TCRL-ADFC": "tab:blue"}
RPM = 30 / np.pi


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stage_lines(ax, run):
    t, st = run.result.time, run.result["dccs.sup.stage"]
    for k in np.nonzero(np.diff(st) != 0)[0]:
        ax.axvline(t[k + 1], color="0.6", lw=0.6, ls="--")


def _save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _by_strategy(runs, case="nominal"):
    return {C.STRATEGIES[r.spec.strategy]: r for r in runs if r.spec.case.name == case}


def fig17_power_sources(run, out_dir):
    plt = _plt()
    r = run.result
    fig, ax = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    ax[0].plot(r.time, r["plant.w_eng"] * RPM, label="engine speed")
    ax[0].plot(r.time, r["dccs.ems.w_ref"] * RPM, "--", lw=0.8, label="speed reference")
    ax[0].set_ylabel("rpm")
    ax[1].plot(r.time, r["plant.engine.tau"], lw=0.7, label="engine ripple torque T_ERT")
    ax[1].plot(r.time, -r["plant.tds.tau"], lw=1.0, label="TDS (engine output shaft) torque")
    ax[1].set_ylabel("N.m")
    ax[2].plot(r.time, r["plant.mg1.tau"], label="MG1 torque")
    ax[2].plot(r.time, r["plant.mg2.tau"], label="MG2 torque")
    ax[2].set_ylabel("N.m")
    ax[2].set_xlabel("time (s)")
    for a in ax:
        _stage_lines(a, run)
        a.legend(fontsize=7, loc="upper left")
        a.grid(alpha=0.3)
    ax[0].set_title(f"Fig 17: power sources during the MT ({C.STRATEGIES[run.spec.strategy]})")
    return _save(fig, out_dir, "fig17_power_sources.png")


def fig18_19_tcrl_bounds(run, out_dir):
    """The band of each motor's torque rate and the rate applied: the whole MT and a 60 ms
    close-up in ECVT (where the band follows the firing ripple of the carrier torque)."""
    plt = _plt()
    r = run.result
    t = r.time
    st = r["dccs.sup.stage"]
    t4 = t[np.argmax(st == 4)] if np.any(st == 4) else t[-1] - 0.1
    zoom = (t >= t4 + 0.2) & (t <= t4 + 0.26)
    if not np.any(zoom):
        zoom = t >= t[-1] - 0.06
    paths = []
    for k, fig_no in ((1, 18), (2, 19)):
        fig, ax = plt.subplots(2, 1, figsize=(8, 5.6))
        y = r[f"dccs.tcrl.Y{k}"] + r[f"dccs.sum.A{k}"]
        rate = np.concatenate([[0.0], np.diff(y) / np.diff(t)])
        lo, hi = r[f"dccs.tcrl.lo{k}"], r[f"dccs.tcrl.hi{k}"]
        for a, sel in ((ax[0], slice(None)), (ax[1], zoom)):
            a.fill_between(t[sel], lo[sel], hi[sel], color="tab:green", alpha=0.35, lw=0,
                           step="pre", label="band of the derived law at -+j_set")
            a.step(t[sel], rate[sel], where="pre", lw=0.8, color="k", label="rate applied")
            a.set_ylabel(f"dT_MG{k}/dt (N.m/s)")
            a.grid(alpha=0.3)
        _stage_lines(ax[0], run)
        ax[0].legend(fontsize=7, loc="upper left")
        ax[1].set_xlabel("time (s)")
        ax[1].set_title("close-up in ECVT", fontsize=8)
        ax[0].set_title(f"Fig {fig_no}: MG{k} torque change rate limitation "
                        f"(j_set = {run.spec.j_set:g} m/s^3, {C.STRATEGIES[run.spec.strategy]})")
        paths.append(_save(fig, out_dir, f"fig{fig_no}_tcrl_mg{k}.png"))
    return paths


def fig20_21_commands(runs, out_dir):
    plt = _plt()
    by = _by_strategy(runs)
    paths = []
    for k, fig_no in ((1, 20), (2, 21)):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        for name, run in by.items():
            ax.plot(run.result.time, run.result[f"dccs.tauMG{k}_ref"], lw=0.8,
                    color=COLORS[name], label=name)
        ax.set_ylabel(f"MG{k} torque command (N.m)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        ax.set_title(f"Fig {fig_no}: MG{k} target torque commands")
        paths.append(_save(fig, out_dir, f"fig{fig_no}_mg{k}_commands.png"))
    return paths


def fig22_adfc(run, out_dir):
    plt = _plt()
    r = run.result
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(r.time, r["dccs.adfc.dT1"], lw=0.8, label="MG1 ADFC torque")
    ax.plot(r.time, r["dccs.adfc.dT2"], lw=0.8, label="MG2 ADFC torque")
    ax.set_ylabel("N.m")
    ax.set_xlabel("time (s)")
    _stage_lines(ax, run)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("Fig 22: active damping feedback compensation torques (TCRL-ADFC)")
    return _save(fig, out_dir, "fig22_adfc_torques.png")


def fig23_jerk(runs, out_dir, case="nominal", name="fig23_jerk.png", title="Fig 23: vehicle jerk"):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for s, run in _by_strategy(runs, case).items():
        ax.plot(run.result.time, run.result["plant.jerk"], lw=0.7, color=COLORS[s],
                label=f"{s}: |jerk| max {run.metrics.jerk_max:.2f} m/s^3")
    j = next(iter(_by_strategy(runs, case).values())).spec.j_set
    for sgn in (1, -1):
        ax.axhline(sgn * j, color="k", lw=0.6, ls=":")
    ax.set_ylabel("jerk (m/s^3)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title(title)
    return _save(fig, out_dir, name)


def fig24_arms(runs, out_dir):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for s, run in _by_strategy(runs).items():
        a = arms(run.result.time, run.result["plant.acc"], run.metrics.arms_window)
        ax.plot(run.result.time, a, color=COLORS[s], lw=1.0,
                label=f"{s}: A_RMS max {run.metrics.arms_max:.3f} m/s^2")
    ax.set_ylabel("A_RMS (m/s^2)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("Fig 24: vehicle A_RMS (ISO 2631-1 W_d, running RMS, "
                 f"tau = {next(iter(runs)).metrics.arms_window:g} s)")
    return _save(fig, out_dir, "fig24_arms.png")


def fig25_spectrum(runs, out_dir, window=C.SPECTRUM_WINDOW):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    fire = None
    for s, run in _by_strategy(runs).items():
        sp = spectrum(run.result.time, run.result["plant.jerk"], *window)
        sel = sp.frequency <= 200
        ax.plot(sp.frequency[sel], sp.amplitude[sel], color=COLORS[s], lw=1.0,
                label=f"{s}: peak {sp.peak_frequency:.1f} Hz")
        fire = firing_frequency(run.result.time, run.result["plant.w_eng"], *window)
    ax.axvline(fire, color="k", lw=0.7, ls="--", label=f"firing frequency {fire:.1f} Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("jerk amplitude (m/s^3)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title(f"Fig 25: jerk spectrum, {window[0]:.3f}-{window[1]:.3f} s (early firing at the "
                 "ECVT speed; the paper's 4.1-4.3 s)")
    return _save(fig, out_dir, "fig25_jerk_spectrum.png")


def fig26_robustness(runs, out_dir):
    plt = _plt()
    names = [c for c in ("case1", "case2", "case3") if any(r.spec.case.name == c for r in runs)]
    fig, ax = plt.subplots(len(names), 1, figsize=(8, 2.6 * len(names)), sharex=True,
                           squeeze=False)
    for a, case in zip(ax[:, 0], names):
        by = _by_strategy(runs, case)
        for s in ("TCRL", "TCRL-ADFC"):
            if s in by:
                a.plot(by[s].result.time, by[s].result["plant.jerk"], lw=0.7, color=COLORS[s],
                       label=f"{s}: |jerk| max {by[s].metrics.jerk_max:.2f}")
        a.set_ylabel("jerk (m/s^3)")
        a.set_title(next(iter(by.values())).spec.case.title, fontsize=8)
        a.legend(fontsize=7, loc="upper left")
        a.grid(alpha=0.3)
    ax[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Fig 26: TCRL-ADFC robustness (Table 3 cases)", fontsize=10)
    return _save(fig, out_dir, "fig26_robustness.png")


def fig16_dste(runs, out_dir):
    plt = _plt()
    sel = [r for r in runs if r.spec.case.name.startswith("dste")]
    fig, ax = plt.subplots(len(sel), 1, figsize=(8, 2.8 * len(sel)), sharex=True, squeeze=False)
    for a, run in zip(ax[:, 0], sel):
        r = run.result
        i0 = 4.044
        a.plot(r.time, r["plant.tau_TI"] * i0, lw=1.2, label="plant drive-shaft torque")
        a.plot(r.time, r["dccs.dste.T_S_hat"], lw=0.8, ls="--", label="DSTE (eq 46)")
        a.plot(r.time, r["dccs.kf.T_S_hat"], lw=0.8, ls=":", label="driveline Kalman filter")
        chk, kf = run.extra.get("dste"), run.extra.get("kf")
        note = (f" (max error: DSTE {100 * chk.share:.1f} %, Kalman filter {100 * kf.share:.1f} %"
                " of max torque)") if chk and kf else ""
        a.set_title(run.spec.case.title + note, fontsize=8)
        a.set_ylabel("N.m")
        a.legend(fontsize=7, loc="upper left")
        a.grid(alpha=0.3)
    ax[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Fig 16: drive-shaft torque estimation (DSTE)", fontsize=10)
    return _save(fig, out_dir, "fig16_dste.png")


def summary(runs, out_dir):
    """The README figure: jerk of the three strategies and |jerk| max against the paper."""
    plt = _plt()
    by = _by_strategy(runs)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [2.4, 1]})
    for s, run in by.items():
        a.plot(run.result.time, run.result["plant.jerk"], lw=0.7, color=COLORS[s], label=s)
    a.set_xlabel("time (s)")
    a.set_ylabel("vehicle jerk (m/s^3)")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    a.set_title("EV -> ECVT mode transition at 30 km/h")
    names = list(by)
    x = np.arange(len(names))
    b.bar(x - 0.2, [by[s].metrics.jerk_max for s in names], 0.4, label="pshev",
          color=[COLORS[s] for s in names])
    b.bar(x + 0.2, [C.PAPER.jerk_max[s] for s in names], 0.4, label="paper (Table 4)",
          color="0.7")
    b.set_xticks(x, names, fontsize=8)
    b.set_ylabel("|jerk| max (m/s^3)")
    b.axhline(by[names[0]].spec.j_set, color="k", lw=0.6, ls=":")
    b.legend(fontsize=7)
    b.set_title("|jerk| max")
    return _save(fig, out_dir, "summary.png")


def fig_jset_sweep(sweep, out_dir):
    """|jerk| max and MT duration against the preset jerk (the calibration trade-off)."""
    from .metrics import mt_duration

    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for s in ("TCRL", "TCRL-ADFC"):
        sel = sorted((r for r in sweep if C.STRATEGIES[r.spec.strategy] == s),
                     key=lambda r: r.spec.j_set)
        if not sel:
            continue
        js = [r.spec.j_set for r in sel]
        a.plot(js, [r.metrics.jerk_max for r in sel], "o-", color=COLORS[s], label=s)
        b.plot(js, [mt_duration(r.result.time, r.result["plant.w_eng"], r.spec.t_mt)
                    for r in sel], "o-", color=COLORS[s], label=s)
    a.plot([0, 16], [0, 16], color="k", lw=0.6, ls=":", label="|jerk| max = j_set")
    a.set_xlabel("preset jerk j_set (m/s^3)")
    a.set_ylabel("|jerk| max (m/s^3)")
    b.set_xlabel("preset jerk j_set (m/s^3)")
    b.set_ylabel("MT duration (s): request to 98 % of 1200 rpm")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Preset jerk sweep (nominal case, realistic sensors)", fontsize=10)
    return _save(fig, out_dir, "fig_jset_sweep.png")


def fig_dste_gain(rows, out_dir):
    """DSTE error (share of the max drive-shaft torque) and |jerk| max against L*G; rows as
    pshev_dsl/commands/mt.py's _gain_rows (LG, K_R, dste_share, jerk_max)."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    groups = {}
    for r in rows:
        key = "K_R calibrated" if r["K_R"] is None else "K_R = %g" % r["K_R"]
        groups.setdefault(key, []).append((r["LG"], 100 * r["dste_share"], r["jerk_max"]))
    for key, pts in groups.items():
        pts.sort()
        a.loglog([x[0] for x in pts], [x[1] for x in pts], "o-", label=key)
        b.semilogx([x[0] for x in pts], [x[2] for x in pts], "o-", label=key)
    a.axhline(3, color="k", lw=0.6, ls=":", label="3 % (paper)")
    a.set_xlabel("DSTE gain L*G (1/s)")
    a.set_ylabel("max DSTE error (% of max torque)")
    b.set_xlabel("DSTE gain L*G (1/s)")
    b.set_ylabel("TCRL-ADFC |jerk| max (m/s^3)")
    for ax in (a, b):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle("DSTE gain: error and jerk (Fig 16(a) case, realistic sensors)", fontsize=10)
    return _save(fig, out_dir, "fig_dste_gain.png")
