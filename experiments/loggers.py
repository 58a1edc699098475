"""Scalar logging of a training run to TensorBoard or Weights & Biases, from the host side of the
training loop (experiments.run calls `log_chunk` after each compiled chunk, with the metrics it
already gathered for metrics.csv: the jitted step is untouched).

    python -m experiments.run config=lockedroom logger=tensorboard   # <run>/tb/events.out.tfevents.*
    tensorboard --logdir results                                     # the [tb] extra installs it
    python -m experiments.run config=lockedroom logger=wandb         # offline unless WANDB_MODE is set

The scalars are metrics.csv's, averaged over the seeds of each ablation (success pooled over them),
on the env-steps-per-run axis of metrics.csv:
    <ablation>/success_rate, <ablation>/mean_return, <ablation>/mean_length   per 2048-step window
    <ablation>/pg_loss, v_loss, entropy, approx_kl, clip_frac                  per PPO update
    train/steps_per_s                                                          per chunk (all runs)

TensorBoard event files are written here without TensorFlow or tensorboard (TFRecord framing with
masked CRC-32C, hand-encoded `Event`/`Summary` protos); `read_events` reads them back.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path

import numpy as np

LOGGERS = ("none", "tensorboard", "wandb")
WINDOW_SCALARS = ("success_rate", "mean_return", "mean_length")
LOSS_SCALARS = ("pg_loss", "v_loss", "entropy", "approx_kl", "clip_frac")


# -- TFRecord + protobuf, the parts an event file needs ----------------------------------------------

def _crc32c_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_CRC_TABLE = _crc32c_table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli), the checksum TFRecord uses."""
    c = 0xFFFFFFFF
    for b in data:
        c = _CRC_TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def _masked_crc(data: bytes) -> int:
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # int64 two's complement, as protobuf encodes negative int64
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _field_bytes(number: int, payload: bytes) -> bytes:
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def encode_event(wall_time: float, step: int = 0, scalars: dict[str, float] | None = None,
                 file_version: str | None = None) -> bytes:
    """A serialized tensorflow `Event`: wall_time (1), step (2), file_version (3) or a `Summary` (5)
    of simple_value `Value`s (tag 1, simple_value 2)."""
    out = struct.pack("<Bd", 1 << 3 | 1, wall_time) + _varint(2 << 3) + _varint(int(step))
    if file_version is not None:
        out += _field_bytes(3, file_version.encode())
    if scalars:
        summary = b"".join(_field_bytes(1, _field_bytes(1, tag.encode()) + struct.pack("<Bf", 2 << 3 | 5, value))
                           for tag, value in scalars.items())
        out += _field_bytes(5, summary)
    return out


def tfrecord(data: bytes) -> bytes:
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", _masked_crc(length)) + data + struct.pack("<I", _masked_crc(data))


