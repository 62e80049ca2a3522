"""A study on a Dask cluster: reaching the scheduler (`connect`, which first checks that a Dask scheduler answers
at the address: `probe`) and following its workers while a sweep waits (`WorkerWatch`). The sweep's Dask runner
itself is `run.dask`."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any

from ..errors import StudyError

CONNECT_TIMEOUT = 5.0
"""s, how long `--scheduler` waits for the Dask scheduler before giving up."""
NO_WORKERS_NOTICE = 10.0
"""s: a Dask scheduler without workers for this long is said so (the sweep goes on waiting for them)."""
WATCH_POLL = 1.0
"""s between two looks at the scheduler's workers while a Dask sweep waits for results."""


class WorkerWatch:
    """The workers of a Dask scheduler during a sweep: every one seen, the ones lost, and a line on stderr (`say`)
    when there have been none for `notice` seconds, and again when they come."""

    def __init__(self, client: Any, *, notice: float = NO_WORKERS_NOTICE, poll: float = WATCH_POLL,
                 say: Callable[[str], None] | None = None) -> None:
        self.client, self.notice, self.poll = client, notice, poll
        self.say = say if say is not None else (lambda line: print(f"  {line}", file=sys.stderr, flush=True))
        self.seen: set[str] = set()
        self.lost: list[str] = []
        self.current: set[str] = set()
        self.empty_since: float | None = None
        self.told = False
        self.check()

    @property
    def workers(self) -> int:
        """The workers that took part: every one seen during the run."""
        return len(self.seen)

    def check(self) -> None:
        now = set(self.client.scheduler_info().get("workers", {}))
        gone = sorted((self.current - now) - set(self.lost))
        for address in gone:
            self.say(f"--scheduler: worker {address} was lost; Dask runs its tasks again on the others")
        self.lost += gone
        self.current = now
        self.seen |= now
        if now:
            if self.told:
                self.say(f"--scheduler: {len(now)} worker{'s' if len(now) > 1 else ''} now; going on")
            self.empty_since, self.told = None, False
            return
        if self.empty_since is None:
            self.empty_since = time.monotonic()
        if not self.told and time.monotonic() - self.empty_since >= self.notice:
            self.told = True
            self.say(f"--scheduler: the scheduler has had no workers for {self.notice:g} s"
                     + (f" ({len(self.lost)} lost)" if self.lost else "")
                     + "; waiting for them: start some with `dask worker <scheduler address>`, or stop with Ctrl-C "
                       "(the rows so far are in the CSV; the same command resumes)")


def connect(scheduler: Any, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A dask.distributed Client for `scheduler`; StudyError (one line) when dask is missing, the address is
    malformed, or no Dask scheduler answers there within `timeout` seconds (`probe`)."""
    if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not (math.isfinite(timeout)
                                                                                  and timeout > 0):
        raise StudyError(f"--connect-timeout {timeout:g}: must be a positive number of seconds")
    try:
        from distributed import Client
    except ImportError:
        raise StudyError("--scheduler: needs dask.distributed; install it with pip install 'dlcc[cluster]'") from None
    where = scheduler if isinstance(scheduler, str) else type(scheduler).__name__
    if isinstance(scheduler, str):
        probe(scheduler, timeout)  # the Client would wait for a handshake forever (by Dask's design)
    try:
        return Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        if len(reason) > 160:
            reason = reason[:157] + "..."
        raise StudyError(f"--scheduler {where}: cannot reach a Dask scheduler there within {timeout:g} s "
                         f"({reason}); start one with `dask scheduler` or check the address") from None


HANDSHAKE_MAX = 1 << 20
"""bytes: a Dask handshake's first message is a few hundred bytes; a larger announced length is not Dask."""


def probe(address: str, timeout: float) -> None:
    """Check that a Dask scheduler answers at `address` (tcp://HOST:PORT) within `timeout` s, before a Client waits
    on it: a Dask server sends its handshake as soon as a connection is accepted (8 bytes of length, then the
    message), while an HTTP server, say, waits for a request. Other protocols (tls://, ucx://) are left to Dask.
    Raises StudyError naming the address and what answered."""
    import socket
    import struct

    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location) if scheme == "tcp" else (None, None)
    except (ValueError, TypeError) as exc:
        raise StudyError(f"--scheduler {address}: not a scheduler address ({exc}); write tcp://HOST:PORT, e.g. "
                         "tcp://10.0.0.5:8786") from None
    if scheme != "tcp":
        return
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise StudyError(f"--scheduler {address}: cannot reach a Dask scheduler there within {timeout:g} s "
                         f"({exc.strerror or exc}); start one with `dask scheduler` or check the address") from None
    head = b""
    with sock:
        try:
            while len(head) < 8:
                sock.settimeout(max(deadline - time.monotonic(), 1e-3))
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
        except OSError:  # the deadline passed: it listens, but says nothing
            pass
    if len(head) == 8 and 0 < struct.unpack("Q", head)[0] <= HANDSHAKE_MAX:
        return
    what = (f"it answers {head!r}..." if head else f"it says nothing within {timeout:g} s")
    raise StudyError(f"--scheduler {address}: something listens there but it is not a Dask scheduler ({what}); "
                     "check the address and port (a scheduler's default is 8786)")
