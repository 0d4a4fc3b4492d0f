"""One process-wide record of the SIGINT / SIGTERM that asked a command to stop.

`axbeam.cli.main` installs `handler` for SIGTERM (and for SIGINT unless the shell made it
ignored). The handler records the signal here and raises it like Ctrl-C (KeyboardInterrupt, or
`Terminated` for SIGTERM), so that every `finally` (staging folders, `.gen-*` folders, compiler
scratch, `*.tmp` cache entries) runs on the way out.

A signal that lands while C code runs (CasADi's integrators and IPOPT check Python's signals
from inside their callbacks) is often turned by that C code into an ordinary error: a
RuntimeError from the integrator ("CV_RHSFUNC_FAIL"), IPOPT's "NonIpopt_Exception_Thrown", a
SystemError of the SWIG layer. Every layer therefore asks this module, not the exception, whether
the user stopped the command: `check()` after a C call re-raises the interrupt, and main() treats
any error raised after a recorded signal as that interrupt (exit 130 / 143, one line).

That C code also reports the failure it made of the signal on stderr (CVODES' "rhs failed:
KeyboardInterrupt", "At t = ..., the right-hand side routine failed", CasADi's dump of the
integrator's inputs; CasADi writes through sys.stderr). Under main() sys.stderr is therefore a
`_Quiet` stream that drops everything written after the signal: the one line `say()` writes is
the last thing on stderr.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time

__all__ = [
    "Terminated",
    "handler",
    "install",
    "received",
    "check",
    "exception",
    "clear",
    "watched",
    "worker_init",
    "run_task",
    "stopping",
    "say",
    "forget_unhandled",
    "MESSAGE",
]

MESSAGE = "axbeam: interrupted"

_received: int | None = None  # the first SIGINT / SIGTERM since install(), or None
_raised_at = 0.0  # time.monotonic() of the handler's last raise
_installed = False  # main() installed the handler (a library caller's process is left alone)
AGAIN_AFTER = 1.0  # s: a repeated signal raises again only after this (not inside cleanup)
GRACE = 1.5  # s: a C call under watched() that keeps a signal longer ends the process
WORKER_GRACE = 1.0  # s: worker processes asked to stop are killed after this


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every `finally` runs before the exit (status 143)."""


def exception(signum: int | None = None) -> KeyboardInterrupt:
    """The exception that stands for the signal (default: the recorded one)."""
    signum = _received if signum is None else signum
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def handler(signum, frame):
    """Record the signal and raise it. A second signal within AGAIN_AFTER of the raise is only
    recorded (the first one's cleanup is running); later ones raise again (C code swallowed it)."""
    global _received, _raised_at
    if _received is None:
        _received = signum
    elif time.monotonic() - _raised_at < AGAIN_AFTER:
        return
    _raised_at = time.monotonic()
    raise exception(signum)


class _Quiet:
    """sys.stderr under main(): passes writes through until a signal is recorded, then drops them
    (the C code's reports of the failure the signal made). Remembers whether the last text that
    went through ended a line (a progress bar's does not), so that say() starts a new one."""

    def __init__(self, stream):
        self._stream, self.at_line_start = stream, True

    def write(self, text):
        if _received is not None:
            return len(text)
        n = self._stream.write(text)
        if text:
            self.at_line_start = text.endswith("\n")
        return n

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def flush(self):
        if _received is None:
            self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


_quiet: _Quiet | None = None


def say(text: str = MESSAGE) -> None:
    """Write the one line that ends an interrupted command to the real stderr (on a line of its
    own after a progress bar); never raises."""
    stream = _quiet._stream if _quiet is not None else sys.stderr
    lead = "" if _quiet is None or _quiet.at_line_start else "\n"
    with contextlib.suppress(BaseException):
        stream.write(f"{lead}{text}\n")
        stream.flush()


def forget_unhandled() -> None:
    """Clear CPython's record that a KeyboardInterrupt went unhandled. A signal that lands while a C
    extension runs Python code through PyRun_String (numpy's and scipy's imports do) sets that record
    although main() catches the interrupt; the interpreter would then end by killing itself with
    SIGINT (status -2) instead of returning 130. Every PyRun_String evaluation starts by clearing
    it, so one empty evaluation does."""
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.pythonapi.PyRun_SimpleString(b"")


