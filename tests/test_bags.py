"""ROS 2 bags in and out: bags written here with rosbags itself (not our exporter) read as
the recordings they were made from, export then import gives a recording back, and bad bags
and maps fail with one line naming the bag, topic and time or the map file and key."""

from __future__ import annotations

import argparse
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from batchlfd.commands.ingest import add_parsers
from batchlfd.demo.analysis import analyse
from batchlfd.demo.bag_export import export_bag
from batchlfd.demo.bag_import import import_bag
from batchlfd.demo.bag_map import (
    DEFAULT_MAP,
    DEFAULT_MAP_TOML,
    BagError,
    BagMapError,
    ClosureSource,
    load_map,
    parse_map_text,
)
from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.pipeline import learn_from_analyses

DEMOS = Path(str(resources.files("batchlfd.scenarios").joinpath("demos")))
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


@pytest.fixture(scope="module")
def goal1() -> Demonstration:
    return load_demonstration(DEMOS / "thesis-goal1.jsonl")


@pytest.fixture(scope="module")
def goal1_learned(goal1):
    a = analyse(goal1)
    return [e.label() for e in a.recognition.episodes], schemas(a)


def schemas(analysis) -> list:
    learned = learn_from_analyses([analysis])[0]
    return sorted((s.name, s.preconditions, s.effects) for s in learned.schemas)


def stamp(t_s: float):
    ns = round(t_s * 1e9)
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def transform(parent: str, child: str, t_s: float, p, q=(0.0, 0.0, 0.0, 1.0)):
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp(t_s), frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
            rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def world_poses(demo: Demonstration, t_s: np.ndarray):
    """The recording's world poses interpolated at ``t_s``: hand (n, 3), cubes (n, c, 3) and
    (n, c, 4), closure and held at the frame at or before each time."""
    hand = demo.frame.to_world(demo.hand_pos_m)
    pos = demo.frame.to_world(demo.cube_pos_m)
    quat = demo.frame.quat_to_world(demo.cube_quat_xyzw)

    def lerp(x):
        flat = x.reshape(len(demo.t_s), -1)
        cols = [np.interp(t_s, demo.t_s, flat[:, k]) for k in range(flat.shape[1])]
        return np.stack(cols, axis=1).reshape((len(t_s), *x.shape[1:]))

    q = lerp(quat)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    i = np.clip(np.searchsorted(demo.t_s, t_s + 1e-9, side="right") - 1, 0, demo.frame_count - 1)
    return lerp(hand), lerp(pos), q, demo.hand_closed[i], demo.held[i]


def write_same_rate_bag(path: Path, demo: Demonstration, storage=StoragePlugin.MCAP) -> None:
    """What a tracker's ROS node would record: one /tf message per frame (hand and cubes in
    the world frame), the closure as a Bool and the held cube as a String."""
    hand, pos, quat, closed, held = world_poses(demo, demo.t_s)
    with Writer(path, version=9, storage_plugin=storage) as w:
        tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=TS)
        cl = w.add_connection("/hand/closed", "std_msgs/msg/Bool", typestore=TS)
        hd = w.add_connection("/hand/held", "std_msgs/msg/String", typestore=TS)
        for f, t in enumerate(demo.t_s):
            ns = round(t * 1e9)
            trs = [transform("world", "hand", t, hand[f])]
            trs += [transform("world", c, t, pos[f, i], quat[f, i]) for i, c in enumerate(demo.cube_names)]
            msg = T["tf2_msgs/msg/TFMessage"](transforms=trs)
            w.write(tf, ns, TS.serialize_cdr(msg, msg.__msgtype__))
            msg = T["std_msgs/msg/Bool"](data=bool(closed[f]))
            w.write(cl, ns, TS.serialize_cdr(msg, msg.__msgtype__))
            name = demo.cube_names[held[f]] if held[f] >= 0 else ""
            msg = T["std_msgs/msg/String"](data=name)
            w.write(hd, ns, TS.serialize_cdr(msg, msg.__msgtype__))


