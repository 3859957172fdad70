"""``havsim simulate | export-inp | export-vtu``: exit status 0 / 2 (bad input, unwritable output,
checked before the solve) / 3 (failed solve), messages that name the problem, and request files
as editors and shells write them."""

from __future__ import annotations

import codecs
import json
from pathlib import Path

import numpy as np
import pytest

from solver import pipeline
from solver.cli import BAD_INPUT, EXAMPLE, main
from solver.export.vtu import read_vtu
from solver.request import SimulationRequest


def _file(tmp_path: Path, name: str, data: bytes) -> str:
    path = tmp_path / name
    path.write_bytes(data)
    return str(path)


def test_the_example_is_a_valid_request(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--example"]) == 0
    assert SimulationRequest.model_validate_json(capsys.readouterr().out) == SimulationRequest.model_validate(EXAMPLE)


@pytest.mark.parametrize("data, message", [
    (None, "cannot read"),
    (b'{"grip_force_n": 30,', "invalid request"),
    (b'{"grip_force_n": -1}', "grip_force_n"),
    (b'{"grip_force_n": "30"}', "grip_force_n"),
    (b'{"grip_force_n": 30, "x": 1}', "x: Extra inputs are not permitted"),
    (b"\xff\xfe\xff", "is not UTF-8"),
    (b'{"grip_force_n": 3\xe9}', "is not UTF-8"),
])
def test_a_bad_request_file_exits_2_naming_the_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                        data: bytes | None, message: str) -> None:
    path = str(tmp_path / "missing.json") if data is None else _file(tmp_path, "r.json", data)
    for command in (["simulate", path], ["export-inp", path, "-o", str(tmp_path / "m.inp")],
                    ["export-vtu", path, "-o", str(tmp_path / "m.vtu")]):
        assert main(command) == BAD_INPUT
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err


@pytest.mark.parametrize("encode", [lambda t: codecs.BOM_UTF8 + t.encode(), lambda t: t.encode("utf-16")],
                         ids=["utf-8-with-bom", "utf-16"])
def test_request_files_with_a_byte_order_mark_are_read(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       encode) -> None:
    """PowerShell's ``havsim simulate --example > request.json`` writes UTF-16; editors add a BOM.
    The request is read (the run stops at the unwritable output, before solving)."""
    path = _file(tmp_path, "r.json", encode(json.dumps(EXAMPLE)))
    assert main(["simulate", path, "-o", str(tmp_path / "no" / "such" / "dir.json")]) == BAD_INPUT
    assert "cannot write" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["-o", "--vtu"])
def test_an_unwritable_output_is_refused_before_the_solve(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                          option: str) -> None:
    path = _file(tmp_path, "r.json", json.dumps(EXAMPLE).encode())
    for target, reason in ((tmp_path / "nope" / "out", "no directory"), (tmp_path, "it is a directory")):
        assert main(["simulate", path, option, str(target)]) == BAD_INPUT
        err = capsys.readouterr().err
        assert reason in err and "%" not in err    # no stage progress: nothing was solved


@pytest.mark.slow
def test_a_deck_takes_moments_only_from_a_result_of_the_same_model(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """``export-inp --result`` with the result's own request writes the deck without solving; with
    another grip force or parameter set it refuses (it wrote the other grip's moments before)."""
    request = _file(tmp_path, "r.json", json.dumps(EXAMPLE).encode())
    result = str(tmp_path / "result.json")
    assert main(["simulate", request, "-o", result]) == 0
    assert "grip" in capsys.readouterr().err
    deck = tmp_path / "m.inp"
    assert main(["export-inp", request, "-o", str(deck), "--result", result]) == 0
    assert "*CLOAD" in deck.read_text() and "grip " not in capsys.readouterr().err
    for change, named in (({"grip_force_n": 10}, "grip_force_n"),
                          ({"materials": {"parameter_set": "wang2022"}}, "materials")):
        other = _file(tmp_path, "other.json", json.dumps({**EXAMPLE, **change}).encode())
        assert main(["export-inp", other, "-o", str(deck), "--result", result]) == BAD_INPUT
        assert f"another model: {named}" in capsys.readouterr().err
    assert main(["export-inp", request, "-o", str(deck), "--result", request]) == BAD_INPUT
    assert "invalid result" in capsys.readouterr().err


@pytest.mark.slow
def test_export_vtu_takes_the_grip_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          coarse_grip_30n) -> None:
    """``export-vtu`` of a request that also asks for the harmonic step writes the gripped model
    without the sweep (it ran the whole pipeline, so the sweep's time and failures were the
    VTU's); the grip is the session's coarse 30 N one."""
    request, system, state = coarse_grip_30n

    def no_sweep(*args, **kwargs):
        raise AssertionError("export-vtu ran the harmonic step")

    monkeypatch.setattr(pipeline, "_grip", lambda req, stage, settings=None: (system, state))
    monkeypatch.setattr(pipeline, "harmonic_result", no_sweep)
    out = tmp_path / "m.vtu"
    assert main(["export-vtu", _file(tmp_path, "r.json", request.model_dump_json().encode()), "-o", str(out)]) == 0
    vtu = read_vtu(out.read_bytes())
    np.testing.assert_array_equal(vtu.point_data["displacement"], state.u)
    np.testing.assert_array_equal(vtu.point_data["contact_pressure_kpa"],
                                  system.contact.nodal_pressure(state.contact) / 1e3)
