"""Evaluate a CasADi pair function over every (observation, candidate) pair in one call.

The controllers of :mod:`groundstation.learning.controller` are CasADi functions
``f(s[3], a[3], g[3], p[P]) -> scalar`` (the 3-D ones of :mod:`groundstation.learning.controller3d` take
4-vectors; the dimensions are read from the function). For action comparison they must be
evaluated for all N x G pairs. Two back ends, same numbers:

* ``compiled``: CasADi generates C for ``f``; a few lines of C loop over the
  pairs (OpenMP over observations) and the library is built once with the
  system C compiler and cached under ``$BNIRL_GCS_CACHE`` (default
  ``~/.cache/bnirl-gcs``), keyed by a hash of the source. Inputs and outputs are
  passed as numpy buffers, so nothing is copied through CasADi's DM.
* ``vm``: CasADi's virtual machine on a nested ``map`` (observations x
  candidates), for machines without a C compiler. About 10x slower.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

_DRIVER = r"""
#include <stddef.h>
#ifdef _OPENMP
#include <omp.h>
#endif
void bnirl_pairs(long long n_obs, long long n_cand, const double* s, const double* a,
                 const double* g, const double* p, double* out) {
#pragma omp parallel
  {
    casadi_int iw[%(sz_iw)d + 1];
    casadi_real w[%(sz_w)d + 1];
    const casadi_real* arg[%(sz_arg)d + 1];
    casadi_real* res[%(sz_res)d + 1];
    long long i, k;
#pragma omp for schedule(static)
    for (i = 0; i < n_obs; ++i) {
      for (k = 0; k < n_cand; ++k) {
        arg[0] = s + %(ns)d * i;
        arg[1] = a + %(na)d * i;
        arg[2] = g + %(ng)d * k;
        arg[3] = p;
        res[0] = out + i * n_cand + k;
        %(name)s(arg, res, iw, w, 0);
      }
    }
  }
}
"""


def cache_dir() -> Path:
    """Directory where compiled controller libraries are kept."""
    env = os.environ.get("BNIRL_GCS_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bnirl-gcs"


def _c_compiler() -> str | None:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    return cc


class PairEvaluator:
    """All-pairs evaluation of ``f(s, a, g, p)`` with the fastest available back end."""

    def __init__(self, fn: ca.Function, backend: str = "auto") -> None:
        if backend not in ("auto", "compiled", "vm"):
            raise ValueError(f"unknown backend {backend!r}")
        self.fn = fn
        self.dims = (fn.nnz_in(0), fn.nnz_in(1), fn.nnz_in(2))
        """Lengths of ``s``, ``a`` and ``g`` (3, 3, 3 for the planar controllers)."""
        self._lib_fn = None
        self.backend = "vm"
        if backend in ("auto", "compiled"):
            try:
                self._lib_fn = self._load_compiled()
                self.backend = "compiled"
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                if backend == "compiled":
                    raise
                log.info("compiled back end unavailable (%s); using the CasADi VM", exc)

    def _source(self) -> str:
        cg = ca.CodeGenerator(f"{self.fn.name()}_gen", {"with_header": False, "casadi_int": "long long int"})
        cg.add(self.fn)
        driver = _DRIVER % {
            "sz_iw": self.fn.sz_iw(),
            "sz_w": self.fn.sz_w(),
            "sz_arg": self.fn.sz_arg(),
            "sz_res": self.fn.sz_res(),
            "name": self.fn.name(),
            "ns": self.dims[0],
            "na": self.dims[1],
            "ng": self.dims[2],
        }
        return cg.dump() + driver

    def _load_compiled(self):
        cc = _c_compiler()
        if cc is None:
            raise RuntimeError("no C compiler found (set CC)")
        source = self._source()
        digest = hashlib.sha256((source + cc).encode()).hexdigest()[:16]
        directory = cache_dir()
        lib_path = directory / f"{self.fn.name()}_{digest}.so"
        if not lib_path.exists():
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=directory) as tmp:
                src = Path(tmp) / "pairs.c"
                src.write_text(source)
                out = Path(tmp) / "pairs.so"
                cmd = [cc, "-O3", "-shared", "-fPIC", "-fopenmp", str(src), "-o", str(out), "-lm"]
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
                if proc.returncode != 0:
                    # retry without OpenMP (e.g. clang without libomp)
                    cmd.remove("-fopenmp")
                    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
                if proc.returncode != 0:
                    raise RuntimeError(f"C compilation failed: {proc.stderr.strip()[:200]}")
                os.replace(out, lib_path)
        lib = ctypes.CDLL(str(lib_path))
        fn = lib.bnirl_pairs
        dptr = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        fn.argtypes = [ctypes.c_longlong, ctypes.c_longlong, dptr, dptr, dptr, dptr, dptr]
        fn.restype = None
        return fn

    def __call__(self, s: np.ndarray, a: np.ndarray, g: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``out[i, k] = f(s[i], a[i], g[k], p)`` for ``s: (N, ns)``, ``a: (N, na)``, ``g: (G, ng)``."""
        s = np.ascontiguousarray(s, dtype=np.float64)
        a = np.ascontiguousarray(a, dtype=np.float64)
        g = np.ascontiguousarray(g, dtype=np.float64)
        p = np.ascontiguousarray(p, dtype=np.float64).ravel()
        n, m = s.shape[0], g.shape[0]
        ns, na, ng = self.dims
        if s.shape != (n, ns) or a.shape != (n, na) or g.shape != (m, ng):
            raise ValueError(f"expected s (N,{ns}), a (N,{na}) and g (G,{ng}); got {s.shape}, {a.shape}, {g.shape}")
        if self._lib_fn is not None:
            out = np.empty((n, m), dtype=np.float64)
            if n and m:
                self._lib_fn(n, m, s, a, g, p, out)
            return out
        return self._vm(s, a, g, p)

    def _vm(self, s: np.ndarray, a: np.ndarray, g: np.ndarray, p: np.ndarray) -> np.ndarray:
        n, m = s.shape[0], g.shape[0]
        over_g = self.fn.map("over_g", "serial", m, [0, 1, 3], [])
        over_all = over_g.map("over_all", "serial", n, [2, 3], [])
        out = over_all(s.T, a.T, g.T, p)
        return np.asarray(out).reshape(n, m)
