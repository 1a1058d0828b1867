"""Floating-point functions that give the same bits on every CPU.

An episode must be the same, bit for bit, on any machine that runs it: the same seed and actions
give the same observations, rewards and end state on an AMD CPU with AVX2 and on an Intel one with
AVX-512.  Two parts of NumPy break that:

* NumPy picks SIMD code for some ufuncs at run time by what the CPU offers.  With AVX-512
  (``X86_V4``) float64 ``sin``, ``cos``, ``tan``, ``arccos``, ``arctan2``, ``exp``, ``log``,
  ``power``, ``tanh`` and others run Intel SVML or NumPy's own AVX-512 kernels, which are
  accurate to a few ULP but round differently from the C library; with AVX2 (``X86_V3``) float64
  ``tanh`` already differs from the C library in about a quarter of its inputs
  (``benchmarks/cpu_variants.py``).
* ``np.dot``, ``@``, ``np.matmul``, ``np.linalg.norm`` of a vector and ``np.einsum`` can hand the
  work to OpenBLAS or to SIMD loops, which choose their kernel, and so the order in which they
  sum, by CPU (Haswell, SkylakeX, ...): the same dot product can end in another last bit.

What stays the same everywhere: IEEE 754 makes ``+ - * /`` and ``sqrt`` correctly rounded, so
NumPy's elementwise arithmetic gives the same bits whatever vector width it runs at, and its
``sum`` adds in a fixed pairwise order that does not depend on the SIMD width.  The functions
here are built from those alone, or call Python's ``math`` module on each element (the C
library's scalar functions, which NumPy's dispatch does not touch).  ``berry_env``'s simulation,
sensors and policies use them instead of the NumPy functions above; ``tests/test_cpu_independence.py``
checks that no other module calls those, and that fixed-seed episodes hash the same under other
SIMD levels and OpenBLAS kernels and against hashes committed in the repository.

Each function takes a float or an array of floats and returns a float or a float64 array of the
same shape.  Costs: the elementwise ``math`` calls run at about 50 ns per element, which is
nothing against a physics step for the few hundred numbers a reset or a step needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

CPU_DEPENDENT_NUMPY = (
    "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh", "arcsinh",
    "arccosh", "arctanh", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "power", "float_power",
    "cbrt", "hypot", "sinc", "dot", "vdot", "inner", "matmul", "einsum", "tensordot", "geomspace", "logspace",
)
"""The NumPy functions whose float64 results can depend on the CPU (SIMD dispatch, a BLAS kernel),
or that call such functions (``geomspace``, ``logspace``), and so that episode code does not call:
``np.linalg`` too (``tests/test_cpu_independence.py`` checks it; ``benchmarks/cpu_variants.py`` moves
them one ULP off).  ``hypot`` is listed because NumPy documents no SIMD-independent result for it."""


def _elementwise(fn: Callable[[float], float], x):
    """``fn`` (a ``math`` function) on every element of ``x``: a float for a scalar, else a float64
    array of ``x``'s shape."""
    if type(x) is float:
        return fn(x)
    a = x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        return np.fromiter(map(fn, a.tolist()), dtype=np.float64, count=a.size)
    if a.ndim == 0:
        return fn(float(a))
    return np.fromiter(map(fn, a.ravel().tolist()), dtype=np.float64, count=a.size).reshape(a.shape)


def sin(x):
    """sin(x), x in rad."""
    return _elementwise(math.sin, x)


def cos(x):
    """cos(x), x in rad."""
    return _elementwise(math.cos, x)


def arccos(x):
    """acos(x) [rad] in [0, pi]; ValueError for an element outside [-1, 1] (clip first)."""
    return _elementwise(math.acos, x)


def exp(x):
    """e ** x."""
    return _elementwise(math.exp, x)


def log(x):
    """The natural logarithm of x > 0; ValueError for an element <= 0."""
    return _elementwise(math.log, x)


def arctan2(y, x):
    """atan2(y, x) [rad] in [-pi, pi], elementwise over the broadcast of y and x."""
    if type(y) is float and type(x) is float:
        return math.atan2(y, x)
    yb, xb = np.broadcast_arrays(np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64))
    if yb.ndim == 0:
        return math.atan2(float(yb), float(xb))
    values = map(math.atan2, yb.ravel().tolist(), xb.ravel().tolist())
    return np.fromiter(values, dtype=np.float64, count=yb.size).reshape(yb.shape)


def power(x, p: float):
    """x ** p for x >= 0 and a real exponent p (the C library's ``pow`` on each element)."""
    p = float(p)
    return _elementwise(lambda v: math.pow(v, p), x)


def hypot(x, y):
    """sqrt(x² + y²), elementwise (no guard against overflow: for lengths in metres)."""
    if type(x) is float and type(y) is float:
        return math.sqrt(x * x + y * y)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return np.sqrt(x * x + y * y)


def dot(a, b, axis: int = -1):
    """The dot product of a and b along ``axis`` (by default their last), summed by NumPy's fixed
    pairwise order: a float for two vectors, else an array without that axis."""
    prod = np.multiply(a, b, dtype=np.float64)
    if prod.ndim == 1:
        return float(np.add.reduce(prod))
    return np.add.reduce(prod, axis=axis)


def norm(v, axis: int = -1):
    """The Euclidean length of v along ``axis`` (by default its last): a float for a vector, else
    an array without that axis."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        return math.sqrt(float(np.add.reduce(v * v)))
    return np.sqrt(np.add.reduce(v * v, axis=axis))


def cross(a, b) -> np.ndarray:
    """The cross product a x b of two 3-vectors, as a float64 array: ``np.cross``'s three
    products and differences, in its order (the same bits), on Python floats, without NumPy's
    per-call cost for one pair of vectors (about 25 us against 2 us)."""
    a0, a1, a2 = (float(x) for x in a)
    b0, b1, b2 = (float(x) for x in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def geomspace(start: float, stop: float, num: int) -> np.ndarray:
    """``num`` points from ``start`` to ``stop`` (both > 0, both included exactly) spaced evenly in
    log scale, as ``np.geomspace``."""
    lo, hi = math.log(start), math.log(stop)
    out = exp(np.linspace(lo, hi, num))
    out[0], out[-1] = start, stop
    return out
