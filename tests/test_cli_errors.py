"""Every user-caused error is one line on stderr and exit 2; Ctrl-C is one line and exit 130 (issue 13, item 4).

The cases run through :func:`relume.cli.main` (the ``relume`` script's entry point, where the usage
error hook lives), in this process; Ctrl-C runs the real command in a subprocess and sends it SIGINT.
"""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from relume import cli
from relume.errors import MAX_SEED
from relume.core.linalg import Truncation
from relume.io.models import save_model
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import save_dataset
from relume.evaluation.synthetic import synthetic_transport

IMAGE, LIGHTS = (12, 16, 3), (8, 10)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli-errors")
    T = synthetic_transport(image_shape=IMAGE, light_shape=LIGHTS, rank=5, seed=2)
    save_dataset(d / "d.npz", T)
    save_model(d / "m.zarr", fit(uniform_random_samples(MatrixRig(T), 16, seed=1), gamma=0.25,
                                 truncation=Truncation("relative", 1e-6)))
    (d / "seq.json").write_text(json.dumps({"fps": 2, "frames": 2, "keyframes": [{"t": 0, "lights": [[0.2, 0.5]]},
                                                                                   {"t": 1, "lights": [[0.8, 0.5]]}]}))
    return d


def run_main(capsys, *args):
    """``relume ARGS`` through :func:`relume.cli.main`: (exit code, stdout, stderr lines)."""
    saved = warnings.showwarning, signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(SystemExit) as ended:
            cli.main([str(a) for a in args])
    finally:
        warnings.showwarning = saved[0]
        signal.signal(signal.SIGINT, saved[1])
    out, err = capsys.readouterr()
    return ended.value.code, out, err.strip().splitlines()


def assert_one_error(result, *match):
    code, _, lines = result
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("relume: error: "), lines
    assert "Traceback" not in lines[0] and "╭" not in lines[0]
    for m in match:
        assert m in lines[0], lines[0]
    return lines[0]


# ---- usage errors: the typer/click hook ---------------------------------------------------------

@pytest.mark.parametrize("group", [[], ["capture"], ["scene"]])
def test_a_group_without_its_command_is_one_line_naming_where_help_is(capsys, group):
    code, out, lines = run_main(capsys, *group)
    assert out == ""  # no help dumped on stdout
    assert_one_error((code, out, lines), "Missing command", f"see '{' '.join(['relume', *group])} --help'")


@pytest.mark.parametrize("args,match", [
    (["evaluate", "{d}/d.npz", "--samples", "abc"], "Invalid value for '--samples'"),
    (["evaluate", "{d}/d.npz", "--samples", "5", "--bogus"], "No such option: --bogus"),
    (["evaluate", "{d}/d.npz", "--samples", "5", "extra"], "unexpected extra argument"),
    (["render", "{d}/m.zarr", "--light", "0.5,0.5"], "Missing option '-o'"),
    (["render", "{d}/m.zarr", "-o"], "requires an argument"),
    (["scene", "render", "shadow", "--bogus"], "No such option: --bogus"),
    (["scene", "render"], "Missing argument"),
    (["scene", "render", "shadow", "-o", "x.npz", "--spp", "many"], "Invalid value for '--spp'"),
    (["capture", "init"], "Missing argument 'folder'"),
    (["capture", "bogus"], "No such command 'bogus'"),
    (["bogus"], "No such command 'bogus'"),
])
def test_usage_errors_are_one_line(capsys, files, args, match):
    line = assert_one_error(run_main(capsys, *[a.format(d=files) for a in args]), match)
    assert "--help" in line  # where to look


def test_help_is_still_printed_when_asked(capsys):
    for args in (["--help"], ["scene", "--help"], ["capture", "--help"]):
        code, out, lines = run_main(capsys, *args)
        assert code == 0 and "Usage" in out and lines == []


