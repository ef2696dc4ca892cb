"""The numba boundary: how arrays are handed to photofit's numba kernels.

numba compiles a kernel once per signature, and a read-only array (a
:class:`photofit.raster.Fragments` view, ``np.broadcast_to``'s result, a file reader's array)
is a numba type of its own, as is a non-contiguous one: a kernel given both kinds is compiled,
and loaded from the cache, twice. Every Python wrapper of a kernel passes the arrays the kernel
reads through :func:`readonly`, so each kernel has one signature per dtype.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["readonly"]


def readonly(array: ArrayLike) -> np.ndarray:
    """``array`` as a read-only, C-contiguous view: no copy unless it is not contiguous (the
    caller's array keeps its own flags).

    Examples
    --------
    >>> a = np.arange(3.0)
    >>> view = readonly(a)
    >>> view.flags.writeable, a.flags.writeable, np.shares_memory(view, a)
    (False, True, True)
    """
    view = np.ascontiguousarray(array).view()
    view.flags.writeable = False
    return view
