"""read_mcap: a log written by run_experiment as numpy columns, and its errors."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

import zeroslack as zs
from conftest import Experiment

TOPICS = {
    "/target",
    "/tip/measured",
    "/tip/model",
    "/motors",
    "/tendons",
    "/board/state",
    "/board/events",
    "/board/log",
    "/board/status",
    "/experiment/run",
    "/transforms",
    "/scene",
}


def test_every_topic_of_an_experiment_is_there(experiment: Experiment) -> None:
    assert set(experiment.log) == TOPICS
    for topic, columns in experiment.log.items():
        t = columns["log_time_s"]
        assert t.dtype == np.float64 and t.ndim == 1 and t.size > 0, topic
        assert all(c.shape[0] == t.size for c in columns.values()), topic


def test_number_columns_are_float64_with_one_row_per_message(experiment: Experiment) -> None:
    target = experiment.log["/target"]
    assert set(target) == {
        "log_time_s",
        "desired_ap_deg",
        "desired_rl_deg",
        "commanded_ap_deg",
        "commanded_rl_deg",
    }
    assert all(c.dtype == np.float64 and c.shape == target["log_time_s"].shape for c in target.values())
    # Telemetry every 1 ms tick of board time, in order.
    dt = np.diff(target["log_time_s"])
    assert dt.min() >= 0.0 and np.median(dt) == pytest.approx(1e-3)
    amplitude = 60.0
    assert np.abs(target["desired_ap_deg"]).max() <= amplitude + 1e-3
    assert np.abs(target["desired_ap_deg"]).max() > amplitude - 0.5
    assert np.all(target["desired_rl_deg"] == 0.0)


def test_fixed_length_lists_are_two_dimensional(experiment: Experiment) -> None:
    tip = experiment.log["/tip/measured"]
    m = tip["log_time_s"].size
    assert tip["position_mm"].shape == (m, 3) and tip["position_mm"].dtype == np.float64
    assert tip["quaternion_wxyz"].shape == (m, 4)
    np.testing.assert_allclose(np.linalg.norm(tip["quaternion_wxyz"], axis=1), 1.0, atol=1e-5)
    # The tip of the simulated ~60 mm section (the plant's own length, not the calibration's
    # l0) stays within a few mm of that distance from its base.
    distance = np.linalg.norm(tip["position_mm"], axis=1)
    assert 40.0 < distance.min() and distance.max() < 70.0
    motors = experiment.log["/motors"]
    n = motors["log_time_s"].size
    for name in ("setpoint_mm", "position_mm", "force_n"):
        assert motors[name].shape == (n, 4) and motors[name].dtype == np.float64, name
    tensions = experiment.log["/tendons"]["tension_n"]
    assert tensions.shape == (n, 4) and tensions.dtype == np.float64


def test_strings_booleans_and_missing_numbers(experiment: Experiment) -> None:
    runs = experiment.log["/experiment/run"]
    assert runs["phase"].dtype.kind == "U" and runs["axis"].dtype.kind == "U"
    assert list(runs["phase"]) == ["start", "end", "start", "end"]
    assert list(runs["axis"]) == ["ap"] * 4
    assert runs["compensated"].dtype == np.bool_
    assert list(runs["compensated"]) == [False, False, True, True]
    np.testing.assert_array_equal(runs["run"], [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(runs["period_s"], 4.0)
    # wall_s is on the end markers only: NaN on the starts.
    assert np.isnan(runs["wall_s"][[0, 2]]).all()
    assert (runs["wall_s"][[1, 3]] > 0.0).all()
    # The evaluation window is the full-amplitude cycles: 2 x 4 s.
    np.testing.assert_allclose(runs["eval_end_s"] - runs["eval_start_s"], 8.0, atol=1e-9)
    states = experiment.log["/board/state"]["state"]
    assert states.dtype.kind == "U" and "tracking" in set(states)
    events = experiment.log["/board/events"]
    assert events["kind"].dtype.kind == "U" and events["tick"].dtype == np.float64


def test_foxglove_topics(experiment: Experiment) -> None:
    transforms = experiment.log["/transforms"]
    for name in ("translation.x", "translation.z", "rotation.w", "timestamp.sec"):
        assert transforms[name].dtype == np.float64, name
    assert transforms["child_frame_id"].dtype.kind == "U"
    # The transform is the tracker's pose: its translation is the measured tip (m vs mm).
    tip = experiment.log["/tip/measured"]
    common, ti, mi = np.intersect1d(transforms["log_time_s"], tip["log_time_s"], return_indices=True)
    assert common.size > 0
    np.testing.assert_allclose(
        transforms["translation.z"][ti] * 1e3, tip["position_mm"][mi, 2], atol=1e-3
    )
    scene = experiment.log["/scene"]
    assert scene["entities"].dtype == object
    first = scene["entities"][0]
    assert isinstance(first, list) and isinstance(first[0], dict)
    assert first[0]["frame_id"] and isinstance(first[0]["lines"][0]["points"], list)


def test_the_log_holds_what_the_result_reports(experiment: Experiment) -> None:
    runs = experiment.log["/experiment/run"]
    assert int((runs["phase"] == "start").sum()) == len(experiment.result["runs"])
    status = experiment.log["/board/status"]
    assert status["state"][-1] == "holding" and status["crc_errors"][-1] == 0.0


def test_paths_may_be_str_or_pathlike(experiment: Experiment) -> None:
    again = zs.read_mcap(str(experiment.log_path))
    assert set(again) == set(experiment.log)
    np.testing.assert_array_equal(again["/target"]["log_time_s"], experiment.log["/target"]["log_time_s"])
    with pytest.raises(TypeError):
        zs.read_mcap(3)  # type: ignore[arg-type]


def test_topics_limit_what_is_read(experiment: Experiment) -> None:
    some = zs.read_mcap(experiment.log_path, topics=["/tip/measured", "/experiment/run", "/tip/measured"])
    assert list(some) == ["/tip/measured", "/experiment/run"]
    np.testing.assert_array_equal(some["/tip/measured"]["ap_deg"], experiment.log["/tip/measured"]["ap_deg"])
    assert zs.read_mcap(experiment.log_path, topics=[]) == {}
    with pytest.raises(ValueError, match=r"^topics: unknown topic '/tip' \(topics: /target, "):
        zs.read_mcap(experiment.log_path, topics=["/target", "/tip"])
    with pytest.raises(TypeError):
        zs.read_mcap(experiment.log_path, topics="/target")


def test_a_missing_file_is_an_os_error_naming_it(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "nothing.mcap"
    with pytest.raises(FileNotFoundError) as e:
        zs.read_mcap(path)
    assert e.value.filename == str(path)
    assert str(path) in str(e.value)
    with pytest.raises(IsADirectoryError):
        zs.read_mcap(tmp_path)


def test_a_file_that_is_not_mcap_is_a_value_error_naming_it(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "table.mcap"
    path.write_text("t_s,ap_deg,rl_deg\n0,0,0\n")
    with pytest.raises(ValueError, match=f"^{path}: not a readable MCAP file"):
        zs.read_mcap(path)


def test_a_cut_off_log_is_read_up_to_its_last_whole_chunk(
    experiment: Experiment, tmp_path: pathlib.Path
) -> None:
    # What a killed run leaves: the start of the file, without the summary and end magic.
    data = experiment.log_path.read_bytes()
    path = tmp_path / "killed.mcap.partial"
    path.write_bytes(data[: len(data) // 2])
    cut = zs.read_mcap(path)
    full = experiment.log["/target"]["log_time_s"]
    assert 0 < cut["/target"]["log_time_s"].size < full.size
    np.testing.assert_array_equal(cut["/target"]["log_time_s"], full[: cut["/target"]["log_time_s"].size])


def _write_mcap(path: pathlib.Path, messages: list[tuple[str, bytes]]) -> None:
    from mcap.writer import Writer

    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        channels: dict[str, int] = {}
        for i, (topic, data) in enumerate(messages):
            if topic not in channels:
                schema = writer.register_schema(name=topic, encoding="jsonschema", data=b"{}")
                channels[topic] = writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema
                )
            writer.add_message(channels[topic], log_time=i * 1000, data=data, publish_time=i * 1000)
        writer.finish()


def test_a_message_that_does_not_decode_is_a_value_error_naming_it(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("mcap")
    good = {"desired_ap_deg": 1.0, "desired_rl_deg": 0.0, "commanded_ap_deg": 1.0, "commanded_rl_deg": 0.0}
    bad = {"desired_ap_deg": "one"}
    path = tmp_path / "bad.mcap"
    _write_mcap(path, [("/target", json.dumps(good).encode()), ("/target", json.dumps(bad).encode())])
    with pytest.raises(ValueError, match=f"^{path}: /target message at 0.000001 s: "):
        zs.read_mcap(path)


def test_channels_of_other_topics_are_skipped(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("mcap")
    good = {"desired_ap_deg": 1.5, "desired_rl_deg": -2.0, "commanded_ap_deg": 11.5, "commanded_rl_deg": -2.0}
    path = tmp_path / "other.mcap"
    _write_mcap(path, [("/target", json.dumps(good).encode()), ("/mine", b'{"x": 1}')])
    log = zs.read_mcap(path)
    assert set(log) == {"/target"}
    np.testing.assert_array_equal(log["/target"]["log_time_s"], [0.0])
    assert log["/target"]["commanded_ap_deg"].tolist() == [11.5]
