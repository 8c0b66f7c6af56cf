"""Transmit-power control of thesis chapter 5 (docs/theory.md §18–19): pure numpy, no I/O, no clocks.

Two families share one interface, :class:`PowerLaw` (python-can style: the base class validates and
clamps, a law fills in :meth:`PowerLaw._step`), and one registry by name, :data:`LAWS`:

* §5.1, all-to-all CDMA mesh, linear power units: the discrete form of Ṗ_i = a(e_i − R_t) (5.1.9);
* §5.2, clients of one server, dBm: centralised (5.2.7), decentralised (5.2.10), direct (5.2.14),
  each iterative one with f_L or f_S.

Beside the laws: the CIR matrix (5.1.1), the capacity bounds (5.1.7, 5.1.8), the R_t bound
(Prop. 5.1.1), the optimal γ_t (5.2.6) and the log-distance path loss (5.2.1–5.2.2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from swarmlink.errors import ParameterError

ArrayLike = npt.ArrayLike

# --- §5.1.4 "Simulation Results": the numbers the thesis runs with --------------------------
P_MIN = 0.1  # minimum transmit power, linear units (thesis §5.1.4)
P_MAX = 3.0  # maximum transmit power, linear units (thesis §5.1.4)
G_MIN = 0.3  # smallest link gain (thesis §5.1.4)
G_MAX = 0.6  # largest link gain (thesis §5.1.4)
R_MIN = 0.1  # receiver threshold R_min, linear units (thesis §5.1.4)
GAMMA_T = 0.1  # CIR threshold γ_t (thesis §5.1.4, printed as γ_min)
ETA = 0.05  # noise power η, linear units (thesis §5.1.4)
A_GAIN = -1.0  # controller gain a < 0 of (5.1.9); not printed in the thesis, our choice (see law)


# --- §5.1 network model --------------------------------------------------------------------
def _square(name: str, G: ArrayLike) -> np.ndarray:
    g = np.asarray(G, dtype=float)
    if g.ndim != 2 or g.shape[0] != g.shape[1] or g.shape[0] < 2:
        raise ParameterError(f"{name}: expected an N×N matrix with N ≥ 2, got shape {g.shape}")
    return g


def rss_matrix(P: ArrayLike, G: ArrayLike, eta: float) -> np.ndarray:
    """R_ij = P_i G_ij + η, the received power at j of i's signal (5.1.2); diagonal NaN."""
    g = _square("G", G)
    p = np.asarray(P, dtype=float)
    r = p[:, None] * g + eta
    np.fill_diagonal(r, np.nan)
    return r


def cir_matrix(P: ArrayLike, G: ArrayLike, eta: float) -> np.ndarray:
    """γ_ij = P_i G_ij / (Σ_{k≠i,j} P_k G_kj + η) (5.1.1); diagonal NaN.

    Every node transmits at once (CDMA), so the interference at j is everything j hears but i.
    """
    g = _square("G", G)
    p = np.asarray(P, dtype=float)
    s = p[:, None] * g
    np.fill_diagonal(s, 0.0)
    total_at_j = s.sum(axis=0)
    cir = s / (total_at_j[None, :] - s + eta)
    np.fill_diagonal(cir, np.nan)
    return cir


def capacity_connectivity_guaranteed(
    p_min: float, p_max: float, g_min: float, g_max: float, gamma_t: float, eta: float
) -> float:
    """Largest N of a connectivity-guaranteed network (5.1.7)."""
    _positive(p_min=p_min, p_max=p_max, g_min=g_min, g_max=g_max, gamma_t=gamma_t)
    return 1.0 + (1 + gamma_t) / gamma_t * (p_min * g_min) / (p_max * g_max) - eta / (p_max * g_max)


def capacity_feasible(
    g_min: float, g_max: float, p_max: float, gamma_t: float, eta: float
) -> float:
    """Largest N of a feasible "limited capacity" network, (5.1.8) as printed.

    With §5.1.4's numbers this gives 6.472; the thesis prints 6.417, which divides η by G_max
    alone instead of P_max·G_max (docs/theory.md §18).
    """
    _positive(p_max=p_max, g_min=g_min, g_max=g_max, gamma_t=gamma_t)
    return 1.0 + (1 + gamma_t) / gamma_t * g_min / g_max - eta / (p_max * g_max)


def r_t_bound(r_min: float, eta: float, n: int, g_min: float, g_max: float) -> float:
    """Smallest R_t that keeps every link connected, (R_min + η(X − 1))/X (Prop. 5.1.1, 5.1.13).

    X = min G_ij/A_i = (N−1)G_min/(G_min + (N−2)G_max) (5.1.12).
    """
    if n < 2:
        raise ParameterError(f"n={n}: the all-to-all bound needs at least 2 nodes")
    _positive(g_min=g_min, g_max=g_max)
    x = (n - 1) * g_min / (g_min + (n - 2) * g_max)
    return (r_min + eta * (x - 1.0)) / x


