"""Hand-arm vibration exposure: ISO 5349-1 weighting Wh (ISO 8041-1), a_hv, A(8) (docs/exposure.md).

``assess(ExposureRequest) -> ExposureResult`` is the whole assessment; ``weighted_response``
weights simulated body-point spectra the same way (a model prediction, not an ISO 5349
quantity). Requests come from JSON (``request_from_json``) or from a CSV time history
(``csv_request``, ``csv_task``). The service (``POST /v1/exposure``) and ``havsim exposure``
call these.
"""

from solver.exposure.assessment import assess, weighted_response
from solver.exposure.csv_input import CsvInputError, csv_request, csv_task, read_time_history_csv
from solver.exposure.json_input import request_from_json
from solver.exposure.models import ExposureRequest, ExposureResult, TransmittedVibration

__all__ = ["CsvInputError", "ExposureRequest", "ExposureResult", "TransmittedVibration", "assess",
           "csv_request", "csv_task", "read_time_history_csv", "request_from_json",
           "weighted_response"]
