"""Fast reading of an :class:`ExposureRequest` from JSON text (docs/exposure.md, Speed).

``ExposureRequest.model_validate_json`` builds a Python float for every sample and the
assessment then copies them into arrays: for a one-minute three-axis 10 kHz history (1.8
million numbers, 17 MB) that is most of the request's cost. :func:`request_from_json` parses
with simdjson (pysimdjson) instead and copies each time-history axis straight into a float64
array (``Array.as_buffer``), then validates the document with the same model, so every rule
and every error location is the model's. Whenever the fast reading does not apply (text
simdjson rejects, an axis that is not a flat list of numbers, a top level that
is not an object, an object with a repeated key), the text goes through ``model_validate_json`` unchanged, so errors read as
they always did (``tasks.0.time_history.x_m_s2.17: Input should be a valid number``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from solver.exposure.models import ExposureRequest

import simdjson

SAMPLE_FIELDS = frozenset({"x_m_s2", "y_m_s2", "z_m_s2"})
"""Fields of a ``time_history`` read into arrays."""


def request_from_json(text: bytes | str) -> ExposureRequest:
    """Validated request from JSON text; raises pydantic.ValidationError like
    ``ExposureRequest.model_validate_json``."""
    data = text.encode() if isinstance(text, str) else text
    document = _fast_document(data)
    if document is None:
        return ExposureRequest.model_validate_json(data)
    return ExposureRequest.model_validate(document)


def _fast_document(data: bytes) -> dict[str, Any] | None:
    """The JSON object with time-history axes as float64 arrays, or None if that reading does
    not apply. ``Array.as_buffer`` flattens nested lists, so an axis like [[0.1], [0.2]] would
    pass as numbers: the count of '[' in the text must equal the arrays read, or the text
    takes the exact path (a '[' inside a string only costs that detour)."""
    try:
        root = simdjson.Parser().parse(data)
    except (ValueError, UnicodeDecodeError, RuntimeError):   # RuntimeError: an integer beyond 64 bits
        return None
    if not isinstance(root, simdjson.Object):
        return None
    arrays = [0]
    try:
        document = _convert(root, arrays, in_history=False)
    except _RepeatedKey:
        return None
    return document if arrays[0] == data.count(b"[") else None


class _RepeatedKey(Exception):
    """An object names a key twice: simdjson's lookup finds the first value, JSON readers
    (and the model) keep the last, so the text takes the exact path."""


def _keys(node: Any) -> list[str]:
    keys = list(node.keys())
    if len(set(keys)) != len(keys):
        raise _RepeatedKey
    return keys


def _convert(node: Any, arrays: list[int], *, in_history: bool) -> Any:
    """Python value of a simdjson node; counts the arrays met in ``arrays[0]``."""
    if isinstance(node, simdjson.Object):
        return {key: _sample_array(node[key], arrays) if in_history and key in SAMPLE_FIELDS
                else _convert(node[key], arrays, in_history=key == "time_history")
                for key in _keys(node)}  # node[key] is a lazy proxy; items() would convert all
    if isinstance(node, simdjson.Array):
        if len(node) and isinstance(node[0], simdjson.Object):  # e.g. tasks: walk each object
            arrays[0] += 1
            return [_convert(node[i], arrays, in_history=False) for i in range(len(node))]
        values = node.as_list()
        arrays[0] += _count_lists(values)
        return values
    return node


def _sample_array(node: Any, arrays: list[int]) -> Any:
    """One axis as a float64 array if it is a list of numbers only, else its Python value."""
    if isinstance(node, simdjson.Array):
        try:
            values = np.frombuffer(node.as_buffer(of_type="d"), dtype=np.float64)
        except TypeError:  # an element that is not a number: the model reports it
            return _convert(node, arrays, in_history=False)
        arrays[0] += 1
        return values
    return _convert(node, arrays, in_history=False)


def _count_lists(value: Any) -> int:
    """Number of lists in a Python value from JSON (itself included)."""
    if isinstance(value, list):
        return 1 + sum(_count_lists(v) for v in value if isinstance(v, (list, dict)))
    if isinstance(value, dict):
        return sum(_count_lists(v) for v in value.values() if isinstance(v, (list, dict)))
    return 0
