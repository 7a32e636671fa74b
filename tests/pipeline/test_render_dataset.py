"""`pourgen render`'s library call on synthetic SimulationRecords, in this process: a
second call with more simulations extends the index; the simulations are only read."""

from __future__ import annotations

import json

import pytest

from pourgen.config import RenderConfig
from pourgen.errors import UserError
from pourgen.pipeline.generate import render_dataset
from pourgen.render.synthetic import write_synthetic_simulation


def _digest(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_render_extends_the_index_and_only_reads_the_simulations(tmp_path):
    sims = [write_synthetic_simulation(tmp_path / "sims" / name, frames=3, sim_id=name) for name in ("syn-a", "syn-b")]
    before = _digest(tmp_path / "sims")
    config = RenderConfig(width=48, height=32, renders_per_sim=2, negative_share=0.5, ior=(1.0, 1.5))
    out = tmp_path / "renders"
    first = render_dataset(sims[:1], out, config, seed=3, executor="inline", progress=False)
    assert not first.failed and first.sequences == 2
    second = render_dataset(sims, out, config, seed=3, executor="inline", progress=False)
    assert not second.failed and second.skipped == 2, "the first simulation's sequences are kept"
    entries = [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines()]
    assert [e["sim_id"] for e in entries] == ["syn-a", "syn-a", "syn-b", "syn-b"]
    assert [e["negative"] for e in entries].count(True) == 2 and len({e["render_id"] for e in entries}) == 4
    assert all(e["render_id"].startswith(f"{e['sim_id']}-r000") for e in entries)
    info = json.loads((out / "dataset.json").read_text())
    assert info["sims"] == sorted(str(s.resolve()) for s in sims) and info["complete"]
    for e in entries:
        meta = json.loads((out / e["path"] / "meta.json").read_text())
        assert meta["variables"]["ior"] in (1.0, 1.5) and meta["variable_specs"] == {"ior": {"choices": [1.0, 1.5]}}
    assert _digest(tmp_path / "sims") == before
    with pytest.raises(UserError, match="another config"):
        render_dataset(sims, out, RenderConfig(width=48, height=32, renders_per_sim=2), seed=3, executor="inline")
    with pytest.raises(UserError, match="two simulations named 'syn-a'"):
        render_dataset([sims[0], sims[0]], tmp_path / "twice", config, executor="inline")


@pytest.mark.slow
def test_full_disk_under_render_is_one_line_and_keeps_complete_records(tmp_path):
    """`pourgen render` into a real 96 KiB tmpfs: the PNG writes of a worker find no space;
    the run ends with one line and exit code 2, not retried; complete records stay readable."""
    import subprocess
    import sys

    from pourgen.records import RenderRecord, is_complete

    sim = write_synthetic_simulation(tmp_path / "sims" / "syn-a", frames=6, sim_id="syn-a")
    before = _digest(tmp_path / "sims")
    mount = tmp_path / "small"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mount)]).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        result = subprocess.run([sys.executable, "-m", "pourgen", "render", str(sim), "-o", str(mount / "ds"),
                                 "-n", "2", "--width", "96", "--height", "72", "--workers", "1"],
                                capture_output=True, text=True, timeout=600)
        assert result.returncode == 2, result.stdout + result.stderr
        lines = result.stderr.strip().splitlines()
        assert lines[-1].startswith("pourgen: error: disk full: ") and "Traceback" not in result.stderr, lines
        ran = [line for line in result.stdout.splitlines() if line.startswith("FAILED")]
        assert ran and all("after 1 attempt(s)" in line for line in ran), ran
        for record in (mount / "ds" / "renders").iterdir():
            if is_complete(record):
                RenderRecord.open(record)
    finally:
        subprocess.run(["umount", "-l", str(mount)])
    assert _digest(tmp_path / "sims") == before
