"""`pourgen dataset report` on the tiny dataset (a real pour, three sequences), opened in a
real headless browser (Debian's chromium): the page loads with no console message, every
simulation and sequence of the dataset is on it, its figures are the records' own, and a
screenshot shows it. chromium logs the page's console to stderr (``--enable-logging=stderr
--v=0``: lines with ``CONSOLE``) while it loads the page and prints the DOM (``--dump-dom``)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from tiny_dataset import generate

from pourgen.pipeline.report import write_report
from pourgen.records import RenderRecord, SimulationRecord

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def _browser() -> str:
    for name in BROWSERS:
        if found := shutil.which(name):
            return found
    pytest.skip("no headless browser (chromium): `make browser` installs Debian's where apt-get can")


def _chromium(page: Path, profile: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [_browser(), "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--hide-scrollbars",
           f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000",
           *args, page.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _console(result: subprocess.CompletedProcess) -> list[str]:
    return [line for line in result.stderr.splitlines() if ":CONSOLE" in line]


class _Ids(HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids: dict[str, dict] = {}

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids[attrs["id"]] = {"tag": tag, **attrs}


@pytest.fixture(scope="module")
def report(reference, tmp_path_factory) -> Path:
    """The report of the tiny dataset, written beside it (the dataset is only read)."""
    return write_report(reference, tmp_path_factory.mktemp("report") / "report")


def _check_in_browser(page: Path, dataset: Path, tmp_path: Path) -> tuple[dict, list[dict]]:
    """Open ``page`` (the report of ``dataset``) in chromium: it loads with no console
    message, every simulation and sequence of the index has its row, and a screenshot
    shows a page, not a blank. The page's elements by id, and the index's entries."""
    loaded = _chromium(page, tmp_path / "profile", "--dump-dom")
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    assert _console(loaded) == [], "the page logs nothing: every image and clip loads, no script error"
    dom = _Ids()
    dom.feed(loaded.stdout)
    entries = [json.loads(line) for line in (dataset / "index.jsonl").read_text().splitlines()]
    for entry in entries:
        assert dom.ids[f"render-{entry['render_id']}"]["tag"] == "tr"
        assert dom.ids[f"sim-{entry['sim_id']}"]["tag"] == "tr"

    shot = tmp_path / "report.png"
    taken = _chromium(page, tmp_path / "profile", "--window-size=1280,1800", f"--screenshot={shot}")
    assert taken.returncode == 0 and shot.is_file(), taken.stderr[-2000:]
    import imageio.v3 as iio

    image = iio.imread(shot)
    assert image.shape[:2] == (1800, 1280)
    assert np.asarray(image[..., :3], np.float64).std() > 10, "the screenshot shows a page, not a blank"
    return dom.ids, entries


def test_report_loads_in_a_browser_with_every_sequence(reference, report, tmp_path):
    ids, entries = _check_in_browser(report, reference, tmp_path)
    assert len(entries) == 3
    record = RenderRecord.open(reference / entries[0]["path"])
    for name in record.meta["variables"]:
        assert f"var-{name}" in ids, f"the distribution of {name}"


def test_demo_report_loads_in_a_browser_with_every_sequence(tmp_path):
    """What `make demo` ends with: `pourgen generate scenes/demo.toml`, then `pourgen dataset
    report`, opened in the browser. The demo's config as it is (its variant, 400 x 300, four
    sequences, one a negative, preview clips), its pour cut to the test preset's grid and
    0.6 s so the test runs in a minute; the report reads the same records either way."""
    _browser()  # skips before the dataset is made
    out = tmp_path / "demo"
    made = generate(ROOT / "scenes" / "demo.toml", out, "--set", "sim.preset=test", "--set", "sim.duration_s=0.6")
    assert made.returncode == 0, made.stdout + made.stderr
    reported = subprocess.run([sys.executable, "-m", "pourgen", "dataset", "report", str(out)], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
    assert reported.returncode == 0, reported.stderr
    page = Path(reported.stdout.strip().splitlines()[-1])
    assert page == out / "report" / "index.html", "the last line is the page to open"

    ids, entries = _check_in_browser(page, out, tmp_path)
    assert len(entries) == 4 and sum(entry["negative"] for entry in entries) == 1
    for entry in entries:
        assert (out / entry["path"] / "preview.mp4").is_file()


def test_report_figures_are_the_records_own(reference, report):
    page = report.read_text()
    sim = SimulationRecord.open(reference / "sims" / "cup-bowl-f60-slow")
    end = sim.volumes()[-1]
    v0 = sim.meta["initial_volume_m3"]
    row = page[page.index('<tr id="sim-cup-bowl-f60-slow">'):]
    row = row[:row.index("</tr>")]
    for key in ("target_m3", "spilled_m3", "flight_m3", "pourer_m3"):
        assert f"{end[key] * 1e6:.1f} mL ({100 * end[key] / v0:.0f}%)" in row
    assert f"{sim.meta['mass_drift']:+.1e} / {sim.meta['max_abs_mass_drift']:.1e}" in row
    assert f"{sim.meta['wall_time_s']:.1f} s" in row
    assert f"{sim.meta['coherence']['frames_judged']}, " in row
    assert ">cup-bowl-f60-slow<" in row and ">test<" in row, "the variant and the preset"
    for strip in report.parent.glob("strips/*.png"):
        assert strip.stat().st_size > 0
    assert len(list(report.parent.glob("strips/*.png"))) == 3


def test_a_missing_image_is_a_console_error(report, tmp_path):
    """The browser check sees a broken page: the same report with one strip gone."""
    broken = tmp_path / "broken"
    shutil.copytree(report.parent, broken)
    next(broken.glob("strips/*.png")).unlink()
    page = broken / "index.html"
    page.write_text(page.read_text().replace('src="../', f'src="{report.parent.as_uri()}/../'))
    loaded = _chromium(page, tmp_path / "profile", "--dump-dom")
    assert [line for line in _console(loaded) if "pourgen report: cannot load strips/" in line]


def test_report_of_no_dataset_is_one_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "pourgen", "dataset", "report", str(tmp_path / "none")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.strip().splitlines() == [
        f"pourgen: error: no dataset at {tmp_path / 'none'}: dataset.json is missing"]
