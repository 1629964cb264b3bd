"""SimulatedBoard: the separable workflow from Python. Engage catheter A, run, release, swap
it on the bench for B, engage B; A's calibration is refused on B by id (unless told to
ignore it); the fan lock refuses a catheter with a rod forward; engaging with no catheter
faults cleanly."""

from __future__ import annotations

import pathlib
import typing
from typing import Any

import pytest

import zeroslack as zs

#: Catheter A: the default plant's catheter with id 1.
PLANT_A = """[front]
id = 1
"""

#: Catheter B: other contact gaps, more slack, a stiffer bending section, id 2.
CATHETER_B = """[front]
id = 2

[motors]
contact_gap_mm = [13.6, 12.9, 14.2, 13.4]

[tendons]
slack_mm = [0.55, 0.45, 0.65, 0.5]

[catheter]
kb_nm2 = [2.3e-4, 2.2e-4]
"""

#: One short AP trial without and with compensation (10 s of board time).
ONE_TRIAL: dict[str, Any] = {
    "trials": 1,
    "axes": "ap",
    "period_s": 4,
    "cycles": 1,
    "ease_s": 1.0,
    "no_progress": True,
}


@pytest.fixture
def files(tmp_path: pathlib.Path) -> dict[str, pathlib.Path]:
    plant_a = tmp_path / "plant_a.toml"
    plant_a.write_text(PLANT_A)
    catheter_b = tmp_path / "catheter_b.toml"
    catheter_b.write_text(CATHETER_B)
    cal_a = tmp_path / "cal_a.toml"
    zs.write_calibration(cal_a, zs.CatheterParams.default(), catheter_id=1)
    cal_b = tmp_path / "cal_b.toml"
    zs.write_calibration(cal_b, zs.CatheterParams.default(), catheter_id=2)
    return {"plant_a": plant_a, "catheter_b": catheter_b, "cal_a": cal_a, "cal_b": cal_b}


def _row_ok(result: zs.ExperimentResult) -> None:
    for row in (result["no_comp"], result["comp"]):
        assert 0.0 < row["position_mae_mm"] < 50.0, row
        assert 0.0 < row["angle_mae_deg"] < 90.0, row


