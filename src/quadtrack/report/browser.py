"""Open a report in headless Chromium: console errors, rendered plots, the replay playing, and
screenshots (used by the test suite and by ``docs``' screenshot script).

Needs the ``playwright`` package and a Chromium (the system's: ``apt-get install chromium``, found
on ``PATH`` or at ``$QUADTRACK_CHROMIUM``); no browser download.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["BrowserCheck", "check_report", "chromium_path"]


_SEEK = """t => { const gd = document.getElementById('fig-replay');
  const names = gd._transitionData._frames.map(f => f.name);
  let best = names[0];
  for (const n of names) if (Math.abs(n - t) < Math.abs(best - t)) best = n;
  return Plotly.animate(gd, [best], {mode: 'immediate', frame: {duration: 0, redraw: true},
                                     transition: {duration: 0}}); }"""


def chromium_path() -> str | None:
    """The system Chromium, or ``None``."""
    env = os.environ.get("QUADTRACK_CHROMIUM")
    if env:
        return env
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


@dataclass
class BrowserCheck:
    """What the browser saw."""

    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    rendered: list[str] = field(default_factory=list)
    svg_plots: int = 0
    first_s: float = float("nan")  # until the first figure is drawn
    load_s: float = float("nan")  # until every figure is drawn
    replay_t: list[float] = field(default_factory=list)
    network: list[str] = field(default_factory=list)  # requests other than file://, refused
    screenshots: dict[str, Path] = field(default_factory=dict)
    probe: object = None  # what ``probe`` evaluated to, once every figure was drawn


def check_report(path: str | Path, shots: str | Path | None = None, *, play_s: float = 2.0,
                 width: int = 1360, height: int = 900, timeout_s: float = 60.0,
                 seek_s: float | None = None, probe: str | None = None) -> BrowserCheck:
    """Load ``path`` (a report.html) in headless Chromium, wait for every figure, press the
    replay's first play button (if any) and sample its time; screenshots into ``shots``
    (the replay's after seeking to the frame nearest ``seek_s``, when given). ``probe``: a
    JavaScript expression evaluated once every figure is drawn (a test's
    ``typeof window.pwned``)."""
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    if exe is None:
        raise RuntimeError("no Chromium found (apt-get install chromium, or set "
                           "QUADTRACK_CHROMIUM)")
    out = BrowserCheck()
    path = Path(path).resolve()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox",
                                                               "--use-gl=swiftshader",
                                                               "--enable-webgl",
                                                               "--ignore-gpu-blocklist"])
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.on("console", lambda m: out.console_errors.append(m.text)
                    if m.type == "error" else None)
            page.on("pageerror", lambda e: out.page_errors.append(str(e)))

            def refuse(route) -> None:
                url = route.request.url
                if url.startswith(("file:", "data:", "blob:")):
                    route.continue_()
                else:
                    out.network.append(url)
                    route.abort()

            page.route("**/*", refuse)
            t0 = time.perf_counter()
            page.goto(path.as_uri(), wait_until="load", timeout=timeout_s * 1000)
            page.wait_for_function("window.quadtrackReport && "
                                   "window.quadtrackReport.rendered.length > 0",
                                   timeout=timeout_s * 1000)
            out.first_s = time.perf_counter() - t0
            page.evaluate("window.quadtrackReport.renderAll()")
            page.wait_for_function(
                "window.quadtrackReport.rendered.length == "
                "window.quadtrackReport.figures.length", timeout=timeout_s * 1000)
            out.load_s = time.perf_counter() - t0
            out.figures = page.evaluate("window.quadtrackReport.figures")
            out.rendered = page.evaluate("window.quadtrackReport.rendered")
            out.svg_plots = page.evaluate(
                "document.querySelectorAll('.js-plotly-plot .main-svg').length")
            if probe is not None:
                page.wait_for_timeout(300)  # an injected handler (an img's onerror) fires
                out.probe = page.evaluate(probe)
            if shots is not None:
                shots = Path(shots)
                shots.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(shots / "report.png"))
                out.screenshots["report"] = shots / "report.png"
            if "fig-replay" in out.figures:
                el = page.locator("#fig-replay")
                el.scroll_into_view_if_needed()
                if seek_s is not None:  # to a frame mid-flight, for the screenshot
                    page.evaluate(_SEEK, seek_s)
                    page.wait_for_timeout(500)
                    if shots is not None:
                        el.screenshot(path=str(shots / "replay.png"))
                        out.screenshots["replay"] = shots / "replay.png"
                out.replay_t.append(page.evaluate("window.quadtrackReplay.t"))
                page.locator("#fig-replay .updatemenu-button").first.click()
                t1 = time.perf_counter()
                while time.perf_counter() - t1 < play_s:
                    page.wait_for_timeout(250)
                    out.replay_t.append(page.evaluate("window.quadtrackReplay.t"))
                if shots is not None and seek_s is None:
                    el.screenshot(path=str(shots / "replay.png"))
                    out.screenshots["replay"] = shots / "replay.png"
        finally:
            browser.close()
    return out
