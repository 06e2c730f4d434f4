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

import os
import pickle
import signal
import subprocess
import sys
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

__all__ = ["UsdWorker"]

_PROTOCOL = pickle.HIGHEST_PROTOCOL


class UsdWorker:
    """A child process that loads usd-core in the background and then builds USD bytes on request.

    Use as a context manager; ``UsdWorker(start=False)`` starts nothing until :meth:`start` and builds in-process
    until then. :meth:`close` (or leaving the ``with`` block) ends the child.
    """

    def __init__(self, start: bool = True) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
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

    def usd_bytes(self, motion: Any, **kwargs: Any) -> bytes:
        """:func:`pipeline.usd.usd_bytes` ``(motion, **kwargs)``, built by the child if it runs, else here."""
        proc = self._proc
        if proc is not None and proc.poll() is None:
            assert proc.stdin is not None and proc.stdout is not None
            try:
                pickle.dump((motion, kwargs), proc.stdin, protocol=_PROTOCOL)
                proc.stdin.flush()
                status, value = pickle.load(proc.stdout)
            except (OSError, EOFError, pickle.PickleError, ValueError, TypeError):
                self._stop()  # the child is gone or out of step: nothing more is asked of it
            else:
                if status == "ok" and isinstance(value, bytes):
                    return value
                if status == "error" and isinstance(value, BaseException):
                    raise value
                self._stop()
        from pipeline.usd import usd_bytes

        return usd_bytes(motion, **kwargs)

    def close(self) -> None:
        """End the child: end of input lets it exit; one that does not within 5 s is killed."""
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
        proc, self._proc = self._proc, None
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


if __name__ == "__main__":
    main()
