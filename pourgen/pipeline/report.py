"""`pourgen dataset report`: one static HTML page about a dataset, to open in a browser.

``DIR/report/index.html`` plus its images in ``DIR/report/strips/`` (a thumbnail strip
per sequence); the preview clips are linked where they lie (``DIR/renders/*/preview.mp4``)
and the distributions are inline SVG, so the page needs no network and no server (its
only script: an image or clip that fails to load says so in the browser's console). It
shows:

- the dataset's counts (planned and complete) and the config it was made with;
- a row per simulation: variant, preset, the liquid at the last frame in the target,
  spilled, in flight and left in the pourer (millilitres and share of the initial volume,
  from ``volumes.csv``), the mass drift, the coherence of the falling liquid and the wall
  time (from ``meta.json``);
- a row per sequence: its simulation, whether it is a negative, the main variables, a
  strip of evenly spaced rgb frames and the preview clip;
- the distribution of every render variable the sequences drew (``meta.json``
  ``variables``), a bar per value, or a histogram where the values are many.

Everything is read from the records; the page is rewritten whole on every call and its
bytes depend only on the dataset.
"""

from __future__ import annotations

import html
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np

from pourgen.errors import UserError, disk_error
from pourgen.pipeline.stats import write_thumbnail_grid
from pourgen.records import (
    DATASET_NAME,
    DatasetIndex,
    RenderRecord,
    SimulationRecord,
    atomic_write_text,
    inside,
    is_complete,
    read_json,
    simulation_roots,
)
from pourgen.records.media import read_png

REPORT_DIR = "report"
STRIP_FRAMES = 6  # rgb frames per thumbnail strip, evenly spaced over the sequence
STRIP_WIDTH_PX = 100  # width of one frame in a strip
HISTOGRAM_BINS = 10
MAX_BARS = 12  # a variable with more distinct values is shown as a histogram (numbers) or its top values
PRELOAD_MAX = 200  # up to this many sequences the page preloads each clip's first frame
# A file that does not load says so in the browser's console (where a test looks).
ON_ERROR = "console.error('pourgen report: cannot load ' + this.getAttribute('src'))"
ROW_VARIABLES = ("viewpoint", "environment", "table", "ior", "reflectivity", "exposure_ev")

STYLE = """
body { font: 14px/1.4 sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; }
table { border-collapse: collapse; } td, th { border: 1px solid #ccc; padding: 3px 6px; vertical-align: top; }
th { background: #f2f2f2; text-align: left; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre { background: #f7f7f7; padding: 0.6em; max-height: 24em; overflow: auto; }
.dists { display: flex; flex-wrap: wrap; gap: 1em; } .dist { border: 1px solid #ddd; padding: 0.4em; }
.dist h3 { font-size: 1em; margin: 0 0 0.3em; } video { display: block; max-width: 360px; }
td.vars { font-size: 0.85em; min-width: 9em; }
"""


def write_report(dataset_dir: Path, out_dir: Path | None = None) -> Path:
    """Write the report of the dataset at ``dataset_dir`` into ``out_dir`` (default
    ``DIR/report``); returns the path of its ``index.html``."""
    dataset_dir = Path(dataset_dir)
    if not (dataset_dir / DATASET_NAME).is_file():
        raise UserError(f"no dataset at {dataset_dir}: {DATASET_NAME} is missing")
    out_dir = Path(out_dir) if out_dir else dataset_dir / REPORT_DIR
    info = read_json(dataset_dir / DATASET_NAME)
    renders = [(entry, RenderRecord.open(dataset_dir / entry["path"])) for entry in DatasetIndex(dataset_dir)]
    sims = _simulations(dataset_dir, [record for _, record in renders], simulation_roots(dataset_dir))
    try:
        (out_dir / "strips").mkdir(parents=True, exist_ok=True)
        strips = {record.render_id: _strip(record, out_dir) for _, record in renders}
    except OSError as exc:
        raise disk_error(out_dir, exc) from None
    page = _page(dataset_dir, out_dir, info, sims, renders, strips)
    path = out_dir / "index.html"
    try:
        atomic_write_text(path, page)
    except OSError as exc:
        raise disk_error(path, exc) from None
    return path


def _simulations(dataset_dir: Path, renders: list[RenderRecord], roots: list[Path]) -> list[SimulationRecord]:
    """The complete simulations of the dataset: its own ``sims/`` and those its sequences
    were rendered from (a re-render dataset's live in another folder: one of ``roots``), by id."""
    own = [inside(dataset_dir, p.relative_to(dataset_dir), "simulation folder")
           for p in (dataset_dir / "sims").glob("*")]
    folders = {p.resolve() for p in own if is_complete(p)}
    for record in renders:
        if record.meta.get("sim_path") and is_complete(sim := record.sim_dir(roots)):
            folders.add(sim.resolve())
    sims = {}
    for folder in sorted(folders):
        sim = SimulationRecord.open(folder)
        sims.setdefault(sim.sim_id, sim)
    return [sims[k] for k in sorted(sims)]


