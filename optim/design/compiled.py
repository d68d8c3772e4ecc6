"""Compiled design NLPs: C code of the NLP's derivatives, built once per machine.

CasADi's SX virtual machine spends about half of an Ipopt start evaluating the Hessian and
Jacobians; compiled C runs them several times faster.  :func:`compiled_nlp` returns the
path of a shared library holding the NLP's functions (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``) for ``casadi.nlpsol(name, "ipopt", path)``.

The library is cached under ``$CALDOE_CACHE_DIR`` (default ``~/.cache/caldoe``), named by a
hash of the serialized NLP and the CasADi version, so the compiler runs once per NLP
structure and machine (about 10 s for the pre-calibration).  The C code is generated and
compiled by a child process (:data:`_BUILD`), in a directory of its own: CasADi writes into
the current directory, which a threaded service must not change.  One build of a library
runs at a time (a lock beside it), and it ends with the service or batch that owns it.

:func:`compiled_nlp` waits for the build; :func:`start_build` starts it detached (its own
session: it outlives a CLI run that started it) and returns at once, so the caller serves
the interpreted NLP meanwhile and picks up the library once :func:`ready` finds it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

from caldoe.optim.errors import SolverError

#: The environment variable naming the pid of the process that owns this process's builds
#: (``caldoe serve``, ``caldoe batch``): a build ends, compiler and all, once that process
#: is gone.  Without it (``caldoe optimize``) a build outlives its starter, and the next
#: start of the same library adopts it through its lock rather than building it twice.
OWNER_ENV = "CALDOE_BUILD_OWNER"
#: Exit status of a build that found another build of the same library running.
BUSY = 75
#: The compiler's own time limit (seconds); the whole process group goes at it.
COMPILE_LIMIT_S = 1200

#: The child: oracle file, C compiler, target path, owner pid (0: none), compile limit.
#: Holding ``<target>.lock`` (a second build of the same library exits with BUSY), it
#: removes what dead builds of this library left, generates the C code, compiles it in a
#: temporary folder beside the target (the compiler in a process group of its own, killed
#: whole at the limit, on SIGTERM or once the owner is gone) and moves the library into
#: place atomically.  Everything it prints goes to its log, the only descriptor it has.
_BUILD = r"""
import fcntl, glob, os, shutil, signal, subprocess, sys, tempfile, threading, time
oracle, cc, target, owner, limit = sys.argv[1:6]
owner, limit = int(owner), float(limit)
compiler = []

def stop(*_):
    raise SystemExit(1)

def kill_compiler():
    for proc in compiler:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except OSError:
                pass
            proc.wait()

def watch_owner():
    while True:
        try:
            os.kill(owner, 0)
        except ProcessLookupError:
            kill_compiler()
            os.kill(os.getpid(), signal.SIGTERM)
            return
        except PermissionError:
            pass
        time.sleep(0.5)

signal.signal(signal.SIGTERM, stop)
signal.signal(signal.SIGHUP, stop)
if owner:
    threading.Thread(target=watch_owner, daemon=True).start()
lock = open(target[:-3] + ".lock", "a+")
try:
    fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
except OSError:
    os.unlink(oracle)
    sys.exit(75)
os.ftruncate(1, 0)  # the log is this build's alone now (opened for appending)
folder, stem = os.path.dirname(target), os.path.basename(target)[:-3]
try:
    if os.path.exists(target):
        sys.exit(0)
    for dead in glob.glob(os.path.join(folder, ".build-" + stem + "-*")):
        shutil.rmtree(dead, ignore_errors=True)
    import casadi as ca
    fn = ca.Function.deserialize(open(oracle).read())
    x = ca.SX.sym("x", fn.size1_in(0)); p = ca.SX.sym("p", fn.size1_in(1))
    f, g = fn(x, p)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build-" + stem + "-") as tmp:
        os.chdir(tmp)
        ca.nlpsol("caldoe_nlp", "ipopt", {"x": x, "p": p, "f": f, "g": g}
                  ).generate_dependencies("caldoe_nlp.c")
        proc = subprocess.Popen([cc, "-O2", "-fPIC", "-shared", "caldoe_nlp.c", "-o", "nlp.so",
                                 "-lm"], start_new_session=True)
        compiler.append(proc)
        try:
            code = proc.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            print(f"the compiler ran past {limit:.0f} s: stopped", file=sys.stderr)
            code = 1
        finally:
            kill_compiler()
        os.chdir(folder)
        if code != 0:
            sys.exit(f"the compiler failed (exit code {code})")
        os.replace(os.path.join(tmp, "nlp.so"), target)
finally:
    kill_compiler()
    if os.path.exists(oracle):
        os.unlink(oracle)
