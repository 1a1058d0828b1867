"""Unit conversions used only at the edges (the paper reports mm and degrees).

Everything inside berry_env is SI: metres, seconds, radians, kilograms, newtons.
These helpers exist so that a value quoted from the paper is written the way the
paper writes it (``mm(40)``, ``deg(28.3)``) and converted once, where it is defined.
"""

from __future__ import annotations

import numpy as np

MM_PER_M = 1000.0


def mm(value):
    """Millimetres -> metres (works on scalars and numpy arrays)."""
    return np.asarray(value, dtype=float) / MM_PER_M if np.ndim(value) else float(value) / MM_PER_M


def to_mm(value):
    """Metres -> millimetres (works on scalars and numpy arrays)."""
    return np.asarray(value, dtype=float) * MM_PER_M if np.ndim(value) else float(value) * MM_PER_M


def deg(value):
    """Degrees -> radians (works on scalars and numpy arrays)."""
    return np.radians(value) if np.ndim(value) else float(np.radians(value))


def to_deg(value):
    """Radians -> degrees (works on scalars and numpy arrays)."""
    return np.degrees(value) if np.ndim(value) else float(np.degrees(value))
