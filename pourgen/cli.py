"""The pourgen command line: one command per stage, each a thin wrapper over one library call.

Bad input ends with a one-line ``pourgen: error: ...`` and exit code 2, never a traceback;
any other exception is a defect of pourgen: its traceback, then one line saying so, exit 1.
Stage modules are imported inside their command, so ``pourgen --help`` needs none of
taichi, GL, torch or ray.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import sys
from pathlib import Path

import click

from pourgen import __version__
from pourgen.config import DatasetConfig, RenderConfig, SimConfig
from pourgen.errors import FailureKind, SimulationBlowUp, StageUnavailable, UserError

# Which extra installs the third-party modules a stage needs.
_EXTRAS = {"taichi": "sim", "skimage": "sim", "trimesh": "sim", "scipy": "sim", "moderngl": "render",
           "glcontext": "render", "cv2": "render", "imageio": "render", "torch": "train",
           "matplotlib": "train", "ray": "ray"}


class InternalError(Exception):
    """A defect of pourgen itself (not the user's input): reported as a bug, exit code 1."""


def stage(module: str, attr: str):
    """The library function ``module.attr``; a StageUnavailable naming what to install when
    an optional third-party package is missing; an InternalError when pourgen's own code
    does not import (a bug, not something to install)."""
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing in ("pourgen", "train"):
            raise InternalError(f"cannot import {module}: {exc}") from exc
        extra = _EXTRAS.get(missing, "sim,render,train")
        raise StageUnavailable(f"{module} needs the Python package {missing!r}: pip install 'pourgen[{extra}]'") \
            from None
    except ImportError as exc:  # a name missing inside pourgen's own modules
        raise InternalError(f"cannot import {module}: {exc}") from exc
    return getattr(mod, attr)


def _dir(path: str) -> Path:
    return Path(path).expanduser()


def _field(cls: type, name: str):
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def _default(cls: type, name: str):
    """The default of config field ``name``: the CLI shows and uses the dataclass's own."""
    return _field(cls, name).default


def _choices(cls: type, name: str) -> list[str]:
    return list(_field(cls, name).metadata["choices"])


set_option = click.option(
    "--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
    help="Override one config value, typed and validated (repeatable).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="pourgen")
def cli() -> None:
    """pourgen: labelled datasets of liquid pours.

    Simulate pours with a free-surface lattice-Boltzmann solver, render them headless
    with the liquid fully transparent (seen only by refraction, reflection and
    highlights) and exact amodal labels, and train detection and tracking baselines.
    """


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list of objects instead of a table.")
@click.option("--render-space", is_flag=True, help="Describe the render-variable space instead.")
@click.option("--validation", is_flag=True, help="List the physics validation scenes instead.")
def variants(as_json: bool, render_space: bool, validation: bool) -> None:
    """List the 81 pour variants (pourer x target x fill x trajectory)."""
    from pourgen import variants as v

    if validation:
        rows = [{"case": k, "description": d} for k, d in v.VALIDATION_CASES.items()]
    elif render_space:
        rows = [{"viewpoint": p.index, "azimuth_deg": p.azimuth_deg, "pitch": p.pitch,
                 "pitch_deg": p.pitch_deg, "distance_m": p.distance_m,
                 "paper": p.index in v.PAPER_VIEWPOINTS} for p in v.VIEWPOINTS]
        if not as_json:
            click.echo(f"{len(v.VIEWPOINTS)} viewpoints x {v.BACKGROUND_VIDEOS} videos x "
                       f"{v.POURER_TEXTURES} x {v.TARGET_TEXTURES} textures x reflectivity "
                       f"{dict(v.REFLECTIVITY)} x IOR {dict(v.IOR)} = {v.render_space_size(False)} "
                       f"renders per simulation ({v.render_space_size()} with negatives)")
    else:
        rows = [x.as_dict() for x in v.VARIANTS]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    keys = list(rows[0])
    widths = [max(len(k), *(len(str(r[k])) for r in rows)) for k in keys]
    click.echo("  ".join(k.ljust(w) for k, w in zip(keys, widths)))
    for r in rows:
        click.echo("  ".join(str(r[k]).ljust(w) for k, w in zip(keys, widths)))


@cli.command()
@click.argument("variant_ids", nargs=-1, required=True, metavar="VARIANT...")
@click.option("-o", "--out", "out_dir", required=True, help="Folder for the SimulationRecords.")
@click.option("--preset", type=click.Choice(_choices(SimConfig, "preset")), default=_default(SimConfig, "preset"),
              show_default=True,
              help="Grid resolution: quick (minutes per pour here) or paper (~29 cells across the cup).")
@click.option("--duration", "duration_s", type=float, default=_default(SimConfig, "duration_s"), show_default=True,
              help="Simulated seconds.")
@click.option("--arch", type=click.Choice(_choices(SimConfig, "arch")), default=_default(SimConfig, "arch"),
              show_default=True)
@click.option("--checkpoint-every", type=int, default=_default(SimConfig, "checkpoint_every"), show_default=True,
              help="Frames between checkpoints (0: none).")
@set_option
def simulate(variant_ids, out_dir, preset, duration_s, arch, checkpoint_every, overrides) -> None:
    """Simulate pours (ids or patterns such as 'cup-*-f60-*' or 'all') to SimulationRecords.

    Complete records are skipped; an interrupted one resumes from its last checkpoint.
    --set sim.KEY=VALUE sets any SimConfig value, e.g. --set sim.fps=15.
    """
    from pourgen.config import load_section
    from pourgen.variants import select_variants

    config = load_section(SimConfig, "sim", overrides, dict(preset=preset, duration_s=duration_s, arch=arch,
                                                            checkpoint_every=checkpoint_every))
    if config.from_dataset:
        raise UserError("sim.from takes simulations from a dataset: it belongs in a dataset config "
                        "(pourgen generate), not pourgen simulate")
    chosen = select_variants(variant_ids)
    simulate_variant = stage("pourgen.sim.pour", "simulate_variant")
    for variant in chosen:
        path = simulate_variant(variant.id, _dir(out_dir), config)
        click.echo(f"simulated {variant.id} -> {path}")


def _executor_options(f):
    """--executor, --address, --workers, --retries: how a plan's jobs run."""
    from pourgen.pipeline.executors import EXECUTORS

    for option in reversed([
        click.option("--executor", type=click.Choice(EXECUTORS), default="local", show_default=True,
                     help="local: worker processes here; ray: a Ray cluster; inline: this process."),
        click.option("--address", default=None, help="Ray cluster address (with --executor ray)."),
        click.option("--workers", type=int, default=None, help="Worker processes (default: the CPU cores)."),
        click.option("--retries", type=int, default=2, show_default=True, help="Retries of a failing job."),
    ]):
        f = option(f)
    return f


def _finish(summary) -> None:
    """Print the run's report; failed jobs end the command with the exit code of their
    kind (:data:`pourgen.errors.CLI_EXIT`): a full disk or bad input 2, a blow-up 3, else 1."""
    from pourgen.errors import DiskFull

    click.echo(summary.report())
    by_kind: dict[FailureKind, list] = {}
    for f in summary.failed:
        by_kind.setdefault(f.kind, []).append(f)
    if FailureKind.DISK_FULL in by_kind:
        raise DiskFull(f"disk full: {len(by_kind[FailureKind.DISK_FULL])} job(s) could not write; complete "
                       "records are kept, free space and rerun to finish")
    for kind, error in ((FailureKind.BAD_INPUT, UserError), (FailureKind.BLOW_UP, SimulationBlowUp)):
        if kind in by_kind:
            first = by_kind[kind][0]
            raise error(f"{len(by_kind[kind])} job(s) failed ({kind}), first {first.key}: {first.error}")
    if summary.failed:
        sys.exit(1)


@cli.command()
@click.argument("sim_dirs", nargs=-1, required=True, metavar="SIM...")
@click.option("-o", "--out", "out_dir", required=True, help="Dataset folder for the renders and their index.")
@click.option("-n", "n", type=int, default=_default(RenderConfig, "renders_per_sim"), show_default=True,
              help="Sequences to render per simulation.")
@click.option("--seed", type=int, default=_default(DatasetConfig, "seed"), show_default=True,
              help="Seed of the render variables (as a dataset config's seed).")
@click.option("--width", type=int, default=_default(RenderConfig, "width"), show_default=True)
@click.option("--height", type=int, default=_default(RenderConfig, "height"), show_default=True)
@click.option("--negative-share", type=float, default=_default(RenderConfig, "negative_share"), show_default=True,
              help="Share of the sequences rendered without liquid.")
@click.option("--viewpoints", type=click.Choice(_choices(RenderConfig, "viewpoints")),
              default=_default(RenderConfig, "viewpoints"), show_default=True,
              help="Draw the viewpoint from all 48 or the 6 the paper used.")
@click.option("--frame-stride", type=int, default=_default(RenderConfig, "frame_stride"), show_default=True,
              help="Render every n-th frame.")
@_executor_options
@set_option
def render(sim_dirs, out_dir, n, seed, width, height, negative_share, viewpoints, frame_stride, executor, address,
           workers, retries, overrides) -> None:
    """Render N sequences of each simulation into a dataset folder, indexed.

    The same render jobs (ids, negatives, seeds, files) as `pourgen generate` with these
    settings; resumable, and a rerun with more simulations extends the index.
    --set render.KEY=VALUE fixes or widens a render variable: render.ior=1.5,
    render.ior=[1.0,1.33], render.ior=1.0..1.6, render.viewpoint=3,
    render.background_video='clips/*.mp4'. The simulation records are only read.
    """
    from pourgen.config import load_section

    config = load_section(RenderConfig, "render", overrides, dict(
        width=width, height=height, renders_per_sim=n, negative_share=negative_share, viewpoints=viewpoints,
        frame_stride=frame_stride))
    if seed < 0:
        raise UserError(f"--seed {seed}: must be >= 0")
    render_dataset = stage("pourgen.pipeline.generate", "render_dataset")
    if executor != "ray":  # a Ray head node need not render
        _check_render_stage()
    _finish(render_dataset([_dir(d) for d in sim_dirs], _dir(out_dir), config, seed=seed, executor=executor,
                           address=address, workers=workers, retries=retries))


def _check_render_stage() -> None:
    """Bad GL setups fail here, once, before anything is written."""
    create_context = stage("pourgen.render.gl", "create_context")
    create_context().release()


@cli.command()
@click.argument("config", metavar="CONFIG")
@click.option("-o", "--out", "out_dir", required=True, help="Dataset folder.")
@_executor_options
@set_option
def generate(config, out_dir, executor, address, workers, retries, overrides) -> None:
    """Generate a whole dataset from a config under scenes/: plan, simulate, render, index.

    With [sim] from = "OTHER_DATASET" the simulations are that dataset's (only read;
    `variants` defaults to all of them) and only render jobs are planned.
    """
    from pourgen.config import load_config

    cfg = load_config(DatasetConfig, _dir(config), overrides)
    generate_dataset = stage("pourgen.pipeline.generate", "generate_dataset")
    _finish(generate_dataset(cfg, _dir(out_dir), executor=executor, address=address, workers=workers,
                             retries=retries))


@cli.group()
def dataset() -> None:
    """Inspect a generated dataset."""


@dataset.command("stats")
@click.argument("dataset_dir", metavar="DIR")
@click.option("--thumbnails", default=None, help="Thumbnail grid PNG (default DIR/thumbnails.png).")
def dataset_stats(dataset_dir, thumbnails) -> None:
    """Counts, liquid-pixel fractions and a thumbnail grid of a dataset."""
    stats = stage("pourgen.pipeline.stats", "dataset_stats")
    result = stats(_dir(dataset_dir), Path(thumbnails) if thumbnails else None)
    click.echo(json.dumps(result, indent=2))


@dataset.command("report")
@click.argument("dataset_dir", metavar="DIR")
@click.option("-o", "--out", "out_dir", default=None, help="Folder for the page and its images (default DIR/report).")
def dataset_report(dataset_dir, out_dir) -> None:
    """A static HTML page of a dataset: counts, config, a row per simulation and per
    sequence (thumbnails, preview clip), the render variables drawn. Prints its path."""
    write_report = stage("pourgen.pipeline.report", "write_report")
    click.echo(write_report(_dir(dataset_dir), _dir(out_dir) if out_dir else None))


@cli.command()
@click.option("--dataset", "dataset_dir", required=True, help="Dataset folder (with index.jsonl).")
@click.option("--model", type=click.Choice(["cnn", "mfcnn", "lstm"]), required=True)
@click.option("--task", type=click.Choice(["detection", "tracking"]), required=True)
@click.option("--config", "config_path", default="smoke", show_default=True,
              help="Training config: a TOML path or a shipped name (smoke, paper_detection, paper_tracking).")
@click.option("-o", "--out", "out_dir", required=True, help="Run folder: checkpoints, logs.")
@click.option("--resume", is_flag=True, help="Continue from the run folder's last checkpoint.")
@set_option
def train(dataset_dir, model, task, config_path, out_dir, resume, overrides) -> None:
    """Train a detection or tracking network (cnn, mfcnn, lstm) on a dataset."""
    run_training = stage("train.loop", "train")
    ckpt = run_training(config_path, _dir(dataset_dir), _dir(out_dir), model=model, task=task,
                        overrides=list(overrides), resume=resume)
    click.echo(f"checkpoint: {ckpt}")


@cli.command()
@click.argument("checkpoints", nargs=-1, required=True, metavar="CHECKPOINT...")
@click.option("--dataset", "dataset_dir", required=True, help="Dataset folder (with index.jsonl).")
@click.option("-o", "--out", "out_dir", required=True, help="Folder for PR curves, figures, metrics.json.")
@click.option("--slack", "slack_max", type=int, default=5, show_default=True, help="Largest slack in pixels.")
def evaluate(checkpoints, dataset_dir, out_dir, slack_max) -> None:
    """Precision-recall with 0..k pixels of slack, per network, with plots."""
    run_evaluation = stage("train.evaluate", "evaluate")
    metrics = run_evaluation([Path(c) for c in checkpoints], _dir(dataset_dir), _dir(out_dir), slack_max=slack_max)
    click.echo(json.dumps(metrics, indent=2))


@cli.command()
@click.argument("case", metavar="CASE")
@click.option("-o", "--out", "out_dir", required=True, help="Folder for CSV files and plots.")
@click.option("--size", type=click.Choice(["small", "full"]), default="small", show_default=True)
@click.option("--arch", type=click.Choice(["auto", "cpu", "cuda", "vulkan"]), default="auto", show_default=True)
def validate(case, out_dir, size, arch) -> None:
    """Run a physics validation scene (see `pourgen variants --validation`)."""
    from pourgen.variants import VALIDATION_CASES

    if case not in VALIDATION_CASES:
        raise UserError(f"unknown validation case {case!r}: one of {', '.join(VALIDATION_CASES)}")
    run_case = stage("pourgen.sim.validate", "run_case")
    figures = run_case(case, _dir(out_dir), size=size, arch=arch)
    click.echo(json.dumps(figures, indent=2))


@cli.command()
@click.argument("record", metavar="RECORD")
@click.option("-o", "--out", "out_file", required=True, help="Output video (.mp4) or contact sheet (.png).")
def preview(record, out_file) -> None:
    """A quick look at a record: a shaded video of a simulation's meshes; for a render, its
    rgb-beside-labels video (.mp4) or a contact sheet (.png)."""
    from pourgen.records import inside, read_meta

    record_dir, out = _dir(record), Path(out_file)
    meta = read_meta(record_dir)
    if out.suffix not in (".mp4", ".png"):
        raise UserError(f"preview output {out}: expected a .mp4 video or a .png contact sheet")
    if "render_id" in meta and out.suffix == ".png":
        written = stage("pourgen.render.contact_sheet", "contact_sheet")([record_dir], out)
    elif "render_id" in meta:
        import shutil

        clip = inside(record_dir, "preview.mp4", "record file")  # (not a symlink out of the record)
        out.parent.mkdir(parents=True, exist_ok=True)
        written = shutil.copyfile(clip, out)
    else:
        written = stage("pourgen.preview", "preview_simulation")(record_dir, out)
    click.echo(f"wrote {written}")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _report_bug(exc: Exception) -> None:
    """A defect of pourgen: its traceback to stderr (the log), then the one line that says
    it is a bug and what it was; exit code 1."""
    import traceback

    from pourgen.errors import CLI_EXIT

    cause = exc.__cause__ if isinstance(exc, InternalError) and exc.__cause__ else exc
    traceback.print_exception(cause)
    what = str(exc) if isinstance(exc, InternalError) else f"{type(exc).__name__}: {exc}".rstrip(": ")
    click.echo(f"pourgen: internal error (a bug in pourgen {__version__}, please report it): {_one_line(what)}",
               err=True)
    sys.exit(CLI_EXIT[FailureKind.ERROR])


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI. Bad input, a full disk and a blow-up are one line
    ``pourgen: error: ...`` with the exit code of their kind (:data:`pourgen.errors.CLI_EXIT`);
    any other exception is a defect of pourgen: it keeps its traceback, says it is a bug,
    and exits with 1."""
    from pourgen.errors import CLI_EXIT, disk_error, failure_kind

    try:
        cli.main(args=argv, prog_name="pourgen", standalone_mode=False)
    except (UserError, SimulationBlowUp) as exc:
        click.echo(f"pourgen: error: {_one_line(str(exc))}", err=True)
        sys.exit(CLI_EXIT[failure_kind(exc)])
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.UsageError as exc:  # a bad option or argument: one line, with where to look
        where = f" (see pourgen {exc.ctx.command_path.removeprefix('pourgen').strip()} --help)" if exc.ctx else ""
        click.echo(f"pourgen: error: {_one_line(exc.format_message())}{where}", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        click.echo(f"pourgen: error: {_one_line(exc.format_message())}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except KeyboardInterrupt:
        click.echo("interrupted: rerun the same command to resume", err=True)
        sys.exit(130)
    except Exception as exc:
        if failure_kind(exc) == FailureKind.DISK_FULL:  # an OSError below the writers: the user's to fix
            disk = disk_error(getattr(exc, "filename", None) or "a record", exc)
            click.echo(f"pourgen: error: {_one_line(str(disk))}", err=True)
            sys.exit(CLI_EXIT[FailureKind.DISK_FULL])
        _report_bug(exc)
    sys.exit(0)


if __name__ == "__main__":
    main()
