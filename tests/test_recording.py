"""The recording format: round trip, and one-line errors naming file, line and field."""

import json

import numpy as np
import pytest

from batchlfd.demo.recording import Demonstration, load_demonstration, save_demonstration
from batchlfd.errors import RecordingError
from batchlfd.reference import HELD_NONE
from batchlfd.scene import SideFrame


def tiny_demo() -> Demonstration:
    frame = SideFrame("human", (2.0, 0.0, 0.75), np.pi)
    t = np.arange(3) / 10.0
    pos = np.array([[[0.4, 0.1, 0.025], [0.5, -0.1, 0.025]]] * 3)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (3, 2, 1))
    return Demonstration(
        path="tiny.jsonl", rate_hz=10.0, side="human", frame=frame, cube_names=("red", "blue"),
        edges_m=np.array([0.05, 0.05]), t_s=t, hand_pos_m=np.array([[0.4, 0.0, 0.2]] * 3),
        hand_closed=np.array([False, True, False]), held=np.array([HELD_NONE, 0, HELD_NONE], np.int32),
        cube_pos_m=pos, cube_quat_xyzw=quat,
    )


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "demo.jsonl"
    save_demonstration(tiny_demo(), path)
    return path


def test_round_trip_restores_side_frame_poses(recording):
    demo = load_demonstration(recording)
    ref = tiny_demo()
    assert demo.cube_names == ref.cube_names
    np.testing.assert_allclose(demo.cube_pos_m, ref.cube_pos_m, atol=1e-5)
    np.testing.assert_allclose(demo.hand_pos_m, ref.hand_pos_m, atol=1e-5)
    np.testing.assert_allclose(np.abs(demo.cube_quat_xyzw[..., 3]), 1.0, atol=1e-5)
    assert list(demo.held) == [HELD_NONE, 0, HELD_NONE]
    # Stored in the world frame: the human side is mirrored about the far end of the table.
    first = json.loads(recording.read_text().splitlines()[1])
    assert first["cubes"]["red"]["pos"][0] == pytest.approx(2.0 - 0.4)


def edit(path, line, mutate):
    lines = path.read_text().splitlines()
    obj = json.loads(lines[line])
    mutate(obj)
    lines[line] = json.dumps(obj)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("line", "mutate", "message"),
    [
        (2, lambda o: o.__setitem__("t", 0.0), r"demo\.jsonl:3: t: time does not increase"),
        (1, lambda o: o["cubes"]["red"]["pos"].__setitem__(0, float("nan")), r":2: cubes\.red\.pos: not finite"),
        (3, lambda o: o["hand"]["pos"].__setitem__(2, float("inf")), r":4: hand\.pos: not finite"),
        (1, lambda o: o["cubes"].__setitem__("purple", o["cubes"]["red"]), r":2: cubes\.purple: unknown cube"),
        (2, lambda o: o["cubes"].pop("blue"), r":3: cubes\.blue: missing field"),
        (1, lambda o: o["hand"].pop("closed"), r":2: hand\.closed: missing field"),
        (2, lambda o: o["hand"].__setitem__("holds", "purple"), r":3: hand\.holds: unknown cube 'purple'"),
        (1, lambda o: o["cubes"]["red"].__setitem__("quat", [0, 0, 0, 2]), r"not a unit quaternion"),
        (0, lambda o: o.__setitem__("rate_hz", -5), r":1: rate_hz: must be positive"),
        (0, lambda o: o.pop("cubes"), r":1: cubes: missing field"),
    ],
)
def test_malformed_recordings(recording, line, mutate, message):
    edit(recording, line, mutate)
    with pytest.raises(RecordingError, match=message) as info:
        load_demonstration(recording)
    assert "\n" not in str(info.value)


def test_empty_and_headless_files(tmp_path):
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    with pytest.raises(RecordingError, match=r"empty\.jsonl: empty file"):
        load_demonstration(empty)
    broken = tmp_path / "broken.jsonl"
    broken.write_text("{not json\n")
    with pytest.raises(RecordingError, match=r"broken\.jsonl:1: not valid JSON"):
        load_demonstration(broken)
    with pytest.raises(RecordingError, match="cannot read"):
        load_demonstration(tmp_path / "missing.jsonl")