def test_a_bag_recorded_like_the_recording_learns_the_same(tmp_path, goal1, goal1_learned):
    bag = tmp_path / "goal1_bag"
    write_same_rate_bag(bag, goal1)
    result = import_bag(bag)  # no recording header in the bag: the default map
    assert result.bag_map is DEFAULT_MAP
    assert result.gaps == ()
    demo = result.demo
    assert demo.frame_count == goal1.frame_count
    assert demo.rate_hz == pytest.approx(90.0, rel=1e-3)
    np.testing.assert_allclose(demo.cube_pos_m, goal1.cube_pos_m, atol=1e-5)
    a = analyse(demo)
    labels, learned = goal1_learned
    assert [e.label() for e in a.recognition.episodes] == labels
    assert schemas(a) == learned


MAP_100HZ = """\
world_frame = "map"
rate_hz = 90.0

[side]
origin_m = [2.0, 0.0, 0.75]
yaw_deg = 180

[hand]
topic = "/vr/hand_pose"        # PoseStamped in the headset's frame
closed_topic = "/vr/joints"    # JointState: the hand is closed below 2 cm of finger opening
closed_joint = "finger"
closed_below = 0.02

[cubes.red]
frame = "tracker/red"
edge_m = 0.05
[cubes.green]
frame = "tracker/green"
edge_m = 0.05
[cubes.blue]
frame = "tracker/blue"
edge_m = 0.05
[cubes.yellow]
frame = "tracker/yellow"
edge_m = 0.05
"""

VR_ORIGIN = np.array([0.5, -0.25, 0.1])  # the headset frame in the world (tf_static)
TRACKER_AT = np.array([0.1, -0.2, 0.05])  # the cube tracker's frame: moved and turned 90 degrees
TRACKER_Q = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])


