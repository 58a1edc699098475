"""experiments.loggers: TensorBoard event files written without TensorFlow (checked by our own
TFRecord reader always, and by TensorBoard's EventAccumulator where tensorboard is installed), the
scalars of `experiments.run logger=tensorboard` against metrics.csv, W&B offline where installed."""

import csv
import importlib.util
import struct
from collections import defaultdict

import numpy as np
import pytest
import yaml

from experiments.config import ConfigError, resolve_config
from experiments.loggers import (
    EventFileWriter,
    WandbLogger,
    chunk_scalars,
    crc32c,
    read_events,
    read_records,
    scalars_of,
)

HAS_TB = importlib.util.find_spec("tensorboard") is not None
HAS_WANDB = importlib.util.find_spec("wandb") is not None
TOY = ["env=tests.training.toy_envs:KeyCorridor", "progress=false", "eval_episodes=16"]


def _accumulator(logdir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(logdir), size_guidance={"scalars": 0})
    acc.Reload()
    return acc


def test_crc32c_and_event_file_round_trip(tmp_path):
    assert crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value
    w = EventFileWriter(tmp_path)
    w.add_scalars(2048, {"mrbt/success_rate": 0.25, "mrbt/pg_loss": -0.125})
    w.add_scalars(4096, {"mrbt/success_rate": 0.5, "train/steps_per_s": 1.5e6}, wall_time=1.0)
    w.add_scalars(2 ** 40, {"big/step": 1.0})
    w.close()
    events = read_events(w.path)
    assert events[0]["file_version"] == "brain.Event:2" and events[0]["scalars"] == {}
    assert [e["step"] for e in events[1:]] == [2048, 4096, 2 ** 40]
    assert events[1]["scalars"] == {"mrbt/success_rate": 0.25, "mrbt/pg_loss": -0.125}
    assert events[2]["wall_time"] == 1.0 and events[2]["scalars"]["train/steps_per_s"] == np.float32(1.5e6)
    assert scalars_of(tmp_path)["mrbt/success_rate"] == [(2048, 0.25), (4096, 0.5)]
    data = bytearray(w.path.read_bytes())
    data[-6] ^= 0xFF  # a flipped bit in the last record's payload
    w.path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="CRC"):
        read_records(w.path)


@pytest.mark.skipif(not HAS_TB, reason="tensorboard not installed (pip install -e .[tb])")
def test_tensorboards_reader_reads_our_event_files(tmp_path):
    w = EventFileWriter(tmp_path)
    for i in range(5):
        w.add_scalars((i + 1) * 2048, {"rbt/success_rate": i / 4, "rbt/entropy": 1.0 - i / 10})
    w.close()
    acc = _accumulator(tmp_path)
    assert set(acc.Tags()["scalars"]) == {"rbt/success_rate", "rbt/entropy"}
    got = [(e.step, e.value) for e in acc.Scalars("rbt/success_rate")]
    assert got == [((i + 1) * 2048, i / 4) for i in range(5)]
    assert acc.Scalars("rbt/entropy")[-1].value == pytest.approx(0.6)


def test_logger_key_is_validated():
    with pytest.raises(ConfigError, match="logger='tb'; valid: none, tensorboard, wandb"):
        resolve_config(TOY + ["logger=tb"])
    assert resolve_config(TOY)["logger"] == "none"
    if not HAS_WANDB:
        with pytest.raises(ConfigError, match="wandb package"):
            resolve_config(TOY + ["logger=wandb"])


def _csv_expectations(path):
    """metrics.csv pooled as the logger pools it: tag -> {env_steps: value}."""
    sums = defaultdict(lambda: np.zeros(4))  # episodes, successes, return sum, length sum
    losses = defaultdict(list)
    with open(path) as f:
        for r in csv.DictReader(f):
            n = int(r["episodes"])
            if n:
                s = sums[(r["ablation"], int(r["env_steps"]))]
                s += [n, int(r["successes"]), float(r["mean_return"]) * n, float(r["mean_length"]) * n]
            losses[(r["ablation"], int(r["env_steps"]))].append({k: float(r[k]) for k in ("pg_loss", "entropy",
                                                                                           "approx_kl")})
    want = defaultdict(dict)
    for (a, step), (n, succ, ret, length) in sums.items():
        want[f"{a}/success_rate"][step] = succ / n
        want[f"{a}/mean_return"][step] = ret / n
        want[f"{a}/mean_length"][step] = length / n
    return want, losses