def _say_raw(text: str = MESSAGE) -> None:
    """say() for the watcher thread's last act before os._exit: the bytes to fd 2 directly."""
    lead = "" if _quiet is None or _quiet.at_line_start else "\n"
    with contextlib.suppress(BaseException):
        if _quiet is not None:
            _quiet._stream.flush()
    with contextlib.suppress(OSError):
        os.write(2, f"{lead}{text}\n".encode())


def received() -> int | None:
    """The signal number that asked the command to stop, or None."""
    return _received


def check() -> None:
    """Raise the recorded interrupt, if any: call after a C call that may have swallowed it."""
    if _received is not None:
        raise exception()


def clear() -> None:
    global _received
    _received = None


@contextlib.contextmanager
def watched(grace: float = GRACE):
    """A block whose C code may keep a signal for long (IPOPT's set-up differentiates the whole
    transcription in one call; CVODES checks signals only between right-hand sides), and in which
    nothing of ours is half-written (no output, staging folder or cache entry is open): if the
    block has not ended `grace` s after a SIGINT / SIGTERM, a watcher thread prints the one line
    and ends the process with 130 / 143. The C-level signal handler writes the signal number to
    the wakeup fd even while the main thread is inside C code; CasADi releases the GIL there.
    Only under main() and in the main thread; elsewhere a no-op."""
    if not _installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        old = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):
        os.close(r)
        os.close(w)
        yield
        return
    done = threading.Event()

    def watch():
        import select

        while not done.is_set():
            if not select.select([r], [], [], 0.1)[0]:
                continue
            got = [b for b in os.read(r, 64) if b in (signal.SIGINT, signal.SIGTERM)]
            if got and not done.wait(grace):
                try:
                    _say_raw()
                finally:
                    os._exit(128 + got[0])

    watcher = threading.Thread(target=watch, name="axbeam-interrupt-watch", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        signal.set_wakeup_fd(old)
        watcher.join()
        os.close(r)
        os.close(w)


# worker processes (runtime/studies/chart.py, runtime/studies/sweep.py): the parent ends them when it is stopped
_in_task = False


def _worker_handler(signum, frame):
    if not _in_task:  # idle between tasks: nothing is open, no traceback
        os._exit(128 + signum)
    handler(signum, frame)


def worker_init(init=None, *args):
    """A worker process's initializer: SIGINT ignored (a terminal's Ctrl-C reaches the whole
    process group; the parent stops its workers), SIGTERM unwinds the task like in main()."""
    global _quiet
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_handler)
    clear()
    if sys.stderr is not None and not isinstance(sys.stderr, _Quiet):  # its C code's reports of the stop
        _quiet = sys.stderr = _Quiet(sys.stderr)
    if init is not None:
        init(*args)


def run_task(fn, *args):
    """fn(*args) in a worker started with worker_init (picklable: pass fn by reference)."""
    global _in_task
    _in_task = True
    try:
        check()
        result = fn(*args)
        check()
        return result
    finally:
        _in_task = False


def stop_workers(pool, grace: float = WORKER_GRACE) -> None:
    """End a ProcessPoolExecutor's workers now: no new tasks, SIGTERM to each (its task unwinds
    through its `finally`s), SIGKILL after `grace` s."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + grace
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - time.monotonic()))
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.kill()
                p.join(1.0)


@contextlib.contextmanager
def stopping(pool):
    """`with ProcessPoolExecutor(...) as pool, stopping(pool):` an interrupt (or any error) in the
    block ends the workers at once instead of waiting for every queued task (the executor's exit)."""
    try:
        yield pool
    except BaseException:
        stop_workers(pool)
        raise


def install():
    """Our handler for SIGTERM and SIGINT (main thread only; SIGINT left alone when ignored, as
    a shell without job control starts background jobs) and sys.stderr wrapped in _Quiet. Clears
    the record. Returns a function that restores the previous handlers and stderr and clears the
    record."""
    global _installed, _quiet
    clear()
    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            old = signal.getsignal(sig)
            if sig == signal.SIGINT and old is not signal.default_int_handler:
                continue
            signal.signal(sig, handler)
            previous[sig] = old
        except ValueError:  # not the main thread
            pass
    _installed = bool(previous)
    wrapped = None
    if _installed and sys.stderr is not None and not isinstance(sys.stderr, _Quiet):
        wrapped = sys.stderr
        _quiet = sys.stderr = _Quiet(wrapped)

    def restore():
        global _installed, _quiet
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        if wrapped is not None:
            if sys.stderr is _quiet:
                sys.stderr = wrapped
            _quiet = None
        _installed = False
        clear()

    return restore
