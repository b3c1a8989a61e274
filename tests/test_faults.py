"""Fault injection: every command that writes, SIGKILLed while it writes (issue 13, item 5).

How (no hooks in ``src``): the command runs through ``relume.cli.main`` in a forked child of this
(warm) test process, with ``os.replace/rename/fsync/unlink/remove/rmdir/mkdir/open`` (write flags),
``open`` in a write mode and every ``write`` on such a file counted as events. The child SIGKILLs
itself at the k-th event. So that a kill costs only the writing phase, the child forks at the
start of its first publication (the first ``relume.io.atomic._tmp_name`` or ``commit``): there it
snapshots the working folder and, for each kill point, forks a grandchild that carries on the
command and is killed at that point, then checks what the grandchild left, as the next writer would
(``atomic.recover``), and restores the snapshot. Events before that fork (the output checks and
their lock) are killed at one by one in whole runs.

Kill points per command (seeded): 20 random events of the writing phase (all of them when it has
fewer), at least 8 random times of it (more when it has fewer than 20 events: the writes inside C
code, OpenEXR, ffmpeg, zarr's codecs, are no events; a time is a fraction of the span from the
grandchild's start to its last event, and a kill that comes after the writes' end is tried again at
half the time), every fsync, rename and replace that
``relume.io.atomic`` issues (killed just before it), and every event before the first publication.
After each kill: every output holds nothing (only when it held nothing before), the old or the new,
each whole (loaded and validated; contents equal to a reference run's where deterministic); an old
output left aside is restored; no temporary survives recovery. Reruns from saved killed states
succeed and give the reference output, with nothing left beside it.
"""

from __future__ import annotations

import builtins
import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.io import atomic

SEED = 13
RANDOM_POINTS = 20
#: Seconds a forked run may take before it counts as hung: a hang guard only (the slowest,
#: evaluate --report, takes about 3 s on an idle machine, several times that on a busy one).
HANG_SECONDS = 300


def wait(pid: int, timeout: float = HANG_SECONDS):
    """``waitpid`` with a deadline: the status, or None after SIGKILLing a hung child."""
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return None
        time.sleep(0.002)

# ---- events -------------------------------------------------------------------------------------

_REAL = {name: getattr(os, name) for name in ("replace", "rename", "fsync", "unlink", "remove", "rmdir", "mkdir", "open")}
_REAL_OPEN = builtins.open
_REAL_TMP_NAME = atomic._tmp_name
_REAL_COMMIT = atomic.commit
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND
#: The events "at every fsync/rename": those relume's atomic writes issue (relume.io.atomic and the
#: fsync and internal-file helpers of relume.io.durable).
_COMMIT_EVENTS = ("replace", "rename", "fsync")
_COMMIT_MODULES = ("relume.io.atomic", "relume.io.durable")


class _State:
    on = False          # counting
    count = 0           # events since the start, or since the fork point
    commits = 0         # relume.io.atomic's fsync/rename/replace events, likewise
    kill = None         # ("any", n) or ("commit", n): SIGKILL before that event
    record = None       # list of (event, issued by relume.io.atomic), when recording
    trigger = None      # called once, at the first publication
    grandchild = False
    last_event = None   # time.monotonic() of the last event, when timing (a grandchild measuring)
    timing = None       # where a measuring grandchild writes the time of its last event


S = _State()


def _event(kind: str) -> None:
    if not S.on:
        return
    if S.timing is not None:
        S.last_event = time.monotonic()
    mine = kind in _COMMIT_EVENTS and sys._getframe(2).f_globals.get("__name__") in _COMMIT_MODULES
    if S.kill is not None:
        mode, n = S.kill
        if (mode == "any" and S.count == n) or (mode == "commit" and mine and S.commits == n):
            os.kill(os.getpid(), signal.SIGKILL)
    if S.record is not None:
        S.record.append((kind, mine))
    S.count += 1
    S.commits += mine


