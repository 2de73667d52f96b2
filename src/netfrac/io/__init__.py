"""File formats: run files and checkpoints (HDF5), LAMMPS data, GSD.

The only package that imports h5py and gsd; Parquet tables are written and
read with pyarrow by the campaign and analysis layers."""

from .checkpoint import checkpoint_path, read_checkpoint, write_checkpoint
from .gsd import read_gsd, write_gsd
from .lammps import read_lammps_data, write_lammps_data
from .._files import atomic_path
from .runfile import FORMAT_VERSION, read_run, write_run

__all__ = [
    "checkpoint_path",
    "read_checkpoint",
    "write_checkpoint","FORMAT_VERSION", "atomic_path", "read_lammps_data", "read_run", "write_lammps_data", "write_run",
    "read_gsd", "write_gsd"]
