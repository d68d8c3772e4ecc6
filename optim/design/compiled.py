"""Compiled design NLPs: C code of the NLP's derivatives, built once per machine.

CasADi's SX virtual machine spends about half of an Ipopt start evaluating the Hessian and
Jacobians; compiled C runs them several times faster.  ``compiled_nlp`` returns the path
of a shared library holding the NLP's functions (``nlp_f``, ``nlp_g``, ``nlp_grad_f``,
``nlp_jac_g``, ``nlp_hess_l``) for ``casadi.nlpsol(name, "ipopt", path)``.

The library is cached under ``$CALDOE_CACHE_DIR`` (default ``~/.cache/caldoe``), named by a
hash of its C source, so the compiler runs once per NLP structure and machine (about 10
s).  The code is generated in a child process, in a directory of its own: CasADi writes
into the current directory, which a threaded service must not change.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

from optim.errors import SolverError

_CHILD = r"""
import sys, casadi as ca
fn = ca.Function.deserialize(open(sys.argv[1]).read())
x = ca.SX.sym("x", fn.size1_in(0)); p = ca.SX.sym("p", fn.size1_in(1))
f, g = fn(x, p)
ca.nlpsol("caldoe_nlp", "ipopt", {"x": x, "p": p, "f": f, "g": g}).generate_dependencies(
    "caldoe_nlp.c")
"""


def cache_dir() -> Path:
    return Path(os.environ.get("CALDOE_CACHE_DIR", Path.home() / ".cache" / "caldoe"))


def compiler() -> str | None:
    """The C compiler to use (``$CC``, else cc or gcc), or None when there is none."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return name
    return None


def compiled_nlp(x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX) -> Path:
    """Path of the shared library of this NLP, compiling it on first use.

    Raises :class:`~optim.errors.SolverError` when no compiler is available or it fails.
    """
    cc = compiler()
    if cc is None:
        raise SolverError("no C compiler found (set CC) for a compiled design NLP")
    oracle = ca.Function("caldoe_oracle", [x, p], [f, g])
    with tempfile.TemporaryDirectory(prefix="caldoe-cg-") as tmp:
        Path(tmp, "oracle.casadi").write_text(oracle.serialize())
        try:
            subprocess.run(
                [sys.executable, "-c", _CHILD, "oracle.casadi"],
                cwd=tmp,
                check=True,
                capture_output=True,
                timeout=600,
            )
        except (subprocess.SubprocessError, OSError) as exc:
            raise SolverError(f"generating the NLP's C code failed: {exc}") from exc
        source = Path(tmp, "caldoe_nlp.c").read_bytes()
    digest = hashlib.sha256(source + ca.__version__.encode()).hexdigest()[:24]
    target = cache_dir() / f"nlp-{digest}.so"
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c_file = Path(tmp, "caldoe_nlp.c")
        c_file.write_bytes(source)
        so_file = Path(tmp, "nlp.so")
        try:
            subprocess.run(
                [cc, "-O2", "-fPIC", "-shared", str(c_file), "-o", str(so_file), "-lm"],
                check=True,
                capture_output=True,
                timeout=1200,
            )
        except (subprocess.SubprocessError, OSError) as exc:
            raise SolverError(f"compiling the design NLP with {cc} failed: {exc}") from exc
        os.replace(so_file, target)  # atomic: concurrent builders agree on the result
    return target