def _counted(name):
    real = _REAL[name]

    def wrapper(*args, **kwargs):
        if name != "open" or (len(args) > 1 and args[1] & _WRITE_FLAGS) or kwargs.get("flags", 0) & _WRITE_FLAGS:
            _event(name)
        return real(*args, **kwargs)

    return wrapper


class _CountingFile:
    """A file opened for writing whose writes are events."""

    def __init__(self, f):
        object.__setattr__(self, "_f", f)

    def write(self, data):
        _event("write")
        return self._f.write(data)

    def writelines(self, lines):
        _event("write")
        return self._f.writelines(lines)

    def __enter__(self):
        self._f.__enter__()
        return self

    def __exit__(self, *exc):
        return self._f.__exit__(*exc)

    def __iter__(self):
        return iter(self._f)

    def __getattr__(self, name):
        return getattr(self._f, name)

    def __setattr__(self, name, value):
        setattr(self._f, name, value)


def _open(file, mode="r", *args, **kwargs):
    f = _REAL_OPEN(file, mode, *args, **kwargs)
    if any(c in mode for c in "wax+") and not isinstance(file, int):
        _event("open")
        return _CountingFile(f)
    return f


def _first_publication(real):
    def wrapper(*args, **kwargs):
        if S.trigger is not None:
            trigger, S.trigger = S.trigger, None
            trigger()
        return real(*args, **kwargs)

    return wrapper


def _install() -> None:
    # libgomp is not fork-safe: a forked child that opens an OpenMP team after its parent had one
    # waits forever in gomp_team_start. scikit-learn's k-means is relume's only OpenMP user: one
    # thread in the children (its results do not depend on the thread count).
    import sklearn.cluster._kmeans as kmeans

    kmeans._openmp_effective_n_threads = lambda *args, **kwargs: 1
    for name in _REAL:
        setattr(os, name, _counted(name))
    builtins.open = io.open = _open
    atomic._tmp_name = _first_publication(_REAL_TMP_NAME)
    atomic.commit = _first_publication(_REAL_COMMIT)


# ---- running a command in a forked child ---------------------------------------------------------

@dataclass
class Run:
    code: int | None        # exit code (None when killed)
    killed: bool
    log: str
    messages: list = field(default_factory=list)


def _cli(args) -> int:
    from relume.cli import main

    sys.argv = ["relume", *[str(a) for a in args]]
    try:
        main()
        return 0
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # a traceback is a failure of its own: report it
        traceback.print_exc()
        return 99


