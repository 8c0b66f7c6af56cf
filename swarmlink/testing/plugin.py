"""swarmlink's pytest plugin: real swarm components as fixtures, and a leak check at teardown.

Registered as the ``pytest11`` entry point ``swarmlink``, so an installed swarmlink gives every
pytest run these fixtures (``pytest --fixtures`` lists them). Each starts real components on
127.0.0.1 and stops them at teardown; a test that used any of them then fails at teardown if a
child process, thread or socket it started is still alive (what a module- or session-scoped
fixture holds is exempt until that fixture is finalized). See docs/testing.md.

The fixtures import swarmlink's components when first used, not here: with swarmlink installed,
this module is imported at every pytest start, and JSBSim, matplotlib and SciPy would cost about
a second of every test run that never uses them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import pytest

from swarmlink.testing.leaks import EMPTY, Snapshot, leaked, snapshot

if TYPE_CHECKING:  # names for the annotations only; imported by the fixtures when used
    from cantools.database import Database

    from swarmlink.laws.channel import ChannelParams
    from swarmlink.run.children import Child
    from swarmlink.testing.bus import CanBus, Radios
    from swarmlink.testing.mavlink import Sitl
    from swarmlink.testing.processes import Processes
    from swarmlink.testing.swarm import SwarmOutcome

FIXTURE_PREFIX = "swarmlink_"
_BEFORE = pytest.StashKey[Snapshot]()
_exempt: dict[object, Snapshot] = {}  # what each live wider-scoped fixture started


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("swarmlink")
    group.addoption(
        "--swarmlink-bus", default=None, metavar="SPEC",
        help="run swarmlink's bus fixtures on this python-can bus (e.g. socketcan:can0) instead "
        "of a fresh bus server on 127.0.0.1; tests are skipped where the interface does not exist",
    )  # fmt: skip


def _checked(item: pytest.Item) -> bool:
    return any(n.startswith(FIXTURE_PREFIX) for n in getattr(item, "fixturenames", ()))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    if _checked(item):
        item.stash[_BEFORE] = snapshot()
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef: pytest.FixtureDef[Any], request: pytest.FixtureRequest) -> Iterator[Any]:
    """A module- or session-scoped fixture's processes, threads and sockets outlive the test
    that set it up: they are exempt from that test's check until the fixture is finalized."""
    if fixturedef.scope == "function":
        return (yield)
    before = snapshot()
    try:
        return (yield)
    finally:
        _exempt[fixturedef] = snapshot() - before


def pytest_fixture_post_finalizer(fixturedef: pytest.FixtureDef[Any]) -> None:
    _exempt.pop(fixturedef, None)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item) -> Iterator[None]:
    result = yield
    before = item.stash.get(_BEFORE, None)
    if before is not None:
        exempt = EMPTY
        for held in _exempt.values():
            exempt = exempt | held
        left = leaked(before, exempt)
        if left:
            pytest.fail(f"{item.nodeid} left running after teardown: " + "; ".join(left),
                        pytrace=False)
    return result


class _Closable(Protocol):
    def close(self) -> None: ...


C = TypeVar("C", bound=_Closable)


def _closed_at_teardown(build: Callable[..., C]) -> Iterator[Callable[..., C]]:
    """A factory fixture's body: what ``build`` made is closed at teardown, last made first."""
    made: list[C] = []

    def make(*args: Any, **kw: Any) -> C:
        made.append(build(*args, **kw))
        return made[-1]

    make.__doc__ = build.__doc__
    yield make
    for obj in reversed(made):
        obj.close()


@pytest.fixture
def swarmlink_processes(tmp_path: Path) -> Iterator[Processes]:
    """Child processes of your own, each up once it prints its ready line (``start(name, argv)``,
    ``module(name, "pkg.mod", *args)``); stderr in tmp_path; all stopped at teardown."""
    from swarmlink.testing.processes import Processes

    procs = Processes(tmp_path)
    yield procs
    procs.close()


