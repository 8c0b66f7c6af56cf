"""The artificial forces (docs/theory.md §6) for all N units in one call: complex positions in, forces out.

Positions and velocities are complex (N,) arrays z = x + iy (metres, m/s); forces are complex (N,)
in newtons. Nothing here does I/O or keeps state.

Regularisation (so coincident units or a unit on the contour give finite forces):

* Contour kernels use Plummer softening, ``|z_i − z|² → |z_i − z|² + ε²`` with ε the contour's mean
  segment length (default). Closer than one segment the discrete sum is no longer the integral, so
  nothing physical is lost; the force near the line is capped at about ``k·2/ε``-scale instead of ∞.
* Inter-member forces use ``max(|d_ij| − d_0, gap_min_m)`` for the gap (4.4.1), so a unit inside
  another's operational diameter is pushed out hard but finitely. Exactly coincident units get a
  deterministic direction: ``+x`` for the lower unit index, ``−x`` for the higher, equal and opposite.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypeVar

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from swarmlink.errors import ParameterError
from swarmlink.laws.contour import Contour

Positions = TypeVar("Positions", np.ndarray, complex)  # a swarm's positions, or one unit's

#: Smallest gap |d_ij| − d_0 the inter-member law sees, metres (regularisation, see module doc).
GAP_MIN_M = 1e-3
#: Elements per chunk of an N×K contour kernel or an N×N inter-member block: 128 kB temporaries stay
#: in cache (measured at N = 200, K = 1000: 1.4× faster than 256 kB chunks, 1.7× than 32 kB).
_CHUNK_ELEMS = 1 << 14
#: From this many units inter_member sums by a matrix product (see there).
PRODUCT_MIN_N = 64
#: Above this many units the range-limited inter-member force uses a KD-tree instead of N×N.
KDTREE_MIN_N = 400


def _check_z(z: npt.ArrayLike, name: str = "z") -> np.ndarray:
    """``z`` as a flat complex128 array, every entry finite. An array that is one already is not
    copied (an agent checks its own row several times a tick); no law writes into its input."""
    arr = np.asarray(z)
    if arr.dtype != np.complex128:
        if not np.iscomplexobj(arr):
            arr = arr.astype(float)
        arr = arr.astype(np.complex128)
    arr = arr.ravel()
    if not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr))
        raise ParameterError(
            f"{name}[{int(bad[0])}] is not finite ({arr[bad[0]]}); positions must be finite"
        )
    return arr


def _check_weight(value: float, name: str) -> float:
    if not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name}={value!r}: expected a finite weight ≥ 0")
    return float(value)


def contour_kernel(
    z: np.ndarray, contour: Contour, power: int, eps_m: float | None = None
) -> np.ndarray:
    """Σ_k w_k (z_i − z_k) / (|z_i − z_k|² + ε²)^{power/2}: the discretised ∮ (z_i − z)/|z_i − z|^p |dz|.

    ``power`` 3 is the contour repulsion of 3.1.9 (and, negated, the k_AC term of 4.4.5); 4 is the
    obstacle law 4.4.6. The N×K distances come from one matrix product about z_c
    (|a−b|² = |a|² + |b|² − 2a·b); the softening ε² bounds the round-off of that expansion.
    """
    z = _check_z(z)
    if power not in (3, 4):
        raise ParameterError(f"power={power!r}: expected 3 or 4")
    eps = contour.mean_segment_m if eps_m is None else float(eps_m)
    zc = contour.centroid
    zi = z - zc
    zk = contour.z - zc
    n, K = zi.size, zk.size
    xi, yi, xk, yk = zi.real, zi.imag, zk.real, zk.imag
    # |p − q|² + ε² = [x, y, 1, |p|²] · [−2x_k, −2y_k, |q|² + ε², 1]: one matrix product per chunk
    P = np.empty((n, 4))
    P[:, 0], P[:, 1], P[:, 2], P[:, 3] = xi, yi, 1.0, xi * xi + yi * yi
    QT = np.empty((4, K))
    QT[0], QT[1], QT[2], QT[3] = -2 * xk, -2 * yk, xk * xk + yk * yk + eps * eps, 1.0
    # Σ_k w_k f_ik [x_k, y_k, 1] in one product too: F_i = z_i Σ w_k f_ik − Σ w_k f_ik z_k
    w = contour.weights
    back = np.empty((K, 3))
    back[:, 0], back[:, 1], back[:, 2] = w * xk, w * yk, w
    sums = np.empty((n, 3))
    step = max(1, _CHUNK_ELEMS // max(1, K))
    for s in range(0, n, step):
        r2 = P[s : s + step] @ QT
        if power == 3:
            f = np.sqrt(r2)
            f *= r2
        else:
            f = np.multiply(r2, r2, out=r2)
        np.divide(1.0, f, out=f)
        np.matmul(f, back, out=sums[s : s + step])
    return zi * sums[:, 2] - (sums[:, 0] + 1j * sums[:, 1])


def attraction(
    z: npt.ArrayLike, contour: Contour, k_a: float, inside: np.ndarray | None = None
) -> np.ndarray:
    """F_a = k_a (1 − n(γ, z_i)) ∮ (z − z_i)|dz| = k_a (1 − n) l(γ)(z_c − z_i) (3.1.8).

    The integral has this closed form exactly under the contour's quadrature. ``inside`` is n(γ, z_i)
    (computed if not given). Stage 1's always-on F_A1 is :func:`stage1_attraction`.

    Where z_c is not well inside γ (a C or U shape: :attr:`Contour.centroid_well_inside`), a pull
    toward z_c would hold a unit outside; the law is then :func:`nearest_point_attraction`.
    """
    z = _check_z(z)
    k_a = _check_weight(k_a, "k_a")
    n = contour.winding_number(z) if inside is None else np.asarray(inside)
    if not contour.centroid_well_inside:
        return nearest_point_attraction(z, contour, k_a, n)
    return k_a * (1 - n) * contour.length * (contour.centroid - z)


def stage1_attraction(z: Positions, contour: Contour, k_A1: float,
                      centre: complex) -> Positions:
    """F_A1 = k_A1 l(γ)(c − z_i) (4.2.11): 3.1.8's closed form with n = 0, always on, toward the
    stage-1 circle's centre c (:attr:`Contour.stage1_circle`). On an array or on one unit's
    point (an agent's tick); positions and weight checked by the caller (the formation's)."""
    return k_A1 * contour.length * (centre - z)


def nearest_point_attraction(
    z: npt.ArrayLike, contour: Contour, k_a: float, inside: np.ndarray | None = None
) -> np.ndarray:
    """k_a (1 − n) l(γ) (s_i + r) ê_i: 3.1.8 aimed at the nearest point of γ instead of z_c.

    s_i is the distance to γ, ê_i its direction and r the largest inscribed radius. On a circle
    this is 3.1.8 exactly (the nearest point lies on the ray to z_c, and s_i + r = |z_c − z_i|);
    on any shape it brings a unit outside in where it is closest, so a centroid outside the
    area (a C or U shape) holds nobody outside (docs/theory.md §6).
    """
    z = _check_z(z)
    k_a = _check_weight(k_a, "k_a")
    n = contour.winding_number(z) if inside is None else np.asarray(inside)
    out = np.zeros(z.shape, dtype=np.complex128)
    idx = np.flatnonzero(n == 0)
    if idx.size and k_a:
        gap = contour.nearest_points(z[idx]) - z[idx]
        s = np.abs(gap)
        e = np.where(s > 0, gap / np.where(s > 0, s, 1.0), 0)
        out[idx] = k_a * contour.length * (s + contour.inscribed_circle[1]) * e
    return out


def contour_repulsion(
    z: npt.ArrayLike,
    contour: Contour,
    k_r: float,
    inside: np.ndarray | None = None,
    eps_m: float | None = None,
) -> np.ndarray:
    """F_r = k_r n(γ, z_i) ∮ (z_i − z)/|z_i − z|³ |dz| (3.1.9): spreads units inside γ."""
    z = _check_z(z)
    k_r = _check_weight(k_r, "k_r")
    n = contour.winding_number(z) if inside is None else np.asarray(inside)
    out = np.zeros(z.shape, dtype=np.complex128)
    idx = np.flatnonzero(n)
    if idx.size and k_r:
        out[idx] = k_r * contour_kernel(z[idx], contour, 3, eps_m)
    return out


def anti_chattering_attraction(
    z: npt.ArrayLike,
    contour: Contour,
    k_A2: float,
    k_AC: float,
    inside: np.ndarray | None = None,
    eps_m: float | None = None,
) -> np.ndarray:
    """F̃_A2 = (1 − n)(k_A2 ∮(z − z_i)|dz| + k_AC ∮ (z − z_i)/|z − z_i|³ |dz|) (4.4.5).

    The k_AC term grows near the line, so a unit that slips out is pulled back even when many units
    inside push it away.
    """
    z = _check_z(z)
    k_AC = _check_weight(k_AC, "k_AC")
    n = contour.winding_number(z) if inside is None else np.asarray(inside)
    out = attraction(z, contour, k_A2, n)
    idx = np.flatnonzero(n == 0)
    if idx.size and k_AC:
        out[idx] -= k_AC * contour_kernel(z[idx], contour, 3, eps_m)
    return out


def obstacle(
    z: npt.ArrayLike, obstacle_contour: Contour, k_O: float, eps_m: float | None = None
) -> np.ndarray:
    """F_O = k_O ∮ (z_i − z_O)/|z_i − z_O|⁴ |dz_O| (4.4.6): a 1/r³ field, short-ranged so that units
    may pass close to an obstacle on their way to a nearby area."""
    z = _check_z(z)
    k_O = _check_weight(k_O, "k_O")
    if not k_O:
        return np.zeros(z.shape, dtype=np.complex128)
    return k_O * contour_kernel(z, obstacle_contour, 4, eps_m)


def inter_member(
    z: npt.ArrayLike,
    k_m: float,
    d_0: float = 0.0,
    d_c: float = np.inf,
    *,
    known: np.ndarray | None = None,
    known_mask: np.ndarray | None = None,
    gap_min_m: float = GAP_MIN_M,
) -> np.ndarray:
    """F̃_M = k_M Σ_{j≠i, |d_ij|<d_c} d_ij / (|d_ij| (|d_ij| − d_0)²) (4.4.1, 4.4.8).

    With d_0 = 0 this is exactly the point law 3.1.10, k_m Σ (z_i − z_j)/|z_i − z_j|³. ``d_c`` limits
    the sum to neighbours in sensing/communication range; with full knowledge and many units it
    runs on a KD-tree. ``known[i, j]`` is where unit i believes unit j is, and ``known_mask[i, j]``
    whether it knows at all (partial knowledge through a lossy network); the diagonal is ignored.
    """
    z = _check_z(z)
    k_m = _check_weight(k_m, "k_m")
    if not np.isfinite(d_0) or d_0 < 0:
        raise ParameterError(f"d_0={d_0!r}: expected a finite operational diameter ≥ 0 m")
    if not d_c > 0:
        raise ParameterError(f"d_c={d_c!r}: expected a range > 0 m (inf for unlimited)")
    n = z.size
    if known is None and np.isfinite(d_c) and n >= KDTREE_MIN_N:
        return _inter_member_kdtree(z, k_m, d_0, d_c, gap_min_m)
    if n == 0:
        return np.zeros(0, dtype=np.complex128)
    mask = None  # None: every pair but the diagonal counts
    # F_i = z_i Σ_j g_ij − Σ_j g_ij z_j as a matrix product pays from about this many units (below,
    # its setup costs more than it saves: measured 35 against 20 µs at N = 12)
    product = known is None and n >= PRODUCT_MIN_N
    zm, xy = z, None
    if product:
        zm = z - z.mean()  # about the mean, so the product form cancels little
        xy = np.c_[zm.real, zm.imag]
    if known is not None:
        known, mask = _known(known, known_mask, n)
    out = np.empty(n, dtype=np.complex128)
    # rows in blocks whose temporaries stay in cache and are reused: fresh N×N arrays cost more in
    # page faults than in arithmetic (measured 1.6× slower at N = 200)
    rows = max(1, _CHUNK_ELEMS // n)
    bufs = tuple(np.empty((min(rows, n), n)) for _ in range(4))
    for s in range(0, n, rows):
        e = min(n, s + rows)
        block = tuple(b[: e - s] for b in bufs)
        if known is None:
            np.subtract(zm.real[s:e, None], zm.real[None, :], out=block[0])
            np.subtract(zm.imag[s:e, None], zm.imag[None, :], out=block[1])
        else:
            d = z[s:e, None] - np.where(mask[s:e], known[s:e], 0)
            block[0][...], block[1][...] = d.real, d.imag
        out[s:e] = _inter_member_rows(
            block, s, None if mask is None else mask[s:e], k_m, d_0, d_c, gap_min_m,
            zm[s:e] if product else None, xy,
        )  # fmt: skip
    return out


def unit_inter_member(
    z_i: complex,
    i: int,
    peers: Sequence[complex],
    peer_ids: Sequence[int],
    k_m: float,
    d_0: float = 0.0,
    d_c: float = math.inf,
    gap_min_m: float = GAP_MIN_M,
) -> complex:
    """F̃_M on unit i alone (4.4.1, 4.4.8) from ``peers`` (the units ``peer_ids``), the row of
    :func:`inter_member` one agent needs, without its N×N blocks; a coincident peer pushes +x on
    the lower index, as there. Plain numbers: an agent's peers in range are a few dozen at most,
    where numpy's cost per call is most of the time."""
    u = 0j
    for z_j, j in zip(peers, peer_ids, strict=True):
        d = z_i - z_j
        r = abs(d)
        if not r < d_c:
            continue
        if r == 0:
            d, r = (1.0 if j > i else -1.0), 1.0
        gap = max(r - d_0, gap_min_m)
        u += d * (k_m / (r * gap * gap))
    return u