def _read_varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = n = 0
    while True:
        b = buf[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _fields(buf: bytes):
    """(field number, wire type, value) of a serialized proto message."""
    i = 0
    while i < len(buf):
        key, i = _read_varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _read_varint(buf, i)
        elif wire == 1:
            value, i = buf[i:i + 8], i + 8
        elif wire == 2:
            n, i = _read_varint(buf, i)
            value, i = buf[i:i + n], i + n
        elif wire == 5:
            value, i = buf[i:i + 4], i + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")
        yield number, wire, value


def read_records(path) -> list[bytes]:
    """The records of a TFRecord file, their CRCs checked."""
    data, out, i = Path(path).read_bytes(), [], 0
    while i < len(data):
        header = data[i:i + 8]
        (n,) = struct.unpack("<Q", header)
        if struct.unpack("<I", data[i + 8:i + 12])[0] != _masked_crc(header):
            raise ValueError(f"{path}: bad length CRC at byte {i}")
        body = data[i + 12:i + 12 + n]
        if struct.unpack("<I", data[i + 12 + n:i + 16 + n])[0] != _masked_crc(body):
            raise ValueError(f"{path}: bad data CRC at byte {i}")
        out.append(body)
        i += 16 + n
    return out


def read_events(path) -> list[dict]:
    """Events of an event file: {"wall_time", "step", "file_version"?, "scalars": {tag: value}}."""
    events = []
    for rec in read_records(path):
        ev = {"wall_time": None, "step": 0, "scalars": {}}
        for number, _, value in _fields(rec):
            if number == 1:
                ev["wall_time"] = struct.unpack("<d", value)[0]
            elif number == 2:
                ev["step"] = value - (1 << 64) if value >= 1 << 63 else value
            elif number == 3:
                ev["file_version"] = value.decode()
            elif number == 5:
                for n2, _, val in _fields(value):
                    if n2 == 1:
                        tag, x = None, None
                        for n3, _, v in _fields(val):
                            if n3 == 1:
                                tag = v.decode()
                            elif n3 == 2:
                                x = struct.unpack("<f", v)[0]
                        if tag is not None and x is not None:
                            ev["scalars"][tag] = x
        events.append(ev)
    return events


def scalars_of(logdir) -> dict[str, list[tuple[int, float]]]:
    """Every scalar series under logdir (all its event files): tag -> [(step, value), ...]."""
    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(Path(logdir).glob("events.out.tfevents.*")):
        for ev in read_events(path):
            for tag, x in ev["scalars"].items():
                out.setdefault(tag, []).append((ev["step"], x))
    return out


class EventFileWriter:
    """Appends scalar summaries to a new TensorBoard event file in logdir."""

    def __init__(self, logdir):
        self.logdir = Path(logdir)
        self.logdir.mkdir(parents=True, exist_ok=True)
        now = time.time()
        self.path = self.logdir / f"events.out.tfevents.{int(now)}.{socket.gethostname()}.{os.getpid()}"
        self._f = open(self.path, "ab")
        self._f.write(tfrecord(encode_event(now, 0, file_version="brain.Event:2")))
        self._f.flush()

    def add_scalars(self, step: int, scalars: dict[str, float], wall_time: float | None = None):
        if scalars:
            self._f.write(tfrecord(encode_event(time.time() if wall_time is None else wall_time, step,
                                                {k: float(v) for k, v in scalars.items()})))

    def flush(self):
        self._f.flush()

    def close(self):
        if not self._f.closed:
            self._f.close()


# -- what a chunk of training logs -----------------------------------------------------------------

def chunk_scalars(metrics: dict, labels, ablations, window: int, start_update: int) -> list[tuple[int, dict]]:
    """(env_steps, {tag: value}) of updates start_update.. of `metrics` (experiments.run's layout:
    window keys [R, U, W], loss keys [R, U]), seeds of an ablation pooled, in step order."""
    episodes = np.asarray(metrics["episodes"], np.float64)
    R, U, W = episodes.shape
    rows = {a: [i for i, (ab, _) in enumerate(labels) if ab == a] for a in ablations}
    out: dict[int, dict] = {}
    for a, idx in rows.items():
        if not idx:
            continue
        n = episodes[idx].sum(0)  # [U, W]
        with np.errstate(invalid="ignore", divide="ignore"):
            per = {"success_rate": np.asarray(metrics["successes"], np.float64)[idx].sum(0) / n,
                   "mean_return": np.asarray(metrics["return_sum"], np.float64)[idx].sum(0) / n,
                   "mean_length": np.asarray(metrics["length_sum"], np.float64)[idx].sum(0) / n}
        for u in range(start_update, U):
            for j in range(W):
                if n[u, j] > 0:
                    out.setdefault((u * W + j + 1) * window, {}).update(
                        {f"{a}/{k}": float(per[k][u, j]) for k in WINDOW_SCALARS})
            out.setdefault((u + 1) * W * window, {}).update(
                {f"{a}/{k}": float(np.mean(np.asarray(metrics[k])[idx, u])) for k in LOSS_SCALARS if k in metrics})
    return sorted(out.items())


class _Logger:
    def __init__(self, labels, ablations, window: int, start_update: int = 0):
        self.labels, self.ablations, self.window = list(labels), tuple(ablations), int(window)
        self.logged = int(start_update)

    def log_chunk(self, metrics: dict, steps_per_s: float | None = None):
        U = np.asarray(metrics["episodes"]).shape[1]
        rows = chunk_scalars(metrics, self.labels, self.ablations, self.window, self.logged)
        if steps_per_s is not None and rows:
            rows[-1][1]["train/steps_per_s"] = float(steps_per_s)
        for step, scalars in rows:
            self._write(step, scalars)
        self.logged = U
        self._flush()

    def _flush(self):
        pass

    def close(self):
        pass


class TensorBoardLogger(_Logger):
    def __init__(self, logdir, labels, ablations, window, start_update=0):
        super().__init__(labels, ablations, window, start_update)
        self.writer = EventFileWriter(logdir)

    def _write(self, step, scalars):
        self.writer.add_scalars(step, scalars)

    def _flush(self):
        self.writer.flush()

    def close(self):
        self.writer.close()


class WandbLogger(_Logger):
    def __init__(self, run_dir, cfg, labels, ablations, window, start_update=0):
        super().__init__(labels, ablations, window, start_update)
        import wandb

        os.environ.setdefault("WANDB_MODE", "offline")  # nothing leaves the machine unless asked
        os.environ.setdefault("WANDB_SILENT", "true")
        self.run = wandb.init(project=os.environ.get("WANDB_PROJECT", "mrbt-jax"), dir=str(run_dir),
                              name=Path(run_dir).name, config={k: v for k, v in cfg.items() if k != "resume"},
                              reinit="create_new")
        self.run.define_metric("env_steps")
        self.run.define_metric("*", step_metric="env_steps")

    def _write(self, step, scalars):
        self.run.log({**scalars, "env_steps": step})

    def close(self):
        self.run.finish()


def make_logger(cfg: dict, run_dir, labels, ablations, window: int, start_update: int = 0):
    """The logger `cfg["logger"]` names (None for "none"); run_dir/tb holds TensorBoard's events."""
    kind = cfg.get("logger", "none") or "none"
    if kind == "none":
        return None
    if kind == "tensorboard":
        return TensorBoardLogger(Path(run_dir) / "tb", labels, ablations, window, start_update)
    if kind == "wandb":
        return WandbLogger(run_dir, cfg, labels, ablations, window, start_update)
    raise ValueError(f"logger={kind!r}; valid: {', '.join(LOGGERS)}")
