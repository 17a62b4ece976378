"""Run logs: RunLog writes an MCAP file Foxglove reads; read_run reads it back."""

from __future__ import annotations

import importlib.util
import json
import math
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from smores_cli.core.errors import InputError
from smores_cli.io.runlog import RunLog, read_run
from smores_cli.io.runlog.records import KEEPALIVE, PROFILE, RESOLUTION

ROOT = Path(__file__).resolve().parents[1]
FOXGLOVE_DIR = next((d for d in (ROOT.parent / "shared" / "foxglove-schemas",
                                  Path("/work/shared/foxglove-schemas")) if d.is_dir()),
                    ROOT.parent / "shared" / "foxglove-schemas")  # team material beside the clone, or the team's
SMORES_SCHEMAS = {name: ROOT / "schemas" / f"{name}.schema.json"
                  for name in ("smores.ModuleCommand", "smores.Alignment", "smores.Event")}
FOXGLOVE_TOPIC_SCHEMAS = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate",
                          "/events": "foxglove.Log"}

MODULES = (1, 2, 3)
HELPER = "H0"
RATE = 10  # Hz
DURATION = 5.0  # s
START_NS = 1_767_225_600 * 10**9 + 123_456_789  # 2026-01-01T00:00:00.123456789Z, the synthetic run's start
NS = 10**9


def _pose(module, t: float) -> tuple:
    """A smooth made-up path per id (m, m, rad); headings cross +-pi to exercise wrapping."""
    k = {1: 0, 2: 1, 3: 2, HELPER: 3}[module]
    return 0.3 * k + 0.1 * t, 0.2 * math.sin(t + k), -3.0 + 1.3 * t + 0.2 * k


def write_synthetic(path, modules=MODULES, helpers=(HELPER,), duration=DURATION, rate=RATE,
                    report=True) -> dict:
    """Write a small run (modules + helper, poses at ``rate`` Hz); returns what was written."""
    ids = list(modules) + list(helpers)
    n = round(duration * rate)
    written = {"poses": {m: [] for m in ids}, "commands": {}, "alignment": {}, "joints": {}, "events": [],
               "count": {}}

    def count(topic):
        written["count"][topic] = written["count"].get(topic, 0) + 1

    with RunLog(path, list(modules), module_width=0.08, helpers=helpers, start_ns=START_NS) as log:
        for i in range(n):
            t = i / rate
            poses = {m: _pose(m, t) for m in ids}
            for m, (x, y, th) in poses.items():
                log.pose(t, m, x, y, th)
                written["poses"][m].append((t, x, y, th))
                count(f"/modules/{m}/pose")
            if i % 5 == 0:
                log.transforms(t, poses)
                count("/tf")
                log.scene(t, poses, docked={1} if t > 3 else set())
                count("/scene")
        for i, m in enumerate(modules):
            for j in range(4):
                t = 0.5 + j * 0.25
                row = (0.05 * (i + 1), 0.1 * j, 1.5 - j, 2.0 + j)
                log.command(t, m, *row)
                written["commands"].setdefault(m, []).append((t, *row))
                count(f"/modules/{m}/cmd")
        for i, m in enumerate(modules):  # a deploy phase's joint states
            for j in range(20):
                t = 2.0 + j * 0.05
                angle = {"left": 0.0, "right": 0.01 * j, "pan": 0.0, "tilt": -0.07 * j * (i + 1)}
                torque = {"left": 0.0, "right": 0.02, "pan": 0.1, "tilt": 0.1 * j}
                log.joints(t, m, angle, torque)
                written["joints"].setdefault(m, []).append((t, *angle.values(), *torque.values()))
                count(f"/modules/{m}/joints")
        for m, axis in ((2, "y"), (3, "x")):
            for j in range(20):
                t = 3.0 + j * 0.05
                x, y, th = 0.1 * math.exp(-j / 5), -0.04 * math.exp(-j / 4), 0.3 * math.exp(-j / 3)
                log.alignment(t, m, x, y, th, axis)
                written["alignment"].setdefault(m, []).append((t, x, y, th))
                count(f"/modules/{m}/alignment")
        events = [(0.0, "start", "", 1, 2), (0.0, "start", "", 2, 2), (0.1, "start", "", 3, 2),
                  (3.0, "aligned", "y' = 0.001 m", 1, 2), (3.5, "docked", "to 8 (TOP-BOTTOM)", 1, 2),
                  (3.9, "aligned", "", 2, 2), (4.4, "docked", "to 1 (LEFT-RIGHT) with H0", 2, 2),
                  (4.2, "failure", "lost the connector", 3, 4), (4.9, "finished", "2 of 3 docked", None, 2),
                  (4.85, "retry", "retry 1: H0 for module 3", HELPER, 3)]
        for t, kind, message, module, level in events:
            log.event(t, kind, message, module=module, level=level)
            written["events"].append({"t": t, "level": level, "kind": kind, "module": module, "message": message})
            count("/events")
            count("/smores/events")
        plan = {"format": "smores.plan/1", "name": "synthetic", "module_width": 0.08}
        log.attach("plan.json", plan)
        written["plan"] = plan
        if report:
            doc = {"name": "synthetic", "actions": [
                {"module": 1, "to": 8, "helper": None, "start": 0.0, "aligned": 3.0, "docked": 3.5,
                 "outcome": "docked", "retries": 0},
                {"module": 2, "to": 1, "helper": HELPER if helpers else None, "start": 0.0, "aligned": 3.9,
                 "docked": 4.4, "outcome": "docked", "retries": 1},
                {"module": 3, "to": 1, "helper": None, "start": 0.1, "aligned": None, "docked": None,
                 "outcome": "failed", "retries": 2}]}
            log.attach("report.json", doc)
            written["report"] = doc
        log.metadata("sim", {"dt": 0.001, "engine": "pybullet"})
    return written


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    return path, write_synthetic(path)


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def _messages(path, topics=None):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(s, c, json.loads(m.data), m) for s, c, m in reader.iter_messages(topics)]
    return summary, messages