def _known(
    known: np.ndarray, known_mask: np.ndarray | None, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """What each unit believes of the others, checked: finite wherever it counts."""
    known = np.asarray(known, dtype=np.complex128)
    if known.shape != (n, n):
        raise ParameterError(f"known: expected shape ({n}, {n}), got {known.shape}")
    mask = np.ones((n, n), bool) if known_mask is None else np.asarray(known_mask, bool).copy()
    np.fill_diagonal(mask, False)
    bad = mask & ~np.isfinite(known)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ParameterError(f"known[{i}, {j}] is not finite; a peer position must be finite")
    return known, mask


def _inter_member_rows(
    block: tuple[np.ndarray, ...],
    s: int,
    mask: np.ndarray | None,
    k_m: float,
    d_0: float,
    d_c: float,
    gap_min_m: float,
    zm_rows: np.ndarray | None,
    xy: np.ndarray | None,
) -> np.ndarray:
    """F̃_M for rows s..s+len of the pair block (bx, by = x and y of d_ij; br, bg scratch)."""
    bx, by, br, bg = block
    m, n = bx.shape
    np.multiply(bx, bx, out=br)
    np.multiply(by, by, out=bg)
    br += bg
    np.sqrt(br, out=br)
    # pairs that do not count get r = ∞, so g = 1/(r·gap²) = 0: self, unheard, out of range
    br[np.arange(m), np.arange(s, s + m)] = np.inf
    if mask is not None:
        np.putmask(br, ~mask, np.inf)
    if np.isfinite(d_c):
        np.putmask(br, br >= d_c, np.inf)
    coincident = br == 0
    if coincident.any():  # i < j: +x for the lower index, −x for the higher
        lower = np.arange(n)[None, :] > np.arange(s, s + m)[:, None]
        bx = np.where(coincident, np.where(lower, 1.0, -1.0), bx)
        by = np.where(coincident, 0.0, by)
        np.putmask(br, coincident, 1.0)
        zm_rows = None  # the product form would not see the push apart
    np.subtract(br, d_0, out=bg)
    np.maximum(bg, gap_min_m, out=bg)
    bg *= bg
    bg *= br
    np.divide(k_m, bg, out=bg)
    if zm_rows is not None:
        assert xy is not None
        b = bg @ xy
        return zm_rows * bg.sum(axis=1) - (b[:, 0] + 1j * b[:, 1])
    return np.einsum("ij,ij->i", bg, bx) + 1j * np.einsum("ij,ij->i", bg, by)


def _inter_member_kdtree(
    z: np.ndarray, k_m: float, d_0: float, d_c: float, gap_min_m: float
) -> np.ndarray:
    tree = cKDTree(np.c_[z.real, z.imag])
    pairs = tree.query_pairs(d_c, output_type="ndarray")
    out = np.zeros(z.shape, dtype=np.complex128)
    if pairs.size == 0:
        return out
    i, j = pairs[:, 0], pairs[:, 1]  # i < j
    d = z[i] - z[j]
    r = np.abs(d)
    keep = r < d_c  # query_pairs is ≤ r; the law is strict
    i, j, d, r = i[keep], j[keep], d[keep], r[keep]
    d = np.where(r > 0, d, 1.0)  # coincident: unit i (lower) pushed +x
    r = np.where(r > 0, r, 1.0)
    gap = np.maximum(r - d_0, gap_min_m)
    f = k_m * d / (r * gap * gap)
    n = z.size
    fx = np.bincount(i, f.real, n) - np.bincount(j, f.real, n)
    fy = np.bincount(i, f.imag, n) - np.bincount(j, f.imag, n)
    return fx + 1j * fy


def damping(v: npt.ArrayLike, k_f: float) -> np.ndarray:
    """F_f = k_f ż_i (3.1.11); it enters the control input with a minus sign (3.1.7)."""
    return _check_weight(k_f, "k_f") * _check_z(v, "v")


def saturate(u: npt.ArrayLike, F_max: float) -> np.ndarray:
    """|u_i| limited to F_max, direction kept (4.4.2–4.4.3; realistic runs use m·2 g)."""
    u = _check_z(u, "u")
    if not F_max > 0:
        raise ParameterError(f"F_max={F_max!r}: expected > 0 N (inf for no limit)")
    mag = np.abs(u)
    scale = np.where(mag > F_max, F_max / np.where(mag > 0, mag, 1.0), 1.0)
    return u * scale


def horizontal_drag(v: npt.ArrayLike, rho: float, A_rh: float, C_dh: float) -> np.ndarray:
    """−½ ρ A_{r,h} C_{d,h} |ż|² ż/|ż| (4.4.4): aerodynamic drag, opposing the horizontal motion."""
    v = _check_z(v, "v")
    for key, val in (("rho", rho), ("A_rh", A_rh), ("C_dh", C_dh)):
        _check_weight(val, key)
    return -0.5 * rho * A_rh * C_dh * np.abs(v) * v