def optimal_gamma_t(n: int) -> float:
    """γ_t = 1/(n − 1), the optimal CIR at a server with n clients (5.2.6)."""
    if n < 2:
        raise ParameterError(f"n={n}: the optimal CIR needs at least 2 clients")
    return 1.0 / (n - 1)


def _positive(**values: float) -> None:
    for name, v in values.items():
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{name}={v!r}: expected a finite number > 0")


# --- §5.2.3 path loss -------------------------------------------------------------------------
def path_loss_rss_dbm(
    r0_dbm: ArrayLike, d_m: ArrayLike, exponent: float, d0_m: float, s_db: ArrayLike = 0.0
) -> np.ndarray:
    """R = R_0 − 10η log10(d/d_0) + S (5.2.1–5.2.2); S is shared by both directions of a link.

    ``exponent`` is the thesis' path attenuation factor η (not the noise η of §5.1).
    """
    d = np.asarray(d_m, dtype=float)
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise ParameterError("d_m: distances must be finite and > 0")
    _positive(d0_m=d0_m, exponent=exponent)
    r0 = np.asarray(r0_dbm, dtype=float)
    return r0 - 10.0 * exponent * np.log10(d / d0_m) + np.asarray(s_db, dtype=float)


def reciprocal_shadowing_db(n: int, sigma_db: float, rng: np.random.Generator) -> np.ndarray:
    """A symmetric N×N matrix of N(0, σ²) dB terms: S_ij = S_ji (the ray-tracing claim, §5.2.3)."""
    if sigma_db < 0:
        raise ParameterError(f"sigma_db={sigma_db!r}: expected ≥ 0")
    s = np.triu(rng.normal(0.0, sigma_db, size=(n, n)), k=1)
    return s + s.T


def fading_step_db(
    s_db: np.ndarray, dt_s: float, coherence_s: float, sigma_db: float, rng: np.random.Generator
) -> np.ndarray:
    """Advance a reciprocal temporal fading term by dt_s: AR(1), stationary N(0, σ²), symmetric.

    ρ = exp(−dt/τ); S' = ρS + √(1−ρ²)·W, W reciprocal. The thesis only asks S_im(k) = S_mi(k).
    """
    if dt_s < 0 or coherence_s <= 0:
        raise ParameterError(f"dt_s={dt_s!r}, coherence_s={coherence_s!r}: expected ≥ 0 and > 0")
    rho = math.exp(-dt_s / coherence_s)
    w = reciprocal_shadowing_db(s_db.shape[0], sigma_db, rng)
    return rho * s_db + math.sqrt(1.0 - rho * rho) * w


# --- §5.2.4 controller functions (Lipschitz ≤ 1) ------------------------------------------------
def f_linear(a: ArrayLike) -> np.ndarray:
    """f_L(a) = 0.3a, Lipschitz constant 0.3 (Remark 5.2.4)."""
    return 0.3 * np.asarray(a, dtype=float)


def f_sigmoid(a: ArrayLike) -> np.ndarray:
    """f_S(a) = 2(−0.5 + 1/(1 + e^{−a})) = tanh(a/2), Lipschitz constant 0.5 (Remark 5.2.4)."""
    return np.tanh(0.5 * np.asarray(a, dtype=float))


# --- one interface for every law ----------------------------------------------------------------
@dataclass(frozen=True)
class Observation:
    """What each node knows at step k, arrays over nodes (NaN where a node does not know it).

    rssi_at_server_dbm: R_im, the server's RSSI of the client's packet, returned in the ACK.
    server_tx_dbm:      PT_m, the server's transmit power, carried in the ACK.
    rssi_from_server_dbm: R_mi, the client's own RSSI of the ACK.
    mean_rss_at_peers:  e_i = Σ_{j≠i}(P_i G_ij + η)/(N−1), in the law's linear units (5.1.9).
    """

    rssi_at_server_dbm: ArrayLike = math.nan
    server_tx_dbm: ArrayLike = math.nan
    rssi_from_server_dbm: ArrayLike = math.nan
    mean_rss_at_peers: ArrayLike = math.nan


