"""One deployed episode end to end, and the transfer CLI's bad-input errors (exit 2, one line,
before any flight)."""

import json
import math
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from envs.quadrotor.deploy import COLLISION, OUTCOMES, SUCCESS, TIME_LIMIT, Deployment, summarize
from envs.quadrotor.flight import STOCHASTIC
from experiments import transfer


def test_one_deployed_episode(mrbt_run_folder):
    saved, world = transfer.check_run_folder(mrbt_run_folder, None)
    study, rs, updates, spec, _ = transfer.restore_study(mrbt_run_folder, saved)
    assert study.ablations == ("mrbt",) and updates == 0
    params = jax.tree_util.tree_map(lambda x: x[0], rs.params)
    dep = Deployment(study.trainer, spec, world=world, time_limit=30.0)
    out = dep.run(params, jax.random.key(0), 1, masked=True, trace_episode=0)
    s = summarize(out)
    # a random policy under the MRBT mask flies only where the grid lets it: no collision, and it
    # runs into the flight-time limit (or, unlikely, succeeds) after several grid steps and flights
    assert out["outcome"][0] in (TIME_LIMIT, SUCCESS), OUTCOMES[out["outcome"][0]]
    assert out["outcome"][0] != COLLISION
    assert out["grid_steps"][0] >= 5 and out["flights"][0] >= 3, s
    assert math.isclose(out["flight_time"][0], 30.0, abs_tol=0.02) or out["outcome"][0] == SUCCESS
    tr = out["trace"]
    assert len(tr.grid_states) == out["grid_steps"][0]
    # the map's obstacle volumes are the walls of the grid states the policy acted on
    from envs.quadrotor.world import grid_walls

    assert grid_walls(tr.grid_states[0].grid) == grid_walls(tr.grid_states[-1].grid) == world.walls
    from envs.minigrid.constants import DOOR, TYPE

    g = np.asarray(tr.grid_states[0].grid)
    doors = [(int(x), int(y)) for y, x in zip(*np.nonzero(g[..., TYPE] == DOOR))]
    assert len(doors) == 6 and not set(doors) & set(world.walls)  # doors are regions, not volumes
    # the drone stays at flight altitude and inside the map
    poses = np.array(tr.poses)
    assert np.all(np.abs(poses[:, 2] - world.altitude) < 0.2)
    assert not world.collides(poses[:, :3]).any()


def _run(argv, capsys):
    with pytest.raises(SystemExit) as e:
        transfer.main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    return e.value.code, err


def _fake_run(path: Path, env="dronesupplier", checkpoint=True) -> Path:
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump({"config": {"env": env, "env_kwargs": {}}, "seeds": 1}))
    if checkpoint:  # what checkpoint.latest looks for; the map check comes before any restore
        step = path / "checkpoints" / "00000001"
        (step / "state").mkdir(parents=True)
        np.savez(step / "metrics.npz")
    return path


def test_bad_input(tmp_path, capsys):
    code, err = _run([f"run={tmp_path / 'nothing'}"], capsys)
    assert code == 2 and "no config.yaml" in err and len(err.splitlines()) == 1
    code, err = _run([f"run={_fake_run(tmp_path / 'dk', env='doorkey')}"], capsys)
    assert code == 2 and "not a DroneSupplier run folder (env=doorkey)" in err and len(err.splitlines()) == 1
    code, err = _run([f"run={_fake_run(tmp_path / 'nockpt', checkpoint=False)}"], capsys)
    assert code == 2 and "no checkpoint" in err and len(err.splitlines()) == 1
    # a layout file with one more obstacle cell than the grid's
    from envs.minigrid.dronesupplier_layout import LAYOUT_PATH

    data = json.loads(LAYOUT_PATH.read_text())
    data["obstacle_cells_xy"].append([5, 5])
    other = tmp_path / "other.json"
    other.write_text(json.dumps(data))
    code, err = _run([f"run={_fake_run(tmp_path / 'ds')}", f"layout={other}"], capsys)
    assert code == 2 and "map/layout mismatch" in err and "(5, 5)" in err and len(err.splitlines()) == 1
    code, err = _run([f"run={tmp_path / 'ds'}", "episodes=0"], capsys)
    assert code == 2 and "episodes must be" in err
    code, err = _run([f"run={tmp_path / 'ds'}", "colour=red"], capsys)
    assert code == 2 and "unknown keys: colour" in err
    code, err = _run([f"run={tmp_path / 'ds'}", "workers=0"], capsys)
    assert code == 2 and "workers must be a positive int" in err


