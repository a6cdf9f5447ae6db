"""cvgnn: complex-valued, basis-invariant graph neural networks and the planar swarm, from Python.

The compiled extension (cvgnn._cvgnn) holds the library: Variable (autodiff), Graph, radius_graph,
GraphBatch, the models (InvariantGNN / BaselineGNN in float32, InvariantGNN64 / BaselineGNN64 in
float64), model files, optimizers, the swarm, the nominal controllers, observations, DAgger
training, evaluation and the sweep. Pure-Python parts: cvgnn.SwarmEnv (a Gymnasium-shaped
environment), cvgnn.assert_invariant, and cvgnn.torch (PyTorch interop, imported on demand).

Errors raised by the library are cvgnn.Error, a subclass of ValueError; the bindings' own
argument checks raise TypeError (wrong dtype or type) or ValueError (wrong shape, non-contiguous
array). See docs/python.md.
"""

from ._cvgnn import *  # noqa: F401,F403  (the extension's public names)
from ._cvgnn import Error  # noqa: F401
from .env import Box, EdgeSpace, SwarmEnv  # noqa: F401
from .invariance import assert_invariant, invariance_error  # noqa: F401

__version__ = "0.1.0"
