"""The CLI: real --help for every command, one-line errors with exit code 2, a light import."""

from __future__ import annotations

import subprocess
import sys

import pytest

COMMANDS = ["variants", "simulate", "render", "generate", "train", "evaluate", "validate", "preview",
            "dataset"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(run_cli, command):
    result = run_cli(command, "--help")
    assert result.returncode == 0, result.stderr
    assert "Usage: pourgen " + command in result.stdout
    assert len(result.stdout.splitlines()) > 3


def test_import_is_light():
    code = (
        "import sys, pourgen, pourgen.cli, pourgen.config, pourgen.records, pourgen.variants, pourgen.rng\n"
        "heavy = [m for m in ('taichi', 'moderngl', 'torch', 'ray', 'trimesh', 'cv2') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize(
    "args, words",
    [
        (["simulate", "cup-plate-f60-slow", "-o", "OUT"], ["unknown variant"]),
        (["simulate", "cup-bowl-f60-slow", "-o", "OUT", "--duration", "-1"], ["sim.duration_s", "out of range"]),
        (["generate", "missing.toml", "-o", "OUT"], ["config file not found"]),
        (["render", "NOSIM", "-o", "OUT"], ["no record"]),
        (["validate", "tsunami", "-o", "OUT"], ["unknown validation case", "dam-break"]),
        (["preview", "NOSIM", "-o", "x.mp4"], ["no record"]),
        (["simulate", "cup-bowl-f60-slow", "-o", "OUT", "--arch", "gpu"], ["gpu"]),
    ],
)
def test_bad_input_is_one_line_exit_2(run_cli, tmp_path, args, words):
    args = [str(tmp_path / a) if a in ("OUT", "NOSIM", "missing.toml") else a for a in args]
    result = run_cli(*args)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert any(all(w in line for w in words) for line in lines), result.stderr
    assert not (tmp_path / "OUT").exists(), "nothing written on bad input"


def test_simulation_blow_up_is_one_line_exit_3(tmp_path, monkeypatch, capsys):
    from pourgen import cli
    from pourgen.errors import SimulationBlowUp
    from pourgen.sim import pour

    def blow_up(variant_id, out_dir, *args, **kwargs):
        raise SimulationBlowUp(f"{variant_id}, frame 12: simulation blew up at step 1200")

    monkeypatch.setattr(pour, "simulate_variant", blow_up)
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["simulate", "cup-bowl-f60-slow", "-o", str(tmp_path / "out")])
    assert exit_info.value.code == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pourgen: error: cup-bowl-f60-slow, frame 12: simulation blew up at step 1200"]


def test_generate_rejects_bad_config_before_work(run_cli, tmp_path):
    config = tmp_path / "bad.toml"
    config.write_text('variants = ["all"]\n[render]\nwidht = 300\n')
    result = run_cli("generate", config, "-o", tmp_path / "ds")
    assert result.returncode == 2
    assert "unknown config key 'render.widht'" in result.stderr
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "cup-bowl-f60-slow", "-o", "OUT"],
        ["render", "NOSIM", "-o", "OUT"],
        ["generate", "CONFIG", "-o", "OUT"],
        ["train", "--dataset", "OUT", "--model", "cnn", "--task", "detection", "-o", "OUT"],
    ],
)
def test_unknown_set_key_is_one_line_exit_2_on_every_command(run_cli, tmp_path, args):
    config = tmp_path / "c.toml"
    config.write_text('variants = ["cup-bowl-f60-slow"]\n')
    section = {"simulate": "sim", "render": "render", "generate": "render", "train": "optim"}[args[0]]
    args = [str(tmp_path / a) if a in ("OUT", "NOSIM") else str(config) if a == "CONFIG" else a for a in args]
    result = run_cli(*args, "--set", f"{section}.no_such_key=1")
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pourgen: error: ") and f"{section}.no_such_key" in lines[0], lines
    assert not (tmp_path / "OUT").exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["simulate", "cup-bowl-f60-slow", "-o", "OUT", "--arch", "gpu"],
         ["'--arch'", "'gpu'", "pourgen simulate --help"]),
        (["train", "--model", "cnn"], ["Missing option", "pourgen train --help"]),
        (["simulate"], ["Missing argument", "VARIANT"]),
        (["no-such-command"], ["No such command"]),
    ],
)
def test_usage_errors_are_one_line_exit_2(run_cli, tmp_path, args, words):
    result = run_cli(*[str(tmp_path / a) if a == "OUT" else a for a in args])
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pourgen: error: "), lines
    assert all(w in lines[0] for w in words), lines[0]


