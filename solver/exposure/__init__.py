"""Hand-arm vibration exposure: ISO 5349-1 weighting Wh (ISO 8041-1), a_hv, A(8) (docs/exposure.md).

``assess(ExposureRequest) -> ExposureResult`` is the whole assessment; ``weighted_response``
weights simulated body-point spectra the same way (a model prediction, not an ISO 5349
quantity). The service (``POST /v1/exposure``) and ``havsim exposure`` call these.
"""

from solver.exposure.assessment import assess, weighted_response
from solver.exposure.models import ExposureRequest, ExposureResult, TransmittedVibration

__all__ = ["ExposureRequest", "ExposureResult", "TransmittedVibration", "assess", "weighted_response"]