def _validator(schema: dict):
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema)


# --------------------------------------------------------------------------- read_run round trip

def test_poses_round_trip_with_times_and_id_types(synthetic):
    path, w = synthetic
    run = read_run(path)
    assert list(run.poses) == [1, 2, 3, HELPER]  # ints stay ints, id order, helper last
    assert run.ids == (1, 2, 3, HELPER)
    assert run.helpers == frozenset({HELPER})
    assert run.module_width == pytest.approx(0.08)
    for m, rows in w["poses"].items():
        expected = np.array(rows)
        got = run.poses[m]
        assert got.shape == (int(DURATION * RATE), 4)  # a moving module: every sample changed, every one logged
        np.testing.assert_array_equal(got[:, 0], expected[:, 0])  # simulated times exactly as written
        np.testing.assert_allclose(got[:, 1:3], expected[:, 1:3], rtol=0, atol=RESOLUTION / 2 + 1e-12)
        np.testing.assert_allclose(_wrap(got[:, 3] - expected[:, 3]), 0.0, atol=1e-6)
        assert np.all(np.abs(got[:, 3]) <= math.pi)


def test_commands_and_alignment_round_trip(synthetic):
    path, w = synthetic
    run = read_run(path)
    assert set(run.commands) == set(MODULES)
    for m, rows in w["commands"].items():
        np.testing.assert_allclose(run.commands[m], np.array(rows), rtol=0, atol=RESOLUTION / 2 + 1e-12)
    assert set(run.alignment) == {2, 3}
    assert run.alignment_axis == {2: "y", 3: "x"}
    for m, rows in w["alignment"].items():
        np.testing.assert_allclose(run.alignment[m], np.array(rows), atol=1e-9)


def test_events_round_trip_kind_module_message(synthetic):
    path, w = synthetic
    run = read_run(path)
    expected = sorted(w["events"], key=lambda e: e["t"])
    assert [(e["kind"], e["module"], e["message"], e["level"]) for e in run.events] == \
        [(e["kind"], e["module"], e["message"], e["level"]) for e in expected]
    assert [e["t"] for e in run.events] == pytest.approx([e["t"] for e in expected])
    assert all(type(e["module"]) is type(x["module"]) for e, x in zip(run.events, expected))


def test_attachments_metadata_and_topics(synthetic):
    path, w = synthetic
    run = read_run(path)
    assert run.attachments == {"plan.json": w["plan"], "report.json": w["report"]}
    assert run.metadata["sim"] == {"dt": "0.001", "engine": "pybullet"}
    assert "smores.run" in run.metadata
    assert run.topics["/modules/1/pose"] == "foxglove.PoseInFrame"
    assert run.topics["/modules/H0/pose"] == "foxglove.PoseInFrame"
    assert run.topics["/modules/2/cmd"] == "smores.ModuleCommand"
    assert run.topics["/modules/3/alignment"] == "smores.Alignment"
    assert {run.topics[t] for t in FOXGLOVE_TOPIC_SCHEMAS} == set(FOXGLOVE_TOPIC_SCHEMAS.values())


def test_human_readable_event_lines(synthetic):
    path, _ = synthetic
    _, messages = _messages(path)
    lines = [doc["message"] for _, c, doc, _ in messages if c.topic == "/events"]
    assert "docked: module 1 to 8 (TOP-BOTTOM)" in lines
    assert "start: module 2" in lines
    assert "finished: 2 of 3 docked" in lines
    assert "retry 1: H0 for module 3" in lines  # a message that starts with its kind is not prefixed again


# --------------------------------------------------------------------------- what Foxglove sees

