"""A study on a Dask cluster (`study.cluster`): a port where no Dask scheduler answers and a malformed
address are one line each, and the worker watch says which workers were lost and when the cluster is empty."""

from __future__ import annotations

import pytest

from dlcc_sym.errors import StudyError
from dlcc_sym.study import cluster as dask_cluster


def _listener(reply: bytes | None):  # noqa: ANN202
    """A TCP server on a free port that is not Dask: it accepts, sends `reply` (or nothing) and holds the line."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    held = []

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return server, f"tcp://127.0.0.1:{server.getsockname()[1]}"


@pytest.mark.parametrize(("reply", "what"), [(None, "it says nothing within 0.5 s"),
                                             (b"HTTP/1.0 400 Bad request\r\n", "it answers b'HTTP/1.0'...")])
def test_a_port_where_something_else_listens_is_one_line_within_the_timeout(reply, what):
    """`python -m http.server 8123` and `--scheduler tcp://127.0.0.1:8123`: Dask's Client waited for a handshake
    past 120 s (by its design the handshake has no timeout), or died allocating 3.07 EiB from "HTTP/1.0" read as a
    length; the address is probed first now."""
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    import time

    server, address = _listener(reply)
    start = time.monotonic()
    try:
        with pytest.raises(StudyError) as err:
            dask_cluster.connect(address, timeout=0.5)
    finally:
        server.close()
    assert time.monotonic() - start < 10
    assert str(err.value) == (f"--scheduler {address}: something listens there but it is not a Dask scheduler "
                              f"({what}); check the address and port (a scheduler's default is 8786)")


def test_a_malformed_address_and_a_negative_timeout_are_one_line_at_once():
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    with pytest.raises(StudyError, match=r"^--scheduler nonsense: not a scheduler address \(missing port number"):
        dask_cluster.connect("nonsense")
    with pytest.raises(StudyError, match=r"^--connect-timeout -1: must be a positive number of seconds$"):
        dask_cluster.connect("tcp://127.0.0.1:9", timeout=-1)


class _Scheduler:
    """A Dask client's scheduler_info() that replays a list of worker sets (the last one from then on)."""

    def __init__(self, *states: set[str]) -> None:
        self.states = list(states)

    def scheduler_info(self) -> dict:
        state = self.states.pop(0) if len(self.states) > 1 else self.states[0]
        return {"workers": {a: {} for a in state}}


def test_the_worker_watch_reports_lost_workers_and_an_empty_cluster():
    """A lost worker was not reported (the output still said "dask x2"), and a scheduler without workers made the
    sweep wait in silence."""
    lines: list[str] = []
    watch = dask_cluster.WorkerWatch(_Scheduler({"tcp://a:1", "tcp://b:2"}, {"tcp://a:1"}, set(), set(), {"tcp://c:3"}),
                            notice=0.0, say=lines.append)
    for _ in range(4):
        watch.check()
    assert watch.lost == ["tcp://a:1", "tcp://b:2"][1:] + ["tcp://a:1"] and watch.workers == 3
    assert lines == ["--scheduler: worker tcp://b:2 was lost; Dask runs its tasks again on the others",
                     "--scheduler: worker tcp://a:1 was lost; Dask runs its tasks again on the others",
                     lines[2], "--scheduler: 1 worker now; going on"]
    assert lines[2].startswith("--scheduler: the scheduler has had no workers for 0 s (2 lost); waiting for them: "
                               "start some with `dask worker <scheduler address>`")
