"""The one place where Numba options are set.

Every compiled kernel in netfrac is decorated with :func:`kernel`, so the
compilation options are uniform and can be changed in one place:

- ``cache=True``: compiled machine code is stored next to the sources, so the
  test suite and the CLI pay the compilation once per install.
- ``fastmath=False``: re-association of floating-point sums can change which
  bond has the largest strain/threshold ratio, and that argmax decides the
  whole avalanche; results must be bit-reproducible.
- ``nogil=True``: kernels can run in threads of a campaign executor.
- ``error_model="numpy"``: a division by zero gives inf/nan instead of a
  Python exception inside a hot loop (the kernels guard the cases that matter).
"""

from __future__ import annotations

import numba

_OPTIONS = dict(cache=True, fastmath=False, nogil=True, error_model="numpy")


def kernel(fn=None, **extra):
    """Decorate ``fn`` as a netfrac compiled kernel (``numba.njit`` with the
    project-wide options)."""
    opts = dict(_OPTIONS, **extra)
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)