def _foxglove_schema(name: str) -> dict:
    if not FOXGLOVE_DIR.is_dir():
        pytest.skip(f"Foxglove's schemas are not at {FOXGLOVE_DIR} (team material, not shipped)")
    return json.loads((FOXGLOVE_DIR / f"{name.removeprefix('foxglove.')}.json").read_text())


def _expected_schema(topic: str) -> str:
    if topic in FOXGLOVE_TOPIC_SCHEMAS:
        return FOXGLOVE_TOPIC_SCHEMAS[topic]
    if topic == "/smores/events":
        return "smores.Event"
    return {"pose": "foxglove.PoseInFrame", "cmd": "smores.ModuleCommand",
            "alignment": "smores.Alignment", "joints": "smores.JointState"}[topic.rsplit("/", 1)[1]]


def test_every_foxglove_message_validates_against_foxglove_schemas(synthetic):
    path, _ = synthetic
    validators = {n: _validator(_foxglove_schema(n)) for n in
                  ("foxglove.PoseInFrame", "foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log")}
    _, messages = _messages(path)
    checked = 0
    for schema, channel, doc, _ in messages:
        assert schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        assert schema.name == _expected_schema(channel.topic)
        if schema.name.startswith("foxglove."):
            validators[schema.name].validate(doc)
            checked += 1
    assert checked > 200


def test_events_keep_foxglove_log_fields_only(synthetic):
    """/events is a plain foxglove.Log (no extra fields); the structured event is its own smores.Event."""
    path, w = synthetic
    log_schema = _foxglove_schema("foxglove.Log")
    strict = _validator({**log_schema, "additionalProperties": False})  # Foxglove's Log, nothing more
    _, messages = _messages(path, ["/events", "/smores/events"])
    lines = [(d, m) for _, c, d, m in messages if c.topic == "/events"]
    events = [(d, m) for _, c, d, m in messages if c.topic == "/smores/events"]
    assert len(lines) == len(events) == len(w["events"])
    for doc, _ in lines:
        strict.validate(doc)
        assert set(doc) == set(log_schema["properties"])
    event_schema = _validator(json.loads(SMORES_SCHEMAS["smores.Event"].read_text()))
    for (line, at), (event, at2) in zip(lines, events):
        event_schema.validate(event)
        assert at.log_time == at2.log_time and line["timestamp"] == event["timestamp"]
        assert line["level"] == event["level"] and line["message"].startswith(event["kind"])
        assert set(event) == {"timestamp", "level", "kind", "module", "detail"}


def test_embedded_foxglove_schemas_accept_the_messages_and_keep_foxglove_titles(synthetic):
    path, _ = synthetic
    summary, messages = _messages(path)
    embedded = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    assert set(embedded) == {"foxglove.PoseInFrame", "foxglove.FrameTransforms", "foxglove.SceneUpdate",
                             "foxglove.Log", "smores.ModuleCommand", "smores.Alignment", "smores.Event",
                             "smores.JointState"}
    validators = {name: _validator(doc) for name, doc in embedded.items()}
    for schema, _, doc, _ in messages:
        validators[schema.name].validate(doc)
    for name, doc in embedded.items():
        assert doc["title"] == name
        if FOXGLOVE_DIR.is_dir() and name.startswith("foxglove."):
            theirs = _foxglove_schema(name)
            assert set(doc["properties"]) >= set(theirs["properties"])
            assert set(doc["required"]) == set(theirs["required"])
    assert set(embedded["foxglove.Log"]["properties"]) == {"timestamp", "level", "message", "name", "file", "line"}


