"""The reports as a person sees them: rendered in headless Chromium, every image loads and every link resolves.

A run of two scenarios (one passing, one failing a check) writes its reports; Chromium
loads each ``report.html`` and the ``index.html``, and a script in the page reports each
image's decoded size: zero means the browser could not load it. Every link of the pages
must name a file that exists. A screenshot of each page is kept in
``build/test-artefacts/`` for a person to look at.
"""

from __future__ import annotations

import html.parser
import json
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from scenario_texts import scenario_text

from smartbrake.scenarios.cli import run_main
from smartbrake.scenarios.plots import PLOTS
from smartbrake.scenarios.report import write_links_page

ROOT = Path(__file__).resolve().parents[1]
ARTEFACTS = ROOT / "build" / "test-artefacts"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
PROBE = """<script>window.addEventListener("load", () => {
  const images = [...document.images].map(i => [i.getAttribute("src"), i.naturalWidth, i.naturalHeight]);
  const out = document.createElement("pre"); out.id = "probe"; out.textContent = JSON.stringify(images);
  document.body.appendChild(out);
});</script>"""

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make system-deps)")


class _Links(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is not None and ((tag == "a" and name == "href") or (tag == "img" and name == "src")):
                self.links.append(value)


def _render(page: Path, screenshot: Path) -> list[tuple[str, int, int]]:
    """Load ``page`` in headless Chromium; return (src, width, height) of every image as the browser decoded it."""
    probe = page.with_name(f".probe-{page.name}")
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"), encoding="utf-8")
    common = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
              "--allow-file-access-from-files", "--virtual-time-budget=10000"]
    dom = subprocess.run([*common, "--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=600)  # bounds a hang only
    probe.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom.stdout, re.S)
    assert found, f"Chromium did not run the page's script: {dom.stderr[-2000:]}"
    screenshot.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([*common, "--window-size=1100,2600", f"--screenshot={screenshot}", page.as_uri()],
                   capture_output=True, timeout=600, check=True)
    assert screenshot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return [tuple(x) for x in json.loads(html.unescape(found[1]))]


def _dangling(page: Path) -> list[str]:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    assert parser.links, page
    missing = []
    for link in parser.links:
        url = urlparse(link)
        if url.scheme in ("http", "https", "mailto"):
            missing.append(f"{link} (a page of a run must not link outside)")
        elif not (page.parent / unquote(url.path)).exists():
            missing.append(link)
    return missing


@pytest.fixture(scope="module")
def reports(fmu_build, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("browser")
    fmus = folder / "fmu"
    fmus.mkdir()
    for name in ("HydraulicBrake", "BrakeController"):
        shutil.copy(fmu_build(name), fmus / f"{name}.fmu")
    (folder / "pass.toml").write_text(scenario_text("passes", limit=0.8))
    (folder / "fail.toml").write_text(scenario_text("fails", limit=0.5))
    code = run_main([str(folder / "pass.toml"), str(folder / "fail.toml"), "-o", str(folder / "out"),
                     "--fmu-dir", str(fmus), "--junit", str(folder / "out" / "junit.xml")])
    assert code == 1  # one check fails, by design
    return folder / "out"


@pytest.mark.parametrize("page", ["passes/report.html", "fails/report.html", "index.html"])
def test_every_image_loads_and_every_link_resolves(reports: Path, page: str) -> None:
    path = reports / page
    images = _render(path, ARTEFACTS / f"report-{page.replace('/', '-')}.png")
    assert _dangling(path) == []
    if page.endswith("report.html"):
        assert sorted(src for src, _, _ in images) == sorted(PLOTS)
    assert all(width > 100 and height > 100 for _, width, height in images), images


def test_a_failed_check_reads_with_engineering_prefixes(reports: Path) -> None:
    text = re.sub(r"<[^>]+>", " ", (reports / "fails" / "report.html").read_text(encoding="utf-8"))
    assert "≤ 500 kPa" in text and "700 kPa" in text.replace("699.9", "700").replace("700.1", "700")
    assert "MPa" not in text.split("Checks", 1)[1].split("Plots", 1)[0].replace("0.5 MPa", "")


def test_the_showcase_index_shows_its_plots_and_names_what_is_missing(reports: Path, tmp_path: Path) -> None:
    plot = reports / "passes" / PLOTS[0]
    page = write_links_page(tmp_path / "index.html", "showcase", "test", [
        ("scenario runs", reports / "index.html", "every scenario"),
        ("valve steps", plot, "a plot"),
        ("HIL run", tmp_path / "hil" / "hil.png", "not written"),
    ])
    images = _render(page, ARTEFACTS / "showcase-index.png")
    assert _dangling(page) == []
    assert len(images) == 1 and images[0][1] > 100
    assert "HIL run: <i>missing</i>" in page.read_text(encoding="utf-8")