def fork_run(args, cwd: Path, *, kill=None, record: bool = False, orchestrate=None, pause=None) -> Run:
    """Run ``relume ARGS`` in a forked child in ``cwd``.

    kill : ("any", n) or ("commit", n), SIGKILL the child at that event (counted from the start).
    record : send back the list of events (before and after the first publication).
    orchestrate : callable(send) run at the first publication (see the module docstring).
    pause : (ready_w, go_r) pipe ends: at the first publication, say ready and wait for go.
    """
    log = cwd.parent / f"{cwd.name}.log"
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 98
        try:
            os.close(r)
            os.chdir(cwd)
            fd = _REAL["open"](str(log), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            sys.stdout = sys.stderr = io.TextIOWrapper(_REAL_OPEN(fd, "wb", closefd=False), write_through=True)
            _install()
            send = lambda obj: os.write(w, (json.dumps(obj) + "\n").encode())  # noqa: E731
            events = [] if record else None
            S.record, S.kill, S.count, S.commits = events, kill, 0, 0

            def at_first_publication():
                if record:
                    send({"pre": len(events), "t": time.monotonic()})
                if pause is not None:
                    os.write(pause[0], b"ready\n")
                    os.read(pause[1], 10)
                if orchestrate is not None:
                    orchestrate(send)

            S.trigger = at_first_publication
            S.on = True
            code = _cli(args)
            S.on = False
            if not S.grandchild:
                send({"final": code, "events": events, "t": time.monotonic()})
            elif S.timing is not None and S.last_event is not None:
                with _REAL_OPEN(S.timing, "w") as f:
                    f.write(repr(S.last_event))
        except BaseException:
            traceback.print_exc()
        finally:
            sys.stdout.flush()
            os._exit(code if isinstance(code, int) else 97)
    os.close(w)
    os.set_blocking(r, False)
    data, deadline = b"", time.monotonic() + 10 * HANG_SECONDS
    status = None
    while status is None:
        try:
            while chunk := os.read(r, 1 << 16):
                data += chunk
        except BlockingIOError:
            pass
        done, st = os.waitpid(pid, os.WNOHANG)
        if done:
            status = st
        elif time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            raise AssertionError(f"relume {' '.join(map(str, args))} hung in {cwd}")
        else:
            time.sleep(0.002)
    with contextlib.suppress(BlockingIOError):
        while chunk := os.read(r, 1 << 16):
            data += chunk
    os.close(r)
    messages = [json.loads(line) for line in data.decode().splitlines()]
    killed = os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
    return Run(None if killed else os.waitstatus_to_exitcode(status), killed, log.read_text() if log.exists() else "", messages)


def tree_digest(path: Path) -> str:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return _digest(*[(str(f.relative_to(path.parent)), f.read_bytes()) for f in files])


def copy_dir(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True)
    return dst


def restore(work: Path, snapshot: Path, keep=()) -> None:
    """Make ``work`` (the current folder of a child) hold exactly what ``snapshot`` holds; the
    entries named in ``keep`` (the inputs, checked unchanged at the end) are left as they are."""
    for p in list(work.iterdir()):
        if p.name in keep:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
    for p in snapshot.iterdir():
        if p.name not in keep:
            (shutil.copytree if p.is_dir() and not p.is_symlink() else shutil.copy2)(
                p, work / p.name, **({"symlinks": True} if p.is_dir() else {}))


# ---- what an output holds -------------------------------------------------------------------------

def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(str((part.dtype, part.shape)).encode())
            h.update(np.ascontiguousarray(part).tobytes())
        else:
            h.update(repr(part).encode())
    return h.hexdigest()[:16]


def fp_model(p: Path):
    from relume.io.models import load_model

    m = load_model(p)
    return _digest(m.columns, m.rows, m.coefficients, m.pixels, m.lights, m.gamma, m.scale, m.image_shape)


def fp_dataset(p: Path):
    from relume.io.datasets import load_dataset

    ds = load_dataset(p)
    return _digest(np.asarray(ds.T[...]), ds.light_positions)


def fp_render(p: Path):
    """A rendered dataset or preview: the values (Dr.Jit's parallel sums agree to float32 rounding
    only, docs/virtual-rig.md "Determinism"), compared within 1e-3 of the maximum."""
    from relume.io.images import read_image
    from relume.io.datasets import load_dataset

    return read_image(p) if p.suffix == ".png" else np.asarray(load_dataset(p).T[...])


def fp_image(p: Path):
    from relume.io.images import read_image

    return _digest(read_image(p), p.read_bytes())  # decodes (whole) and the bytes (deterministic)


def fp_video(p: Path):
    import imageio.v2 as iio2

    with iio2.get_reader(str(p)) as reader:
        frames = np.stack([f for f in reader])  # list(reader) asks len(): inf
    return _digest(frames)


def fp_frames(pattern: Path):
    files = atomic.frame_files(pattern)
    return _digest(*[(f.name, fp_image(f)) for f in files]) if files else "no frames"


def fp_report(p: Path):
    from relume.io.images import read_png

    names = sorted(x.name for x in p.iterdir())
    results = json.loads((p / "results.json").read_text())
    assert (p / "report.html").read_text().startswith("<!doctype html>")
    for n in names:
        if n.endswith(".png"):
            read_png(p / n)
    return _digest(names, [r["samples"] for r in results["results"]])


def fp_session(p: Path):
    from relume.capture.rigs.session import Session, status

    s = Session(p)
    status(s)
    return _digest(s.config, sorted(x.name for x in s.data_dir.iterdir()))


def fp_checkpoint(p: Path):
    from relume.capture.checkpoint import load_checkpoint

    load_checkpoint(p)
    return "a whole checkpoint"


@dataclass
class Output:
    path: str
    fingerprint: Callable
    any_whole: bool = False  # a checkpoint: any whole state is right


def state(out: Output, root: Path):
    """``"absent"``, the output's fingerprint (a digest, or values), or ``"broken: ..."``."""
    p = root / out.path
    if "%" not in out.path and not os.path.lexists(p):
        return "absent"
    try:
        fp = out.fingerprint(p)
    except Exception as exc:  # noqa: BLE001 - whatever fails to load is broken
        return f"broken: {type(exc).__name__}: {str(exc)[:200]}"
    return "absent" if isinstance(fp, str) and fp == "no frames" else fp


def same(a, b) -> bool:
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
        return a.shape == b.shape and bool(np.all(np.abs(a - b) <= 1e-3 * max(float(np.abs(b).max()), 1e-30)))
    return isinstance(a, str) and isinstance(b, str) and a == b


def label(out: Output, value, old, new) -> str:
    """What ``value`` is: ``new``, ``old``, ``absent``, ``whole`` (any_whole), ``broken: ...`` or ``other``."""
    if isinstance(value, str) and value.startswith("broken"):
        return value
    if same(value, new):
        return "new"
    if same(value, old):
        return "old"
    if isinstance(value, str) and value == "absent":
        return "absent"
    return "whole" if out.any_whole else "other"


def leftovers(root: Path, *, locks: bool) -> list[str]:
    return sorted(p.name for p in root.iterdir() if ".relume-" in p.name and (locks or not p.name.endswith(".relume-lock")))


# ---- scenarios --------------------------------------------------------------------------------------

@dataclass
class Scenario:
    name: str
    args: tuple
    outputs: list
    old_args: tuple | None = None
    reruns: int = 6              # full reruns from saved killed states
    partial: str | None = None   # a resumable partial store that may stay after a kill
    needs: tuple = ("d.npz", "m.zarr", "m2.zarr", "s3.json", "s5.json")  # the inputs copied in


SCENE = ("shadow", "--lights", "2x2", "--size", "6x4")
ACQ = ("acquire", "--rig", "dataset:d.npz", "--max-samples", "6", "--batch", "3")
SCENARIOS = [
    Scenario("render-png", ("render", "m.zarr", "--light", "0.5,0.5", "-o", "out.png"), [Output("out.png", fp_image)],
             ("render", "m.zarr", "--light", "0.5,0.5", "--exposure", "2", "-o", "out.png")),
    Scenario("render-exr", ("render", "m.zarr", "--light", "0.3,0.6", "-o", "out.exr"), [Output("out.exr", fp_image)],
             ("render", "m.zarr", "--light", "0.7,0.2", "-o", "out.exr")),
    Scenario("render-mp4", ("render", "m.zarr", "--sequence", "s3.json", "-o", "out.mp4"), [Output("out.mp4", fp_video)],
             ("render", "m.zarr", "--sequence", "s5.json", "-o", "out.mp4")),
    Scenario("render-frames", ("render", "m.zarr", "--sequence", "s3.json", "-o", "f_%02d.png"),
             [Output("f_%02d.png", fp_frames)], ("render", "m.zarr", "--sequence", "s5.json", "-o", "f_%02d.png")),
    Scenario("compare", ("compare", "m.zarr", "--truth", "d.npz", "--light-index", "3", "-o", "cmp.png"),
             [Output("cmp.png", fp_image)], ("compare", "m.zarr", "--truth", "d.npz", "--light-index", "5", "-o", "cmp.png")),
    Scenario("reconstruct", ("reconstruct", "m.zarr", "-o", "r.zarr"), [Output("r.zarr", fp_dataset)],
             ("reconstruct", "m2.zarr", "-o", "r.zarr")),
    Scenario("acquire", (*ACQ, "-o", "a.zarr"), [Output("a.zarr", fp_model)], (*ACQ, "--seed", "5", "-o", "a.zarr"), reruns=4),
    Scenario("acquire-checkpoint", (*ACQ, "-o", "a.zarr", "--checkpoint", "ck.npz"),
             [Output("a.zarr", fp_model), Output("ck.npz", fp_checkpoint, any_whole=True)], reruns=4),
    Scenario("evaluate-report", ("evaluate", "d.npz", "--samples", "6", "--method", "kernel-nystrom", "--report", "rep"),
             [Output("rep", fp_report)], ("evaluate", "d.npz", "--samples", "5", "--method", "kernel-nystrom", "--report", "rep"),
             reruns=1),
    Scenario("scene-render-zarr", ("scene", "render", *SCENE, "--spp", "4", "-o", "s.zarr"), [Output("s.zarr", fp_render)],
             ("scene", "render", *SCENE, "--spp", "2", "-o", "s.zarr"), reruns=4, partial="s.zarr.partial.zarr", needs=()),
    Scenario("scene-render-npz", ("scene", "render", *SCENE, "--spp", "4", "-o", "s.npz"), [Output("s.npz", fp_render)],
             ("scene", "render", *SCENE, "--spp", "2", "-o", "s.npz"), reruns=4, partial="s.npz.partial.zarr", needs=()),
    Scenario("scene-preview", ("scene", "preview", *SCENE, "--spp", "4", "-o", "p.png"), [Output("p.png", fp_render)],
             ("scene", "preview", *SCENE, "--spp", "2", "-o", "p.png"), reruns=3, needs=()),
    Scenario("capture-init", ("capture", "init", "S", "--image", "8x6", "--lights", "6x5", "--force"),
             [Output("S", fp_session)], ("capture", "init", "S", "--image", "8x6", "--lights", "6x6"), needs=()),
    Scenario("capture-finish", ("capture", "finish", "sess", "-o", "cm.zarr"), [Output("cm.zarr", fp_model)],
             ("capture", "finish", "sess", "-o", "cm.zarr", "--gamma", "paper"), reruns=4, needs=("sess",)),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Tiny inputs every scenario copies: a dataset, two models, sequences, a captured session."""
    from relume.core.linalg import Truncation
    from relume.io.models import save_model
    from relume.core.method import fit
    from relume.capture.rigs import MatrixRig
    from relume.capture.rigs.calibration import save_calibration
    from relume.capture.rigs.session import init_session
    from relume.capture.rigs.session_steps import ingest, plan
    from relume.capture.rigs.simulator import SimulatedCapture
    from relume.capture.sampling import uniform_random_samples
    from relume.io.datasets import save_dataset
    from relume.evaluation.synthetic import synthetic_transport

    d = tmp_path_factory.mktemp("fault-inputs")
    T = synthetic_transport(image_shape=(6, 8, 3), light_shape=(5, 6), rank=4, shadows=1, seed=0)
    save_dataset(d / "d.npz", T)
    for name, seed in (("m.zarr", 1), ("m2.zarr", 2)):
        save_model(d / name, fit(uniform_random_samples(MatrixRig(T), 10, seed=seed), gamma=0.25,
                                 truncation=Truncation("relative", 1e-6)))
    for n in (3, 5):
        (d / f"s{n}.json").write_text(json.dumps({"fps": 8, "frames": n, "keyframes": [
            {"t": 0, "lights": [[0.1 * n, 0.5]]}, {"t": 1, "lights": [[0.9, 0.5]]}]}))
    sim = SimulatedCapture(T, seed=0)
    save_calibration(d / "cal.npz", sim.calibration())
    H, W, C, Ly, Lx = T.shape
    session = init_session(d / "sess", image=(W, H), lights=(Lx, Ly), calibration=str(d / "cal.npz"), batch=4)
    for _ in range(2):  # a columns step and a rows step
        _, folder = plan(session)
        sim.capture(folder)
        ingest(session, folder)
    return d


def _cli_in_process(args, cwd: Path) -> None:
    here = os.getcwd()
    os.chdir(cwd)
    try:
        r = CliRunner().invoke(__import__("relume.cli", fromlist=["app"]).app, [str(a) for a in args])
        assert r.exit_code == 0, r.output
    finally:
        os.chdir(here)


def _fork_grandchild():
    """Fork; in the parent return (pid, the time.monotonic() at which the grandchild started),
    read from a pipe (an event, not a guess at the fork's cost); in the grandchild return None."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        os.write(w, repr(time.monotonic()).encode())
        os.close(w)
        return None
    os.close(w)
    started = os.read(r, 64)
    os.close(r)
    return pid, float(started)


#: Tries of a timed kill that came after the grandchild ended, each at half the time before.
TIME_TRIES = 4


def _orchestrator(specs, work: Path, sc: Scenario, old: dict, new: dict, saved: Path, save_at: set):
    """What the child does at its first publication (see the module docstring)."""

    def run(send):
        S.on = False
        snapshot = work.parent / f"{work.name}.snapshot"
        copy_dir(work, snapshot)
        # how long a grandchild writes, for the kills at random times: from its start to its last
        # event (its last rename or fsync, not the process's exit), the shorter of two runs
        seconds = float("inf")
        timing = work.parent / f"{work.name}.timing"
        for _ in range(2):
            timing.unlink(missing_ok=True)
            forked = _fork_grandchild()
            if forked is None:
                S.grandchild, S.kill, S.record, S.on, S.timing = True, None, None, True, str(timing)
                return
            pid, started = forked
            wait(pid)
            ended = float(timing.read_text()) if timing.exists() else time.monotonic()
            seconds = min(seconds, ended - started)
            restore(work, snapshot, sc.needs)
        timing.unlink(missing_ok=True)
        for i, spec in enumerate(specs):
            # a timed kill that came after the writes' end (a faster run than the measured ones)
            # is tried again at half the time, so that it lands in the writing phase
            for attempt in range(TIME_TRIES if spec[0] == "time" else 1):
                forked = _fork_grandchild()
                if forked is None:  # the grandchild: carries on, killed at spec
                    S.grandchild, S.count, S.commits, S.record, S.on = True, 0, 0, None, True
                    S.kill = tuple(spec) if spec[0] != "time" else None
                    return
                pid, started = forked
                if spec[0] == "time":  # killed after a random fraction of the writing phase
                    time.sleep(max(0.0, started + spec[1] * seconds / 2**attempt - time.monotonic()))
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)
                status = wait(pid)
                killed = status is not None and os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
                if killed or attempt == TIME_TRIES - 1 or spec[0] != "time":
                    break
                restore(work, snapshot, sc.needs)
            result = check_after_kill(work, sc, old, new, spec, killed, saved / f"{i}" if i in save_at else None)
            if status is None:
                result["problems"].append(f"hung for {HANG_SECONDS} s")
            send(result)
            restore(work, snapshot, sc.needs)
        shutil.rmtree(snapshot)
        S.kill, S.on = None, False  # this child finishes the command itself

    return run


def check_after_kill(work: Path, sc: Scenario, old: dict, new: dict, spec, killed: bool, save: Path | None) -> dict:
    """What a kill left (raw), then what the next writer sees after recovery; problems listed."""
    problems = []
    raw = {o.path: label(o, state(o, work), old[o.path], new[o.path]) for o in sc.outputs}
    raw_left = leftovers(work, locks=False)
    if save is not None:
        copy_dir(work, save)
    for path in [o.path for o in sc.outputs] + ([sc.partial] if sc.partial else []):
        atomic.recover(work / path)  # what the next run's check_output does first
    after = dict(raw) if not raw_left else {o.path: label(o, state(o, work), old[o.path], new[o.path]) for o in sc.outputs}
    for o in sc.outputs:
        was = label(o, old[o.path], old[o.path], new[o.path])  # "old", or "absent" when nothing was there
        allowed = {was, "new"} | ({"whole", "absent"} if o.any_whole else set())
        if after[o.path] not in allowed:
            problems.append(f"{o.path}: after recovery {after[o.path]!r}, want {sorted(allowed)}")
        aside = [n for n in raw_left if n.startswith(f".{Path(o.path).name}.relume-")]
        raw_ok = raw[o.path] in allowed or (raw[o.path] == "absent" and aside) or ("%" in o.path and aside)
        if not raw_ok:
            problems.append(f"{o.path}: right after the kill {raw[o.path]!r} with {aside}")
        if raw[o.path] == "absent" and was == "old" and after[o.path] != "old" and "%" not in o.path:
            problems.append(f"{o.path}: the old output left aside was not restored, got {after[o.path]!r}")
    left = leftovers(work, locks=False)
    if left:
        problems.append(f"left after recovery: {left}")
    if sc.partial and (work / sc.partial).exists():
        import zarr

        try:
            g = zarr.open_group(str(work / sc.partial), mode="r")
            assert "T" in g and "done" in g
        except Exception as exc:  # noqa: BLE001
            problems.append(f"partial store broken: {exc}")
    return {"spec": list(spec), "killed": killed, "raw": raw, "after": after, "problems": problems}


#: Kills at random times of the writing phase, at least (they land inside C code too: OpenEXR,
#: ffmpeg, zarr's codecs), and as many more as the phase has fewer than RANDOM_POINTS events.
TIME_POINTS = 8


def kill_points(n_post: int, n_commit: int) -> list:
    """Seeded: RANDOM_POINTS events of the writing phase (all when fewer); random fractions of its
    duration, TIME_POINTS or as many more as the events are fewer than RANDOM_POINTS; and every
    fsync/rename/replace of relume.io.atomic."""
    rng = np.random.default_rng(SEED)
    picks = sorted(rng.choice(n_post, size=min(RANDOM_POINTS, n_post), replace=False).tolist())
    # fractions of the time from the fork to the last event of the shortest measured run
    times = rng.uniform(0, 0.9, size=max(TIME_POINTS, 2 * (RANDOM_POINTS - len(picks))))
    return ([("any", int(k)) for k in picks] + [("time", float(t)) for t in sorted(times)]
            + [("commit", j) for j in range(n_commit)])


def check_rerun(sc: Scenario, cwd: Path, new: dict) -> list[str]:
    r = fork_run(sc.args, cwd)
    problems = []
    if r.code != 0:
        problems.append(f"rerun in {cwd.name} exited {r.code}: {r.log[-500:]}")
    for o in sc.outputs:
        got = label(o, state(o, cwd), new[o.path], new[o.path])
        if got not in ("new", "whole"):
            problems.append(f"rerun in {cwd.name}: {o.path} is {got!r}, want the reference output")
    left = leftovers(cwd, locks=True) + ([sc.partial] if sc.partial and (cwd / sc.partial).exists() else [])
    if left:
        problems.append(f"rerun in {cwd.name} left {left}")
    return problems


#: Cases tried per scenario, for the README's reliability table (printed with -s).
TALLY: dict[str, dict] = {}


@pytest.mark.parametrize("sc", SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_kill_anywhere_leaves_nothing_the_old_or_the_new(sc, inputs, tmp_path):
    init = tmp_path / "init"
    init.mkdir()
    for name in sc.needs:
        (copy_dir if (inputs / name).is_dir() else shutil.copy2)(inputs / name, init / name)
    if sc.old_args:
        _cli_in_process(sc.old_args, init)
    old = {o.path: state(o, init) for o in sc.outputs}
    assert all(not (isinstance(v, str) and v.startswith("broken")) for v in old.values()), old

    ref = fork_run(sc.args, copy_dir(init, tmp_path / "ref"), record=True)
    assert ref.code == 0, ref.log
    new = {o.path: state(o, tmp_path / "ref") for o in sc.outputs}
    assert all(not (isinstance(v, str) and (v == "absent" or v.startswith("broken"))) for v in new.values()), new
    assert not any(same(new[o.path], old[o.path]) for o in sc.outputs), "old and new must differ"
    pre = next(m["pre"] for m in ref.messages if "pre" in m)
    events = next(m["events"] for m in ref.messages if "final" in m)
    post = events[pre:]
    n_commit = sum(1 for kind, mine in post if mine)
    assert n_commit >= 3, post  # at least the fsync, the rename(s) and the folder's fsync of one commit
    specs = kill_points(len(post), n_commit)
    rng = np.random.default_rng(SEED)
    saved = tmp_path / "saved"
    saved.mkdir()
    save_at = set(rng.choice(len(specs), size=min(sc.reruns, len(specs)), replace=False).tolist())

    work = copy_dir(init, tmp_path / "work")
    run = fork_run(sc.args, work, orchestrate=_orchestrator(specs, work, sc, old, new, saved, save_at))
    assert run.code == 0, run.log
    results = [m for m in run.messages if "spec" in m]
    assert len(results) == len(specs)
    problems = [f"{m['spec']}: {p}" for m in results for p in m["problems"]]
    missed = [m["spec"] for m in results if not m["killed"]]
    assert not [spec for spec in missed if spec[0] != "time"], f"event kills that did not land: {missed}"
    assert len(results) - len(missed) >= RANDOM_POINTS, f"only {len(results) - len(missed)} kills landed, missed {missed}"
    assert all(same(state(o, work), new[o.path]) or o.any_whole for o in sc.outputs)  # the orchestrating child finished
    for name in sc.needs:  # no kill changed an input
        assert tree_digest(work / name) == tree_digest(inputs / name), name

    # the events before the first publication (the output checks and their lock), one run each
    for i in range(pre):
        d = copy_dir(init, tmp_path / f"pre{i}")
        r = fork_run(sc.args, d, kill=("any", i))
        problems += [f"pre {i}: {p}" for p in check_after_kill(d, sc, old, new, ("pre", i), r.killed, None)["problems"]]
        problems += check_rerun(sc, d, new)
    for d in sorted(saved.iterdir()):
        problems += check_rerun(sc, d, new)
    TALLY[sc.name] = {"events": len(post), "commit_events": n_commit, "pre": pre,
                      "kills": len(specs) + pre, "killed": sum(m["killed"] for m in results) + pre,
                      "reruns": len(save_at) + pre, "replacing": any(not same(v, "absent") for v in old.values())}
    print(f"\n{sc.name}: {TALLY[sc.name]}")
    assert not problems, "\n".join(problems[:20])


# ---- two writers at once ---------------------------------------------------------------------------

@pytest.mark.parametrize("args", [("reconstruct", "m.zarr", "-o", "r.zarr"),
                                  ("render", "m.zarr", "--light", "0.5,0.5", "-o", "x.png")], ids=["reconstruct", "render"])
def test_two_writers_one_wins_the_other_gets_one_line(inputs, tmp_path, args):
    work = copy_dir(inputs, tmp_path / "w")
    ready_r, ready_w = os.pipe()
    go_r, go_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # writer A: stops at its first publication until told to go on
        code = 97
        try:
            os.close(ready_r)
            os.close(go_w)
            code = fork_run(args, work, pause=(ready_w, go_r)).code
        finally:
            os._exit(code if isinstance(code, int) else 96)
    os.close(ready_w)
    os.close(go_r)
    try:
        assert os.read(ready_r, 10) == b"ready\n"
        b = fork_run(args, work)
        assert b.code == 2, b.log
        lines = [line for line in b.log.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("relume: error:") and "one relume process at a time" in lines[0], b.log
        assert not os.path.lexists(work / args[-1])  # A has not published yet, B wrote nothing
        assert leftovers(work, locks=False) == []
    finally:
        os.write(go_w, b"go\n")
        _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    assert leftovers(work, locks=True) == []
    from relume.io.images import read_image
    from relume.io.datasets import load_dataset

    assert (load_dataset(work / "r.zarr").n_lights == 30) if args[0] == "reconstruct" else read_image(work / "x.png").shape == (6, 8, 3)
