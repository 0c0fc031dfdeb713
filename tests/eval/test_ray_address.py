"""A Ray address is checked before Ray starts (``ray.init`` has no timeout): an unreachable port,
a malformed address or a ``ray://`` address without the Ray client is one clear error, fast."""

from __future__ import annotations

import importlib.util
import socket
import time

import pytest
from typer.testing import CliRunner

from r2f.cli import app
from r2f.eval.ray_backend import check_ray_address
from r2f.eval.validation import UsageError


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_an_unreachable_address_is_refused_within_the_timeout() -> None:
    start = time.monotonic()
    with pytest.raises(UsageError, match="cannot reach a Ray cluster there within 2 s"):
        check_ray_address(f"127.0.0.1:{_closed_port()}", timeout=2.0)
    assert time.monotonic() - start < 3.0
    for bad in ("localhost", "host:port", "host:0", ":6379", "host:70000"):
        with pytest.raises(UsageError, match="expected auto, HOST:PORT"):
            check_ray_address(bad)


def test_a_listening_port_and_the_local_forms_pass() -> None:
    check_ray_address(None)
    check_ray_address("auto")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        check_ray_address(f"127.0.0.1:{s.getsockname()[1]}", timeout=2.0)


@pytest.mark.skipif(importlib.util.find_spec("grpc") is not None, reason="the Ray client is installed")
def test_ray_client_addresses_need_the_client() -> None:
    with pytest.raises(UsageError, match=r"pip install 'ray\[client\]'"):
        check_ray_address("ray://127.0.0.1:10001")


def test_the_cli_refuses_before_any_episode(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from r2f.eval.generate import make_objectnav_episodes
    from r2f.housegen.house import write_houses

    houses = write_houses(tmp_path / "h.jsonl.gz", [3], n_rooms=3)
    make_objectnav_episodes(houses, tmp_path / "e.json.gz", 1, 3)
    argv = ["eval", "--episodes", str(tmp_path / "e.json.gz"), "--out", str(tmp_path / "o"),
            "--backend", "ray", "--address", f"127.0.0.1:{_closed_port()}"]  # fmt: skip
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 2 and "cannot reach a Ray cluster" in res.output, res.output
    assert not (tmp_path / "o").exists()