def assert_tensorboard_matches_metrics_csv(run, ablations):
    """run/tb holds one event file whose scalars are run/metrics.csv's (pooled over seeds), the PPO
    losses once per update and steps/s once per chunk (also called from test_run_cli's run)."""
    files = sorted((run / "tb").glob("events.out.tfevents.*"))
    assert len(files) == 1
    got = scalars_of(run / "tb")
    want, losses = _csv_expectations(run / "metrics.csv")
    assert want  # episodes ended
    for tag, series in want.items():
        assert dict(got[tag]) == pytest.approx(series, rel=1e-5), tag
    # losses: one value per PPO update, the mean over seeds (csv repeats it on the update's windows)
    saved = yaml.safe_load((run / "config.yaml").read_text())
    spu = saved["ppo"]["num_envs"] * saved["ppo"]["num_steps"]
    for a in ablations:
        steps = [s for s, _ in got[f"{a}/pg_loss"]]
        assert steps == [spu * (u + 1) for u in range(saved["ppo"]["total_steps"] // spu)]
        for step, value in got[f"{a}/entropy"]:
            rows = losses[(a, step)]
            assert value == pytest.approx(np.mean([r["entropy"] for r in rows]), rel=1e-4, abs=1e-6)
    assert len(got["train/steps_per_s"]) >= 1 and all(v > 0 for _, v in got["train/steps_per_s"])
    if HAS_TB:
        acc = _accumulator(run / "tb")
        for a in ablations:
            assert [e.value for e in acc.Scalars(f"{a}/pg_loss")] == pytest.approx([v for _, v in got[f"{a}/pg_loss"]])
            assert [e.step for e in acc.Scalars(f"{a}/success_rate")] == [s for s, _ in got[f"{a}/success_rate"]]


@pytest.mark.slow
def test_run_with_logger_tensorboard_all_ablations(tmp_path):
    from experiments.run import main
    from tests.training.toy_envs import corridor_spec

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(corridor_spec(7)))
    run = main(TOY + [f"spec={spec}", "ablation=all", "seeds=2", "total_steps=8192", "checkpoints=2",
                      f"out={tmp_path}", "name=tb", "logger=tensorboard"])
    assert_tensorboard_matches_metrics_csv(run, ("task", "procedure", "rbt", "mrbt"))
    assert len(scalars_of(run / "tb")["train/steps_per_s"]) == 2


def test_chunk_scalars_skip_empty_windows_and_start_after_resume():
    R, U, W = 2, 3, 2
    m = {k: np.zeros((R, U, W)) for k in ("episodes", "successes", "return_sum", "length_sum")}
    m["episodes"][:, 1, 0] = [2, 2]
    m["successes"][:, 1, 0] = [1, 2]
    m.update({k: np.ones((R, U)) for k in ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")})
    rows = dict(chunk_scalars(m, [("mrbt", 0), ("mrbt", 1)], ("mrbt",), 100, start_update=1))
    assert sorted(rows) == [300, 400, 600]  # window (1, 0) ends at 300 steps; losses at 400 and 600
    assert rows[300] == {"mrbt/success_rate": 0.75, "mrbt/mean_return": 0.0, "mrbt/mean_length": 0.0}
    assert set(rows[400]) == {"mrbt/pg_loss", "mrbt/v_loss", "mrbt/entropy", "mrbt/approx_kl", "mrbt/clip_frac"}


@pytest.mark.skipif(not HAS_WANDB, reason="wandb not installed")
def test_wandb_logger_runs_offline(tmp_path, monkeypatch):
    monkeypatch.delenv("WANDB_MODE", raising=False)
    R, U, W = 1, 2, 2
    m = {k: np.ones((R, U, W)) for k in ("episodes", "successes", "return_sum", "length_sum")}
    m.update({k: np.full((R, U), 0.5) for k in ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")})
    log = WandbLogger(tmp_path, {"env": "toy", "logger": "wandb"}, [("mrbt", 0)], ("mrbt",), 100)
    assert log.run.settings.mode == "offline"
    log.log_chunk(m, steps_per_s=10.0)
    assert log.run.summary["mrbt/success_rate"] == 1.0 and log.run.summary["train/steps_per_s"] == 10.0
    log.close()
    assert list((tmp_path / "wandb").glob("offline-run-*/run-*.wandb"))


def test_masked_crc_framing_is_tfrecords():
    """The framing: u64 length, masked CRC of the length, payload, masked CRC of the payload."""
    from experiments.loggers import _masked_crc, tfrecord

    rec = tfrecord(b"abc")
    assert struct.unpack("<Q", rec[:8])[0] == 3 and rec[12:15] == b"abc"
    assert struct.unpack("<I", rec[8:12])[0] == _masked_crc(rec[:8])
    assert struct.unpack("<I", rec[15:])[0] == _masked_crc(b"abc")
