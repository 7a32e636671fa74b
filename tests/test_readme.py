"""The README tells the truth about the command line: it stays short, every `pourgen ...`
example parses with the real CLI (options, choices, types), every `--set` example is a
key the command's loader accepts, and every TOML example loads as a dataset config."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import click
import pytest

from pourgen.cli import cli
from pourgen.config import DatasetConfig, RenderConfig, SimConfig, load_config, load_section

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
MAX_LINES = 250
# Placeholders in the README's synopses, and a value each parses as.
PLACEHOLDERS = {"N": "4", "S": "3", "VARIANT...": "cup-bowl-f60-slow", "CASE": "laplace"}


def examples(text: str) -> list[str]:
    """Each `pourgen ...` command in a code span or a code block line (a block line's
    description, after two spaces, and its comment left off). A bare command name
    (`pourgen generate`, naming it) is no example."""
    found = [span for span in re.findall(r"`([^`\n]+)`", text) if span.startswith("pourgen ")]
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, re.S):
        found += [re.split(r"\s{2,}|#", line)[0].strip() for line in block.splitlines()
                  if line.startswith("pourgen ")]
    names = set(command_names(cli, "pourgen")) - {"pourgen variants"}  # `pourgen variants` runs as it is
    return sorted({c for c in found if c not in names})


def command_names(group: click.Group, prefix: str) -> list[str]:
    """``pourgen generate``, ``pourgen dataset stats``, ...: every command's name."""
    out = []
    for name, command in group.commands.items():
        out.append(f"{prefix} {name}")
        if isinstance(command, click.Group):
            out += command_names(command, f"{prefix} {name}")
    return out


def parse(args: list[str]) -> click.Context:
    """The context of the (sub)command ``args`` name, every parameter parsed and converted:
    what running it would check before doing anything."""
    ctx = cli.make_context("pourgen", list(args))
    command: click.Command = cli
    while isinstance(command, click.Group):
        name, command, rest = command.resolve_command(ctx, [*ctx._protected_args, *ctx.args])
        ctx = command.make_context(name, rest, parent=ctx)
    return ctx


def test_the_readme_is_short():
    assert len(README.splitlines()) <= MAX_LINES


def test_examples_are_found():
    commands = examples(README)
    assert {"pourgen generate mine.toml -o mine", "pourgen dataset report DIR"} <= set(commands)
    assert len(commands) >= 12


@pytest.mark.parametrize("command", examples(README))
def test_every_example_parses(command):
    words = [PLACEHOLDERS.get(w, w) for w in shlex.split(command.replace("[", "").replace("]", ""))]
    ctx = parse(words[1:])
    sets = ctx.params.get("overrides") or ()
    if sets and ctx.info_name == "simulate":
        load_section(SimConfig, "sim", sets)
    if sets and ctx.info_name == "render":
        load_section(RenderConfig, "render", sets)
    if ctx.info_name == "validate":  # checked by the command itself, not by click
        from pourgen.variants import VALIDATION_CASES

        assert ctx.params["case"] in VALIDATION_CASES


def test_set_examples_are_keys_of_their_commands():
    """The prose's `--set KEY=VALUE` examples, each through the loader its command uses."""
    sets = re.findall(r"`--set ([^`]+)`", README)
    by_section = {s.split("=")[0].split(".")[0]: s for s in sets}
    assert {"sim", "render", "optim"} <= set(by_section), sets
    assert load_section(SimConfig, "sim", [by_section["sim"]]).fps == 15
    assert load_section(RenderConfig, "render", [by_section["render"]]).ior == 1.45
    dataset = [s for span in sets for s in span.split(" --set ") if s.startswith(("seed=", "sim.preset="))]
    cfg = load_config(DatasetConfig, ROOT / "scenes" / "demo.toml", dataset)
    assert (cfg.seed, cfg.sim.preset) == (3, "test")
    from train.config import load_train_config

    assert load_train_config("smoke", "detection", [by_section["optim"]]).optim.full_steps == 100


def test_toml_examples_load(tmp_path):
    blocks = re.findall(r"```toml\n(.*?)```", README, re.S)
    assert len(blocks) == 2
    (tmp_path / "paper-v1").mkdir()  # what the re-rendering example takes its simulations from
    configs = tmp_path / "configs"
    (configs / "clips").mkdir(parents=True)
    (configs / "clips" / "a.mp4").write_bytes(b"")  # its background videos
    loaded = []
    for k, block in enumerate(blocks):
        path = configs / f"example{k}.toml"
        path.write_text(block)
        loaded.append(load_config(DatasetConfig, path))
    assert loaded[0].render.liquid == ("water", "apple_juice", "milk")
    assert Path(loaded[1].sim.from_dataset) == tmp_path / "paper-v1"