def test_cmd_and_alignment_validate_against_smores_schemas(synthetic):
    path, _ = synthetic
    summary, messages = _messages(path)
    files = {name: json.loads(p.read_text()) for name, p in SMORES_SCHEMAS.items()}
    for name, doc in files.items():
        assert doc["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert doc["title"] == name
    validators = {name: _validator(doc) for name, doc in files.items()}
    embedded = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    seen = set()
    for schema, _, doc, _ in messages:
        if schema.name in files:
            validators[schema.name].validate(doc)
            assert embedded[schema.name] == files[schema.name]
            seen.add(schema.name)
    assert seen == set(files)


def test_poses_are_module_centres_with_heading_quaternions(synthetic):
    path, _w = synthetic
    _, messages = _messages(path)
    doc = next(d for _, c, d, m in messages if c.topic == "/modules/2/pose" and m.log_time == START_NS + 1_500_000_000)
    x, y, th = _pose(2, 1.5)
    p = doc["pose"]
    at = START_NS + 1_500_000_000
    assert doc["frame_id"] == "world" and doc["timestamp"] == {"sec": at // NS, "nsec": at % NS}
    assert (p["position"]["x"], p["position"]["y"], p["position"]["z"]) == \
        pytest.approx((x, y, 0.04), rel=0, abs=RESOLUTION / 2 + 1e-12)  # to the resolution
    q = p["orientation"]
    assert (q["x"], q["y"], q["z"], q["w"]) == \
        pytest.approx((0, 0, math.sin(th / 2), math.cos(th / 2)), rel=0, abs=5e-8 + 1e-12)
    tf = next(d for _, c, d, _ in messages if c.topic == "/tf")
    assert {t["child_frame_id"] for t in tf["transforms"]} == {"module_1", "module_2", "module_3", "module_H0"}
    assert {t["parent_frame_id"] for t in tf["transforms"]} == {"world"}


def test_scene_colours_docked_free_and_helper_modules_apart(synthetic):
    path, _ = synthetic
    _, messages = _messages(path)
    last = [d for _, c, d, _ in messages if c.topic == "/scene"][-1]
    entities = {e["id"]: e for e in last["entities"]}
    assert set(entities) == {"module_1", "module_2", "module_3", "module_H0"}
    color = {k: tuple(e["cubes"][0]["color"].values()) for k, e in entities.items()}
    assert color["module_2"] == color["module_3"]  # both free
    assert len({color["module_1"], color["module_2"], color["module_H0"]}) == 3
    for e in entities.values():
        assert e["frame_id"] == "world" and e["frame_locked"] is False
        assert e["lifetime"] == {"sec": 0, "nsec": 0}
        assert e["cubes"][0]["size"] == {"x": 0.08, "y": 0.08, "z": 0.08}


def test_summary_statistics_count_every_message(synthetic):
    path, w = synthetic
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.chunk_indexes, "messages are indexed"
    assert summary.statistics.message_count == sum(w["count"].values())
    by_topic = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert by_topic == w["count"]
    assert summary.statistics.attachment_count == 2
    assert len(summary.attachment_indexes) == 2
    assert summary.statistics.channel_count == len(w["count"])  # each channel registered once
    assert summary.statistics.schema_count == 8  # each schema registered once
    assert summary.statistics.message_start_time == START_NS
    assert summary.statistics.message_end_time == START_NS + round((DURATION - 1 / RATE) * 1e9)


# --------------------------------------------------------------------------- times, header, chunks

def test_times_are_wall_clock_from_the_start_stamp_and_read_back_as_run_time(synthetic):
    path, w = synthetic
    _, messages = _messages(path)
    for _, channel, doc, m in messages:
        assert m.log_time >= START_NS and m.publish_time == m.log_time
        stamps = [doc["timestamp"]] if "timestamp" in doc else [
            x["timestamp"] for x in doc.get("transforms", []) + doc.get("entities", [])]
        assert stamps and all(s["sec"] * NS + s["nsec"] == m.log_time for s in stamps), channel.topic
    run = read_run(path)
    assert run.start_ns == START_NS and run.metadata["smores.run"]["start_ns"] == str(START_NS)
    assert run.end == pytest.approx(DURATION - 1 / RATE)
    for m, rows in w["alignment"].items():
        assert list(run.alignment[m][:, 0]) == [r[0] for r in rows]
    assert [e["t"] for e in run.events] == sorted(e["t"] for e in w["events"])


def test_the_start_is_the_time_the_log_is_opened_by_default(tmp_path):
    before = time.time_ns()
    with RunLog(tmp_path / "run.mcap", [1]) as log:
        log.pose(2.5, 1, 0.0, 0.0, 0.0)
    after = time.time_ns()
    assert before <= log.start_ns <= after
    _, messages = _messages(tmp_path / "run.mcap")
    assert [m.log_time for _, _, _, m in messages] == [log.start_ns + 2_500_000_000]
    run = read_run(tmp_path / "run.mcap")
    assert run.start_ns == log.start_ns and run.poses[1][0, 0] == 2.5


def test_header_profile_and_zstd_chunks_of_one_schema_each(synthetic):
    path, _ = synthetic
    with open(path, "rb") as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
    assert header.profile == PROFILE == "x-smores" and header.library.startswith("smores ")
    assert summary.chunk_indexes
    for chunk in summary.chunk_indexes:
        assert chunk.compression == "zstd" and chunk.compressed_size < chunk.uncompressed_size
        schemas = {summary.schemas[summary.channels[c].schema_id].name for c in chunk.message_index_offsets}
        assert len(schemas) == 1, schemas  # a reader of some topics skips the other chunks


@pytest.mark.parametrize("start_ns", [-1, 1.5, True, "0"])
def test_a_bad_start_stamp_is_refused(tmp_path, start_ns):
    with pytest.raises(ValueError, match="start_ns"):
        RunLog(tmp_path / "run.mcap", [1], start_ns=start_ns)


# --------------------------------------------------------------------------- what is not re-logged

CONTROL = 40  # Hz, the executive's command rate


def test_an_unchanged_pose_is_logged_at_the_keepalive_and_a_change_after_its_held_sample(tmp_path):
    """Still for 10 s at 20 Hz, then moving: 1 Hz keep-alives, the last still sample, every moving one."""
    path = tmp_path / "run.mcap"
    with RunLog(path, [1], start_ns=START_NS) as log:
        for i in range(300):  # 15 s at 20 Hz
            t = i / 20
            x = 1.0 if t < 10 else 1.0 + 0.01 * (i - 199)
            log.pose(t, 1, x, 2.0, 0.5)
    rows = read_run(path).poses[1]
    still = rows[rows[:, 1] == 1.0]
    assert list(still[:, 0]) == [float(s) for s in range(10)] + [9.95]  # keep-alives, then the held sample
    moving = rows[rows[:, 1] > 1.0]
    assert list(moving[:, 0]) == [i / 20 for i in range(200, 300)]  # every changed sample
    np.testing.assert_allclose(moving[:, 1], [1.0 + 0.01 * (i - 199) for i in range(200, 300)], atol=1e-9)
    assert KEEPALIVE == 1.0


def test_a_command_is_logged_on_change_settling_at_every_sample_and_the_last_one_at_close(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1, 2], start_ns=START_NS) as log:
        for i in range(CONTROL * 5):  # 5 s at 40 Hz
            t = i / CONTROL
            log.command(t, 1, 0.05 if t >= 2 else 0.0, 0.0, 2.0 if t >= 2 else 0.0, 2.0 if t >= 2 else 0.0)
            log.command(t, 2, 0.01, -0.1, 0.2, 0.6)  # never changes
    run = read_run(path)
    one, two = run.commands[1], run.commands[2]
    settling = [i / CONTROL for i in range(2 * CONTROL, 3 * CONTROL)]  # every sample for 1 s after the change
    assert list(one[:, 0]) == [0.0, 1.0, 1.975, *settling, 3.975, 4.975]  # the held 0 before 2 s, keep-alives
    assert list(one[:, 1]) == [0.0] * 3 + [0.05] * (len(settling) + 2)
    assert list(two[:, 0]) == [0.0, 1.0, 2.0, 3.0, 4.0, 4.975]
    np.testing.assert_allclose(two[:, 1:], [[0.01, -0.1, 0.2, 0.6]] * 6)


def _hold(rows: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A step signal (the logged commands) at times ``t``: the last logged value at or before each."""
    return rows[np.searchsorted(rows[:, 0], t, side="right") - 1, 1:]


def test_logged_signals_are_the_signals(tmp_path):
    """What was skipped is recovered: commands as steps, poses by straight lines between logged samples."""
    rng = np.random.default_rng(3)
    t = np.arange(0, 60, 1 / CONTROL)
    cmd = np.where((t // 7 % 2)[:, None] == 1, np.round(rng.normal(0, 0.05, (len(t), 4)), 3), 0.0)
    cmd[(t > 30) & (t < 40)] = [0.02, 0.1, 0.5, 1.1]  # a constant stretch while moving
    x = np.interp(t, [0, 20, 35, 60], [0.0, 0.0, 1.5, 1.5])  # still, a drive, still
    path = tmp_path / "run.mcap"
    with RunLog(path, [1], start_ns=START_NS) as log:
        for i, ti in enumerate(t):
            log.command(ti, 1, *cmd[i])
            if i % 2 == 0:
                log.pose(ti, 1, x[i], 0.5, 0.0)
    run = read_run(path)
    np.testing.assert_allclose(_hold(run.commands[1], t), cmd, atol=RESOLUTION)
    poses = run.poses[1]
    np.testing.assert_allclose(np.interp(t[::2], poses[:, 0], poses[:, 1]), x[::2], atol=RESOLUTION)
    assert len(poses) < 0.5 * len(t[::2])  # the still minute is not logged at 20 Hz
    assert np.max(np.diff(poses[:, 0])) <= KEEPALIVE + 1e-9


def test_keepalive_zero_logs_every_sample(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1], keepalive=0, start_ns=START_NS) as log:
        for i in range(50):
            log.pose(i / 20, 1, 0.0, 0.0, 0.0)
            log.command(i / 20, 1, 0.0, 0.0, 0.0, 0.0)
    run = read_run(path)
    assert len(run.poses[1]) == len(run.commands[1]) == 50


def test_transforms_and_scene_of_still_modules_wait_for_the_keepalive(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1, 2], start_ns=START_NS) as log:
        for i in range(60):  # 3 s at 20 Hz; module 2 moves from 1.5 s on, module 1 docks at 2 s
            t = i / 20
            poses = {1: (0.0, 0.0, 0.0), 2: (0.0 if t < 1.5 else 0.05 * (t - 1.45), 1.0, 0.0)}
            log.transforms(t, poses)
            if i % 10 == 0:
                log.scene(t, poses, docked={1} if t >= 2 else set())
    _, messages = _messages(path, ["/tf", "/scene"])
    tf = [(round((m.log_time - START_NS) / NS, 3), sorted(x["child_frame_id"] for x in d["transforms"]))
          for _, c, d, m in messages if c.topic == "/tf"]
    times = [t for t, _ in tf]
    assert tf[0] == (0.0, ["module_1", "module_2"]) and (1.0, ["module_1", "module_2"]) in tf
    assert (1.45, ["module_2"]) in tf  # module 2's held transform before it moved
    assert all(frames == ["module_2"] for t, frames in tf if t not in (0.0, 1.0, 2.0, 2.95))
    assert times == sorted(times) and times[-1] == 2.95  # the last transforms, at close
    scene = [(round((m.log_time - START_NS) / NS, 3), {e["id"]: e["metadata"][1]["value"] for e in d["entities"]})
             for _, c, d, m in messages if c.topic == "/scene"]
    assert scene == [(0.0, {"module_1": "free", "module_2": "free"}),
                     (1.0, {"module_1": "free", "module_2": "free"}),  # a keep-alive
                     (1.5, {"module_2": "free"}),
                     (2.0, {"module_1": "docked", "module_2": "free"}),
                     (2.5, {"module_1": "docked", "module_2": "free"})]  # module 1 settling after its change


def _bench():
    spec = importlib.util.spec_from_file_location("bench_log", ROOT / "bench" / "bench_log.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_hour_long_log_takes_at_most_1_mb_per_module_hour(tmp_path):
    """The benchmark's synthetic run (bench/bench_log.py), three modules for an hour at the executive's rates,
    every channel kept: each module drives for 1 to 4 minutes, adjusts, docks and stays docked."""
    path = tmp_path / "hour.mcap"
    figures = _bench().synthesise(path, modules=3, helpers=0, hours=1.0, seed=2)
    assert figures["mb_per_module_hour"] <= 1.0
    run = read_run(path)
    assert set(run.topics) >= {"/tf", "/scene", "/events", "/smores/events", "/modules/0/pose", "/modules/0/cmd",
                               "/modules/0/alignment"}
    assert run.end == pytest.approx(3600 - 1 / 40)
    for rows in run.poses.values():
        assert rows[0, 0] == 0.0 and rows[-1, 0] == pytest.approx(3600 - 1 / 20)
        assert np.max(np.diff(rows[:, 0])) <= KEEPALIVE + 1e-9
    assert [e["kind"] for e in run.events].count("docked") == 3


# --------------------------------------------------------------------------- atomic, interrupted

def test_nothing_at_path_until_closed(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1]) as log:
        log.pose(0.0, 1, 0.0, 0.0, 0.0)
        assert not path.exists()
        assert len(list(tmp_path.iterdir())) == 1  # the temporary file, next to path
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]
    assert log.closed
    log.close()  # idempotent


@pytest.mark.parametrize("exc", [RuntimeError("simulation blew up"), KeyboardInterrupt()])
def test_interrupted_run_still_leaves_a_readable_log(tmp_path, exc):
    path = tmp_path / "sub" / "run.mcap"
    with pytest.raises(type(exc)), RunLog(path, [1, "H0"], helpers=["H0"]) as log:
        for i in range(30):
            log.pose(i * 0.1, 1, 0.01 * i, 0.0, 0.0)
        log.event(2.9, "failure", "interrupted", module=1, level=4)
        raise exc
    run = read_run(path)
    assert run.poses[1].shape == (30, 4)
    assert run.events[0]["kind"] == "failure"
    assert [p.name for p in path.parent.iterdir()] == ["run.mcap"]


def test_closed_log_refuses_writes(tmp_path):
    log = RunLog(tmp_path / "run.mcap", [1])
    log.close()
    with pytest.raises(ValueError, match="closed"):
        log.pose(0.0, 1, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("call", [
    lambda log: log.pose(-1.0, 1, 0, 0, 0),
    lambda log: log.pose(float("nan"), 1, 0, 0, 0),
    lambda log: log.pose(0.0, 1, float("nan"), 0, 0),
    lambda log: log.command(0.0, 1, float("inf"), 0, 0, 0),
    lambda log: log.pose(0.0, "a/b", 0, 0, 0),
    lambda log: log.pose(0.0, True, 0, 0, 0),
    lambda log: log.pose(0.0, "1", 0, 0, 0),  # same topic as the int 1
    lambda log: log.alignment(0.0, 1, 0, 0, 0, "z"),
    lambda log: log.event(0.0, "two words", "x"),
    lambda log: log.event(0.0, "docked", "x", level=9),
    lambda log: log.metadata("smores.run", {}),
])
def test_bad_values_are_refused_and_the_log_survives(tmp_path, call):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1]) as log:
        with pytest.raises(ValueError):
            call(log)
        log.pose(0.0, 1, 0.0, 0.0, 0.0)
    assert read_run(path).poses[1].shape == (1, 4)


def test_numpy_values_and_ids_are_accepted(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [np.int64(4)]) as log:
        log.pose(np.float64(0.5), np.int64(4), np.float32(0.25), np.float64(1.0), np.float32(0.0))
        log.transforms(0.5, {np.int64(4): np.array([0.25, 1.0, 0.0])})
    run = read_run(path)
    assert list(run.poses) == [4] and type(run.ids[0]) is int
    np.testing.assert_allclose(run.poses[4], [[0.5, 0.25, 1.0, 0.0]])


def test_samples_come_back_in_time_order(tmp_path):
    path = tmp_path / "run.mcap"
    with RunLog(path, [1]) as log:
        for t in (2.0, 0.0, 1.0):
            log.pose(t, 1, t, 0.0, 0.0)
            log.event(t, "tick", f"at {t}")
    run = read_run(path)
    np.testing.assert_allclose(run.poses[1][:, :2], [[0, 0], [1, 1], [2, 2]])
    assert [e["message"] for e in run.events] == ["at 0.0", "at 1.0", "at 2.0"]


# --------------------------------------------------------------------------- foreign logs

def test_ids_and_events_from_a_log_without_smores_metadata(tmp_path):
    """A plain MCAP with the same topics: digit ids become ints, event lines are parsed back."""
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        log_schema = writer.register_schema("foxglove.Log", "jsonschema", b"{}")
        for topic in ("/modules/7/pose", "/modules/H1/pose", "/modules/007/pose"):
            channel = writer.register_channel(topic, "json", schema)
            doc = {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "world",
                   "pose": {"position": {"x": 1.0, "y": 2.0, "z": 0.04},
                            "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}}
            writer.add_message(channel, log_time=10**9, data=json.dumps(doc).encode(), publish_time=10**9)
        channel = writer.register_channel("/events", "json", log_schema)
        for text in ("docked: module 7 to 8 (TOP-BOTTOM)", "hello world"):
            doc = {"timestamp": {"sec": 2, "nsec": 0}, "level": 2, "message": text, "name": "x", "file": "",
                   "line": 0}
            writer.add_message(channel, log_time=2 * 10**9, data=json.dumps(doc).encode(), publish_time=2 * 10**9)
        writer.finish()
    run = read_run(path)
    assert set(run.poses) == {7, "H1", "007"}
    assert run.events[0] == {"t": 2.0, "level": 2, "kind": "docked", "module": 7, "message": "to 8 (TOP-BOTTOM)"}
    assert run.events[1]["message"] == "hello world" and run.events[1]["module"] is None


def test_a_log_written_before_the_start_stamp_reads_from_zero(tmp_path):
    """The previous format: log times are run seconds, /events carries kind, module and detail, no smores.Event."""
    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="smores 0.1.0")
        pose = writer.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        line = writer.register_schema("foxglove.Log", "jsonschema", b"{}")
        channel = writer.register_channel("/modules/3/pose", "json", pose)
        events = writer.register_channel("/events", "json", line)
        for i in range(5):
            doc = {"timestamp": {"sec": i, "nsec": 0}, "frame_id": "world",
                   "pose": {"position": {"x": 0.1 * i, "y": 0.0, "z": 0.04},
                            "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}}
            writer.add_message(channel, log_time=i * NS, data=json.dumps(doc).encode(), publish_time=i * NS)
        doc = {"timestamp": {"sec": 4, "nsec": 0}, "level": 2, "message": "docked: module H0 to 3", "name": "smores",
               "file": "", "line": 0, "kind": "docked", "module": "H0", "detail": "to 3"}
        writer.add_message(events, log_time=4 * NS, data=json.dumps(doc).encode(), publish_time=4 * NS)
        writer.add_metadata("smores.run", {"format": "smores.runlog/1", "ids": "[3, \"H0\"]", "helpers": "[\"H0\"]",
                                           "module_width": "0.08", "smores": "0.1.0"})
        writer.finish()
    run = read_run(path)
    assert run.start_ns == 0 and run.end == 4.0
    assert list(run.poses[3][:, 0]) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert list(run.events) == [{"t": 4.0, "level": 2, "kind": "docked", "module": "H0", "message": "to 3"}]


def with_a_broken_message(path, topic: str) -> None:
    """The synthetic smores log with ``topic``'s messages not JSON."""
    write_synthetic(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages())
        metadata = list(reader.iter_metadata())
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile=PROFILE)
        schemas = {i: writer.register_schema(s.name, s.encoding, s.data) for i, s in summary.schemas.items()}
        channels = {i: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
                    for i, c in summary.channels.items()}
        for _, channel, m in messages:
            data = b"{not json" if channel.topic == topic else m.data
            writer.add_message(channels[channel.id], log_time=m.log_time, data=data, publish_time=m.publish_time)
        for m in metadata:
            writer.add_metadata(m.name, m.metadata)
        writer.finish()


def test_each_kind_of_message_is_read_when_first_used(tmp_path):
    """A figure of the paths reads the poses only: a broken command does not stop it, reading commands does."""
    path = tmp_path / "run.mcap"
    with_a_broken_message(path, "/modules/2/cmd")
    run = read_run(path)  # the summary, metadata and attachments only
    assert run.ids == (1, 2, 3, HELPER) and set(run.poses) == {1, 2, 3, HELPER}
    assert len(run.events) == 10 and set(run.alignment) == {2, 3}
    with pytest.raises(InputError, match="/modules/2/cmd") as err:
        dict(run.commands)
    assert err.value.file == str(path)


# --------------------------------------------------------------------------- bad files

def test_missing_file_is_an_input_error(tmp_path):
    path = tmp_path / "nope.mcap"
    with pytest.raises(InputError, match="no such file") as err:
        read_run(path)
    assert err.value.file == str(path) and "nope.mcap" in str(err.value)


def test_directory_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="directory"):
        read_run(tmp_path)


