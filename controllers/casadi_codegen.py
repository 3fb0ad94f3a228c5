"""Compile a CasADi Function to C in the background and call it through ctypes.

The SX virtual machine evaluates the MPC's rollout-with-Jacobians in about 0.1 ms, but
converting numpy arguments into CasADi matrices and back costs as much again on every
call. Generated C called with raw numpy pointers removes both.

`FastFunction(f)` evaluates with CasADi until the compiled library is ready: the C
compiler runs as a background process (a cold build takes seconds to tens of seconds on
a loaded machine), and the library is cached under BRIDGEAD_CACHE (default
~/.cache/bridgead/casadi) by a hash of the generated source, renamed into place
atomically so parallel workers share it. Both paths give bitwise identical results
(same operations in the same order, no floating-point contraction), so a run does not
depend on when the switch happened. Without a C compiler it stays on CasADi.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

CFLAGS = ["-O1", "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC"]


def cache_dir() -> Path:
    root = os.environ.get("BRIDGEAD_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "bridgead")
    path = Path(root) / "casadi"
    path.mkdir(parents=True, exist_ok=True)
    return path


class FastFunction:
    """f(*dense numpy inputs) -> list of dense numpy outputs; compiled C once available."""

    def __init__(self, f: ca.Function, compile_c: bool = True) -> None:
        self.f = f
        self.n_in, self.n_out = f.n_in(), f.n_out()
        self._in_shapes = [(f.size1_in(i), f.size2_in(i)) for i in range(self.n_in)]
        self._out_shapes = [(f.size1_out(i), f.size2_out(i)) for i in range(self.n_out)]
        self._fn = None
        self._proc: subprocess.Popen | None = None
        self.library: Path | None = None
        dense_in = all(f.sparsity_in(i).nnz() == s[0] * s[1] for i, s in enumerate(self._in_shapes))
        if compile_c and dense_in:
            try:
                self._start_build()
            except (OSError, RuntimeError):
                self._proc = None

    # -- build ----------------------------------------------------------------------
    def _start_build(self) -> None:
        compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
        if compiler is None:
            return
        folder = cache_dir()
        name = self.f.name()
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_int": "long long"})
        cg.add(self.f)
        source = cg.dump()
        digest = hashlib.sha1(source.encode()).hexdigest()[:16]
        self.library = folder / f"{name}_{digest}.so"
        if self.library.exists():
            self._load()
            return
        src = folder / f"{name}_{digest}.{os.getpid()}.c"
        src.write_text(source)
        self._partial = folder / f"{name}_{digest}.{os.getpid()}.tmp"
        self._src = src
        self._proc = subprocess.Popen([compiler, *CFLAGS, "-o", str(self._partial), str(src)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def _poll(self) -> None:
        proc = self._proc
        if proc is None or proc.poll() is None:
            return
        self._proc = None
        ok = proc.returncode == 0 and self._partial.exists()
        if ok:
            os.replace(self._partial, self.library)
        self._src.unlink(missing_ok=True)
        if ok or self.library.exists():
            self._load()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the compiled library is in use (or the build failed); True if compiled."""
        if self._proc is not None:
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                return False
            self._poll()
        return self._fn is not None

    @property
    def compiled(self) -> bool:
        return self._fn is not None

    def _load(self) -> None:
        f = self.f
        lib = ctypes.CDLL(str(self.library))
        fn = getattr(lib, f.name())
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p),
                       ctypes.POINTER(ctypes.c_longlong), ctypes.POINTER(ctypes.c_double), ctypes.c_int]
        self._iw = np.zeros(max(1, f.sz_iw()), dtype=np.int64)
        self._w = np.zeros(max(1, f.sz_w()), dtype=np.float64)
        self._out_bufs = [np.zeros(f.sparsity_out(i).nnz()) for i in range(self.n_out)]
        self._scatter = []
        for i in range(self.n_out):
            rows, cols = f.sparsity_out(i).get_triplet()
            # flat positions in a C-ordered dense output
            self._scatter.append(np.asarray(rows, dtype=np.int64) * self._out_shapes[i][1]
                                 + np.asarray(cols, dtype=np.int64))
        # column-major input buffers, filled in place on every call (so their addresses,
        # looked up once here, stay valid: reading .ctypes.data costs microseconds a call)
        self._in_bufs = [np.zeros((s[1], s[0])) for s in self._in_shapes]
        self._arg = (ctypes.c_void_p * max(1, f.sz_arg()))()
        for i, buf in enumerate(self._in_bufs):
            self._arg[i] = buf.ctypes.data
        self._res = (ctypes.c_void_p * max(1, f.sz_res()))()
        for i, buf in enumerate(self._out_bufs):
            self._res[i] = buf.ctypes.data
        self._iw_p = self._iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong))
        self._w_p = self._w.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._fn = fn

    # -- call -----------------------------------------------------------------------
    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        if self._proc is not None:
            self._poll()
        if self._fn is None:
            out = self.f(*inputs)
            out = [out] if self.n_out == 1 else list(out)
            return [o.full() for o in out]
        for i, x in enumerate(inputs):
            # CasADi is column-major: the transpose of a C-ordered buffer has that layout
            self._in_bufs[i][...] = np.asarray(x, dtype=np.float64).reshape(self._in_shapes[i]).T
        if self._fn(self._arg, self._res, self._iw_p, self._w_p, 0) != 0:
            raise RuntimeError(f"compiled {self.f.name()} failed")
        outs = []
        for buf, shape, flat in zip(self._out_bufs, self._out_shapes, self._scatter, strict=True):
            dense = np.zeros(shape)
            dense.ravel()[flat] = buf
            outs.append(dense)
        return outs
