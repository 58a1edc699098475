"""Counterexample pictures: `verify.run pictures=true` draws a wrong spec's witness as a PNG strip
and a GIF, frame by frame, with the env's own renderer."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest
import yaml

from verify import pictures
from verify import run as cli

#: DoorKey with phi_2 constantly false: psi_2 (goal reached) turns true while phi_2 never held, so
#: proximity correctness fails with a 25-step witness; Z3 finds it in about a second
WRONG_PHI = "False"


@pytest.fixture(scope="module")
def wrong_spec(tmp_path_factory):
    d = yaml.safe_load(open("experiments/specs/doorkey.yaml"))
    d["subtasks"][2]["proximity"] = WRONG_PHI
    path = tmp_path_factory.mktemp("spec") / "doorkey_bad.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_cli_pictures_of_a_wrong_spec(wrong_spec, tmp_path, capsys):
    out = tmp_path / "rep" / "bad.json"
    code = cli.exit_code([f"spec={wrong_spec}", f"out={out}", "only=proximity_correctness:2", "pictures=true"])
    assert code == cli.EXIT_FAILED
    png, gif = (tmp_path / "rep" / f"bad.proximity_correctness.2.{ext}" for ext in ("png", "gif"))
    assert png.is_file() and gif.is_file()
    assert str(png) in capsys.readouterr().out
    report = json.loads(out.read_text())
    cx = report["results"][0]["counterexample"]
    assert cx["pictures"]["png"] == str(png) and cx["pictures"]["renderer"] == "minigrid"
    n = len(cx["steps"])
    assert n == 25 == cx["pictures"]["frames"]

    frames = iio.imread(gif, index=None)
    w, h = cx["pictures"]["frame_size"]
    assert frames.shape[:3] == (n, h, w)
    # every step's frame differs from the next one (at least its "t=" line), and the agent moves
    assert all(not np.array_equal(frames[i], frames[i + 1]) for i in range(n - 1))
    grid_h = 16 * cx["size"]
    assert not np.array_equal(frames[0][:grid_h], frames[-1][:grid_h])

    strip = iio.imread(png)
    cols = pictures.STRIP_COLUMNS
    assert strip.shape[:2] == (-(-n // cols) * h, cols * w)
    # the strip's first cell is the GIF's first frame (up to GIF palette quantisation)
    assert np.abs(strip[:h, :w, :3].astype(int) - frames[0][..., :3].astype(int)).mean() < 8


def test_bad_pictures_value_is_a_usage_error(wrong_spec, capsys):
    assert cli.exit_code([f"spec={wrong_spec}", "pictures=maybe"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pictures" in err and "maybe" in err


def _cx_minigrid():
    """A hand-made two-step DoorKey witness: the agent picks the key up, then faces a locked door."""
    def state(carried):
        return {"agent_pos": [1, 1], "agent_dir": 0, "doors": [{"pos": [3, 1], "color": "yellow", "state": "locked"}],
                "done": False, "goal": [3, 3],
                "key": {"pos": [2, 1], "color": "yellow", "carried": carried, "in_box": False}}
    walls = [[x, y] for y in range(5) for x in range(5) if x in (0, 4) or y in (0, 4)]
    steps = [{"t": 0, "state": state(False), "predicates": {"carrying_type": -1}, "goal": False, "action": "pickup",
              "labels": {"psi_0": False, "phi_0": True}},
             {"t": 1, "state": state(True), "predicates": {"carrying_type": 5}, "goal": False,
              "labels": {"psi_0": True, "phi_0": False}}]
    return {"task_space": "doorkey", "size": 5, "horizon": 2, "task": {}, "walls": walls, "steps": steps,
            "violation": {"steps": [1], "what": "made up"}}


def test_minigrid_grid_uses_the_env_encoding():
    from envs.minigrid import constants as C

    cx = _cx_minigrid()
    g0, g1 = pictures.minigrid_grid(cx, 0), pictures.minigrid_grid(cx, 1)
    assert tuple(g0[1, 2, :3]) == (C.KEY, C.YELLOW, 0) and g1[1, 2, 0] == C.EMPTY  # picked up
    assert tuple(g0[1, 3, :3]) == (C.DOOR, C.YELLOW, C.LOCKED)
    assert tuple(g0[3, 3]) == tuple(C.GOAL_CELL) and tuple(g0[0, 0]) == tuple(C.WALL_CELL)
    groups = pictures.frame_text(cx, 1, ["carrying_type"], ["acquire key"])
    flat = " ".join(w for g in groups for w in g)
    assert "psi=T" in flat and "phi=F" in flat and "carrying_type=5" in flat and "violation" in flat


def test_fetch_sketch_without_opengl(monkeypatch, tmp_path):
    """Without a GL backend the Fetch frames are the top-down sketch; the block moves in it."""
    monkeypatch.setattr(pictures, "fetch_renderer", lambda: "top-down")

    def preds(bx):
        return {"grip_pos": [1.3, 0.75, 0.5], "block_pos": [bx, 0.75, 0.425], "finger_width": 0.1,
                "gripper_closed": False, "block_held": False, "target_pos": [[1.25, 0.6, 0.425]]}
    steps = [{"t": t, "predicates": preds(1.2 + 0.05 * t), "goal": False, "labels": {"psi_0": False}}
             for t in range(3)]
    for s in steps[:-1]:
        s["action"] = "+x"
    cx = {"task_space": "pickandplace", "horizon": 3, "task": {}, "steps": steps}
    info = pictures.write_pictures(cx, tmp_path / "f", preds=["block_pos"])
    assert info["renderer"] == "top-down" and info["frames"] == 3
    frames = iio.imread(info["gif"], index=None)
    assert frames.shape[0] == 3
    top = [f[:240, 60:300] for f in frames]  # the sketch itself, above the text
    assert not np.array_equal(top[0], top[1]) and not np.array_equal(top[1], top[2])


def test_fetch_frames_are_mujoco_renders_where_opengl_works(tmp_path):
    """With a GL backend (MUJOCO_GL=egl) the frames are the MJCF scene posed at the decoded values:
    moving the block in the witness moves it in the picture."""
    from envs.fetch.render import renderer_available

    ok, why = renderer_available()
    if not ok:
        pytest.skip(f"no MuJoCo OpenGL backend (try MUJOCO_GL=egl): {why}")
    steps = [{"t": t, "goal": False, "labels": {"psi_0": False},
              "predicates": {"grip_pos": [1.34, 0.75, 0.53], "block_pos": [1.25 + 0.08 * t, 0.75, 0.425],
                             "finger_width": 0.1, "gripper_closed": False, "block_held": False,
                             "target_pos": [[1.3, 0.6, 0.425]]}} for t in range(2)]
    steps[0]["action"] = "+x"
    info = pictures.write_pictures({"task_space": "pickandplace", "horizon": 2, "task": {}, "steps": steps},
                                   tmp_path / "m")
    assert info["renderer"] == "mujoco" and info["frames"] == 2
    frames = iio.imread(info["gif"], index=None)
    scene = [f[4:244, 20:340] for f in frames]  # the 320 x 240 render, centred in a 360-wide frame
    assert not np.array_equal(scene[0], scene[1])
