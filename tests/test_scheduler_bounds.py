"""A Dask scheduler that cannot serve is one line within a stated bound (issue 30, class 4):
a port that accepts and never answers, one that answers garbage, one without workers."""

from __future__ import annotations

import socket
import threading

import pytest

from quadtrack.campaign.runner import connect_scheduler
from quadtrack.errors import InputError

pytest.importorskip("distributed")


def _server(answer: bytes | None):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def serve() -> None:
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            held.append(c)
            if answer is not None:
                c.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()
    return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"


@pytest.mark.parametrize("answer", [None, b"\xff" * 64, b"\x00\x00\x00\x00\xff\xff\xff\xff" * 8])
def test_a_port_that_does_not_serve_dask_is_one_line_within_the_bound(monkeypatch, answer):
    monkeypatch.setenv("QUADTRACK_SCHEDULER_TIMEOUT", "1")
    srv, address = _server(answer)
    try:
        with pytest.raises(InputError) as err:
            connect_scheduler(address)
    finally:
        srv.close()
    assert err.value.field == "--scheduler" and "\n" not in str(err.value)


def test_a_scheduler_without_workers_is_one_line(monkeypatch):
    import distributed

    monkeypatch.setenv("QUADTRACK_SCHEDULER_TIMEOUT", "1")
    with distributed.LocalCluster(n_workers=0, processes=False,
                                  dashboard_address=None) as cluster:
        with pytest.raises(InputError, match="has no worker after 1 s"):
            connect_scheduler(cluster.scheduler_address)


def test_the_bound_is_validated(monkeypatch):
    monkeypatch.setenv("QUADTRACK_SCHEDULER_TIMEOUT", "soon")
    with pytest.raises(InputError, match="QUADTRACK_SCHEDULER_TIMEOUT"):
        connect_scheduler("tcp://127.0.0.1:1")
