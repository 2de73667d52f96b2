"""netfrac: athermal quasi-static fracture of disordered elastic spring networks.

Reproduces and extends Dussi, Tauber & van der Gucht, "Athermal fracture of
elastic networks: how rigidity challenges the unavoidable size-induced
brittleness".  See README.md for the commands, docs/model.md for the model and
ARCHITECTURE.md for the data flow.

The names below are imported on first use (PEP 562), so that ``import
netfrac`` and ``netfrac --help`` do not load Numba, h5py or SciPy.
"""

from ._version import __version__

_EXPORTS = {
    "FireOptions": "netfrac.minimize",
    "Network": "netfrac.network",
    "NetworkSpec": "netfrac.network",
    "ParameterError": "netfrac.errors",
    "ProtocolOptions": "netfrac.protocol",
    "RunFileError": "netfrac.errors",
    "ThresholdSpec": "netfrac.network",
    "build_network": "netfrac.network",
    "read_run": "netfrac.io",
    "simulate": "netfrac.simulation",
    "write_run": "netfrac.io",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'netfrac' has no attribute {name!r}")


def __dir__():
    return __all__
