"""Open a written report in headless Chromium: what the browser rendered, and a screenshot.

Used by the report tests and by ``docs/make_report_screenshot.py``. The report itself has no
scripts; :func:`rendered` opens a copy with one inline script appended that, after the page's
load event (which waits for every image), writes what the browser laid out (natural image sizes, table
shapes, resources fetched) as JSON into the DOM, which ``--dump-dom`` prints.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--hide-scrollbars",
                  "--mute-audio")

_CHECK_SCRIPT = """<script>
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const box = e => e.getBoundingClientRect();
  const out = {
    title: document.title,
    sections: Array.from(document.querySelectorAll("section > h2")).map(h => h.textContent),
    images: imgs.map(i => ({name: i.dataset.name || "", complete: i.complete,
      natural_w: i.naturalWidth, natural_h: i.naturalHeight, shown_w: box(i).width,
      shown_h: box(i).height, png_data_uri: i.src.startsWith("data:image/png;base64,")})),
    tables: Array.from(document.querySelectorAll("table")).map(t => ({
      caption: t.caption ? t.caption.textContent : "",
      section: t.closest("section") ? t.closest("section").id : "",
      headers: Array.from(t.tHead ? t.tHead.rows[0].cells : []).map(c => c.textContent),
      body_rows: t.tBodies.length ? t.tBodies[0].rows.length : 0,
      first_row: t.tBodies.length && t.tBodies[0].rows.length ?
        Array.from(t.tBodies[0].rows[0].cells).map(c => c.textContent) : [],
      shown_h: box(t).height, shown_w: box(t).width})),
    captions: Array.from(document.querySelectorAll("figure")).map(f => ({
      section: f.closest("section") ? f.closest("section").id : "",
      text: f.querySelector("figcaption") ? f.querySelector("figcaption").textContent : ""})),
    links: Array.from(document.querySelectorAll("a[href]")).map(a => ({
      section: a.closest("section") ? a.closest("section").id : "",
      href: a.getAttribute("href"), text: a.textContent})),
    resources: performance.getEntriesByType("resource").map(e => e.name),
    page_h: document.documentElement.scrollHeight,
  };
  const pre = document.createElement("pre");
  pre.id = "skycast-browser-check";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def artifact_path(tmp_path: Path, name: str) -> Path:
    """Where a test keeps a screenshot: ``$SKYCAST_TEST_ARTIFACTS/<name>`` when that is set (it
    outlives pytest's rotating temporary folders), else ``tmp_path/<name>``."""
    folder = os.environ.get("SKYCAST_TEST_ARTIFACTS")
    return (Path(folder) if folder else Path(tmp_path)) / name


def chromium() -> str | None:
    """Path of the Chromium executable (``$SKYCAST_CHROMIUM``, else ``chromium`` on PATH)."""
    env = os.environ.get("SKYCAST_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _run(args: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    exe = chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="skycast-chromium-") as profile:
        return subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, text=True, timeout=timeout_s)


def rendered(html_path: str | os.PathLike, *, timeout_s: float = 120.0,
             width_px: int = 1280) -> dict:
    """What Chromium rendered of the page at ``html_path`` (see the module docstring)."""
    src = Path(html_path)
    page = src.read_text(encoding="utf-8")
    if "</body>" not in page:
        raise ValueError(f"{src}: no </body> in the page")
    with tempfile.TemporaryDirectory(prefix="skycast-report-check-") as tmp:
        probe = Path(tmp) / src.name
        probe.write_text(page.replace("</body>", _CHECK_SCRIPT + "</body>", 1),
                         encoding="utf-8")
        proc = _run(["--dump-dom", "--virtual-time-budget=20000",
                     f"--window-size={width_px},1000", probe.as_uri()], timeout_s)
    m = re.search(r'<pre id="skycast-browser-check">(.*?)</pre>', proc.stdout, re.S)
    if m is None:
        raise RuntimeError(f"chromium printed no check result (exit {proc.returncode}): "
                           f"{proc.stderr[-2000:]}")
    import html as _html

    return json.loads(_html.unescape(m.group(1)))


def screenshot(html_path: str | os.PathLike, png_path: str | os.PathLike, *,
               width_px: int = 1280, height_px: int = 2400,
               timeout_s: float = 120.0) -> Path:
    """A PNG screenshot of the page's top ``height_px`` pixels at ``width_px`` wide."""
    png = Path(png_path)
    png.parent.mkdir(parents=True, exist_ok=True)
    proc = _run([f"--screenshot={png}", f"--window-size={width_px},{height_px}",
                 "--virtual-time-budget=20000", Path(html_path).resolve().as_uri()], timeout_s)
    if not png.is_file() or png.stat().st_size == 0:
        raise RuntimeError(f"chromium wrote no screenshot (exit {proc.returncode}): "
                           f"{proc.stderr[-2000:]}")
    return png