@pytest.mark.parametrize("content", [b"", b"hello, not an mcap file\n", b'{"format": "smores.plan/1"}'])
def test_not_mcap_is_an_input_error(tmp_path, content):
    path = tmp_path / "plan.mcap"
    path.write_bytes(content)
    with pytest.raises(InputError, match="not an MCAP file") as err:
        read_run(path)
    assert err.value.file == str(path) and "plan.mcap" in str(err.value)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_mcap_is_an_input_error(synthetic, tmp_path, fraction):
    source, _ = synthetic
    data = source.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: max(8, int(len(data) * fraction))] if fraction else data[:-1])
    with pytest.raises(InputError, match="truncated") as err:
        read_run(path)
    assert err.value.file == str(path)


def test_damaged_mcap_never_leaks_an_mcap_exception(synthetic, tmp_path):
    source, _ = synthetic
    data = source.read_bytes()
    path = tmp_path / "damaged.mcap"
    rng = np.random.default_rng(7)
    for offset in sorted(rng.integers(8, len(data) - 8, size=40)):
        damaged = bytearray(data)
        damaged[offset:offset + 4] = b"\xff\x00\x13\x37"
        path.write_bytes(bytes(damaged))
        try:
            run = read_run(path)
            for part in (run.poses, run.commands, run.alignment, run.alignment_axis):
                dict(part)
            list(run.events)
        except InputError as exc:
            assert exc.file == str(path)


