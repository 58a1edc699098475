"""Many experiments.run commands at once, one process per CPU core, resumable.

    python -m experiments.parallel jobs=<file> [cores=all|N|A-B] [cores_per_run=1] [time_limit=<s>]
        [out=results] [prune=none|latest] [accelerator_runs=1] [status_every=60]

For engines that run one program per core best (MuJoCo's C engine: each Fetch step calls the
host), a machine of many cores trains many runs side by side this way. The jobs file has one run
per line, `<name> [@accelerator] <experiments.run key=value ...>`; `#` starts a comment. Each run
goes to `<out>/<name>`, its output to `<out>/logs/<name>.log`:
- a run whose folder holds final_eval.json is finished and skipped;
- a run with a checkpoint continues from it (`resume=`), so the same command after a time limit,
  a lost machine or on another day picks up where each run stopped;
- otherwise the run starts.
CPU runs are pinned to `cores_per_run` cores each (taken from `cores`: how many, or which) and
XLA:CPU's Eigen pool and OpenMP are made single-threaded, so that runs do not compete; runs wait
for free cores. A C-engine Fetch run steps its environments on one thread per pinned core
(envs/fetch/hostenv.py), with the same results on any number, so `cores_per_run=2` or more
finishes each run sooner for fewer runs at once (docs/performance.md, "Fetch on the C engine").
`@accelerator` runs use JAX's default backend, are not pinned and do not take a core; at most
`accelerator_runs` of them go at once (one program fills a GPU; more only share it).
At `time_limit` seconds, or on SIGINT / SIGTERM to this command (Ctrl-C, `kill`), every run still
going gets SIGINT (its last checkpoint stays; SIGKILL 30 s later), the summary is printed and the
command exits with status 3; 0 when every run finished, 1 when one failed.
`prune=latest` keeps only each run's latest checkpoint: what an unfinished run needs to resume, and
a finished run's final policy (for experiments.evaluate and experiments.fetch_outcomes); no more to
move between machines.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mrbt_jax.cli import UsageError, key_values, parse_choice, parse_float, parse_int, parse_path, run

KEYS = ("jobs", "cores", "cores_per_run", "time_limit", "out", "prune", "accelerator_runs", "status_every")
USAGE = ("usage: python -m experiments.parallel jobs=<file> [cores=all|N|A-B] [cores_per_run=1] [time_limit=<s>] "
         "[out=results] [prune=none|latest] [accelerator_runs=1] [status_every=60]")
#: keys of experiments.run that this tool sets itself
OWN_KEYS = ("name", "out", "resume", "progress")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*\Z")
#: seconds between SIGINT and SIGKILL at the time limit
GRACE_S = 30.0
# XLA:CPU's Eigen thread pool off; the core pinning keeps the remaining runtime threads on the run's cores
SINGLE_THREAD = "--xla_cpu_multi_thread_eigen=false"


@dataclass
class Job:
    name: str
    args: list[str]
    accelerator: bool = False
    cores: tuple[int, ...] = ()
    proc: subprocess.Popen | None = None
    state: str = "waiting"  # waiting | running | finished | stopped | failed | done before
    rc: int | None = None


def read_jobs(path: Path) -> list[Job]:
    """The jobs of a jobs file; a bad line is a UsageError naming the file and line."""
    if not path.is_file():
        raise UsageError(f"jobs={path}: no such file")
    jobs, names = [], set()
    for i, raw in enumerate(path.read_text().splitlines(), 1):
        text = raw.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            tokens = shlex.split(text)
        except ValueError as e:
            raise UsageError(f"{path}:{i}: {e}") from None
        name, rest = tokens[0], tokens[1:]
        if not NAME.match(name):
            raise UsageError(f"{path}:{i}: run name {name!r}: letters, digits, '.', '_' and '-' only")
        if name in names:
            raise UsageError(f"{path}:{i}: run name {name!r} appears twice")
        names.add(name)
        accelerator = bool(rest) and rest[0] == "@accelerator"
        if accelerator:
            rest = rest[1:]
        for tok in rest:
            key = tok.split("=", 1)[0]
            if "=" not in tok:
                raise UsageError(f"{path}:{i}: {tok!r} is not key=value (or @accelerator right after the name)")
            if key in OWN_KEYS:
                raise UsageError(f"{path}:{i}: {key}= is set by experiments.parallel; leave it out")
        jobs.append(Job(name, rest, accelerator))
    if not jobs:
        raise UsageError(f"jobs={path}: no runs in the file")
    return jobs


def parse_cores(text: str) -> list[int]:
    """`all`, a count N (cores 0..N-1 of those this process may use) or a range A-B."""
    allowed = sorted(os.sched_getaffinity(0))
    if text == "all":
        return allowed
    m = re.fullmatch(r"(\d+)-(\d+)", text)
    if m:
        lo, hi = int(m.group(1)), int(m.group(2))
        picked = [c for c in allowed if lo <= c <= hi]
        if lo > hi or not picked:
            raise UsageError(f"cores={text}: no usable core in that range; usable: {allowed[0]}-{allowed[-1]}")
        return picked
    n = parse_int("cores", text, minimum=1)
    if n > len(allowed):
        raise UsageError(f"cores={n}: only {len(allowed)} usable cores here")
    return allowed[:n]


def latest_checkpoint(run_dir: Path) -> int | None:
    done = [int(p.name) for p in (run_dir / "checkpoints").glob("[0-9]*") if (p / "metrics.npz").exists()]
    return max(done) if done else None


def command_for(job: Job, out: Path) -> list[str]:
    run_dir = out / job.name
    if latest_checkpoint(run_dir) is not None:
        args = [f"resume={run_dir}"]
    else:
        args = [*job.args, f"out={out}", f"name={job.name}"]
    return [sys.executable, "-m", "experiments.run", *args, "progress=false"]


def start(job: Job, out: Path, cores: tuple[int, ...]) -> None:
    env = dict(os.environ)
    if not job.accelerator:
        env.update(JAX_PLATFORMS="cpu", OMP_NUM_THREADS="1",
                   XLA_FLAGS=(env.get("XLA_FLAGS", "") + " " + SINGLE_THREAD).strip())
    log = open(out / "logs" / f"{job.name}.log", "a")
    pin = (lambda: os.sched_setaffinity(0, set(cores))) if cores else None
    job.proc = subprocess.Popen(command_for(job, out), stdout=log, stderr=subprocess.STDOUT, env=env,
                                preexec_fn=pin, cwd=os.getcwd())
    log.close()
    job.cores, job.state = cores, "running"


def to_start(jobs: list[Job], free: list[int], slots: int, per_run: int = 1) -> list[tuple[Job, tuple[int, ...]]]:
    """The waiting jobs that start now, in file order, with their cores (taken from `free`, the
    first `per_run` free ones; none for accelerator jobs): CPU jobs while that many cores are free,
    accelerator jobs while fewer than `slots` of them run."""
    picked, accel = [], sum(j.accelerator and j.state == "running" for j in jobs)
    for j in jobs:
        if j.state != "waiting":
            continue
        if j.accelerator and accel < slots:
            picked.append((j, ()))
            accel += 1
        elif not j.accelerator and len(free) >= per_run:
            picked.append((j, tuple(free.pop(0) for _ in range(per_run))))
    return picked


def prune(run_dir: Path) -> None:
    ckpts = run_dir / "checkpoints"
    if not ckpts.is_dir():
        return
    keep = latest_checkpoint(run_dir)
    for p in ckpts.iterdir():
        if keep is None or p.name != f"{keep:08d}":
            shutil.rmtree(p, ignore_errors=True)


def status_line(jobs: list[Job], out: Path, t0: float) -> str:
    counts: dict[str, int] = {}
    for j in jobs:
        counts[j.state] = counts.get(j.state, 0) + 1
    going = [f"{j.name}@{latest_checkpoint(out / j.name) or 0}" for j in jobs if j.state == "running"]
    head = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    return f"[{time.monotonic() - t0:7.0f} s] {head}" + (f"; updates done: {' '.join(going)}" if going else "")


def main(argv=None) -> int:
    args = key_values(argv, KEYS, required=("jobs",), usage=USAGE)
    jobs = read_jobs(Path(args["jobs"]))
    cores = parse_cores(args.get("cores", "all"))
    per_run = parse_int("cores_per_run", args.get("cores_per_run", "1"), minimum=1)
    if per_run > len(cores):
        raise UsageError(f"cores_per_run={per_run}: more than the {len(cores)} cores of cores=")
    limit = parse_float("time_limit", args["time_limit"]) if "time_limit" in args else None
    if limit is not None and not limit > 0:  # also rejects nan
        raise UsageError(f"time_limit={args['time_limit']}: a number of seconds > 0")
    every = parse_float("status_every", args.get("status_every", "60"))
    if not every > 0:
        raise UsageError(f"status_every={args['status_every']}: a number of seconds > 0")
    pruning = parse_choice("prune", args.get("prune", "none"), ("none", "latest"))
    slots = parse_int("accelerator_runs", args.get("accelerator_runs", "1"), minimum=1)
    out = Path(parse_path("out", args["out"]) if "out" in args else "results")
    (out / "logs").mkdir(parents=True, exist_ok=True)

    for j in jobs:
        if (out / j.name / "final_eval.json").exists():
            j.state = "done before"
    free = list(cores)
    t0 = last_status = time.monotonic()
    stopping_since = None
    # SIGINT / SIGTERM (Ctrl-C, kill, a batch system's stop) end the study as the time limit does:
    # the runs get SIGINT and GRACE_S seconds, then the summary is printed and the checkpoints pruned
    stop_requested = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: stop_requested.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    print(f"{len(jobs)} runs, {len(cores)} cores ({per_run} per run), out {out}", flush=True)
    try:
        while True:
            for j in jobs:
                if j.state == "running" and j.proc.poll() is not None:
                    j.rc = j.proc.returncode
                    finished = (out / j.name / "final_eval.json").exists()
                    j.state = "finished" if finished and j.rc == 0 else "stopped" if stopping_since else "failed"
                    free.extend(j.cores)
            if stopping_since is None:
                for j, cores_of_run in to_start(jobs, free, slots, per_run):
                    start(j, out, cores_of_run)
            if not any(j.state == "running" for j in jobs) and (stopping_since or not any(
                    j.state == "waiting" for j in jobs)):
                break
            now = time.monotonic()
            if stopping_since is None and (stop_requested or (limit is not None and now - t0 >= limit)):
                stopping_since = now
                if stop_requested:
                    print(f"stopping on signal {signal.Signals(stop_requested[0]).name}", flush=True)
                for j in jobs:
                    if j.state == "running":
                        j.proc.send_signal(signal.SIGINT)
            if stopping_since is not None and now - stopping_since >= GRACE_S:
                for j in jobs:
                    if j.state == "running":
                        j.proc.kill()
            if now - last_status >= every:
                print(status_line(jobs, out, t0), flush=True)
                last_status = now
            time.sleep(0.2)
    finally:  # a caller's own handlers (pytest's, an IDE's) come back
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    for j in jobs:
        if j.state == "waiting":
            j.state = "stopped"
        if pruning == "latest":
            prune(out / j.name)
    print(f"{'run':48s} {'state':12s} rc  updates done", flush=True)
    for j in jobs:
        ck = latest_checkpoint(out / j.name)
        done = "all" if j.state in ("finished", "done before") else ("none" if ck is None else str(ck))
        print(f"{j.name:48s} {j.state:12s} {'' if j.rc is None else j.rc:<3} {done}  "
              f"(log {out / 'logs' / (j.name + '.log')})", flush=True)
    if any(j.state == "failed" for j in jobs):
        return 1
    return 3 if any(j.state == "stopped" for j in jobs) else 0


if __name__ == "__main__":
    raise SystemExit(run(main, doc=__doc__))
