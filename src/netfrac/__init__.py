"""netfrac: athermal quasi-static fracture of disordered elastic spring networks.

Reproduces and extends Dussi, Tauber & van der Gucht, "Athermal fracture of
elastic networks: how rigidity challenges the unavoidable size-induced
brittleness".  See README.md for the commands and ARCHITECTURE.md for the
data flow.
"""

__version__ = "0.1.0"

from .errors import ParameterError, RunFileError  # noqa: E402
from .minimize import FireOptions  # noqa: E402
from .network import Network, NetworkSpec, ThresholdSpec, build_network  # noqa: E402
from .protocol import ProtocolOptions  # noqa: E402
from .simulation import simulate  # noqa: E402
from .io import read_run, write_run  # noqa: E402

__all__ = [
    "FireOptions",
    "Network",
    "NetworkSpec",
    "ParameterError",
    "ProtocolOptions",
    "RunFileError",
    "ThresholdSpec",
    "build_network",
    "read_run",
    "simulate",
    "write_run",
]