def test_old_alignment_samples_without_a_phase_read_as_adjustment(tmp_path):
    path = tmp_path / "old.mcap"
    with RunLog(path, [1]) as log:
        log._write("/modules/1/alignment", "smores.Alignment", 0,  # as written before the phase was stored
                   {"timestamp": {"sec": 0, "nsec": 0}, "x": 0.1, "y": 0.0, "theta": 0.0, "axis": "y"})
        log.alignment(0.025, 1, 0.09, 0.0, 0.0, "y", phase="approach")
    run = read_run(path)
    assert list(run.alignment_phase[1]) == ["adjust", "approach"]
    assert run.alignment[1].shape == (2, 4)


def test_joint_states_and_3d_frames_round_trip(synthetic, tmp_path):
    path, w = synthetic
    run = read_run(path)
    assert run.topics["/modules/1/joints"] == "smores.JointState"
    for m, rows in w["joints"].items():
        assert np.allclose(run.joints[m], np.array(rows))  # t, left, right, pan, tilt, their torques
    out = tmp_path / "frames.mcap"
    turn = np.eye(4)
    turn[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]  # 90 deg about y: TOP up
    turn[:3, 3] = (0.1, 0.2, 0.12)
    with RunLog(out, [1]) as log:
        log.frames_3d(1.0, {1: turn}, docked={1})
    _, messages = _messages(out)
    (tf,) = [d for _, c, d, _ in messages if c.topic == "/tf"]
    (scene,) = [d for _, c, d, _ in messages if c.topic == "/scene"]
    _validator(_foxglove_schema("foxglove.FrameTransforms")).validate(tf)
    _validator(_foxglove_schema("foxglove.SceneUpdate")).validate(scene)
    h = math.sqrt(0.5)
    assert tf["transforms"][0]["translation"] == {"x": 0.1, "y": 0.2, "z": 0.12}
    assert tf["transforms"][0]["rotation"] == pytest.approx({"x": 0.0, "y": h, "z": 0.0, "w": h}, abs=1e-7)
    cube = scene["entities"][0]["cubes"][0]
    assert cube["pose"]["orientation"] == tf["transforms"][0]["rotation"]
    assert scene["entities"][0]["metadata"][1] == {"key": "state", "value": "docked"}