"""


def cache_dir() -> Path:
    return Path(os.environ.get("CALDOE_CACHE_DIR", Path.home() / ".cache" / "caldoe"))


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else cc or gcc), or None when there is none."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return name
    return None


def _oracle_text(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> str:
    return str(ca.Function("caldoe_oracle", [x, p], [f, g]).serialize())


def library_path(oracle_text: str) -> Path:
    """Where the library of this serialized NLP is (or will be) cached."""
    digest = hashlib.sha256((oracle_text + ca.__version__).encode()).hexdigest()[:24]
    return cache_dir() / f"nlp-{digest}.so"


#: A build's leftovers older than this are an ended build's (killed with its machine or
#: session): the compiler's own limit is 20 minutes.  A build also removes, under its
#: lock, whatever an earlier build of the same library left.
_STALE_S = 3600.0


def _sweep_stale(folder: Path) -> None:
    """Remove the temporary folders and oracle files of builds that ended unfinished."""
    now = time.time()
    for entry in folder.glob(".build-*"):
        with contextlib.suppress(OSError):
            if now - entry.stat().st_mtime > _STALE_S:
                shutil.rmtree(entry, ignore_errors=True)
    for entry in folder.glob(".oracle-*"):
        with contextlib.suppress(OSError):
            if now - entry.stat().st_mtime > _STALE_S:
                entry.unlink()


def _write_oracle(oracle_text: str, target: Path) -> str:
    target.parent.mkdir(parents=True, exist_ok=True)
    _sweep_stale(target.parent)
    fd, oracle = tempfile.mkstemp(dir=target.parent, prefix=".oracle-", suffix=".casadi")
    with os.fdopen(fd, "w") as fh:
        fh.write(oracle_text)
    return oracle


def _compiler_or_fail() -> str:
    cc = compiler()
    if cc is None:
        raise SolverError("no C compiler found (set CC) for a compiled design NLP")
    return cc


def _owner() -> int:
    given = os.environ.get(OWNER_ENV, "")
    return int(given) if given.isdigit() else 0


class _Build(subprocess.Popen):  # type: ignore[type-arg]
    """A build child.  A background build outlives its starter's interest in it (and may
    outlive the starter itself), so its object going away while it runs is no leak:
    Python's ResourceWarning about that is silenced (the child is still reaped)."""

    def __del__(self) -> None:  # warnings is imported at the top: none at shutdown
        if sys.modules.get("warnings") is None:  # the interpreter is being torn down
            return  # (catch_warnings would raise KeyError; the child is not ours to reap)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResourceWarning)
            super().__del__()


def _spawn_build(text: str, target: Path, cc: str) -> subprocess.Popen[bytes]:
    """Start the build child (:data:`_BUILD`) at the lowest CPU priority, in a session of
    its own, with no descriptor of ours: standard input from /dev/null, standard output
    and error to its log beside the library (``nlp-<hash>.log``), every other descriptor
    closed (an inherited pipe would hold, say, a batch's standard output open)."""
    argv = [sys.executable, "-c", _BUILD, _write_oracle(text, target), cc, str(target)]
    argv += [str(_owner()), str(COMPILE_LIMIT_S)]
    nice = shutil.which("nice")
    if nice:
        argv = [nice, "-n", "19", *argv]
    try:
        with open(log_path(target), "ab") as log:  # a build that proves busy appends
            return _Build(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=log,
                close_fds=True,
                start_new_session=True,
            )
    except OSError as exc:
        raise SolverError(f"cannot start the NLP build: {exc}") from exc


def log_path(target: Path) -> Path:
    """The build log of the library at ``target``."""
    return target.with_suffix(".log")


def _lock_held(target: Path) -> bool:
    """Whether a build of ``target`` holds its lock now (in any process)."""
    import fcntl

    try:
        with open(target.with_suffix(".lock"), "a+") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            return False
    except OSError:
        return False


def _failure(target: Path) -> str:
    try:
        tail = log_path(target).read_text(errors="replace").strip().splitlines()[-1:]
    except OSError:
        tail = []
    return " ".join(tail)


def compiled_nlp(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> Path:
    """Path of the shared library of this NLP, compiling it first if it is not cached
    (waiting for a build of it that another process runs, rather than starting another).

    Raises :class:`~optim.errors.SolverError` when no compiler is available or it fails.
    """
    text = _oracle_text(x, p, f, g)
    target = library_path(text)
    if target.exists():
        return target
    cc = _compiler_or_fail()
    t_end = time.monotonic() + 1800
    while True:
        proc = _spawn_build(text, target, cc)
        try:
            code = proc.wait(timeout=max(t_end - time.monotonic(), 1.0))
        except subprocess.TimeoutExpired as exc:
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise SolverError("building the design NLP took longer than 30 minutes") from exc
        if target.exists():
            return target
        if code != BUSY:
            raise SolverError(f"building the design NLP failed: {_failure(target)}")
        while _lock_held(target) and time.monotonic() < t_end:  # another process builds it
            time.sleep(0.5)
        if target.exists():
            return target
        if time.monotonic() >= t_end:
            raise SolverError("building the design NLP took longer than 30 minutes")


_STARTED: dict[Path, subprocess.Popen[bytes]] = {}  # target -> its build started here


def start_build(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> Path:
    """Start building this NLP's library in the background (once per process and target,
    and not at all while another process builds it); returns where it will appear.
    Without a compiler, nothing starts.

    The build runs at the lowest CPU priority, so it yields the cores to the requests
    being served.  It ends with its owner (:data:`OWNER_ENV`) or, without one, outlives a
    short-lived caller such as ``caldoe optimize``.
    """
    text = _oracle_text(x, p, f, g)
    target = library_path(text)
    proc = _STARTED.get(target)
    if target.exists() or (proc is not None and proc.poll() is None) or _lock_held(target):
        return target
    cc = compiler()
    if cc is None:
        return target
    _STARTED[target] = _spawn_build(text, target, cc)
    return target


def ready(target: Path) -> bool:
    return target.exists()
