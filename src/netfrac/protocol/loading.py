"""Loading: how the box and the nodes follow an imposed strain (SPEC §3).

A strain change rescales the box and maps every node affinely,
x -> H(eps_new) H(eps_old)^-1 x; the relaxation then removes the
non-affine part.  Strain is engineering strain eps = (L_y - L_y0) / L_y0.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

LOADINGS = ("uniaxial",)


class Loading:
    """Uniaxial extension along y of a periodic box with L_x fixed (the paper's
    default): H(eps) = H_0 diag(1, 1 + eps[, 1])."""

    name = "uniaxial"
    #: Axis along which the stress is measured and spanning is checked.
    axis = 1

    def __init__(self, box0: np.ndarray):
        self.box0 = np.array(box0, dtype=np.float64)

    def box(self, strain: float) -> np.ndarray:
        scale = np.ones(self.box0.shape[0])
        scale[self.axis] = 1.0 + strain
        return np.ascontiguousarray(self.box0 * scale[None, :])

    def apply(self, positions: np.ndarray, box: np.ndarray, strain: float) -> np.ndarray:
        """Move to ``strain``: rescale ``box`` in place and map ``positions`` affinely."""
        new = self.box(strain)
        m = new @ np.linalg.inv(box)
        positions[...] = positions @ m.T
        box[...] = new
        return box


def make_loading(name: str, box0: np.ndarray) -> Loading:
    if name != "uniaxial":
        raise ParameterError("loading", f"unknown loading {name!r}; known: {LOADINGS}")
    return Loading(box0)
