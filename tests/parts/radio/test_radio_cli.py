"""`swarmlink-radio` argument handling, in process on a virtual bus."""

from __future__ import annotations

import pytest

from swarmlink.adapters.can import decode
from swarmlink.adapters.can.bus import open_bus
from swarmlink.errors import ParameterError
from swarmlink.parts.radio.cli import main, parse_ids


def test_parse_ids() -> None:
    assert parse_ids("1-50") == list(range(1, 51))
    assert parse_ids("3") == [3]
    assert parse_ids("1,4,7-9,4") == [1, 4, 7, 8, 9]
    for bad in ("0-3", "1-126", "a", "", "5-x"):
        with pytest.raises(ParameterError, match="--nodes"):
            parse_ids(bad)


def test_bad_arguments_exit_2_with_the_reason(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["nodes", "--bus", "virtual:cli_bad", "--nodes", "1-3", "--law", "a,b"]) == 2
    assert "--law" in capsys.readouterr().err
    assert main(["--bus", "virtual:cli_bad", "--nodes", "1", "--role", "client"]) == 2
    assert "server_id" in capsys.readouterr().err


def test_hosts_many_nodes_without_a_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    watch = open_bus("virtual:cli_many")
    try:
        rc = main(["--bus", "virtual:cli_many", "--nodes", "1-20", "--server-id", "30",
                   "--duration-s", "0.3", "--period-s", "0.1"])
        senders = set()
        while (m := watch.recv(timeout=0.2)) is not None:
            f = decode(m)
            if f.name == "RADIO_TX":
                senders.add(f.node_id)
    finally:
        watch.shutdown()
    assert rc == 0 and capsys.readouterr().out == "swarmlink-radio nodes=1-20 bus=virtual:cli_many\n"
    assert senders == set(range(1, 21))
