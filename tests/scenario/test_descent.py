"""What the descent allows a scenario: the sink rate, the release-altitude bound and the latest
stage switch (docs/theory.md §9.1, §13)."""

import math

import pytest

from swarmlink import scenario
from swarmlink.scenario.descent import (
    SWITCH_BY_DESCENT,
    SWITCH_MARGIN,
    convergence_bound_s,
    release_altitude_bound_m,
    sink_rate_m_s,
    switch_by_s,
    switch_cap_s,
)


def test_sink_rate_is_measured_for_minisgs_only():
    assert sink_rate_m_s("minisgs", 12.0) == 0.94
    assert sink_rate_m_s("minisgs", 11.0) == pytest.approx((0.54 + 0.94) / 2)
    assert math.isnan(sink_rate_m_s("c172x", 12.0))  # never another airframe's borrowed numbers


def test_auto_switch_by_is_the_cap_where_t_m_is_unknown():
    """The default's 60 m line is no X swarm: t_m is NaN, so the fallback comes at the cap, half
    the lowest unit's descent from 260 m to the 15 m freeze at 0.94 m/s."""
    default = scenario.default()
    assert math.isnan(convergence_bound_s(default)) and math.isnan(release_altitude_bound_m(default))
    assert switch_cap_s(default) == pytest.approx(SWITCH_BY_DESCENT * (260.0 - 15.0) / 0.94)
    assert switch_by_s(default) == switch_cap_s(default)
    assert default.to_dict()["controller"]["switch_by_s"] == "auto"


def test_auto_switch_by_is_a_margin_on_t_m_under_the_cap(scenario_text):
    """Six units 200 m apart, 500 m west: an X swarm, t_m ≈ 55 s, so 1.5 t_m comes first."""
    scn = scenario.loads(scenario_text(units="6", release_spacing_m="200.0",
                                       release_center_m="[-500.0, 0.0]"))
    t_m = convergence_bound_s(scn)
    assert 0 < SWITCH_MARGIN * t_m < switch_cap_s(scn)
    assert switch_by_s(scn) == pytest.approx(SWITCH_MARGIN * t_m)
    assert release_altitude_bound_m(scn) == pytest.approx(0.94 * t_m)
    # a far release: the margin would come after the cap, so the cap holds
    far = scenario.loads(scenario_text(release_spacing_m="200.0"))
    assert SWITCH_MARGIN * convergence_bound_s(far) > switch_cap_s(far) == switch_by_s(far)


def test_a_switch_by_given_by_hand_overrides_auto(scenario_text):
    assert switch_by_s(scenario.loads(scenario_text(switch_by_s="42.5"))) == 42.5
    off = scenario.loads(scenario_text(switch_by_s="inf"))
    assert switch_by_s(off) == math.inf and off.to_dict()["controller"]["switch_by_s"] == "inf"
    # an aircraft whose sink rate we have not measured: no cap, so no automatic fallback
    other = scenario.loads(scenario_text(aircraft='"c172x"'))
    assert switch_cap_s(other) == math.inf == switch_by_s(other)