def test_release_swap_engage_and_another_catheters_calibration_is_refused(
    files: dict[str, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    board = zs.SimulatedBoard(plant=files["plant_a"])
    s = board.status()
    assert (s["catheter_attached"], s["catheter_id"]) == (True, 1)

    # A: engage, run one trial; the board is left at rest for the next call.
    s = board.engage()
    assert (s["state"], s["catheter_id"]) == ("ready", 1)
    result = zs.run_experiment(**ONE_TRIAL, board=board, out=tmp_path / "a.mcap")
    _row_ok(result)
    assert result["board"] == "in-process simulator"
    assert board.status()["state"] in ("ready", "holding")

    # The fan lock holds the catheter while the rods are forward.
    with pytest.raises(RuntimeError, match="detach refused: rod .* forward"):
        board.detach_catheter()

    # Release: the rods retract, then the bench swaps the catheter.
    s = board.release()
    assert s["state"] == "released"
    assert board.detach_catheter() == 1
    s = board.status()
    assert (s["catheter_attached"], s["catheter_id"]) == (False, None)

    # No catheter: the rods find no contact within the engage travel and the board faults.
    no_contact = "engage failed: motor . found no magnetic contact.*catheter: none attached"
    with pytest.raises(RuntimeError, match=no_contact):
        board.engage()
    s = board.status()
    assert s["state"] == "fault" and s["fault"] is not None and "EngageFailed" in s["fault"]
    assert max(s["motor_pos_mm"]) < 40.0, "no run to the end stop of the 80 mm stroke"
    # The rods are forward: attaching is refused and nothing is attached.
    with pytest.raises(RuntimeError, match=r"attach .*catheter_b\.toml refused: rod \d"):
        board.attach_catheter(files["catheter_b"])
    assert board.status()["catheter_attached"] is False

    # The way out: clear the fault, release (the rods retract), attach B, engage.
    assert board.clear_fault()["state"] == "idle"
    assert board.release()["state"] == "released"
    assert board.attach_catheter(files["catheter_b"]) == 2
    s = board.engage()
    assert (s["state"], s["catheter_attached"], s["catheter_id"]) == ("ready", True, 2)

    # A's calibration on B: refused by id, naming both, by load and by run alike.
    refused = r"identified on catheter 1, but the board has catheter 2 attached"
    with pytest.raises(ValueError, match=refused):
        board.load_calibration(files["cal_a"])
    with pytest.raises(ValueError, match=refused):
        zs.run_experiment(
            **ONE_TRIAL, board=board, calibration=files["cal_a"], out=tmp_path / "x.mcap"
        )
    assert not (tmp_path / "x.mcap").exists()
    assert board.status()["state"] == "ready", "a refused calibration changes nothing"
    # Overridden, it loads; B's own loads without.
    board.load_calibration(files["cal_a"], ignore_catheter_id=True)
    board.load_calibration(files["cal_b"])

    # B runs with its own calibration.
    result = zs.run_experiment(
        **ONE_TRIAL, board=board, calibration=files["cal_b"], out=tmp_path / "b.mcap"
    )
    _row_ok(result)
    assert result["board_late_ticks"] == 0
    s = board.status()
    assert s["state"] in ("ready", "holding") and s["catheter_id"] == 2


def test_status_is_the_typed_dict(files: dict[str, pathlib.Path]) -> None:
    s = zs.SimulatedBoard().status()
    assert set(s) == set(typing.get_type_hints(zs.BoardStatus))
    assert s["board"] == "in-process simulator"
    # The default plant's catheter has no id; no clock to fall behind in process.
    assert (s["catheter_attached"], s["catheter_id"]) == (True, None)
    assert (s["late_ticks"], s["max_lag_ms"]) == (0, 0.0)
    assert len(s["motor_pos_mm"]) == len(s["tension_n"]) == 4
    assert "catheter=" in repr(zs.SimulatedBoard(plant=files["plant_a"]))


def test_attach_over_a_catheter_and_a_second_detach_are_refused(
    files: dict[str, pathlib.Path],
) -> None:
    board = zs.SimulatedBoard(plant=files["plant_a"])
    with pytest.raises(RuntimeError, match="attached already"):
        board.attach_catheter(files["catheter_b"])
    assert board.detach_catheter() == 1, "never engaged: the rods are retracted"
    with pytest.raises(RuntimeError, match="no catheter is attached"):
        board.detach_catheter()


def test_bad_files_are_value_errors_naming_them(
    files: dict[str, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    with pytest.raises(ValueError, match="plant: .*no_such_plant.toml"):
        zs.SimulatedBoard(plant=tmp_path / "no_such_plant.toml")
    board = zs.SimulatedBoard()
    board.detach_catheter()
    bad = tmp_path / "bad_catheter.toml"
    bad.write_text("[stage]\nx = 1\n")
    with pytest.raises(ValueError, match=r"catheter: .*bad_catheter\.toml.*`stage`"):
        board.attach_catheter(bad)
    with pytest.raises(ValueError, match=r"no_such_cal\.toml: cannot read"):
        board.load_calibration(tmp_path / "no_such_cal.toml")
    with pytest.raises(ValueError, match="4 tendons, these have 3"):
        zs.write_calibration(tmp_path / "c.toml", zs.CatheterParams.symmetric(3, 1.2e-3))
    assert not (tmp_path / "c.toml").exists()


def test_run_experiment_on_a_board_refuses_other_board_options(
    tmp_path: pathlib.Path,
) -> None:
    board = zs.SimulatedBoard()
    with pytest.raises(ValueError, match="connect: cannot be used with board"):
        zs.run_experiment(board=board, connect="127.0.0.1:1", out=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match="plant: cannot be used with board"):
        zs.run_experiment(board=board, plant="p.toml", out=tmp_path / "x.mcap")
    assert list(tmp_path.iterdir()) == []


def test_calibrate_on_a_swapped_catheter_writes_its_id(
    files: dict[str, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    board = zs.SimulatedBoard(plant=files["plant_a"])
    board.release()
    board.detach_catheter()
    board.attach_catheter(files["catheter_b"])
    board.engage()
    cal = tmp_path / "cal_b_identified.toml"
    short: dict[str, Any] = {
        "iterations": 1,
        "amplitude_deg": 30.0,
        "period_s": 4.0,
        "ease_s": 0.5,
    }
    # A's calibration as the initial guess is refused on B by id; nothing is written.
    refused = "identified on catheter 1, but the board has catheter 2"
    with pytest.raises(ValueError, match=refused):
        board.calibrate(cal, out=tmp_path / "x.mcap", calibration=files["cal_a"], **short)
    with pytest.raises(ValueError, match="iterations = 0: must be from 1 to 100"):
        board.calibrate(cal, out=tmp_path / "x.mcap", iterations=0)
    assert not cal.exists() and not (tmp_path / "x.mcap").exists()

    result = board.calibrate(cal, out=tmp_path / "cal.mcap", **short)
    assert set(result) == set(typing.get_type_hints(zs.CalibrationResult))
    assert (result["iterations"], result["catheter_id"]) == (1, 2)
    assert result["calibration"] == str(cal) and (tmp_path / "cal.mcap").exists()
    # Identified from B's tracker data: a positive, finite stiffness per axis.
    assert all(0.0 < kb < 1e-2 for kb in result["kb"]), result
    assert "catheter_id = 2" in cal.read_text()
    # The board is at rest, and B's own calibration loads and runs.
    assert board.status()["state"] in ("ready", "holding")
    board.load_calibration(cal)
    _row_ok(zs.run_experiment(**ONE_TRIAL, board=board, calibration=cal, out=tmp_path / "b.mcap"))