def in_tracker(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World poses (n, 3), (n, 4) as seen in the tracker's frame."""
    from batchlfd.scene import quat_mul

    d = p - TRACKER_AT
    local = np.stack([d[:, 1], -d[:, 0], d[:, 2]], axis=1)  # rotate by -90 degrees about z
    inv = TRACKER_Q * np.array([-1.0, -1.0, -1.0, 1.0])
    return local, quat_mul(inv, q)


def write_tracker_bag(path: Path, demo: Demonstration, rng, silent=None) -> None:
    """A tracker's bag: cube tf at 100 Hz in a frame below the world, the hand as PoseStamped
    in a static headset frame, the finger joint at 30 Hz; every message logged 0-4 ms late,
    so the bag's order is not the stamps' order; tf frame 400 missing; ``silent`` =
    (cube, start_s, end_s) drops that cube's transforms for a while."""
    t_tf = np.arange(0.0, demo.t_s[-1], 0.01)
    t_tf = np.delete(t_tf, 400)
    t_grip = np.arange(0.0, demo.t_s[-1], 1 / 30)
    hand, pos, quat, _, _ = world_poses(demo, t_tf)
    *_, closed, _ = world_poses(demo, t_grip)
    messages = []  # (log_ns, topic, msg)

    def late(t):
        return round((t + rng.uniform(0.0, 0.004)) * 1e9)

    static = T["tf2_msgs/msg/TFMessage"](transforms=[transform("map", "vr_origin", 0.0, VR_ORIGIN)])
    messages.append((0, "/tf_static", static))
    local = [in_tracker(pos[:, i], quat[:, i]) for i in range(len(demo.cube_names))]
    for f, t in enumerate(t_tf):
        trs = [transform("map", "tracker", t, TRACKER_AT, TRACKER_Q)]
        for i, c in enumerate(demo.cube_names):
            if silent and c == silent[0] and silent[1] <= t <= silent[2]:
                continue
            trs.append(transform("tracker", f"tracker/{c}", t, local[i][0][f], local[i][1][f]))
        messages.append((late(t), "/tf", T["tf2_msgs/msg/TFMessage"](transforms=trs)))
        p = hand[f] - VR_ORIGIN
        pose = T["geometry_msgs/msg/PoseStamped"](
            header=T["std_msgs/msg/Header"](stamp=stamp(t), frame_id="vr_origin"),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        messages.append((late(t), "/vr/hand_pose", pose))
    for k, t in enumerate(t_grip):
        js = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=""),
            name=["wrist", "finger"],
            position=np.array([0.3, 0.005 if closed[k] else 0.06]),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        messages.append((late(t), "/vr/joints", js))
    messages.sort(key=lambda m: m[0])
    types = {"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
             "/vr/hand_pose": "geometry_msgs/msg/PoseStamped", "/vr/joints": "sensor_msgs/msg/JointState"}  # fmt: skip
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {topic: w.add_connection(topic, msgtype, typestore=TS) for topic, msgtype in types.items()}
        for log_ns, topic, msg in messages:
            w.write(conns[topic], log_ns, TS.serialize_cdr(msg, msg.__msgtype__))


@pytest.fixture
def tracker_map(tmp_path):
    path = tmp_path / "tracker_map.toml"
    path.write_text(MAP_100HZ)
    return load_map(path)


def test_a_100hz_tracker_bag_out_of_order_learns_the_same(tmp_path, goal1, goal1_learned, tracker_map):
    bag = tmp_path / "tracker_bag"
    write_tracker_bag(bag, goal1, np.random.default_rng(0))
    result = import_bag(bag, tracker_map)
    # One missing 100 Hz frame is 20 ms without a message: within 2 frames at 90 Hz.
    assert result.gaps == ()
    demo = result.demo
    assert demo.rate_hz == 90.0
    assert demo.meta["held_known"] is False  # no held topic: the grasp is inferred
    t = demo.t_s
    np.testing.assert_allclose(np.diff(t), 1 / 90, atol=1e-9)
    hand, pos, _, _, _ = world_poses(goal1, t)
    # Resampled from 100 Hz back onto the recording's own clock (both start at 0); across the
    # missing frame a moving cube is interpolated over 20 ms instead of 10.
    np.testing.assert_allclose(demo.frame.to_world(demo.cube_pos_m), pos, atol=3e-3)
    np.testing.assert_allclose(demo.frame.to_world(demo.hand_pos_m), hand, atol=3e-3)
    a = analyse(demo)
    labels, learned = goal1_learned
    assert [e.label() for e in a.recognition.episodes] == labels
    assert schemas(a) == learned


def test_a_silent_cube_is_reported_as_a_gap(tmp_path, goal1, goal1_learned, tracker_map):
    bag = tmp_path / "silent_bag"
    # Yellow rests on the table all through goal1: half a second without it is interpolated.
    write_tracker_bag(bag, goal1, np.random.default_rng(1), silent=("yellow", 5.0, 5.5))
    result = import_bag(bag, tracker_map)
    assert len(result.gaps) == 1
    gap = result.gaps[0]
    assert (gap.body, gap.source) == ("yellow", "tf tracker->tracker/yellow")
    assert gap.start_s == pytest.approx(4.99, abs=0.011)
    assert gap.end_s == pytest.approx(5.51, abs=0.011)
    assert "yellow: tf tracker->tracker/yellow: no message from 4.99" in gap.text()
    labels, _ = goal1_learned
    assert [e.label() for e in analyse(result.demo).recognition.episodes] == labels
    # Stricter: the one missing frame is reported as well at 100 Hz with one period allowed.
    strict = import_bag(bag, tracker_map, rate_hz=100.0, max_gap_periods=1.0)
    assert {g.body for g in strict.gaps} == {"hand", "red", "green", "blue", "yellow"}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_export_then_import_gives_the_recording_back(tmp_path, storage):
    demo = load_demonstration(DEMOS / "thesis-goal2.jsonl")
    bag = export_bag(demo, tmp_path / "out_bag", storage=storage)
    back = import_bag(bag)
    assert back.gaps == ()
    b = back.demo
    assert (b.cube_names, b.side, b.rate_hz) == (demo.cube_names, demo.side, demo.rate_hz)
    assert b.frame == demo.frame
    np.testing.assert_allclose(b.t_s, demo.t_s, atol=1e-6)
    np.testing.assert_allclose(b.hand_pos_m, demo.hand_pos_m, atol=1e-6)
    np.testing.assert_allclose(b.cube_pos_m, demo.cube_pos_m, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(b.cube_quat_xyzw * demo.cube_quat_xyzw, -1)), 1.0, atol=1e-6)
    np.testing.assert_array_equal(b.hand_closed, demo.hand_closed)
    np.testing.assert_array_equal(b.held, demo.held)
    assert b.meta["goal"] == "goal2"  # the header line travels on /batchlfd/recording
    if storage == "mcap":  # a bare .mcap file reads the same
        alone = import_bag(bag / "out_bag.mcap").demo
        np.testing.assert_allclose(alone.cube_pos_m, demo.cube_pos_m, atol=1e-6)


