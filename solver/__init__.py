"""havsim solver: the hybrid finite-element hand-arm model (MODEL.md).

Pure numerics: imports nothing of the web service or the queue. The one way through is
``solver.pipeline.run(request) -> SimulationResult``.
"""

MODEL_VERSION = "0.6.1"
