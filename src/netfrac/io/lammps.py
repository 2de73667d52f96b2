"""LAMMPS data files (atom_style bond): export a network state, import a network.

Export writes the nodes as atoms (id = node + 1, molecule 1, type 1) wrapped
into the box, and the chosen bonds (id = position in the list + 1, type 1),
so LAMMPS ``read_data`` takes the file as it is (``atom_style bond``,
``bond_style harmonic``; 2D boxes get a thin z range around 0).

Import reads such a file back: positions from the Atoms section, bonds from
the Bonds section put in canonical order (i < j, sorted; a file this module
wrote is already in it, so its bonds keep their order and ids; otherwise
``metadata["file_bond_index"]`` maps each bond to its line in the file), the box from the header (orthogonal, or
triclinic with xy/xz/yz), periodic images of bonds by the minimum-image
convention, and rest lengths equal to the bond lengths as read (so the
network is at rest).  A file is two-dimensional when all z coordinates are
equal.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import ParameterError
from ..network import Network
from ..network.network import bond_vectors_at_rest, canonical_bond_order

_ATOM_COLUMNS = {  # atom style -> (index of x, number of leading columns)
    "bond": 3,
    "molecular": 3,
    "angle": 3,
    "atomic": 2,
    "full": 4,
}


def write_lammps_data(path, *, box, positions, bonds, title: str = "netfrac network") -> Path:
    """Write positions and bonds as a LAMMPS data file (atomically)."""
    path = Path(path)
    box = np.asarray(box, dtype=np.float64)
    d = box.shape[0]
    pos = np.asarray(positions, dtype=np.float64)
    # wrap into the box; a node already inside keeps its coordinates bit for bit
    image = np.floor(pos @ np.linalg.inv(box).T).astype(np.int64)
    wrapped = pos - image @ box.T
    if d == 2:
        wrapped = np.column_stack([wrapped, np.zeros(len(wrapped))])
        image = np.column_stack([image, np.zeros(len(image), dtype=np.int64)])
        lz, xz, yz = 1.0, 0.0, 0.0
    else:
        lz, xz, yz = box[2, 2], box[0, 2], box[1, 2]
    xy = box[0, 1]
    g = lambda v: f"{float(v):.17g}"  # noqa: E731  (round-trips exactly)
    lines = [
        f"{title}",
        "",
        f"{len(pos)} atoms",
        f"{len(bonds)} bonds",
        "1 atom types",
        "1 bond types",
        "",
        f"0 {g(box[0, 0])} xlo xhi",
        f"0 {g(box[1, 1])} ylo yhi",
        (f"{g(-0.5 * lz)} {g(0.5 * lz)} zlo zhi" if d == 2 else f"0 {g(lz)} zlo zhi"),
    ]
    if xy != 0 or xz != 0 or yz != 0:
        lines.append(f"{g(xy)} {g(xz)} {g(yz)} xy xz yz")
    lines += ["", "Masses", "", "1 1.0", "", "Atoms # bond", ""]
    for k, (x, im) in enumerate(zip(wrapped, image)):
        lines.append(f"{k + 1} 1 1 {g(x[0])} {g(x[1])} {g(x[2])} {im[0]} {im[1]} {im[2]}")
    lines += ["", "Bonds", ""]
    for k, (i, j) in enumerate(np.asarray(bonds)):
        lines.append(f"{k + 1} 1 {int(i) + 1} {int(j) + 1}")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path


def _bad(path, msg):
    return ParameterError("network", f"{path}: {msg}")


def read_lammps_data(path, threshold=None) -> Network:
    """Read a network from a LAMMPS data file.

    ``threshold`` gives the rupture thresholds: an array (one per bond, in
    canonical order) or a function of the bond count returning one (e.g.
    ``lambda n: draw_thresholds(spec, n, seed)``).  ``None`` reads the
    geometry only: every threshold is then 1 (a bond breaks at twice its
    rest length), a placeholder to replace before simulating.
    Raises :class:`~netfrac.errors.ParameterError` naming ``network`` for a
    missing or malformed file.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise _bad(path, f"cannot read the file ({exc.__class__.__name__})") from None
    lines = text.splitlines()
    counts, bounds, tilt = {}, {}, (0.0, 0.0, 0.0)
    sections: dict[str, list[str]] = {}
    style = "bond"
    k = 1
    try:
        while k < len(lines):
            raw = lines[k]
            line = raw.split("#")[0].strip()
            k += 1
            if not line:
                continue
            words = line.split()
            if words[-1] in ("atoms", "bonds") and len(words) == 2:
                counts[words[-1]] = int(words[0])
            elif len(words) == 4 and words[2].endswith("lo") and words[3].endswith("hi"):
                bounds[words[2][0]] = (float(words[0]), float(words[1]))
            elif words[-3:] == ["xy", "xz", "yz"]:
                tilt = tuple(float(w) for w in words[:3])
            elif words[0][0].isalpha():
                name = words[0]
                if name == "Atoms" and "#" in raw:
                    style = raw.split("#")[1].strip() or "bond"
                body = []
                while k < len(lines) and not lines[k].strip():
                    k += 1
                while k < len(lines) and lines[k].strip() and not lines[k].strip()[0].isalpha():
                    body.append(lines[k].split("#")[0])
                    k += 1
                sections[name] = body
    except (ValueError, IndexError):
        raise _bad(path, f"malformed line {k}") from None

    for need in ("atoms", "bonds"):
        if need not in counts:
            raise _bad(path, f"no '{need}' count in the header")
    for axis in "xy":
        if axis not in bounds:
            raise _bad(path, f"no {axis}lo {axis}hi in the header")
    if style not in _ATOM_COLUMNS:
        raise _bad(path, f"unsupported atom style {style!r}")
    if "Atoms" not in sections or "Bonds" not in sections:
        raise _bad(path, "needs both an Atoms and a Bonds section")
    try:
        atoms = np.array([[float(w) for w in ln.split()] for ln in sections["Atoms"]])
        bond_rows = np.array([[int(w) for w in ln.split()[:4]] for ln in sections["Bonds"]], dtype=np.int64)
    except ValueError:
        raise _bad(path, "non-numeric entry in the Atoms or Bonds section") from None
    if atoms.shape[0] != counts["atoms"] or bond_rows.shape[0] != counts["bonds"]:
        raise _bad(path, "section lengths do not match the header counts")
    if bond_rows.ndim != 2 or bond_rows.shape[1] != 4:
        raise _bad(path, "Bonds lines need: id type atom1 atom2")
    c = _ATOM_COLUMNS[style]
    ids = atoms[:, 0].astype(np.int64)
    order = np.argsort(ids)
    xyz = atoms[order, c : c + 3]
    ids = ids[order]
    if np.any(np.diff(ids) == 0):
        raise _bad(path, "duplicate atom ids")
    index_of = {int(a): n for n, a in enumerate(ids)}
    try:
        bi = np.array([index_of[int(a)] for a in bond_rows[:, 2]], dtype=np.int32)
        bj = np.array([index_of[int(a)] for a in bond_rows[:, 3]], dtype=np.int32)
    except KeyError as exc:
        raise _bad(path, f"bond refers to a missing atom {exc}") from None

    three = "z" in bounds and not np.all(xyz[:, 2] == xyz[0, 2])
    d = 3 if three else 2
    lo = np.array([bounds[a][0] for a in "xyz"[:d]])
    lengths = np.array([bounds[a][1] - bounds[a][0] for a in "xyz"[:d]])
    if np.any(lengths <= 0):
        raise _bad(path, "box lengths must be positive")
    box = np.diag(lengths)
    box[0, 1] = tilt[0]
    if d == 3:
        box[0, 2], box[1, 2] = tilt[1], tilt[2]
    positions = np.ascontiguousarray(xyz[:, :d] - lo)
    bonds = np.ascontiguousarray(np.stack([bi, bj], axis=1))
    # minimum image in fractional coordinates
    inv = np.linalg.inv(box)
    frac = (positions[bj] - positions[bi]) @ inv.T
    if np.any(np.isclose(np.abs(frac - np.round(frac)), 0.5, rtol=0, atol=1e-9)):
        raise _bad(path, "a bond spans half the box: its periodic image is ambiguous")
    shifts = -np.round(frac).astype(np.int64)
    if np.any(np.abs(shifts) > 1):
        raise _bad(path, "bond longer than the box")
    try:
        order, bonds, shifts = canonical_bond_order(bonds, shifts)
    except ValueError as exc:
        raise _bad(path, str(exc)) from None
    rest = np.linalg.norm(bond_vectors_at_rest(box, positions, bonds, shifts), axis=1)
    if np.any(rest <= 0):
        raise _bad(path, "a bond has zero length")
    if threshold is None:
        thr = np.ones(len(bonds))
    else:
        thr = np.ascontiguousarray(threshold(len(bonds)) if callable(threshold) else threshold, dtype=np.float64)
    return Network(
        box=np.ascontiguousarray(box),
        positions=positions,
        bonds=bonds,
        shifts=shifts,
        rest_length=np.ascontiguousarray(rest),
        threshold=thr,
        lattice="custom",
        size=0,
        z_max=0,
        n_lattice_bonds=len(bonds),
        metadata={"file_bond_index": order},
    )