def test_export_writes_poses_in_the_world_frame(tmp_path, goal1):
    from rosbags.highlevel import AnyReader

    bag = export_bag(goal1, tmp_path / "w")
    with AnyReader([bag], default_typestore=TS) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        conn = next(c for c in r.connections if c.topic == "/tf")
        _, _, raw = next(iter(r.messages([conn])))
        msg = r.deserialize(raw, conn.msgtype)
    assert topics == {"/tf": "tf2_msgs/msg/TFMessage", "/hand/closed": "std_msgs/msg/Bool",
                      "/hand/held": "std_msgs/msg/String", "/batchlfd/recording": "std_msgs/msg/String"}  # fmt: skip
    red = next(t for t in msg.transforms if t.child_frame_id == "red")
    assert red.header.frame_id == "world"
    world = goal1.frame.to_world(goal1.cube_pos_m[0, 0])
    v = red.transform.translation
    np.testing.assert_allclose([v.x, v.y, v.z], world, atol=1e-9)
    assert world[0] > 1.0  # the human side's cubes sit at the far end of the table


POSE_MAP = """\
[side]
origin_m = [2.0, 0.0, 0.75]
yaw_deg = 180
[hand]
topic = "/vr/hand_pose"
closed_topic = "/vr/closed"
[cubes.red]
topic = "/red_pose"
edge_m = 0.05
[cubes.green]
frame = "g"
edge_m = 0.05
[cubes.blue]
frame = "b"
edge_m = 0.05
[cubes.yellow]
frame = "y"
edge_m = 0.05
"""


def test_export_with_a_map_of_pose_topics_reads_back(tmp_path, goal1):
    m = parse_map_text(POSE_MAP, "pose_map.toml")
    bag = export_bag(goal1, tmp_path / "p", m)
    back = import_bag(bag, m).demo
    np.testing.assert_allclose(back.cube_pos_m, goal1.cube_pos_m, atol=1e-6)
    np.testing.assert_allclose(back.hand_pos_m, goal1.hand_pos_m, atol=1e-6)
    assert back.meta["held_known"] is False  # the map names no held topic


# --- bad input -----------------------------------------------------------------------------


def test_a_bag_without_the_mapped_topic_names_bag_and_topic(tmp_path, goal1):
    bag = tmp_path / "b"
    export_bag(goal1, bag)
    m = parse_map_text(MAP_100HZ, "tracker_map.toml")
    with pytest.raises(BagError) as e:
        import_bag(bag, m)
    msg = str(e.value)
    assert msg.startswith(f"{bag}: /vr/hand_pose: no such topic in the bag (topics: ")
    assert "\n" not in msg


def test_a_bag_without_the_mapped_frame_names_bag_and_frame(tmp_path, goal1):
    bag = export_bag(goal1, tmp_path / "b")
    m = parse_map_text(DEFAULT_MAP_TOML.replace('frame = "red"', 'frame = "purple"'), "m.toml")
    with pytest.raises(BagError, match=r"b: /tf: no transform to frame 'purple' for red \(child frames: blue, green, hand, red, yellow\)"):
        import_bag(bag, m)


