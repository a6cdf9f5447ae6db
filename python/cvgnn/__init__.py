"""cvgnn: complex-valued, basis-invariant graph neural networks and the planar swarm, from Python.

The compiled extension (cvgnn._cvgnn) holds the library: Variable (autodiff), Graph (with edge
attributes), RotationOrders, radius_graph, GraphBatch, the models (InvariantGNN / BaselineGNN in
float32, InvariantGNN64 / BaselineGNN64 in float64; every model is a GraphModel), the equivariant
toolkit's layers (EquivariantLinear, ComplexGCNConv, ComplexGATConv, NormGate, ...) and
Sequential models built from them, ModelSpec and model files of any registered architecture,
optimizers, the swarm, the nominal controllers, observations, DAgger training, evaluation and
the sweep. Pure-Python parts: cvgnn.SwarmEnv (a Gymnasium-shaped environment),
cvgnn.SwarmParallelEnv (the same swarm in PettingZoo's ParallelEnv shape, one agent per robot),
cvgnn.assert_equivariant / assert_invariant (backed by the library's check), and cvgnn.torch
(PyTorch interop, imported on demand).

Errors raised by the library are cvgnn.Error, a subclass of ValueError; the bindings' own
argument checks raise TypeError (wrong dtype or type) or ValueError (wrong shape, non-contiguous
array). See docs/python.md.
"""

from ._cvgnn import *  # noqa: F401,F403  (the extension's public names)
from ._cvgnn import Error  # noqa: F401
from .env import Box, EdgeSpace, SwarmEnv, SwarmParallelEnv  # noqa: F401
from .invariance import assert_equivariant, assert_invariant, invariance_error  # noqa: F401

__version__ = "0.1.0"
