"""Compile a CasADi Function to C once and call it through ctypes with numpy buffers.

The SX virtual machine evaluates the MPC's rollout-with-Jacobians in about 0.1 ms, but
converting numpy arguments into CasADi matrices and back costs as much again on every
call. Generated C called with raw pointers removes both. The shared library is cached
under BRIDGEAD_CACHE (default ~/.cache/bridgead/casadi) by a hash of the generated
source, built atomically (temporary name, then rename) so parallel workers can share
it. When no C compiler is available, `compile_function` returns None and the caller
keeps the CasADi evaluation.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np


def cache_dir() -> Path:
    root = os.environ.get("BRIDGEAD_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "bridgead")
    path = Path(root) / "casadi"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _build(f: ca.Function) -> Path | None:
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        c_name = f"{f.name()}.c"
        cg = ca.CodeGenerator(c_name, {"with_header": False, "casadi_int": "long long"})
        cg.add(f)
        cg.generate(tmp + os.sep)
        source = Path(tmp, c_name).read_text()
        digest = hashlib.sha1(source.encode()).hexdigest()[:16]
        lib = cache_dir() / f"{f.name()}_{digest}.so"
        if lib.exists():
            return lib
        partial = lib.with_suffix(f".{os.getpid()}.tmp")
        proc = subprocess.run([compiler, "-O1", "-shared", "-fPIC", "-o", str(partial), str(Path(tmp, c_name))],
                              capture_output=True, text=True)
        if proc.returncode != 0 or not partial.exists():
            return None
        os.replace(partial, lib)
        return lib


def compile_function(f: ca.Function) -> Callable[..., list[np.ndarray]] | None:
    """A callable taking dense numpy inputs (shapes of f's inputs) and returning f's dense
    outputs as numpy arrays, evaluated by compiled C; None when it cannot be built."""
    try:
        lib_path = _build(f)
    except (OSError, RuntimeError):
        return None
    if lib_path is None:
        return None
    lib = ctypes.CDLL(str(lib_path))
    fn = getattr(lib, f.name())
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p),
                   ctypes.POINTER(ctypes.c_longlong), ctypes.POINTER(ctypes.c_double), ctypes.c_int]
    n_in, n_out = f.n_in(), f.n_out()
    iw = np.zeros(max(1, f.sz_iw()), dtype=np.int64)
    w = np.zeros(max(1, f.sz_w()), dtype=np.float64)
    in_shapes = [(f.size1_in(i), f.size2_in(i)) for i in range(n_in)]
    for i in range(n_in):
        if f.sparsity_in(i).nnz() != in_shapes[i][0] * in_shapes[i][1]:
            return None                              # only dense inputs are supported
    out_bufs = [np.zeros(f.sparsity_out(i).nnz()) for i in range(n_out)]
    scatter = []
    for i in range(n_out):
        sp = f.sparsity_out(i)
        rows, cols = sp.get_triplet()
        scatter.append(((f.size1_out(i), f.size2_out(i)), np.asarray(rows), np.asarray(cols)))
    arg = (ctypes.c_void_p * max(1, f.sz_arg()))()
    res = (ctypes.c_void_p * max(1, f.sz_res()))()
    for i, buf in enumerate(out_bufs):
        res[i] = buf.ctypes.data
    iw_p = iw.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong))
    w_p = w.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def call(*inputs: np.ndarray) -> list[np.ndarray]:
        keep = []
        for i, x in enumerate(inputs):
            # CasADi is column-major: a C-contiguous copy of the transpose has that layout
            col_major = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(in_shapes[i]).T)
            keep.append(col_major)
            arg[i] = col_major.ctypes.data
        if fn(arg, res, iw_p, w_p, 0) != 0:
            raise RuntimeError(f"compiled {f.name()} failed")
        outs = []
        for buf, (shape, rows, cols) in zip(out_bufs, scatter, strict=True):
            dense = np.zeros(shape)
            dense[rows, cols] = buf
            outs.append(dense)
        return outs

    call.library = str(lib_path)  # type: ignore[attr-defined]
    return call