def test_a_bad_message_names_bag_topic_and_time(tmp_path, goal1, tracker_map):
    bag = tmp_path / "j"
    write_tracker_bag(bag, goal1, np.random.default_rng(2))
    thumb = replace(tracker_map, closure=ClosureSource("/vr/joints", "thumb", closed_below=0.02))
    with pytest.raises(BagError, match=rf"^{bag}: /vr/joints at 0\.000000 s: no joint 'thumb' \(joints: wrist, finger\)$"):
        import_bag(bag, thumb)
    as_bool = replace(tracker_map, closure=ClosureSource("/vr/joints"))
    with pytest.raises(BagError, match=r": /vr/joints: expected std_msgs/msg/Bool, got sensor_msgs/msg/JointState$"):
        import_bag(bag, as_bool)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[hand\n", r"/bad\.toml: not valid TOML: "),
        ("[side]\norigin_m = [2, 0, 0.75]\n[hand]\nframe = 'hand'\n[cubes.red]\nframe = 'r'\nedge_m = 0.05\n",
         r"/bad\.toml: hand\.closed_topic: missing$"),
        ("[side]\norigin_m = [2, 0]\n", r"/bad\.toml: side\.origin_m: expected 3 numbers, got \[2, 0\]$"),
        ("[side]\norigin_m = [2, 0, 0]\n[hand]\nframe = 'h'\ntopic = '/h'\nclosed_topic = '/c'\n",
         r"/bad\.toml: hand: give either frame \(a tf child frame\) or topic \(PoseStamped\)$"),
        ("[side]\norigin_m = [2, 0, 0]\n[hand]\nframe = 'h'\nclosed_topic = '/c'\n[cubes.red]\nframe = 'r'\nedge_m = -1\n",
         r"/bad\.toml: cubes\.red\.edge_m: must be positive, got -1\.0$"),
        ("[side]\norigin_m = [2, 0, 0]\n[hand]\nframe = 'h'\nclosed_topic = '/c'\nclosed_joint = 'f'\n",
         r"/bad\.toml: hand\.closed_joint: give one threshold: closed_below or closed_above$"),
        ("wrold_frame = 'x'\n", r"/bad\.toml: wrold_frame: unknown key \(expected world_frame, "),
        ("stamps = 'wall'\n", r"/bad\.toml: stamps: expected one of header, log, got 'wall'$"),
    ],
)
def test_a_malformed_map_names_file_and_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(BagMapError, match=message):
        load_map(path)


def test_not_a_bag(tmp_path):
    with pytest.raises(BagError, match=r"nothing: no such bag$"):
        import_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"empty: cannot read the bag \("):
        import_bag(tmp_path / "empty")


def test_export_refuses_an_existing_bag_and_a_map_that_does_not_fit(tmp_path, goal1):
    export_bag(goal1, tmp_path / "x")
    with pytest.raises(BagError, match=r"x: exists already \(pass --force to replace it\)$"):
        export_bag(goal1, tmp_path / "x")
    m = parse_map_text(MAP_100HZ, "tracker_map.toml")
    with pytest.raises(BagMapError, match=r"^tracker_map\.toml: hand\.closed_joint: export writes"):
        export_bag(goal1, tmp_path / "y", m)


# --- CLI -----------------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="batchlfd")
    add_parsers(p.add_subparsers(dest="command", required=True))
    return p


