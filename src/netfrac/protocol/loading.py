"""Loading and boundaries: how the box and the nodes follow an imposed strain
(docs/model.md §3), which stress component is measured, and what "failed" means.

A strain change rescales the box and maps every node affinely,
x -> H(eps_new) H(eps_old)^-1 x; the relaxation then removes the non-affine
part.  Uniaxial strain is engineering strain eps = (L_y - L_y0) / L_y0 along
y; shear strain is gamma = (box tilt xy) / L_y0.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mechanics.springs import LOAD_AXIS, stress_tensor
from ..network import BOUNDARIES
from .connectivity import connects, spans

LOADINGS = ("uniaxial", "shear")
# LOAD_AXIS (y): the axis of uniaxial loading and the gradient axis of simple shear.


class Loading:
    """Uniaxial extension along y with the other box lengths fixed (the
    paper's default).  H(eps) = H_0 diag(1, 1 + eps[, 1]).

    Attributes
    ----------
    stress_component : (a, b) of the paper's stress tensor reported as sigma.
    frozen_dofs : flat indices (node * d + axis) of coordinates the
        minimizer must not move (wall rows under ``affine-walls``).
    """

    name = "uniaxial"
    stress_component = (LOAD_AXIS, LOAD_AXIS)

    def __init__(self, network):
        self.network = network
        self.box0 = np.array(network.box, dtype=np.float64)
        self.dim = self.box0.shape[0]
        if network.boundary == "affine-walls":
            bottom, top = network.walls
            walls = np.concatenate([bottom, top])
            self.frozen_dofs = np.ascontiguousarray(walls * self.dim + LOAD_AXIS, dtype=np.int64)
        else:
            self.frozen_dofs = np.zeros(0, dtype=np.int64)

    def box(self, strain: float) -> np.ndarray:
        scale = np.ones(self.dim)
        scale[LOAD_AXIS] = 1.0 + strain
        return np.ascontiguousarray(self.box0 * scale[None, :])

    def apply(self, positions: np.ndarray, box: np.ndarray, strain: float) -> None:
        """Move to ``strain``: set ``box`` in place and map ``positions`` affinely."""
        new = self.box(strain)
        m = new @ np.linalg.inv(box)
        positions[...] = positions @ m.T
        box[...] = new

    def stress_tensor(self, positions: np.ndarray, box: np.ndarray, intact: np.ndarray) -> np.ndarray:
        """The stress tensor the protocol reports (the paper's convention,
        :func:`netfrac.mechanics.springs.stress_tensor`), normalized by the
        volume of the material that carries the load.

        Periodic boundaries: the box volume V.  ``affine-walls``: no bond
        crosses y, so the material fills only the slab between the walls,
        of volume V h / L_y with h the current wall separation; with that
        volume the yy virial equals the summed wall reaction force per unit
        wall area (divided by d in the paper's convention), whereas the box
        volume would report it low by h / L_y = (L - 1) / L.
        """
        return self.carried(stress_tensor(positions, box, self.network, intact), positions, box)

    def carried(self, sigma: np.ndarray, positions: np.ndarray, box: np.ndarray) -> np.ndarray:
        """``sigma`` (box-volume normalized, as :func:`netfrac.mechanics.stress_tensor`
        returns it) renormalized to the volume :meth:`stress_tensor` uses."""
        if self.network.boundary == "affine-walls":
            bottom, top = self.network.walls
            h = float(positions[top[0], LOAD_AXIS] - positions[bottom[0], LOAD_AXIS])
            sigma = sigma * (float(box[LOAD_AXIS, LOAD_AXIS]) / h)
        return sigma

    def spans(self, intact: np.ndarray) -> bool:
        """The failure criterion (docs/model.md §5, step 5): True while the network still
        holds together across the loading direction.  Periodic y: some
        cluster of intact bonds wraps y.  ``affine-walls``: some cluster
        connects the bottom wall to the top wall."""
        if self.network.boundary == "affine-walls":
            bottom, top = self.network.walls
            return connects(self.network, intact, bottom, top)
        return spans(self.network, intact, LOAD_AXIS)


class ConstantAreaUniaxial(Loading):
    """Uniaxial extension along y at constant area (2D) or volume (3D):
    L_y = L_y0 (1 + eps), each transverse length L0 (1 + eps)^(-1/(d-1))."""

    name = "uniaxial"

    def box(self, strain: float) -> np.ndarray:
        scale = np.full(self.dim, (1.0 + strain) ** (-1.0 / (self.dim - 1)))
        scale[LOAD_AXIS] = 1.0 + strain
        return np.ascontiguousarray(self.box0 * scale[None, :])


class SimpleShear(Loading):
    """Simple shear of the periodic box: x -> x + gamma y, i.e. the box tilt
    H_xy = gamma L_y0 (box lengths fixed).  sigma is the xy component; the
    network has failed when no cluster wraps y (nothing carries the shear
    force across the gradient direction)."""

    name = "shear"
    stress_component = (0, LOAD_AXIS)

    def box(self, strain: float) -> np.ndarray:
        h = self.box0.copy()
        h[0, LOAD_AXIS] = self.box0[0, LOAD_AXIS] + strain * self.box0[LOAD_AXIS, LOAD_AXIS]
        return np.ascontiguousarray(h)


def make_loading(name: str, network) -> Loading:
    """The loading for mode ``name`` on ``network`` (its boundary decides the variant)."""
    if name not in LOADINGS:
        raise ParameterError("loading", f"unknown loading {name!r}; known: {', '.join(LOADINGS)}")
    boundary = network.boundary
    if boundary not in BOUNDARIES:
        raise ParameterError("boundary", f"unknown boundary {boundary!r}; known: {', '.join(BOUNDARIES)}")
    if name == "shear":
        if boundary != "periodic":
            raise ParameterError("loading", f"shear needs the periodic boundary (got {boundary!r})")
        return SimpleShear(network)
    if boundary == "constant-area":
        return ConstantAreaUniaxial(network)
    return Loading(network)