@pytest.fixture
def swarmlink_can_bus(request: pytest.FixtureRequest,
                      swarmlink_processes: Processes) -> Iterator[CanBus]:
    """A fresh python-can-remote bus server on 127.0.0.1 (or ``--swarmlink-bus``). ``.bus`` is a
    connected ``can.BusABC``, ``.spec`` what other processes open (``--bus SPEC``), ``.open()``
    another client."""
    from swarmlink.testing.bus import BusUnavailableError, CanBus

    try:
        bus = CanBus(swarmlink_processes, request.config.getoption("swarmlink_bus"))
    except BusUnavailableError as err:
        pytest.skip(str(err))
    yield bus
    bus.close()


@pytest.fixture(scope="session")
def swarmlink_can_db() -> Database:
    """The shipped DBC (RADIO_TX, RADIO_ACK, RADIO_RSSI, RADIO_CONFIG, ...) as a cantools database."""
    from swarmlink.adapters.can import database

    return database()


@pytest.fixture
def swarmlink_radios(swarmlink_can_bus: CanBus) -> Iterator[Callable[..., Radios]]:
    """Factory: ``swarmlink_radios(n, law=None, role="peer", channel=None, positions_m=None,
    seed=0, first_id=1, **node_config)`` puts n emulated CC2420 radios and the RF medium on
    ``swarmlink_can_bus``; ``.move(node_id, x, y, z)`` repositions one over the bus."""
    from swarmlink.parts.radio import table53
    from swarmlink.testing.bus import Radios, node_configs

    def make(n: int = 2, law: str | None = None, role: str = "peer",
             channel: ChannelParams | None = None,
             positions_m: Sequence[Sequence[float]] | None = None, seed: int = 0,
             first_id: int = 1, **node: float | int) -> Radios:
        return Radios(swarmlink_can_bus.spec, node_configs(n, law, role, first_id, **node),
                      channel or table53.STATIC, positions_m, seed)

    yield from _closed_at_teardown(make)


@pytest.fixture
def swarmlink_sitl(swarmlink_processes: Processes) -> Iterator[Callable[..., Sitl]]:
    """Factory: ``swarmlink_sitl(lockstep=False, speedup=1.0, instance=0, release=None, out=(),
    args=())`` starts a JSBSim glider SITL; ``.address``, ``.url`` and ``.station``, a pymavlink
    station with ``step_to``, ``wait_message``, ``wait_altitude``, ``wait_position_within``."""
    from swarmlink.testing.mavlink import start_sitl

    def make(**kw: Any) -> Sitl:
        return start_sitl(swarmlink_processes, **kw)

    yield from _closed_at_teardown(make)


@pytest.fixture
def swarmlink_agent(swarmlink_processes: Processes) -> Callable[..., Child]:
    """Factory: ``swarmlink_agent(vehicle=(host, port), unit=0, scenario="default", hub=None,
    bus=None, args=())`` starts a controller daemon flying that vehicle."""
    from swarmlink.testing.mavlink import start_agent

    def make(vehicle: tuple[str, int], **kw: Any) -> Child:
        return start_agent(swarmlink_processes, vehicle, **kw)

    return make


@pytest.fixture
def swarmlink_swarm(tmp_path: Path) -> Callable[..., SwarmOutcome]:
    """Factory: ``swarmlink_swarm(scenario=None, mode=None, units=None, seed=None, speedup=None)``
    runs a scenario (a Scenario, a TOML path, or the default) to the end and returns its outcome:
    ``.metrics``, ``.units``, ``.paths``."""
    from swarmlink.testing.swarm import run_swarm

    runs: list[int] = []

    def make(scenario: Any = None, **kw: Any) -> SwarmOutcome:
        runs.append(len(runs))
        return run_swarm(scenario, tmp_path / f"run-{len(runs)}", **kw)

    return make
