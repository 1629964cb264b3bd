"""zeroslack.sweep: the command line's sweep from Python, in threads and on a Dask cluster."""

from __future__ import annotations

import json
import pathlib
from typing import Any

import numpy as np
import pytest

import zeroslack as zs
from zeroslack.sweep import TABLE_COLUMNS, run_one, runs

#: Eight short runs: two sheath frictions x two stiffening factors x two seeds, each one AP
#: trial of two 2 s cycles without and with compensation.
SPEC: dict[str, Any] = {
    "seeds": [1, 2],
    "experiment": {
        "trials": 1,
        "axes": ["ap"],
        "period_s": 2.0,
        "cycles": 2.0,
        "ease_s": 0.5,
        "amplitude_deg": 40.0,
    },
    "vary": [
        {"key": "plant.sheath.friction_coefficient", "values": [0.03, 0.06]},
        {"key": "plant.catheter.stiffening_per_rad2", "values": [0.0, 0.08]},
    ],
}


def _figures(table: dict[str, Any]) -> dict[str, Any]:
    """Table 1 without the host's wall time."""
    return {k: v for k, v in table.items() if k != "wall_s"}


@pytest.fixture(scope="module")
def threaded() -> zs.SweepResult:
    return zs.sweep(SPEC, threads=2)


def test_threads_give_every_run_with_columns(threaded: zs.SweepResult) -> None:
    r = threaded
    assert len(r) == 8
    assert r.varied == ["plant.sheath.friction_coefficient", "plant.catheter.stiffening_per_rad2"]
    assert [x["status"] for x in r.records] == ["ok"] * 8
    c = r.columns
    assert c["run"].tolist() == list(range(8))
    assert c["seed"].dtype == np.int64 and c["seed"].tolist() == [1, 2] * 4
    assert c["plant.sheath.friction_coefficient"].dtype == np.float64
    assert c["plant.sheath.friction_coefficient"].tolist() == [0.03] * 4 + [0.06] * 4
    for name, _ in TABLE_COLUMNS:
        assert c[name].shape == (8,) and c[name].dtype == np.float64, name
    assert np.all(np.isfinite(c["comp_angle_mae_deg"]))
    assert c["no_comp_angle_mae_deg"].tolist() == [
        x["table"]["no_comp"]["angle_mae_deg"] for x in r.records
    ]


def test_a_run_alone_is_the_same_run(threaded: zs.SweepResult, tmp_path: pathlib.Path) -> None:
    """The record says how to run it again: the same Table 1 from ``run_experiment``."""
    rec = threaded.records[5]
    plant = tmp_path / "plant.toml"
    plant.write_text(rec["plant_toml"])
    options: dict[str, Any] = {}
    for arg in rec["experiment_args"]:
        key, eq, text = arg.removeprefix("--").partition("=")
        options[key.replace("-", "_")] = _typed(text) if eq else True
    options["no_progress"] = True
    alone: dict[str, Any] = dict(
        zs.run_experiment(plant=plant, out=tmp_path / "alone.mcap", **options)
    )
    for key, value in _figures(rec["table"]).items():
        assert alone[key] == value, key


def _typed(text: str) -> Any:
    """A command-line value as the keyword argument takes it: an int, a float or the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def test_a_dask_cluster_gives_the_same_results(threaded: zs.SweepResult) -> None:
    distributed = pytest.importorskip(
        "dask.distributed", reason="dask[distributed] is not installed (pip install zeroslack[dask])"
    )
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        on_dask = zs.sweep(SPEC, client=client)
    assert len(on_dask) == len(threaded)
    for a, b in zip(on_dask.records, threaded.records):
        assert a["run"] == b["run"] and a["params"] == b["params"] and a["seeds"] == b["seeds"]
        assert _figures(a["table"]) == _figures(b["table"]), a["run"]


def test_a_failing_run_is_recorded_and_the_others_complete() -> None:
    spec = dict(SPEC, seeds=[1], vary=[{"key": "experiment.amplitude_deg", "values": [30.0, 175.0]}])
    r = zs.sweep(spec, threads=2)
    assert [x["status"] for x in r.records] == ["ok", "failed"]
    assert "past the catheter's bending envelope" in r.records[1]["error"]
    assert np.isnan(r.columns["comp_angle_mae_deg"][1])
    assert np.isfinite(r.columns["comp_angle_mae_deg"][0])


def test_a_bad_sweep_names_the_key(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ValueError, match=r"plant\.sheath\.friction: 'sheath\.friction': no key"):
        zs.sweep({"vary": [{"key": "plant.sheath.friction", "values": [0.1]}]})
    bad = tmp_path / "bad.toml"
    bad.write_text('[experiment]\ntrials = 1\n\n[[vary]]\nkey = "experiment.period"\nvalues = [1]\n')
    with pytest.raises(ValueError, match=r"bad\.toml:5: experiment\.period: "):
        zs.sweep(bad)


def test_a_task_is_a_json_string() -> None:
    """What a Dask task carries and returns: strings, nothing else to pickle."""
    tasks, varied, compensators = runs(dict(SPEC, seeds=[3]))
    assert len(tasks) == 4 and compensators == ["paper"] and len(varied) == 2
    record = json.loads(run_one(tasks[0]))
    assert record["status"] == "ok" and record["seed"] == 3


def test_a_dataframe_where_pandas_is_installed(threaded: zs.SweepResult) -> None:
    pandas = pytest.importorskip("pandas", reason="pandas is not installed")
    frame = threaded.frame
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame.columns) == list(threaded.columns)
    assert frame["comp_angle_mae_deg"].tolist() == threaded.columns["comp_angle_mae_deg"].tolist()
