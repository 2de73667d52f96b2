"""The physical network: box, nodes, bonds, rest lengths and thresholds."""

from .network import BOUNDARIES, Adjacency, Network, bond_vectors_at_rest, canonical_bond_order
from .spec import NetworkSpec, ThresholdSpec, build_network

__all__ = [
    "Adjacency", "BOUNDARIES", "Network", "NetworkSpec", "ThresholdSpec", "build_network", "bond_vectors_at_rest", "canonical_bond_order"]