def test_the_relume_script_itself_uses_the_hook(files):
    r = subprocess.run([sys.executable, "-m", "relume.cli", "evaluate", str(files / "d.npz"), "--samples", "abc"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("relume: error: Invalid value")


# ---- bad values: a clear rule instead of an exception or a numpy warning ----------------------

def test_seeds_are_checked_everywhere(capsys, files, tmp_path):
    assert_one_error(run_main(capsys, "evaluate", files / "d.npz", "--samples", 5, "--seed", -1), "seed", "got -1")
    assert_one_error(run_main(capsys, "evaluate", files / "d.npz", "--samples", 5, "--seed", MAX_SEED, "--trials", 2),
                     "2 consecutive seeds")
    assert_one_error(run_main(capsys, "acquire", "--rig", f"dataset:{files / 'd.npz'}", "--seed", -1, "-o",
                              tmp_path / "m.zarr"), "--seed", "got -1")
    assert_one_error(run_main(capsys, "acquire", "--rig", f"dataset:{files / 'd.npz'}", "--seed", MAX_SEED + 1, "-o",
                              tmp_path / "m.zarr"), "--seed")
    assert_one_error(run_main(capsys, "capture", "init", tmp_path / "s", "--image", "8x6", "--lights", "4x4",
                              "--seed", -1), "seed", "-1")
    assert sorted(os.listdir(tmp_path)) == []  # nothing written


@pytest.mark.parametrize("image,lights,match", [("8x6", "1x1", "at least 2 lights"), ("1x1", "4x4", "at least 2 pixels")])
def test_a_session_that_could_never_continue_is_refused(capsys, tmp_path, image, lights, match):
    assert_one_error(run_main(capsys, "capture", "init", tmp_path / "s", "--image", image, "--lights", lights), match)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("option", ["--gamma", "--stop-gamma"])
@pytest.mark.parametrize("value", ["0", "abc", "1e9"])
def test_a_bad_gamma_names_its_option(capsys, files, tmp_path, option, value):
    line = assert_one_error(run_main(capsys, "acquire", "--rig", f"dataset:{files / 'd.npz'}", option, value,
                                     "-o", tmp_path / "m.zarr"), f"got '{value}'")
    assert line.startswith(f"relume: error: {option.removeprefix('--')} must be"), line
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("option", ["--light=0.5,0.5,1e40,1,1", "--light-index=3,1,1e40,1", "--light=0.5,0.5,-1,1,1"])
def test_light_colours_out_of_range(capsys, files, tmp_path, option):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning (overflow in the float32 cast) on the way
        line = assert_one_error(run_main(capsys, "render", files / "m.zarr", option, "-o", tmp_path / "a.exr"), "colour")
    assert "[0, 1e+06]" in line and not (tmp_path / "a.exr").exists()


@pytest.mark.parametrize("stops", ["1e308", "-1e308", "65", "nan", "inf"])
def test_exposure_out_of_range(capsys, files, tmp_path, stops):
    assert_one_error(run_main(capsys, "render", files / "m.zarr", "--light", "0.5,0.5", "--exposure", stops,
                              "-o", tmp_path / "a.png"), "--exposure", "[-64, 64]")
    assert_one_error(run_main(capsys, "compare", files / "m.zarr", "--truth", files / "d.npz", "--light", "0.5,0.5",
                              "--exposure", stops, "-o", tmp_path / "c.png"), "--exposure")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("address", ["tcp://h:abc", "tcp://h:0", "tcp://h:70000"])
def test_a_dask_port_that_is_not_a_port(capsys, files, tmp_path, address):
    assert_one_error(run_main(capsys, "render", files / "m.zarr", "--light", "0.5,0.5", "--dask", address,
                              "-o", tmp_path / "a.png"), "--dask", "[1, 65535]", address)
    assert_one_error(run_main(capsys, "scene", "render", "shadow", "-o", tmp_path / "x.npz", "--size", "8x6",
                              "--lights", "2x2", "--dask", address), "--dask", address)
    assert os.listdir(tmp_path) == []


def test_huge_sweep_and_trials_are_refused_before_anything_is_built(capsys, files, allocates_at_most):
    with allocates_at_most(64):  # no list of 10^9 entries
        assert_one_error(run_main(capsys, "evaluate", files / "d.npz", "--sweep", "5:1000000000:1"), "at most 1000",
                         "999999996")
        assert_one_error(run_main(capsys, "evaluate", files / "d.npz", "--samples", 5, "--trials", 10**9), "trials")


@pytest.mark.parametrize("pattern", ["f_%d_%d.png", "f_%s.png", "f_%04d_%x.exr"])
def test_frame_patterns_with_more_than_one_or_a_non_integer_field(capsys, files, tmp_path, pattern):
    assert_one_error(run_main(capsys, "render", files / "m.zarr", "--sequence", files / "seq.json",
                              "-o", tmp_path / pattern), "sequence output", "frame")
    assert os.listdir(tmp_path) == []


def test_scene_arguments_are_refused_before_rendering(capsys, tmp_path):
    for args, match in ((["--spp", 10**12], "spp must be an integer in [1, 1048576]"), (["--spp", 0], "spp"),
                        (["--batch", 0], "batch must be >= 1"), (["--seed", -1], "seed")):
        assert_one_error(run_main(capsys, "scene", "render", "shadow", "-o", tmp_path / "x.npz", "--size", "8x6",
                                  "--lights", "2x2", *args), match)
    assert_one_error(run_main(capsys, "scene", "preview", "shadow", "-o", tmp_path / "p.png", "--spp", 10**12), "spp")
    assert os.listdir(tmp_path) == []  # no dataset, no partial store


def test_scene_render_into_an_existing_folder_is_refused_before_rendering(capsys, tmp_path, monkeypatch):
    from relume.scenes import ground_truth

    folder = tmp_path / "thesis"
    folder.mkdir()
    (folder / "chapter1.txt").write_text("x")
    built = []
    monkeypatch.setattr(ground_truth.RenderJob, "renderer", lambda job: built.append(job))  # a spy: nothing rendered
    assert_one_error(run_main(capsys, "scene", "render", "shadow", "-o", folder, "--size", "8x6", "--lights", "2x2"),
                     str(folder))
    assert built == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis"] and os.listdir(folder) == ["chapter1.txt"]


# ---- OSError, warnings --------------------------------------------------------------------------

def test_os_errors_are_one_line_naming_the_path(capsys):
    line = assert_one_error(run_main(capsys, "demo", "--out", "/proc/relume-test/out"), "/proc/relume-test")
    assert "Traceback" not in line


def test_os_error_message_of_a_full_disk():
    with pytest.raises(OSError) as full:
        with open("/dev/full", "w") as f:
            f.write("x")
    assert cli.os_error_message(full.value) == "No space left on device (ENOSPC)"  # the write names no path
    with pytest.raises(OSError) as missing:
        open("/proc/relume-test/x", "w")
    assert cli.os_error_message(missing.value) == "'/proc/relume-test/x': No such file or directory (ENOENT)"


def test_numpy_warnings_are_one_line(capsys):
    saved = warnings.showwarning
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            cli._one_line_warnings()
            np.float32(np.float64(1e40))
    finally:
        warnings.showwarning = saved
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["relume: warning: overflow encountered in cast (RuntimeWarning)"]


# ---- Ctrl-C ---------------------------------------------------------------------------------------

def _interrupt(args, cwd, ready: str, delay: float):
    """Start ``relume ARGS``, wait for a stderr line containing ``ready`` and ``delay`` s more, send SIGINT.

    Returns the exit code and every stderr line. SIGINT is restored to its default in the child (a
    test runner started in the background may have it ignored, which the child would inherit).
    """
    p = subprocess.Popen([sys.executable, "-m", "relume.cli", *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    try:
        for line in p.stderr:
            lines.append(line.rstrip("\n"))
            if ready in line:
                break
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        rest = p.communicate(timeout=120)[1]
    finally:
        if p.poll() is None:
            p.kill()
    return p.returncode, lines + rest.strip().splitlines()


def _no_temporaries(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if p.name.startswith(".") or p.name.endswith(".tmp")]


def test_ctrl_c_in_evaluate(files, tmp_path):
    save_dataset(tmp_path / "d.npz", synthetic_transport(image_shape=IMAGE, light_shape=LIGHTS, rank=5, seed=2))
    code, lines = _interrupt(["evaluate", "d.npz", "--samples", 10, "--trials", 1000], tmp_path, "trial 1/1000", 0.3)
    assert code == 130, lines
    others = [l for l in lines if not l.startswith("S=10 ")]  # the progress lines
    assert others == ["relume: interrupted"], lines
    assert os.listdir(tmp_path) == ["d.npz"]


def test_ctrl_c_in_scene_render_inside_mitsuba(tmp_path):
    # The banner is printed when Mitsuba is loaded, before the first of 1024 small renders (measured
    # 5-10 s in all); Dr.Jit may turn the KeyboardInterrupt raised in a render into its own error.
    pytest.importorskip("mitsuba")
    code, lines = _interrupt(["scene", "render", "shadow", "-o", "g.npz", "--size", "16x12", "--lights", "32x32",
                              "--spp", 16], tmp_path, "relume: mitsuba", 1.5)
    assert code == 130, lines
    others = [l for l in lines if not l.startswith("relume: mitsuba")]  # the variant's log line
    assert len(others) == 1 and "Traceback" not in "\n".join(lines), lines
    # the resumable store of the finished batches stays (a rerun resumes there), and the line says
    # where; when no batch had finished there is none, and the line says so; nothing else is left
    if sorted(os.listdir(tmp_path)) == ["g.npz.partial.zarr"]:
        assert others[0] == "relume: interrupted; the finished batches are kept in g.npz.partial.zarr: " \
                            "run the same command again to resume", lines
    else:
        assert os.listdir(tmp_path) == [] and others == ["relume: interrupted; no batch had finished; nothing was kept"], lines
    assert _no_temporaries(tmp_path) == []


def _interrupt_at_import(command: list[str], module: str):
    """Run ``command`` with ``-X importtime`` and send SIGINT once the import of ``module`` has ended
    (its ``import time:`` line), while the imports around it go on: (exit code, other stderr lines)."""
    p = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPROFILEIMPORTTIME": "1"},
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines, sent = [], False
    try:
        for line in p.stderr:
            lines.append(line.rstrip("\n"))
            if line.startswith("import time:") and line.split("|")[-1].strip() == module:
                p.send_signal(signal.SIGINT)
                sent = True
                break
        rest = p.communicate(timeout=120)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert sent, f"no import of {module} seen"
    others = [l for l in lines + rest.splitlines() if not l.startswith("import time:")]
    return p.returncode, others


@pytest.mark.parametrize("form", ["-m", "script"])
@pytest.mark.parametrize("module", ["numpy", "typer", "relume.cli"])
def test_ctrl_c_while_the_command_is_still_importing(form, module):
    """SIGINT during the imports (of relume's numpy, of the CLI's typer, the CLI package's end):
    ``relume: interrupted`` and 130, or a clean end (the signal came after ``scene list`` was done)."""
    if form == "-m":
        command = [sys.executable, "-m", "relume.cli", "scene", "list"]
    else:
        script = Path(sys.executable).with_name("relume")
        if not script.is_file():
            pytest.skip("no relume console script beside this Python")
        command = [str(script), "scene", "list"]
    code, others = _interrupt_at_import(command, module)
    assert "Traceback" not in "\n".join(others), others
    assert (code, others) == (130, ["relume: interrupted"]) or code == 0, (code, others)