class PowerLaw(ABC):
    """A transmit-power law: ``step(tx, obs)`` returns next powers clamped to [p_min, p_max].

    ``domain`` says the units of tx, p_min, p_max and r_t: "dbm" or "linear" (§5.1's abstract
    units, or mW on a radio). ``needs`` names the Observation fields the law reads.
    """

    name: ClassVar[str] = ""
    domain: ClassVar[str] = "dbm"
    needs: ClassVar[tuple[str, ...]] = ()

    def __init__(self, r_t: float, p_min: float, p_max: float) -> None:
        if not all(math.isfinite(v) for v in (r_t, p_min, p_max)):
            raise ParameterError(f"{self.name}: r_t, p_min, p_max must be finite")
        if p_min > p_max:
            raise ParameterError(f"{self.name}: p_min={p_min} > p_max={p_max}")
        if self.domain == "linear" and p_min < 0:
            raise ParameterError(f"{self.name}: linear p_min={p_min} must be ≥ 0")
        self.r_t = float(r_t)
        self.p_min = float(p_min)
        self.p_max = float(p_max)

    def step(self, tx: ArrayLike, obs: Observation) -> np.ndarray:
        """One iteration k → k+1 of the law for every node, clamped to [p_min, p_max]."""
        p = np.asarray(tx, dtype=float)
        fields = {}
        for need in self.needs:
            v = np.broadcast_to(np.asarray(getattr(obs, need), dtype=float), p.shape)
            if not np.all(np.isfinite(v)):
                raise ParameterError(f"{self.name}: observation {need} is missing (NaN/inf)")
            fields[need] = v
        return np.clip(self._step(p, **fields), self.p_min, self.p_max)

    @abstractmethod
    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        """The law itself, unclamped; gets the fields named in ``needs`` as arrays."""


LAWS: dict[str, type[PowerLaw]] = {}


def register(name: str) -> Callable[[type[PowerLaw]], type[PowerLaw]]:
    """Class decorator: file a law in :data:`LAWS` under ``name``."""

    def deco(cls: type[PowerLaw]) -> type[PowerLaw]:
        if name in LAWS:
            raise ValueError(f"power law {name!r} registered twice")
        cls.name = name
        LAWS[name] = cls
        return cls

    return deco


def make_law(name: str, *, r_t: float, p_min: float, p_max: float, **params: float) -> PowerLaw:
    """Build the law registered as ``name``; unknown names raise ParameterError listing the known."""
    try:
        cls = LAWS[name]
    except KeyError:
        raise ParameterError(f"law={name!r}: expected one of {sorted(LAWS)}") from None
    return cls(r_t=r_t, p_min=p_min, p_max=p_max, **params)


@register("fixed")
class Fixed(PowerLaw):
    """No control: the power stays where it is (a server, or a baseline)."""

    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        return tx.copy()


@register("all_to_all")
class AllToAll(PowerLaw):
    """P_i(k+1) = P_i(k) + a(e_i(k) − R_t), a < 0: the forward-Euler form of (5.1.9), unit step.

    e_i converges when |1 + aA_i| < 1, i.e. −2/A_max < a < 0; a = −1 (our choice, the thesis
    prints none) gives the ≈20-step convergence of Fig 5.3 for A_i ∈ [0.3, 0.6].
    """

    domain = "linear"
    needs = ("mean_rss_at_peers",)

    def __init__(self, r_t: float, p_min: float, p_max: float, a: float = A_GAIN) -> None:
        super().__init__(r_t, p_min, p_max)
        if not (math.isfinite(a) and a < 0):
            raise ParameterError(f"all_to_all: gain a={a!r} must be < 0 (5.1.9)")
        self.a = float(a)

    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        return tx + self.a * (obs["mean_rss_at_peers"] - self.r_t)


class _Iterative(PowerLaw):
    """Base of the §5.2 iterative laws: a subclass names its controller function f."""

    @abstractmethod
    def f(self, a: np.ndarray) -> np.ndarray:
        """f_L or f_S of (5.2.7)."""


class Centralised(_Iterative):
    """PT_i(k+1) = PT_i(k) + f(R_t − R_im(k)), R_im from the server's ACK (5.2.7)."""

    needs = ("rssi_at_server_dbm",)

    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        return tx + self.f(self.r_t - obs["rssi_at_server_dbm"])


class Decentralised(_Iterative):
    """PT_i(k+1) = PT_i(k) + f(C − PT_i(k)), C = R_t + PT_m − R_mi (5.2.9–5.2.10)."""

    needs = ("server_tx_dbm", "rssi_from_server_dbm")

    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        c = self.r_t + obs["server_tx_dbm"] - obs["rssi_from_server_dbm"]
        return tx + self.f(c - tx)


class _Linear(_Iterative):
    def f(self, a: np.ndarray) -> np.ndarray:
        return f_linear(a)


class _Sigmoid(_Iterative):
    def f(self, a: np.ndarray) -> np.ndarray:
        return f_sigmoid(a)


@register("centralised_linear")
class CentralisedLinear(Centralised, _Linear):
    pass


@register("centralised_sigmoid")
class CentralisedSigmoid(Centralised, _Sigmoid):
    pass


