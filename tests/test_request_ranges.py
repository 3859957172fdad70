"""Corners of the accepted request space (solver/request.py): hands and handles the geometry cannot
lay out are refused at validation, naming the field, instead of failing in the solver's
geometry stage after being queued. Fast: layout only, no mesh, no solve."""

from __future__ import annotations

import pytest
from pydantic import BaseModel, ValidationError

from solver import geometry as geo
from solver.request import SimulationRequest


def _request(handle: dict | None = None, hand: dict | None = None, **extra: object) -> dict:
    body: dict = {"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip"], **extra}
    if handle:
        body["handle"] = handle
    if hand:
        body["hand"] = hand
    return body


def _only_error(body: dict) -> dict:
    with pytest.raises(ValidationError) as info:
        SimulationRequest.model_validate(body)
    errors = info.value.errors()
    assert len(errors) == 1, errors
    return errors[0]


@pytest.mark.parametrize("handle, hand, field, words", [
    # the default hand spans 105.4 mm along the handle: the 100 mm minimum is too short for it
    ({"length_mm": 100}, None, ("handle", "length_mm"), "spans 105 mm"),
    ({"length_mm": 100}, {"hand_length_mm": 225, "hand_breadth_mm": 105}, ("handle", "length_mm"), "spans 125 mm"),
    # the short, broad corner: the thumb metacarpal cannot reach any handle
    (None, {"hand_length_mm": 160, "hand_breadth_mm": 105}, ("hand", "hand_breadth_mm"), "thumb metacarpal"),
    ({"diameter_mm": 60}, {"hand_length_mm": 160, "hand_breadth_mm": 105}, ("hand", "hand_breadth_mm"),
     "thumb metacarpal"),
    # long fingers round the thinnest handle reach the thumb or the palm
    ({"diameter_mm": 25}, {"hand_length_mm": 225, "hand_breadth_mm": 105}, ("handle", "diameter_mm"), "overlap"),
    ({"diameter_mm": 25}, {"hand_length_mm": 225, "hand_breadth_mm": 70}, ("handle", "diameter_mm"), "palm"),
])
def test_a_hand_that_does_not_fit_is_a_validation_error_naming_the_field(handle, hand, field, words):
    error = _only_error(_request(handle, hand))
    assert error["loc"] == field
    assert error["type"] == "hand_does_not_fit"
    assert words in error["msg"]


def test_a_short_handle_gives_the_length_it_needs():
    error = _only_error(_request({"length_mm": 100}))
    assert error["ctx"] == {"ge": 105.4}
    SimulationRequest.model_validate(_request({"length_mm": 105.4}))
    with pytest.raises(ValidationError):
        SimulationRequest.model_validate(_request({"length_mm": 105.3}))


@pytest.mark.parametrize("handle, hand", [
    (None, None), ({"diameter_mm": 25}, None), ({"diameter_mm": 60}, None), ({"length_mm": 120}, None),
    ({"length_mm": 300}, None), (None, {"hand_length_mm": 160, "hand_breadth_mm": 70}),
    (None, {"hand_length_mm": 225, "hand_breadth_mm": 105}), (None, {"hand_length_mm": 225, "hand_breadth_mm": 70}),
    ({"diameter_mm": 60}, {"hand_length_mm": 160, "hand_breadth_mm": 70}),
    ({"length_mm": 100}, {"hand_length_mm": 160, "hand_breadth_mm": 70}),   # an 84 mm hand fits a 100 mm handle
])
def test_corners_that_lay_out_stay_accepted(handle, hand):
    """Every one of these gripped at coarse, 30 N (the sweep of 2026-12-21, docs/geometry.md)."""
    SimulationRequest.model_validate(_request(handle, hand))


def test_the_posture_plays_no_part():
    posture = {"elbow_flexion_deg": 60, "wrist_flexion_deg": 30, "wrist_deviation_deg": 20,
               "shoulder_abduction_deg": 45}
    SimulationRequest.model_validate(_request(posture=posture))
    assert _only_error(_request({"length_mm": 100}, posture=posture))["loc"] == ("handle", "length_mm")


def test_the_location_is_kept_inside_a_batch():
    class Batch(BaseModel):
        requests: list[SimulationRequest]

    with pytest.raises(ValidationError) as info:
        Batch.model_validate({"requests": [_request(), _request({"length_mm": 100})]})
    assert [e["loc"] for e in info.value.errors()] == [("requests", 1, "handle", "length_mm")]


def test_the_check_is_the_layouts_own():
    """The validator refuses exactly what ``geometry.layout`` raises for (same message)."""
    from solver.anthropometry import anthropometry
    from solver.errors import InvalidModelError
    from solver.request import Handle, HandSize, Posture

    hand, handle = HandSize(hand_length_mm=160, hand_breadth_mm=105), Handle()
    with pytest.raises(InvalidModelError) as info:
        geo.layout(anthropometry(hand), handle, Posture(), 0.5)
    misfit = geo.handle_misfit(hand, handle)
    assert misfit is not None and misfit.message == info.value.message
    assert misfit.field == info.value.details["field"] == "hand.hand_breadth_mm"
