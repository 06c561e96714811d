"""Array types for annotations: numpy arrays named by the dtype the code stores in them.

Shapes are not part of the type; docstrings name them (``(N, 3) float64``). ``IntArray`` also
types index arrays (``np.flatnonzero``, ``np.argsort`` return ``intp``, int64 on the platforms
the project supports).
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
Float32Array: TypeAlias = npt.NDArray[np.float32]
IntArray: TypeAlias = npt.NDArray[np.int64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