def _strip(record: RenderRecord, out_dir: Path) -> str:
    """A strip of ``STRIP_FRAMES`` evenly spaced rgb frames; its path relative to ``out_dir``."""
    frames = np.linspace(0, record.frames - 1, min(STRIP_FRAMES, record.frames)).round().astype(int)
    images = [read_png(record.frame_path("rgb", int(k)))[..., :3] for k in frames]
    rel = f"strips/{record.render_id}.png"
    write_thumbnail_grid(out_dir / rel, images, columns=len(images), width=STRIP_WIDTH_PX)
    return rel


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _page(dataset_dir: Path, out_dir: Path, info: dict, sims: list[SimulationRecord],
          renders: list[tuple[dict, RenderRecord]], strips: dict[str, str]) -> str:
    config = info.get("config", {})
    name = config.get("name", dataset_dir.name)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>pourgen dataset {_e(name)}</title>",
        '<link rel="icon" href="data:,">',  # no favicon request (offline, no console error)
        f"<style>{STYLE}</style></head><body>",
        f"<h1>Dataset <code>{_e(name)}</code></h1>",
        _counts(info, sims, renders),
        "<h2>Simulations</h2>", _sim_table(sims),
        "<h2>Sequences</h2>", _render_table(out_dir, renders, strips),
        "<h2>Render variables drawn</h2>", _distributions([record.meta for _, record in renders], config),
        "<h2>Config</h2>", f"<pre>{_e(json.dumps(config, indent=2, sort_keys=True))}</pre>",
        "</body></html>", "",
    ]
    return "\n".join(parts)


def _counts(info: dict, sims: list[SimulationRecord], renders: list[tuple[dict, RenderRecord]]) -> str:
    planned = info.get("planned", {})
    negatives = sum(1 for entry, _ in renders if entry.get("negative"))
    frames = sum(int(entry["frames"]) for entry, _ in renders)
    rows = [
        ("complete", "yes" if info.get("complete") else "no (rerun the same command to finish it)"),
        ("simulations", f"{len(sims)} (planned {planned.get('simulations', '–')})"),
        ("sequences", f"{len(renders)} (planned {planned.get('sequences', '–')}), {negatives} negatives"),
        ("frames", frames),
        ("simulations from", info.get("sims_from") or "this folder"),
        ("pourgen", info.get("versions", {}).get("pourgen", "–")),
    ]
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return f'<table id="counts">{body}</table>'


def _volume(end: dict[str, float], key: str, v0_m3: float) -> str:
    """A volume at the last frame in mL, with its share of the initial volume."""
    if key not in end:
        return "–"
    share = f" ({100 * end[key] / v0_m3:.0f}%)" if v0_m3 else ""
    return f"{end[key] * 1e6:.1f} mL{share}"


def _sim_cells(sim: SimulationRecord) -> list[str]:
    meta = sim.meta
    variant = meta.get("variant", {})
    v0 = meta.get("initial_volume_m3") or 0.0
    rows = sim.volumes()
    end = rows[-1] if rows else {}
    drift, drift_max = meta.get("mass_drift"), meta.get("max_abs_mass_drift")
    drift_text = "–" if drift is None else f"{drift:+.1e} / {drift_max or 0:.1e}"  # shares of the initial mass
    coh = meta.get("coherence") or {}
    coherence = (f"{coh.get('frames_judged', '–')}, {_fmt(coh.get('median_pieces'))} / "
                 f"{_fmt(coh.get('max_pieces'))}, {_fmt(coh.get('median_largest_share'))}") if coh else "–"
    variant_text = variant.get("id") or f"{variant.get('pourer', '?')} → {variant.get('target', '?')}"
    wall = meta.get("wall_time_s")
    return [f"<code>{_e(sim.sim_id)}</code>", _e(variant_text), _e(meta.get("preset", "–")),
            *(_volume(end, key, v0) for key in ("target_m3", "spilled_m3", "flight_m3", "pourer_m3")),
            _e(drift_text), _e(coherence), "–" if wall is None else f"{wall:.1f} s"]