def test_a_broken_internal_import_is_reported_as_a_bug(tmp_path, monkeypatch, capsys):
    """Not "install something": a module of pourgen that does not import is a defect."""
    from pourgen import cli
    from pourgen.errors import StageUnavailable

    monkeypatch.setitem(sys.modules, "pourgen.pipeline.stats", None)  # import of it now fails
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["dataset", "stats", str(tmp_path)])
    assert exit_info.value.code == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("pourgen: internal error (a bug in pourgen") and "pourgen.pipeline.stats" in last
    # a stage whose third-party package is missing is the user's to install
    (tmp_path / "needs_ray.py").write_text("import ray\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(StageUnavailable, match=r"needs the Python package 'ray': pip install 'pourgen\[ray\]'"):
        cli.stage("needs_ray", "anything")


def test_any_unexpected_exception_is_reported_as_a_bug_with_its_traceback(tmp_path, monkeypatch, capsys):
    """Not only a broken import: whatever a stage raises that is not a UserError or a
    blow-up is a defect, its traceback first, then one line naming it, exit code 1."""
    from pourgen import cli
    from pourgen.pipeline import stats

    def broken_stats(dataset_dir, thumbnails=None):
        return {"frames": sum(e["frames"] for e in [{"frame": 1}])}  # a KeyError, as a typo would give

    monkeypatch.setattr(stats, "dataset_stats", broken_stats)
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["dataset", "stats", str(tmp_path)])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "Traceback (most recent call last):" and any("broken_stats" in line for line in err), err
    assert err[-1] == (f"pourgen: internal error (a bug in pourgen {cli.__version__}, please report it): "
                       "KeyError: 'frames'")


def test_a_full_disk_below_the_writers_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    """An OSError ENOSPC that no writer turned into DiskFull is still the user's to fix."""
    import errno

    from pourgen import cli
    from pourgen.pipeline import stats

    def full(dataset_dir, thumbnails=None):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "thumbnails.png"))

    monkeypatch.setattr(stats, "dataset_stats", full)
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["dataset", "stats", str(tmp_path)])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"pourgen: error: disk full while writing {tmp_path / 'thumbnails.png'}: free space and rerun "
        "(complete records are kept)"]


def test_blow_up_under_generate_is_one_line_exit_3(tmp_path, monkeypatch, capsys):
    """A simulation job that blows up ends `pourgen generate` with one line and exit 3."""
    from pourgen import cli
    from pourgen.errors import SimulationBlowUp
    from pourgen.sim import pour

    def blow_up(variant_id, out_dir, *args, **kwargs):
        raise SimulationBlowUp(f"{variant_id}, frame 3: simulation blew up at step 41 (density 7.2)")

    monkeypatch.setattr(pour, "simulate_variant", blow_up)
    config = tmp_path / "c.toml"
    config.write_text('variants = ["cup-bowl-f60-slow"]\n[sim]\npreset = "test"\n[render]\nrenders_per_sim = 1\n')
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["generate", str(config), "-o", str(tmp_path / "ds"), "--executor", "inline"])
    assert exit_info.value.code == 3
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line.startswith("pourgen: error: ")]
    assert err[-1] == ("pourgen: error: 1 job(s) failed (blow-up), first simulate:cup-bowl-f60-slow: "
                       "cup-bowl-f60-slow, frame 3: simulation blew up at step 41 (density 7.2)")
