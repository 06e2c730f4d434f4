"""USD export in a helper process, so that loading usd-core overlaps the rest of a job.

A single ``retime`` or ``blend`` command spends about a quarter of its time in usd-core: importing ``pxr``
(0.2-0.3 s of shared libraries and plug-in registration) and building the first stage, both at the very end of
the job, on the critical path. A :class:`UsdWorker` started when the command starts does that loading in a child
process, on the machine's other core, while this process parses, unrolls and matches; when the job's motion is
ready the child builds the stage bytes on request. The bytes are those of :func:`pipeline.usd.usd_bytes` (the
child runs that very function), so outputs do not depend on where they were made.

Protocol: one pickled request ``(motion, keyword arguments)`` per export on the child's stdin, one pickled reply
``("ok", bytes)`` or ``("error", exception)`` on its stdout; the child exits at end of input. It ignores SIGINT
(the parent decides what an interrupt means and stops the child). Whenever the child cannot be started, dies or
answers garbage, :meth:`UsdWorker.usd_bytes` builds the stage in this process instead: the worker only ever
changes when the work is done, never what it gives (an error in the export itself, e.g. a bad format, is raised
here as it would be in-process).

This module imports only the standard library, so that starting a worker costs the parent nothing measurable.
"""

from __future__ import annotations

import functools
import os
import pickle
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

__all__ = ["UsdWorker"]

_PROTOCOL = pickle.HIGHEST_PROTOCOL
#: What a dead, killed or confused child looks like from this side of the pipes.
_BROKEN = (OSError, EOFError, pickle.PickleError, ValueError, TypeError, AttributeError)


def _in_process(motion: Any, kwargs: dict[str, Any]) -> bytes:
    from pipeline.usd import usd_bytes

    return usd_bytes(motion, **kwargs)


class UsdWorker:
    """A child process that loads usd-core in the background and then builds USD bytes on request.

    Use as a context manager; ``UsdWorker(start=False)`` starts nothing until :meth:`start` and builds in-process
    until then. :meth:`close` (or leaving the ``with`` block) ends the child.
    """

    def __init__(self, start: bool = True) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._sent = 0  # requests written to the child
        self._received = 0  # replies read from it
        self._replies: dict[int, tuple[str, Any]] = {}
        if start:
            self.start()

    @property
    def running(self) -> bool:
        """True while a child is up and has not failed."""
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> None:
        """Start the child if it is not running yet (idempotent); failing to start is not an error."""
        if self._proc is not None:
            return
        env = dict(os.environ)
        # The child must import this very package, also when it runs from a source tree that is not installed.
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "pipeline.usd_worker"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
            )
        except OSError:
            self._proc = None

    def submit(self, motion: Any, **kwargs: Any) -> Callable[[], bytes]:
        """Start :func:`pipeline.usd.usd_bytes` ``(motion, **kwargs)`` and return a function giving its bytes.

        With the child running, the request goes out now and the child builds while this process does other
        work (formats the BVH, the sidecar); the returned function waits for the reply. Without it, the returned
        function builds in this process. At most one request is in flight: a second ``submit`` first reads the
        reply to the first (so neither process can block the other on a full pipe).
        """
        proc = self._proc
        if proc is not None and proc.poll() is None:
            assert proc.stdin is not None
            try:
                self._receive_all()
                pickle.dump((motion, kwargs), proc.stdin, protocol=_PROTOCOL)
                proc.stdin.flush()
            except _BROKEN:
                self._stop()
            else:
                ticket = self._sent
                self._sent += 1
                return functools.partial(self._collect, ticket, motion, kwargs)
        return functools.partial(_in_process, motion, kwargs)

    def usd_bytes(self, motion: Any, **kwargs: Any) -> bytes:
        """:func:`pipeline.usd.usd_bytes` ``(motion, **kwargs)``, built by the child if it runs, else here."""
        return self.submit(motion, **kwargs)()

    def _receive_all(self) -> None:
        """Read every reply still in the pipe (in order) into ``_replies``."""
        while self._received < self._sent:
            assert self._proc is not None and self._proc.stdout is not None
            self._replies[self._received] = pickle.load(self._proc.stdout)
            self._received += 1

    def _collect(self, ticket: int, motion: Any, kwargs: dict[str, Any]) -> bytes:
        if ticket not in self._replies and self.running:
            try:
                self._receive_all()
            except _BROKEN:
                self._stop()
        status, value = self._replies.pop(ticket, (None, None))
        if status == "ok" and isinstance(value, bytes):
            return value
        if status == "error" and isinstance(value, BaseException):
            raise value
        return _in_process(motion, kwargs)  # the child died or answered garbage: build here instead

    def close(self) -> None:
        """End the child: end of input lets it exit; one that does not within 5 s is killed, and so is one with a
        reply nobody collected (it may be blocked writing it)."""
        if self._received < self._sent:
            self._stop()
            return
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
        finally:
            if proc.stdout is not None:
                proc.stdout.close()

    def _stop(self) -> None:
        """Kill the child; requests still in flight will be built in this process when collected."""
        proc, self._proc = self._proc, None
        self._received = self._sent  # their replies are lost with the child (a new child starts from zero)
        if proc is not None:
            proc.kill()
            proc.wait()
            for pipe in (proc.stdin, proc.stdout):
                if pipe is not None:
                    try:
                        pipe.close()
                    except OSError:
                        pass

    def __enter__(self) -> UsdWorker:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        # After a failure or an interrupt nothing more will be exported: stop at once instead of waiting.
        self.close() if exc_type is None else self._stop()


def _warm_up() -> None:
    """Import usd-core and build one tiny stage, so that plug-in registration is done before the first request."""
    import numpy as np

    from pipeline.motion import Joint, Motion, Skeleton
    from pipeline.usd import usd_bytes

    skeleton = Skeleton((Joint("root", -1, (0.0, 0.0, 0.0), ("Zrotation", "Xrotation", "Yrotation")),))
    usd_bytes(Motion(skeleton, np.zeros((2, 3)), 1.0 / 30.0), meters_per_unit=1.0)


def serve(inp: BinaryIO, out: BinaryIO) -> None:
    """The child's loop: answer pickled requests from ``inp`` on ``out`` until end of input."""
    from pipeline.usd import usd_bytes

    while True:
        try:
            motion, kwargs = pickle.load(inp)
        except EOFError:
            return
        try:
            reply: tuple[str, Any] = ("ok", usd_bytes(motion, **kwargs))
        except Exception as exc:  # any failure of the export itself goes back to the parent, which raises it
            reply = ("error", exc)
        try:
            data = pickle.dumps(reply, protocol=_PROTOCOL)
        except Exception as exc:  # an exception that does not pickle: its type and message still do
            data = pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: {exc}")), protocol=_PROTOCOL)
        out.write(data)
        out.flush()


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing but replies may reach the parent's pipe
    try:
        _warm_up()
    except Exception:  # e.g. usd-core missing: exit quietly; the parent builds in-process and reports the error
        sys.exit(1)
    serve(inp, out)
    # Every reply is flushed: skip the interpreter's teardown of usd-core (0.1 s the parent would wait for).
    os._exit(0)


if __name__ == "__main__":
    main()