def test_checkpoint_of_another_config(tmp_path, capsys, mrbt_run_folder):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(mrbt_run_folder, bad)
    saved = yaml.safe_load((bad / "config.yaml").read_text())
    saved["config"]["ppo"] = {**saved["config"].get("ppo", {}), "mission_encoding": "onehot"}
    (bad / "config.yaml").write_text(yaml.safe_dump(saved))
    code, err = _run([f"run={bad}"], capsys)
    assert code == 2 and "does not fit the run's config" in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_transfer_cli_end_to_end(mrbt_run_folder, tmp_path):
    out = tmp_path / "out"
    res = transfer.main([f"run={mrbt_run_folder}", "episodes=2", "time_limit=120", f"out={out}", "winds=6",
                         "expert=true"])
    assert set(res["settings"]) == {"deterministic", "stochastic", "stochastic wind=6"}
    for f in ("transfer.json", "transfer.md", "transfer.gif", "transfer_wind.png"):
        assert (out / f).is_file()
    row = res["settings"]["stochastic"]["per_run"][0]
    assert row["episodes"] == 2 and row["masked"] is True
    assert "| mrbt |" in (out / "transfer.md").read_text()
    assert res["settings"]["stochastic"]["disturbance"]["wind_std"] == STOCHASTIC.wind_std
    assert res["settings"]["deterministic"]["per_ablation"]["expert"]["success"] == 1.0
    assert [w for w, _ in res["wind_curve"]["mrbt"]] == [STOCHASTIC.wind_std, 6.0]


@pytest.mark.slow
def test_worker_processes_fly_the_same_episodes(mrbt_run_folder, tmp_path):
    args = [f"run={mrbt_run_folder}", "episodes=2", "time_limit=60", "settings=deterministic,stochastic",
            "gif=false", "expert=true"]
    one = transfer.main(args + [f"out={tmp_path / 'one'}"])
    two = transfer.main(args + [f"out={tmp_path / 'two'}", "workers=2"])

    def rows(res):
        return {name: [{k: v for k, v in r.items() if k != "wall_s"} for r in st["per_run"]]
                for name, st in res["settings"].items()}

    assert rows(one) == rows(two) and len(rows(one)["stochastic"]) == 2  # the MRBT run and the expert


@pytest.mark.slow
def test_expert_flies_the_mission():
    """The scripted grid planner, flown through the deployment loop, completes every mission:
    deterministic, and stochastic (wind 3 m/s, sensor noise, key drop)."""
    from envs.quadrotor.expert import expert_policy
    from mrbt_jax.spec import load_spec

    dep = Deployment(None, load_spec("experiments/specs/dronesupplier.yaml"), time_limit=600.0)
    det = dep.run(None, jax.random.key(1), 8, host_policy=expert_policy)
    sto = dep.run(None, jax.random.key(1), 8, host_policy=expert_policy, disturbance=STOCHASTIC, drop_prob=0.05)
    assert (det["outcome"] == SUCCESS).all(), summarize(det)
    assert (sto["outcome"] == SUCCESS).all(), summarize(sto)
    assert 15.0 < det["flight_time"].mean() < 80.0


@pytest.mark.slow
def test_a_stopped_study_flies_only_the_missing_batches(mrbt_run_folder, tmp_path, monkeypatch):
    """Flown batches are kept in <out>/batches/; running the same command again reuses them (and
    only them: another episode count, or a changed file, is flown anew)."""
    out = tmp_path / "out"
    args = [f"run={mrbt_run_folder}", "episodes=1", "time_limit=20", "settings=deterministic", "gif=false",
            "expert=true", f"out={out}"]
    first = transfer.main(args)
    saved = sorted(p.name for p in (out / "batches").iterdir())
    assert saved == ["0-deterministic-expert.json", "0-deterministic-run0-mrbt-seed0.json"]
    flown = []
    real_fly = transfer.Flights.fly
    monkeypatch.setattr(transfer.Flights, "fly", lambda self, *t, **kw: flown.append(t) or real_fly(self, *t, **kw))
    again = transfer.main(args)
    assert flown == [] and again["settings"] == first["settings"]
    (out / "batches" / "0-deterministic-expert.json").write_text("{not json")
    transfer.main(args)
    assert flown == [(0, None, False)]  # the damaged batch, nothing else
    transfer.main(args[:1] + ["episodes=2"] + args[2:])
    assert len(flown) == 3  # a different episode count matches no saved batch