@register("decentralised_linear")
class DecentralisedLinear(Decentralised, _Linear):
    pass


@register("decentralised_sigmoid")
class DecentralisedSigmoid(Decentralised, _Sigmoid):
    pass


@register("direct")
class Direct(PowerLaw):
    """PT_i(k+1) = R_t + PT_m − R_mi(k) (5.2.14): exact in one step when S_im = S_mi."""

    needs = ("server_tx_dbm", "rssi_from_server_dbm")

    def _step(self, tx: np.ndarray, **obs: np.ndarray) -> np.ndarray:
        return self.r_t + obs["server_tx_dbm"] - obs["rssi_from_server_dbm"] + 0.0 * tx


# --- §5.1 runs: the all-to-all network in discrete time -----------------------------------------
@dataclass(frozen=True)
class MeshRun:
    """Trajectories of an all-to-all run: tx[k, i], cir[k, i, j], rss[k, i, j] (true values)."""

    tx: np.ndarray
    cir: np.ndarray
    rss: np.ndarray


@dataclass(frozen=True)
class Impairments:
    """The real-world model of §5.1.4 (5.1.14); Fig 5.5 uses σ_X=2, σ_ν=0.4, α_min=0.8, β_min=0.7.

    Shadowing Ĝ_ij = G_ij·10^{X/10} is drawn once per run and per link, reciprocal; ``fading_db``
    adds a fresh reciprocal N(0, σ²) term every step (0 by default: the thesis' Fig 5.5 converges,
    which a gain redrawn every step would not let it do).
    """

    sigma_x_db: float = 2.0  # shadowing X ~ N(0, σ_X²) of each link gain, dB (thesis Fig 5.5)
    sigma_nu_db: float = 0.4  # RSS measurement error at the receiver
    alpha_min: float = 0.8  # transmitter efficiency α_i ∈ (α_min, 1): P̂_i = α_i P_i
    beta_min: float = 0.7  # measurement factor β_j ∈ (β_min, 1): R̂_ij = β_j R_ij
    fading_db: float = 0.0  # per-step temporal variation of every link, dB (our addition)


def run_mesh(
    G: ArrayLike,
    law: PowerLaw,
    steps: int,
    eta: float = ETA,
    impairments: Impairments | None = None,
    rng: np.random.Generator | None = None,
) -> MeshRun:
    """Run the all-to-all law from P = P_max (Remark 5.1.4) for ``steps`` steps on gains G.

    Each node's e_i is the mean of what the others measured of it (broadcast feedback, §5.1.2).
    With ``impairments`` the gains, measurements and nodes follow (5.1.14); ``rng`` is then needed.
    """
    g = _square("G", G)
    n = g.shape[0]
    if steps < 1:
        raise ParameterError(f"steps={steps}: expected ≥ 1")
    if impairments is not None and rng is None:
        raise ParameterError("run_mesh: impairments need an rng")
    alpha = np.ones(n)
    beta = np.ones(n)
    if impairments is not None and rng is not None:
        g = g * 10.0 ** (reciprocal_shadowing_db(n, impairments.sigma_x_db, rng) / 10.0)
        alpha = np.asarray(rng.uniform(impairments.alpha_min, 1.0, n))
        beta = np.asarray(rng.uniform(impairments.beta_min, 1.0, n))
    p = np.full(n, law.p_max)
    txs, cirs, rsss = [], [], []
    off = ~np.eye(n, dtype=bool)
    for _ in range(steps):
        g_now = g
        if impairments is not None and rng is not None:
            g_now = g * 10.0 ** (reciprocal_shadowing_db(n, impairments.fading_db, rng) / 10.0)
        p_true = alpha * p
        rss = rss_matrix(p_true, g_now, eta)
        txs.append(p.copy())
        cirs.append(cir_matrix(p_true, g_now, eta))
        rsss.append(rss)
        measured = rss
        if impairments is not None and rng is not None:
            nu = rng.normal(0.0, impairments.sigma_nu_db, size=(n, n))
            measured = beta[None, :] * rss * 10.0 ** (nu / 10.0)
        e = np.where(off, measured, 0.0).sum(axis=1) / (n - 1)
        p = law.step(p, Observation(mean_rss_at_peers=e))
    return MeshRun(np.array(txs), np.array(cirs), np.array(rsss))


def random_gains(
    n: int, rng: np.random.Generator, g_min: float = G_MIN, g_max: float = G_MAX
) -> np.ndarray:
    """A reciprocal gain matrix, G_ij = G_ji ~ U[g_min, g_max] (§5.1.4's random gain matrices)."""
    g = np.triu(rng.uniform(g_min, g_max, size=(n, n)), k=1)
    g = g + g.T
    np.fill_diagonal(g, 0.0)
    return g
