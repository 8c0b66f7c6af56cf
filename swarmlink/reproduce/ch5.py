"""Chapter-5 rows of `swarmlink reproduce`: §5.1 all-to-all power control, §5.2 RSSI control.

Every row computes its measurement, compares it with the thesis and draws its figure. Seeds are
fixed here (the thesis prints none): 0 for one-off runs, 0..K−1 for ensembles.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from swarmlink.laws import cc2420
from swarmlink.laws import power as pw
from swarmlink.laws.channel import ChannelParams, Medium
from swarmlink.parts.radio import table53
from swarmlink.parts.radio.loop import Router, run_lockstep
from swarmlink.parts.radio.node import RadioNode
from swarmlink.reproduce import Result, run
from swarmlink.reproduce.plots import save

R_T_FIG_5_3 = 0.2  # thesis §5.1.4: "R_t = 0.2 > 0.1333"
MESH_STEPS = 50  # the time axis of Figs 5.3 and 5.5
EMULATION_S = 15.0  # 300 packets at 50 ms, the time axis of Figs 5.11–5.14
STEADY = 150  # the last 150 exchanges count as steady state
TRANSIENT = 10  # mesh steps before e_i is within 0.7^10 ≈ 3% of R_t (slowest A_i = 0.3, a = −1)


def _mesh_law(r_t: float = R_T_FIG_5_3) -> pw.PowerLaw:
    return pw.make_law("all_to_all", r_t=r_t, p_min=pw.P_MIN, p_max=pw.P_MAX)


def _min_rss(run_: pw.MeshRun, k: int = -1) -> float:
    return float(np.nanmin(run_.rss[k]))


@run("sec5.1-rt", "§5.1 R_t bound (Prop. 5.1.1), N=4")
def sec5_1_rt(out: Path) -> Result:
    bound = pw.r_t_bound(pw.R_MIN, pw.ETA, 4, pw.G_MIN, pw.G_MAX)
    r_ts = np.linspace(0.08, 0.3, 12)
    rng = np.random.default_rng(0)
    gains = [pw.random_gains(4, rng) for _ in range(30)]
    worst = np.array([min(_min_rss(pw.run_mesh(G, _mesh_law(r), 40)) for G in gains) for r in r_ts])
    at_bound = min(_min_rss(pw.run_mesh(G, _mesh_law(bound), 40)) for G in gains)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(r_ts, worst, "o-", label="min converged RSS, 30 random G")
    ax.axhline(pw.R_MIN, color="k", ls="--", label="R_min")
    ax.axvline(bound, color="r", ls=":", label=f"bound {bound:.4f}")
    ax.set_xlabel("target R_t")
    ax.set_ylabel("smallest link RSS")
    ax.legend()
    holds = round(bound, 4) == 0.1333 and at_bound >= pw.R_MIN - 1e-9
    return Result(
        thesis_says="R_t ≥ (R_min + η(X−1))/X = 0.1333 keeps every link ≥ R_min",
        measured=f"bound {bound:.4f}; at R_t = bound the worst link of 30 random G has RSS "
        f"{at_bound:.4f} ≥ R_min = {pw.R_MIN}",
        tolerance="4 decimals because the thesis prints 4; RSS to 1e-9 because the converged "
        "run is exact",
        holds=holds,
        why="the bound is sufficient, not tight: the worst link stays above R_min below it too",
        figures=(save(fig, out, "sec5_1_rt.png"),),
    )


@run("sec5.1-capacity", "§5.1 capacity (5.1.8): 6.472 by the formula, 6.417 printed")
def sec5_1_capacity(out: Path) -> Result:
    formula = pw.capacity_feasible(pw.G_MIN, pw.G_MAX, pw.P_MAX, pw.GAMMA_T, pw.ETA)
    printed = 1 + (1 + pw.GAMMA_T) / pw.GAMMA_T * pw.G_MIN / pw.G_MAX - pw.ETA / pw.G_MAX
    g = np.linspace(0.05, 0.5, 60)
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(g, [pw.capacity_feasible(pw.G_MIN, pw.G_MAX, pw.P_MAX, x, pw.ETA) for x in g],
            label="feasible (5.1.8)")
    ax.plot(g, [pw.capacity_connectivity_guaranteed(pw.P_MIN, pw.P_MAX, pw.G_MIN, pw.G_MAX, x,
                                                    pw.ETA) for x in g],
            label="connectivity guaranteed (5.1.7)")
    ax.axvline(pw.GAMMA_T, color="k", ls=":")
    ax.set_xlabel("γ_t")
    ax.set_ylabel("largest N")
    ax.legend()
    holds = abs(formula - 6.472) < 5e-4 and abs(printed - 6.417) < 5e-4
    return Result(
        thesis_says="N ≤ 6.417 (printed, §5.1.4)",
        measured=f"formula 5.1.8 gives {formula:.3f}; the printed value is {printed:.3f}, "
        "which divides η by G_max instead of P_max·G_max",
        tolerance="3 decimals because the thesis prints 3",
        holds=holds,
        why="both agree that N = 4 is inside the limited capacity; the code uses the formula",
        figures=(save(fig, out, "sec5_1_capacity.png"),),
    )


def _mesh_figure(run_: pw.MeshRun, title: str) -> Figure:
    n = run_.tx.shape[1]
    off = ~np.eye(n, dtype=bool)
    fig = Figure(figsize=(6, 8), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    axes[0].plot(run_.tx)
    axes[0].set_ylabel("transmit power")
    axes[1].plot(run_.cir[:, off])
    axes[1].axhline(pw.GAMMA_T, color="k", ls="--", label="γ_t")
    axes[1].set_ylabel("CIR of each link")
    axes[2].plot(run_.rss[:, off])
    axes[2].axhline(pw.R_MIN, color="k", ls="--", label="R_min")
    axes[2].axhline(R_T_FIG_5_3, color="r", ls=":", label="R_t")
    axes[2].set_ylabel("RSS of each link")
    axes[2].set_xlabel("time step")
    for ax in axes[1:]:
        ax.legend(loc="upper right")
    axes[0].set_title(title)
    return fig


@run("fig5.3", "Fig 5.3 — converged all-to-all powers, N=4")
def fig5_3(out: Path) -> Result:
    G = pw.random_gains(4, np.random.default_rng(0))
    r = pw.run_mesh(G, _mesh_law(), MESH_STEPS)
    off = ~np.eye(4, dtype=bool)
    e = r.rss[-1][off].reshape(4, 3).mean(axis=1)
    min_cir, min_rss = float(np.nanmin(r.cir[-1])), _min_rss(r)
    holds = (
        bool(np.all(r.tx[0] == pw.P_MAX))
        and float(np.max(np.abs(e - R_T_FIG_5_3))) < 1e-3
        and min_cir >= pw.GAMMA_T
        and min_rss >= pw.R_MIN
    )
    return Result(
        thesis_says="from P_max, the powers converge to the least that meets every CIR ≥ γ_t "
        "and RSS ≥ R_min",
        measured=f"converged powers {np.round(r.tx[-1], 3).tolist()}; mean RSS e_i within "
        f"{np.max(np.abs(e - R_T_FIG_5_3)):.1e} of R_t; min CIR {min_cir:.3f} ≥ 0.1, "
        f"min RSS {min_rss:.3f} ≥ 0.1",
        tolerance="e_i within 1e-3 of R_t after 50 steps because (1 − A_i)^50 < 1e-7 for a = −1",
        holds=holds,
        why="gain a = −1 is ours (the thesis prints none); G is one seeded U[0.3, 0.6] matrix",
        figures=(save(_mesh_figure(r, "Fig 5.3 (reproduced), N = 4"), out, "fig5_3.png"),),
    )


@run("fig5.4", "Fig 5.4 — min/max CIR vs N over 20 random gain matrices")
def fig5_4(out: Path) -> Result:
    rng = np.random.default_rng(0)
    ns = np.arange(2, 21)
    lo, hi = [], []
    for n in ns:
        cirs = [pw.run_mesh(pw.random_gains(int(n), rng), _mesh_law(), 40).cir[-1] for _ in range(20)]
        lo.append(min(float(np.nanmin(c)) for c in cirs))
        hi.append(max(float(np.nanmax(c)) for c in cirs))
    below = [int(n) for n, v in zip(ns, lo, strict=True) if v < pw.GAMMA_T]
    first = below[0] if below else None
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(ns, hi, "^-", label="max CIR")
    ax.plot(ns, lo, "v-", label="min CIR")
    ax.axhline(pw.GAMMA_T, color="k", ls="--", label="γ_t")
    ax.set_xlabel("number of nodes")
    ax.set_ylabel("CIR")
    ax.set_ylim(0, 1.2)
    ax.legend()
    return Result(
        thesis_says="the minimum CIR drops below γ_t = 0.1 just after N exceeds 7",
        measured=f"minimum CIR first below γ_t at N = {first} (min CIR at N=7: {lo[5]:.3f}, "
        f"N=8: {lo[6]:.3f})",
        tolerance="N = 7 or 8, because 20 random matrices per N sample the worst case coarsely",
        holds=first in (7, 8),
        figures=(save(fig, out, "fig5_4.png"),),
    )


@run("fig5.5", "Fig 5.5 — all-to-all control with real-world impairments, N=4")
def fig5_5(out: Path) -> Result:
    imp = pw.Impairments()
    runs = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        runs.append(pw.run_mesh(pw.random_gains(4, rng), _mesh_law(), MESH_STEPS, impairments=imp,
                                rng=rng))
    settled = [r.cir[TRANSIENT:] for r in runs]
    cir_ok = [bool(np.nanmin(c) >= pw.GAMMA_T) for c in settled]
    early = sum(bool(np.nanmin(r.cir[:TRANSIENT]) < pw.GAMMA_T) for r in runs)
    rss_ok = [bool(np.nanmin(r.rss[TRANSIENT:]) >= pw.R_MIN) for r in runs]
    worst = min(float(np.nanmin(c)) for c in settled)
    fig = _mesh_figure(runs[0], "Fig 5.5 (reproduced): σ_X=2, σ_ν=0.4, α_min=0.8, β_min=0.7")
    return Result(
        thesis_says="with shadowing, measurement error and heterogeneous nodes the controller keeps "
        "every CIR above γ_t (and RSS above R_min)",
        measured=f"after the first {TRANSIENT} steps CIR ≥ γ_t in {sum(cir_ok)}/40 seeded runs "
        f"(worst {worst:.3f}); RSS ≥ R_min in {sum(rss_ok)}/40; {early}/40 runs dip below γ_t "
        f"in the first {TRANSIENT} steps, at or near P_max, before the law has acted",
        tolerance=f"CIR in every one of 40 runs from step {TRANSIENT} on, because by then e_i is "
        "within 0.7^10 ≈ 3% of R_t; RSS reported, not required, because "
        "shadowing takes gains outside [G_min, G_max], where Prop. 5.1.1 promises nothing",
        holds=all(cir_ok),
        why="shadowing is drawn once per link and run (reciprocal); measurement noise every step",
        figures=(save(fig, out, "fig5_5.png"),),
    )


@run("fig5.8", "Fig 5.8 — f_L and f_S from p(0)=10 to C=50")
def fig5_8(out: Path) -> Result:
    steps = 70
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    reach = {}
    for name, label in (("decentralised_linear", "linear f_L"),
                        ("decentralised_sigmoid", "sigmoid f_S")):
        law = pw.make_law(name, r_t=50.0, p_min=-1e3, p_max=1e3)  # C = R_t + PT_m − R_mi = 50
        obs = pw.Observation(server_tx_dbm=0.0, rssi_from_server_dbm=0.0)
        p = [10.0]
        for _ in range(steps):
            p.append(float(law.step(np.array([p[-1]]), obs)[0]))
        arr = np.array(p)
        inside = np.abs(arr - 50.0) <= 0.5
        reach[label] = int(np.argmax(inside)) if inside.any() else None
        ax.plot(arr, label=label)
    ax.set_xlabel("time step")
    ax.set_ylabel("control value")
    ax.legend()
    holds = all(k is not None and k <= 50 for k in reach.values())
    return Result(
        thesis_says="both controllers converge from 10 to C = 50 (Fig 5.8, ~50 steps)",
        measured="; ".join(f"{k} within 1% of 50 at step {v}" for k, v in reach.items()),
        tolerance="within 1% of C in ≤ 50 steps because that is the span over which Fig 5.8 "
        "shows both converged",
        holds=holds,
        why="f_S moves at most 1 per step far from C, hence its longer, straight approach",
        figures=(save(fig, out, "fig5_8.png"),),
    )


@run("sec5.2-direct", "§5.2 direct method (5.2.14): exact in one step in a static channel")
def sec5_2_direct(out: Path) -> Result:
    # 5.2.1–5.2.2: R_im = PT_i + G_im, R_mi = PT_m + G_mi, G from the medium's path loss and
    # reciprocal shadowing (no noise term: the direct method's claim is about the path)
    medium = Medium(6, ChannelParams(shadowing_db=2.0), np.random.default_rng(0))
    g = medium.gains_db(table53.positions_m())
    server = 5
    pt_m = 0.0
    law = pw.make_law("direct", r_t=table53.R_T_DBM, p_min=cc2420.TX_DBM_MIN,
                      p_max=cc2420.TX_DBM_MAX)
    cont: list[np.ndarray] = []
    quant: list[np.ndarray] = []
    for quantised, trace in ((False, cont), (True, quant)):
        pt = np.zeros(5)
        for _ in range(4):
            trace.append(pt + g[:5, server])  # R_im(k)
            pt = law.step(pt, pw.Observation(server_tx_dbm=pt_m,
                                             rssi_from_server_dbm=pt_m + g[server, :5]))
            if quantised:
                pt = cc2420.PA_DBM[cc2420.quantise_dbm(pt)]
    err1 = float(np.max(np.abs(cont[1] - table53.R_T_DBM)))
    errq = float(np.max(np.abs(quant[1] - table53.R_T_DBM)))
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(np.array(cont), "o-")
    ax.plot(np.array(quant), "x:", color="gray")
    ax.axhline(table53.R_T_DBM, color="k", ls="--")
    ax.set_xlabel("step k (o: continuous power, x: PA_LEVEL)")
    ax.set_ylabel("R_im at the server / dBm")
    holds = err1 < 1e-9 and errq <= 1.25 + 1e-9
    return Result(
        thesis_says="PT_i(k+1) = R_t + PT_m − R_mi(k) reaches R_t in a single step",
        measured=f"after one step max |R_im − R_t| = {err1:.1e} dB (continuous power), "
        f"{errq:.2f} dB through the PA_LEVEL table",
        tolerance="1e-9 dB for continuous power because only rounding remains; 1.25 dB through "
        "the radio because that is the widest PA_LEVEL half-step",
        holds=holds,
        why="reciprocal shadowing S_im = S_mi (§5.2.3) is what makes it exact",
        figures=(save(fig, out, "sec5_2_direct.png"),),
    )


@functools.cache
def _emulate(moving: bool) -> tuple[RadioNode, ...]:
    """The five clients after the seeded lock-step emulation; cached, since the moving row also
    reads the static one and both are deterministic (read-only to the callers)."""
    nodes = table53.nodes()
    router = Router([*nodes, table53.air(moving=moving, seed=0, asymmetric=True)])
    run_lockstep(router, EMULATION_S, table53.PERIOD_S)
    return tuple(nodes[:5])


def _errors(clients: tuple[RadioNode, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state mean and RMS of R_im − R_t per client, dB."""
    mean, rms = [], []
    for c in clients:
        e = np.array([s.rssi_at_server_dbm for s in c.history][-STEADY:]) - table53.R_T_DBM
        mean.append(np.nanmean(e))
        rms.append(np.sqrt(np.nanmean(e**2)))
    return np.array(mean), np.array(rms)