def test_cli_export_then_import(tmp_path, capsys):
    src = DEMOS / "thesis-goal3.jsonl"
    bag, out = tmp_path / "g3", tmp_path / "g3.jsonl"
    args = parser().parse_args(["export", str(src), "-o", str(bag), "--storage", "sqlite3"])
    assert args.func(args) == 0
    args = parser().parse_args(["import", str(bag), "-o", str(out), "--max-gap-periods", "3"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert f"{bag}: 2196 frames at 90 Hz" in text
    assert f"wrote {out} (0 gaps)" in text
    back, ref = load_demonstration(out), load_demonstration(src)
    np.testing.assert_allclose(back.cube_pos_m, ref.cube_pos_m, atol=2e-5)
    with pytest.raises(SystemExit):
        parser().parse_args(["import", str(bag), "-o", str(out), "--max-gap-periods", "0.5"])


def test_a_rollout_replay_exports_and_imports_like_a_recording(tmp_path):
    """A pose replay (stats --replay) is a recording: it goes to a bag and back with its
    poses, held cube and the rollout's events."""
    from batchlfd.execute.replay import Replay, save_replay
    from batchlfd.execute.worldlog import WorldLog

    frames = 40
    t = 0.02 * np.arange(1, frames + 1)
    pos = np.zeros((frames, 2, 3))
    pos[:, 0] = np.c_[0.4 + 0.002 * np.arange(frames), np.zeros(frames), np.full(frames, 0.025)]
    pos[:, 1] = [0.5, 0.1, 0.025]
    events = [{"kind": "perturbation", "perturbation": "drop", "cube": "red", "t_s": 0.3},
              {"kind": "stop", "outcome": "goal-not-reached", "t_s": 0.8}]  # fmt: skip
    log = WorldLog(7, events, "goal-not-reached")
    held = np.where(np.arange(frames) < 20, 0, -1)
    replay = Replay(7, t, pos, np.tile([0, 0, 0, 1.0], (frames, 2, 1)), pos[:, 0] + [0, 0, 0.05],
                    held >= 0, held, log)  # fmt: skip
    path = tmp_path / "goal1-open-loop-7.jsonl"
    save_replay(replay, path, ("red", "blue"), (0.05, 0.05), {"goal": "goal1", "mode": "open-loop"})
    demo = load_demonstration(path)
    back = import_bag(export_bag(demo, tmp_path / "replay_bag")).demo
    np.testing.assert_allclose(back.cube_pos_m, demo.cube_pos_m, atol=1e-6)
    np.testing.assert_array_equal(back.held, demo.held)
    assert back.side == "robot" and back.meta["replay"]["events"] == events


@pytest.mark.parametrize("keep", [8, 40, 400, -200, -20])
def test_a_bag_cut_short_anywhere_is_a_damaged_file_error(tmp_path, goal1, capsys, keep):
    """An MCAP cut to its 8-byte magic (what a recorder that died right after opening its
    file leaves), or anywhere else, is refused in one line naming the file (exit 1), whatever
    the reader raises inside (it was exit 70: TypeError from the MCAP parser)."""
    from batchlfd.cli import main

    export_bag(goal1, tmp_path / "full")
    whole = next((tmp_path / "full").glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[:keep])
    code = main(["import", str(cut), "-o", str(tmp_path / "out.jsonl")])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and str(cut) in err, err
    assert "internal error" not in err


def test_an_exported_bag_keeps_the_recordings_own_start_time(tmp_path, goal1):
    """Bags started at 1970 (time 0): a recording that knows when its time 0 was
    (start_unix_s, which import keeps from a bag and the TUI recorder sets) exports its
    stamps from then, and importing that bag gives the same start and frames back."""
    from dataclasses import replace as with_

    start = 1_766_400_000.25  # 2025-12-22
    dated = with_(goal1, meta={**goal1.meta, "start_unix_s": start})
    path = export_bag(dated, tmp_path / "dated")
    back = import_bag(path).demo
    assert back.meta["start_unix_s"] == pytest.approx(start, abs=1e-6)
    assert np.allclose(back.t_s, goal1.t_s, atol=1e-6)
    stamps = [t for _, t, _ in _raw_messages(path)]
    assert min(stamps) >= round(start * 1e9)
    plain = export_bag(goal1, tmp_path / "plain")  # a synthetic recording has no date
    assert "start_unix_s" not in goal1.meta and min(t for _, t, _ in _raw_messages(plain)) < 10**12


def _raw_messages(bag_dir):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        return list(reader.messages())