def _sim_table(sims: list[SimulationRecord]) -> str:
    head = ("simulation", "variant", "preset", "target", "spilled", "in flight", "pourer", "mass drift (end / max)",
            "coherence: frames judged, median / max pieces, median largest share", "wall time")
    out = ['<table id="simulations"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for sim in sims:
        cells = _sim_cells(sim)
        out.append(f'<tr id="sim-{_e(sim.sim_id)}">' + "".join(
            f'<td class="num">{c}</td>' if i >= 3 else f"<td>{c}</td>" for i, c in enumerate(cells)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _render_table(out_dir: Path, renders: list[tuple[dict, RenderRecord]], strips: dict[str, str]) -> str:
    head = ("sequence", "simulation", "negative", "variables", "frames", "frames, evenly spaced", "preview")
    out = ['<table id="sequences"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    preload = "metadata" if len(renders) <= PRELOAD_MAX else "none"  # a browser opens every clip it preloads
    for entry, record in renders:
        meta = record.meta
        variables = meta.get("variables", {})
        shown = "<br>".join(f"{_e(k)} {_e(_fmt(variables[k]))}" for k in ROW_VARIABLES if k in variables)
        rid = record.render_id
        preview = record.path / "preview.mp4"
        clip = "–"
        if preview.is_file():
            src = Path(os.path.relpath(preview, out_dir)).as_posix()
            clip = (f'<video src="{_e(src)}" controls muted loop preload="{preload}" '
                    f'onerror="{ON_ERROR}"></video>')
        strip = f'<img src="{_e(strips[rid])}" alt="frames of {_e(rid)}" onerror="{ON_ERROR}">'
        out.append(f'<tr id="render-{_e(rid)}" class="sequence"><td><code>{_e(rid)}</code></td>'
                   f'<td><a href="#sim-{_e(entry["sim_id"])}">{_e(entry["sim_id"])}</a></td>'
                   f'<td>{"yes" if entry.get("negative") else "no"}</td><td class="vars">{shown}</td>'
                   f'<td class="num">{_e(entry["frames"])}</td><td>{strip}</td><td>{clip}</td></tr>')
    out.append("</table>")
    return "\n".join(out)


def _distributions(metas: list[dict], config: dict) -> str:
    """A chart per render variable: what the config asked for, and what was drawn."""
    values: dict[str, list] = {}
    for meta in metas:
        for key, value in meta.get("variables", {}).items():
            values.setdefault(key, []).append(value)
    asked = config.get("render", {})
    out = ['<div class="dists" id="distributions">']
    for key in sorted(values):
        spec = asked.get(key)
        said = "default space" if spec is None else f"config: {json.dumps(spec)}"
        out.append(f'<div class="dist" id="var-{_e(key)}"><h3>{_e(key)}</h3><small>{_e(said)}</small>'
                   f"{_chart(values[key])}</div>")
    out.append("</div>")
    return "\n".join(out)


def _chart(values: list) -> str:
    """Inline SVG bars: a bar per distinct value, or a histogram of many numbers."""
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    distinct = sorted(set(map(json.dumps, values)))
    if numbers and len(distinct) > MAX_BARS:
        counts, edges = np.histogram(np.asarray(values, dtype=np.float64), bins=HISTOGRAM_BINS)
        bars = [(f"{edges[i]:.3g}–{edges[i + 1]:.3g}", int(c)) for i, c in enumerate(counts)]
    else:
        counted = Counter(json.dumps(v) for v in values)
        keys = sorted(counted, key=lambda k: (json.loads(k) if numbers else k))
        if len(keys) > MAX_BARS:
            keys = sorted(counted, key=lambda k: (-counted[k], k))[:MAX_BARS]
        bars = [(_label(json.loads(k)), counted[k]) for k in keys]
    top = max(c for _, c in bars) or 1
    row_h, label_w, bar_w = 16, 150, 160
    height = row_h * len(bars) + 4
    rows = []
    for i, (label, count) in enumerate(bars):
        y = 2 + i * row_h
        w = round(bar_w * count / top)
        rows.append(f'<text x="{label_w - 4}" y="{y + 12}" text-anchor="end">{_e(label)}</text>'
                    f'<rect x="{label_w}" y="{y + 2}" width="{w}" height="{row_h - 4}" fill="#4a7ab5"/>'
                    f'<text x="{label_w + w + 4}" y="{y + 12}">{count}</text>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{label_w + bar_w + 40}" height="{height}" '
            f'font-size="11" font-family="sans-serif">{"".join(rows)}</svg>')


def _label(value) -> str:
    text = _fmt(value) if not isinstance(value, str) else value
    if isinstance(value, str) and ("/" in value or os.sep in value):
        text = Path(value).name  # a user's file: its name is enough
    return text if len(text) <= 24 else text[:23] + "…"