def _emulation_figure(clients: tuple[RadioNode, ...], title: str) -> Figure:
    fig = Figure(figsize=(10, 8), layout="constrained")
    axes = fig.subplots(3, 2, sharex=True, sharey=True).ravel()
    for ax, c in zip(axes, clients, strict=False):
        h = list(c.history)
        ax.plot([s.rssi_from_server_dbm for s in h], label="Received power at client")
        ax.plot([s.rssi_at_server_dbm for s in h], label="Received power at server")
        ax.plot([s.tx_dbm for s in h], label="Transmission power of client")
        ax.set_title(f"client {c.config.node_id}: {c.config.law}", fontsize=9)
        ax.set_ylim(-80, 10)
        ax.set_ylabel("Power Level / (dBm)")
    axes[4].set_xlabel("Time Index")
    axes[0].legend(fontsize=7, loc="lower left")
    axes[5].axis("off")
    fig.suptitle(title)
    return fig


def _per_law(values: np.ndarray) -> str:
    return ", ".join(f"{law} {v:+.2f}" for law, v in zip(table53.LAWS_TABLE_5_3, values,
                                                           strict=True))


@run("table5.3-static", "Table 5.3 — five MicaZ clients, static server, R_t = −70 dBm")
def table5_3_static(out: Path) -> Result:
    clients = _emulate(moving=False)
    mean, rms = _errors(clients)
    central, decentral = np.abs(mean[:2]), np.abs(mean[2:])
    holds = bool(np.all(central <= 1.25) and central.mean() < decentral.mean())
    fig = _emulation_figure(clients, "Figs 5.11–5.12 (emulated): static environment")
    return Result(
        thesis_says="static: the centralised controllers are more accurate than the "
        "decentralised ones (Figs 5.11, 5.12)",
        measured=f"steady-state mean error dB: {_per_law(mean)}; RMS dB: {_per_law(rms)}",
        tolerance="centralised within 1.25 dB because that is the widest PA_LEVEL half-step, and "
        "on average closer to R_t than decentralised/direct, the thesis' ranking",
        holds=holds,
        why="the clients carry Table 5.2's antenna asymmetries R_0^i − R_0^m; a decentralised "
        "law cannot see them, the server's RSSI can",
        figures=(save(fig, out, "fig5_11_12_static.png"),),
    )


@run("table5.3-moving", "Table 5.3 — five MicaZ clients, moving server, R_t = −70 dBm")
def table5_3_moving(out: Path) -> Result:
    clients = _emulate(moving=True)
    mean, rms = _errors(clients)
    _, rms_static = _errors(_emulate(moving=False))
    holds = bool(np.all(rms > rms_static))
    fig = _emulation_figure(clients, "Figs 5.13–5.14 (emulated): server moving, fading 3 dB")
    sig = "better" if rms[1] < rms[0] and rms[3] < rms[2] else "not better"
    return Result(
        thesis_says="dynamic: no controller keeps the server RSS constant; the sigmoid ones do "
        "best",
        measured=f"steady-state RMS error dB: {_per_law(rms)} (static: {_per_law(rms_static)}); "
        f"mean error: {_per_law(mean)}; sigmoid {sig} than linear in both configurations",
        tolerance="every law's RMS error above its static RMS (same seed) because the thesis "
        "says none holds the RSS constant when the server moves",
        holds=holds,
        why="the sigmoid ranking depends on the fading draw here and is reported, not required",
        figures=(save(fig, out, "fig5_13_14_moving.png"),),
    )
