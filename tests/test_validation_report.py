"""The validation report's reference data and error measure (scripts/validate.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

SPEC = importlib.util.spec_from_file_location("validate", Path(__file__).resolve().parents[1] / "scripts" / "validate.py")
validate = importlib.util.module_from_spec(SPEC)
sys.modules["validate"] = validate
SPEC.loader.exec_module(validate)


def test_table4_transcription_gives_the_papers_own_13_percent():
    """MODEL.md 6: the paper's model is off the measurements by 13 % on average over the 16 cells."""
    paper = {f: np.array(v, dtype=float) for f, v in validate.TABLE4_PAPER_KPA.items()}
    assert validate.mape(paper, validate.FORCES_N) == pytest.approx(13.0, abs=0.5)


def test_mape_of_a_known_error():
    model = {f: 1.1 * np.array(v, dtype=float) for f, v in validate.TABLE4_MEASURED_KPA.items()}
    assert validate.mape(model, validate.FORCES_N) == pytest.approx(10.0)
    model[20] = np.array(validate.TABLE4_MEASURED_KPA[20]) * 0.5
    assert validate.mape(model, [20]) == pytest.approx(50.0)
    assert validate.mape(model, validate.FORCES_N) == pytest.approx((3 * 10 + 50) / 4)


def test_table4_rows_and_held_out_row():
    sets = ["a"]
    pressures = {"a": {f: np.array(v, dtype=float) for f, v in validate.TABLE4_MEASURED_KPA.items()}}
    lines = validate.table4(sets, pressures)
    assert any(line.startswith("| 20 (held out) |") for line in lines)
    assert lines[-2].endswith("| 0.0 % |") and lines[-1].endswith("| 0.0 % |")


def test_a_stored_result_is_reused_only_for_the_same_request_and_mesh():
    """``--reuse`` keeps the report's coarse probe for its own request on this machine's mesh,
    and recomputes it for another request, another model version, another parameter-set version
    or another mesh. (The probe is read as if this model version had made it.)"""
    probe = validate.SimulationResult.model_validate_json(
        (validate.OUT / "results" / f"probe-{validate.parameters.DEFAULT_SET}-coarse-30N.json").read_text())
    stored = probe.model_copy(update={"provenance": probe.provenance.model_copy(
        update={"model_version": validate.MODEL_VERSION})})
    request = stored.request
    assert validate._still_valid(stored, request)
    older = stored.provenance.model_copy(update={"model_version": "0.0.1"})
    assert not validate._still_valid(stored.model_copy(update={"provenance": older}), request)
    assert not validate._still_valid(stored, request.model_copy(update={"grip_force_n": 31.0}))
    other_version = stored.provenance.model_copy(update={"parameter_set_version": "0"})
    assert not validate._still_valid(stored.model_copy(update={"provenance": other_version}), request)
    other_mesh = stored.provenance.model_copy(update={"node_count": stored.provenance.node_count + 1})
    assert not validate._still_valid(stored.model_copy(update={"provenance": other_mesh}), request)


BOUNDS_SPEC = importlib.util.spec_from_file_location(
    "table4_bounds", Path(__file__).resolve().parents[1] / "scripts" / "table4_bounds.py")
table4_bounds = importlib.util.module_from_spec(BOUNDS_SPEC)
BOUNDS_SPEC.loader.exec_module(table4_bounds)


def test_table4_bounds_find_an_exact_shape_and_order_nested_shapes():
    """The measurements scaled by 1.3 are fitted exactly by one factor; per-finger power laws,
    which contain the one-exponent family, do at least as well as it."""
    mape, x = table4_bounds.best_mape(lambda x: 1.3 * table4_bounds.MEASURED * np.exp(x[0]), [0.0])
    assert mape < 1e-6 and np.exp(x[0]) == pytest.approx(1 / 1.3, rel=1e-6)
    one_exponent, _ = table4_bounds.best_mape(
        lambda x: np.exp(x[:4]) * table4_bounds.F ** x[4], [4.0] * 4 + [0.8])
    per_finger, b = table4_bounds.per_finger_power_laws()
    assert per_finger <= one_exponent + 1e-9 and 0.5 < b[4:].min() < b[4:].max() < 1.2
