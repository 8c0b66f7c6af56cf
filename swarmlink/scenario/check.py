"""What ``swarmlink check`` prints of a scenario that passed (the checks: ``run.preflight``)."""

from __future__ import annotations

from swarmlink.laws.contour import Contour
from swarmlink.laws.formation import Area
from swarmlink.scenario.schema import WEIGHT_KEYS, Scenario


def summary(s: Scenario, areas: list[Area], obstacles: list[Contour]) -> str:
    u, ctl, r = s.units, s.controller, s.radio
    lines = [
        f"scenario {s.name!r} ({s.source}): {s.n_units} units in {len(s.areas)} area(s), "
        f"mode {s.mode}, seed {s.seed}, speedup {s.speedup:g}, time limit {s.time_limit_s:g} s"
    ]
    for spec, area in zip(s.areas, areas, strict=True):
        (centre, radius), p = area.circle, area.params
        lines.append(
            f"  area {spec.name!r}: {spec.units} units, {area.contour.area:.0f} m², stage-1 circle "
            f"r = {radius:.1f} m at ({round(centre.real, 1) + 0.0:g}, {round(centre.imag, 1) + 0.0:g}) m"
        )
        ks = ", ".join(f"{k}={getattr(p, k):.4g}" for k in WEIGHT_KEYS)
        source = "auto" if spec.weights is None else "given"
        lines.append(
            f"    weights ({source}): {ks}; m={p.m:g} kg, d_0={p.d_0:g} m, d_c={p.d_c:g} m"
        )
    lines.append(f"  obstacles: {len(obstacles)}")
    lines.append(
        f"  release: {u.release} of {s.n_units} at ({u.release_center_m[0]:g}, "
        f"{u.release_center_m[1]:g}) m, spacing {u.release_spacing_m:g} m, heading "
        f"{u.release_heading_deg:g}°, alt {u.alt_m:g} m + {u.layer_m:g} m layers "
        f"({'one each' if u.layers is None else u.layers}); {u.aircraft} at "
        f"{u.airspeed_m_s:g} m/s"
    )
    freeze = "none" if ctl.freeze_alt_m is None else f"{ctl.freeze_alt_m:g} m"
    lines.append(
        f"  controller: {ctl.output} setpoints at {ctl.rate_hz:g} Hz, freeze {freeze}; radio: "
        f"{r.law}, R_t {r.R_t_dbm:g} dBm, loss {r.packet_loss:g}, range {r.range_m:g} m"
    )
    return "\n".join(lines)
