"""Compiled design NLPs: C code of the NLP's derivatives, built once per machine.

CasADi's SX virtual machine spends about half of an Ipopt start evaluating the Hessian and
Jacobians; compiled C runs them several times faster.  :func:`compiled_nlp` returns the
path of a shared library holding the NLP's functions (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``) for ``casadi.nlpsol(name, "ipopt", path)``.

The library is cached under ``$CALDOE_CACHE_DIR`` (default ``~/.cache/caldoe``), named by a
hash of the serialized NLP and the CasADi version, so the compiler runs once per NLP
structure and machine (about 10 s for the pre-calibration).  The C code is generated and
compiled by a child process (:data:`_BUILD`), in a directory of its own: CasADi writes into
the current directory, which a threaded service must not change.

:func:`compiled_nlp` waits for the build; :func:`start_build` starts it detached (its own
session: it outlives a CLI run that started it) and returns at once, so the caller serves
the interpreted NLP meanwhile and picks up the library once :func:`ready` finds it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

from caldoe.optim.errors import SolverError

#: The child: oracle file, C compiler, target path.  Generates the C code, compiles it in a
#: temporary folder beside the target and moves it into place atomically.
_BUILD = r"""
import os, subprocess, sys, tempfile
import casadi as ca
oracle, cc, target = sys.argv[1], sys.argv[2], sys.argv[3]
fn = ca.Function.deserialize(open(oracle).read())
x = ca.SX.sym("x", fn.size1_in(0)); p = ca.SX.sym("p", fn.size1_in(1))
f, g = fn(x, p)
folder = os.path.dirname(target)
with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as tmp:
    os.chdir(tmp)
    ca.nlpsol("caldoe_nlp", "ipopt", {"x": x, "p": p, "f": f, "g": g}).generate_dependencies(
        "caldoe_nlp.c")
    subprocess.run([cc, "-O2", "-fPIC", "-shared", "caldoe_nlp.c", "-o", "nlp.so", "-lm"],
                   check=True, capture_output=True, timeout=1200)
    os.replace("nlp.so", target)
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
#: session): the compiler's own limit is 20 minutes.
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


def compiled_nlp(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> Path:
    """Path of the shared library of this NLP, compiling it first if it is not cached.

    Raises :class:`~optim.errors.SolverError` when no compiler is available or it fails.
    """
    text = _oracle_text(x, p, f, g)
    target = library_path(text)
    if target.exists():
        return target
    cc = _compiler_or_fail()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", _BUILD, _write_oracle(text, target), cc, str(target)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
    except OSError as exc:
        raise SolverError(f"cannot start the NLP build: {exc}") from exc
    try:
        _, err = proc.communicate(timeout=1800)
    except subprocess.TimeoutExpired as exc:
        proc.kill()
        raise SolverError("building the design NLP took longer than 30 minutes") from exc
    if proc.returncode != 0 or not target.exists():
        tail = (err or b"").decode(errors="replace").strip().splitlines()[-1:]
        raise SolverError(f"building the design NLP failed: {' '.join(tail)}")
    return target


_STARTED: dict[Path, int] = {}  # target -> pid of its detached build


def _running(pid: int) -> bool:
    """Whether a build started here still runs (reaping it if it has ended)."""
    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return False
    return done == 0


def start_build(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> Path:
    """Start building this NLP's library in the background (once per process and target);
    returns where it will appear.  Without a compiler, nothing starts.

    The build runs detached (a session of its own, at the lowest CPU priority), so it
    outlives a short-lived caller such as ``caldoe optimize`` and yields the cores to the
    requests being served.
    """
    text = _oracle_text(x, p, f, g)
    target = library_path(text)
    pid = _STARTED.get(target)
    if target.exists() or (pid is not None and _running(pid)):
        return target
    cc = compiler()
    if cc is None:
        return target
    argv = [sys.executable, "-c", _BUILD, _write_oracle(text, target), cc, str(target)]
    nice = shutil.which("nice")
    if nice:
        argv = [nice, "-n", "19", *argv]
    try:
        _STARTED[target] = os.posix_spawn(
            argv[0],
            argv,
            os.environ,
            setsid=True,
            file_actions=[
                (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0),
                (os.POSIX_SPAWN_OPEN, 2, os.devnull, os.O_WRONLY, 0),
            ],
        )
    except OSError as exc:
        raise SolverError(f"cannot start the NLP build: {exc}") from exc
    return target


def ready(target: Path) -> bool:
    return target.exists()
