"""One self-contained HTML page per output folder: tables, interactive plots and a 3-D replay.

:func:`write_report` reads what ``reproduce`` / ``run`` / ``replay`` (a study folder:
``metrics.json``, ``scenario.json``, ``timeseries_*``), ``campaign`` (``results.parquet``,
``summary.json``) or ``bench`` (``bench.json``, ``summary.csv``, ``leaderboard.csv``) wrote and
writes ``report.html`` beside it. The page needs no network: plotly.js (from the plotly package)
is inlined once, the figures are plotly JSON drawn by it.

Display data are downsampled to at most :data:`MAX_POINTS` samples per trace (the smallest and
the largest sample of each bucket, so spikes survive; the saturation intervals are found on the
full data); the full data stay in the folder's Parquet files. The 3-D replay has
:data:`REPLAY_FRAMES` frames: the reference path, each
controller's path, a trail and the vehicle drawn as its body frame (arms, rotor discs, the front
arm marked, the thrust axis) at its flown attitude, every controller on one timeline, with play,
pause, speeds and a time slider. Each page sets ``window.quadtrackReport`` (its kind and figure
ids) and, while the replay plays, ``window.quadtrackReplay.t`` (the time shown), for tests.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
import secrets
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadtrack._progress import step
from quadtrack.errors import InputError
from quadtrack.sim.status import COMPLETED
from quadtrack.study.outputs import safe_name

__all__ = ["MAX_POINTS", "REPLAY_FRAMES", "write_report"]

MAX_POINTS = 2000
REPLAY_FRAMES = 200
_STAGE_FILL = "rgba(120,120,120,0.07)"


# ---------------------------------------------------------------------------------------------
# entry point


def write_report(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write ``report.html`` for the output folder ``folder`` and return its path.

    Raises
    ------
    InputError
        ``folder`` is not a quadtrack output folder.
    """
    from quadtrack.errors import require

    require("plotly", "write_report")
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("DIR", str(folder), "is not a folder")
    if (folder / "bench.json").exists():
        build = _bench_page
    elif (folder / "results.parquet").exists() and (folder / "campaign.sqlite").exists():
        build = _campaign_page
    elif (folder / "metrics.json").exists() and (folder / "scenario.json").exists():
        build = _study_page
    else:
        raise InputError("DIR", str(folder), "holds no quadtrack study, campaign or bench "
                         "(no metrics.json, results.parquet or bench.json)")
    from quadtrack.study.outputs import check_output_file, write_atomic

    path = Path(out) if out is not None else folder / "report.html"
    check_output_file(path)  # before the page is built: a link or a FIFO there is refused
    if not path.parent.is_dir():
        raise InputError("--out", str(path), f"cannot be written: {path.parent} is not a "
                         "folder")
    with step(f"writing {path}"):
        try:
            page = build(folder)
        except InputError:
            raise
        except (OSError, ValueError, TypeError, AttributeError, ArithmeticError, LookupError,
                RuntimeError, sqlite3.Error) as err:
            # a file the folder holds is corrupt, truncated, of the wrong type or unreadable
            # (pandas', pyarrow's and json's errors are ValueError, OSError or KeyError kinds)
            raise InputError("DIR", str(folder), f"holds a {build.__name__.strip('_')[:-5]} "
                             "whose files cannot be read (" + type(err).__name__ + ": "
                             + (str(err).splitlines() or [""])[0][:160] + "); re-run the "
                             "command that wrote it") from None
    try:
        write_atomic(path, lambda p: p.write_text(page, encoding="utf-8"))
    except OSError as err:  # a read-only folder, a full disk
        raise InputError("--out", str(path), f"cannot be written ({err.strerror})") from None
    if path.resolve().parent == folder.resolve():
        from quadtrack.study.outputs import register_output

        register_output(folder, path.name)  # the next result written here removes it
    return path


# ---------------------------------------------------------------------------------------------
# page scaffolding

_CSS = """
:root { --fg:#1d2733; --muted:#667085; --line:#e4e7ec; --bg:#f7f8fa; --card:#fff;
        --accent:#D55E00; }
* { box-sizing: border-box; }
body { margin:0; font:14px/1.5 -apple-system, "Segoe UI", Roboto, Helvetica, Arial,
       sans-serif; color:var(--fg); background:var(--bg); }
header { background:#101828; color:#fff; padding:22px 32px 18px; }
header h1 { margin:0 0 4px; font-size:22px; font-weight:650; letter-spacing:.2px; }
header .sub { color:#c0c8d4; font-size:13px; }
nav { position:sticky; top:0; z-index:5; background:#fff; border-bottom:1px solid var(--line);
      padding:8px 32px; font-size:13px; }
nav a { color:var(--fg); text-decoration:none; margin-right:18px; }
nav a:hover { color:var(--accent); }
main { max-width:1280px; margin:0 auto; padding:18px 32px 48px; }
section { background:var(--card); border:1px solid var(--line); border-radius:10px;
          padding:16px 20px; margin:18px 0; }
section h2 { margin:0 0 10px; font-size:17px; }
section p.note { color:var(--muted); margin:4px 0 10px; font-size:13px; }
.cards { display:flex; flex-wrap:wrap; gap:12px; margin-top:14px; }
.card { background:rgba(255,255,255,.08); border-radius:8px; padding:8px 14px; }
.card b { display:block; font-size:16px; color:#fff; }
.card span { font-size:11px; color:#c0c8d4; text-transform:uppercase; letter-spacing:.5px; }
table { border-collapse:collapse; width:100%; font-size:13px; margin:6px 0 4px; }
th, td { border-bottom:1px solid var(--line); padding:5px 8px; text-align:right;
         font-variant-numeric: tabular-nums; }
th { background:#f2f4f7; font-weight:600; }
td:first-child, th:first-child { text-align:left; }
td .paper { color:var(--muted); font-size:11.5px; margin-left:4px; }
tr.best td { background:#fff7f0; }
.swatch { display:inline-block; width:10px; height:10px; border-radius:2px;
          margin-right:6px; vertical-align:baseline; }
details { margin:4px 0; }
details summary { cursor:pointer; font-weight:600; padding:3px 0; }
details table td { text-align:left; }
details table td:first-child { width:34%; color:var(--muted); }
.fig { width:100%; }
.bad { color:#b42318; font-weight:600; }
.ok { color:#067647; }
code { background:#f2f4f7; padding:1px 5px; border-radius:4px; font-size:12.5px; }
footer { color:var(--muted); font-size:12px; text-align:center; padding:12px; }
"""


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def _page(title: str, subtitle: str, cards: Sequence[tuple[str, str]],
          sections: Sequence[tuple[str, str, str]], figures: dict[str, dict], kind: str) -> str:
    """The whole page. ``sections``: (anchor, heading, inner HTML); ``figures``: div id ->
    plotly figure (dict with data, layout, optional frames)."""
    import quadtrack

    nav = "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h, _ in sections)
    body = "".join(f'<section id="{a}"><h2>{html.escape(h)}</h2>{inner}</section>'
                   for a, h, inner in sections)
    cards_html = "".join(f'<div class="card"><b>{html.escape(v)}</b><span>{html.escape(k)}'
                         f"</span></div>" for k, v in cards)
    figs = _script_json(figures)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    nonce = secrets.token_urlsafe(18)
    # only the page's own two scripts run (their nonce); nothing is fetched; plotly.js needs
    # eval for its WebGL traces and inline styles for its layout
    csp = (f"default-src 'none'; script-src 'nonce-{nonce}' 'unsafe-eval'; "
           "style-src 'unsafe-inline'; img-src data: blob:; font-src data:; "
           "connect-src 'none'; base-uri 'none'; form-action 'none'")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{csp}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>{_CSS}</style>
<script nonce="{nonce}">{_plotly_js()}</script>
</head><body>
<header><h1>{html.escape(title)}</h1><div class="sub">{html.escape(subtitle)}</div>
<div class="cards">{cards_html}</div></header>
<nav>{nav}</nav>
<main>{body}</main>
<footer>quadtrack {html.escape(quadtrack.__version__)} &middot; written {stamp} &middot;
self-contained page (plotly.js inlined), display data downsampled; full data in the folder's
files</footer>
<script nonce="{nonce}">
(function() {{
  var figs = {figs};
  var config = {{responsive: true, displaylogo: false,
                 toImageButtonOptions: {{format: "png", scale: 2}}}};
  window.quadtrackReport = {{kind: {_script_json(kind)}, figures: Object.keys(figs),
                             rendered: [], started: performance.now()}};
  window.quadtrackReplay = {{t: 0, frame: null, playing: false}};
  var pending = {{}};
  Object.keys(figs).forEach(function(id) {{ pending[id] = true; }});
  function render(id) {{
    if (!pending[id]) return;
    delete pending[id];
    var f = figs[id], gd = document.getElementById(id);
    Plotly.newPlot(gd, f.data, f.layout, config).then(function() {{
      if (f.frames) {{
        return Plotly.addFrames(gd, f.frames).then(function() {{
          gd.on("plotly_animatingframe", function(e) {{
            window.quadtrackReplay.frame = e.name;
            window.quadtrackReplay.t = parseFloat(e.name);
            window.quadtrackReplay.playing = true;
          }});
          gd.on("plotly_animated", function() {{ window.quadtrackReplay.playing = false; }});
        }});
      }}
    }}).then(function() {{
      window.quadtrackReport.rendered.push(id);
      if (window.quadtrackReport.rendered.length == 1)
        window.quadtrackReport.firstMs = performance.now() - window.quadtrackReport.started;
    }});
  }}
  // figures are drawn as they come near the screen: the page opens at once
  window.quadtrackReport.renderAll = function() {{ Object.keys(pending).forEach(render); }};
  if ("IntersectionObserver" in window) {{
    var io = new IntersectionObserver(function(entries) {{
      entries.forEach(function(e) {{ if (e.isIntersecting) render(e.target.id); }});
    }}, {{rootMargin: "300px"}});
    Object.keys(figs).forEach(function(id) {{ io.observe(document.getElementById(id)); }});
  }} else {{
    window.quadtrackReport.renderAll();
  }}
}})();
</script>
</body></html>
"""


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def _fig(fig) -> dict:
    """A plotly figure as plain JSON data (validated by plotly), every text it displays
    escaped: plotly draws a little HTML in names and titles (and decodes entities back), so a
    name read from a results file is shown as written, never interpreted."""
    return _escape_texts(json.loads(fig.to_json()))


#: Keys whose strings are plotly's own templates, written here (the names in them are escaped
#: where they are put in: :func:`_t`)
_TEMPLATES = {"hovertemplate", "texttemplate"}


def _escape_texts(obj: Any, key: str = "") -> Any:
    if isinstance(obj, str):
        return obj if key in _TEMPLATES else html.escape(obj, quote=False)
    if isinstance(obj, dict):
        return {k: _escape_texts(v, k) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_escape_texts(v, key) for v in obj]
    return obj


def _t(text: Any) -> str:
    """``text`` escaped for a plotly template (a name put into a ``hovertemplate``)."""
    return html.escape(str(text), quote=False).replace("%", "%%")


#: ``json.dumps`` output made safe inside ``<script>``: no ``</script>``, ``<!--``, or line
#: separator that would end the script or the string early
_SCRIPT_SAFE = str.maketrans({"<": "\\u003c", ">": "\\u003e", "&": "\\u0026",
                              "\u2028": "\\u2028", "\u2029": "\\u2029"})


def _script_json(obj: Any) -> str:
    """``obj`` as JSON to place inside an inline ``<script>``."""
    return json.dumps(obj, separators=(",", ":"), default=_json_default).translate(_SCRIPT_SAFE)


def _div(fid: str, height: int) -> str:
    return f'<div id="{fid}" class="fig" style="height:{height}px"></div>'


def _color(c: str) -> str:
    from quadtrack.plotting.style import COLORS

    return COLORS.get(c)  # a variant ("PID [tuned-PID]", "X (Python)") gets its law's colour


def is_variant(c: str) -> bool:
    from quadtrack.plotting.style import is_variant as variant

    return variant(c)


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "—"
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return html.escape(str(x))
    if not math.isfinite(xf):
        return "—"
    return f"{xf:.{nd}f}"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], classes=None) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)  # heads are text
    body = []
    for i, r in enumerate(rows):
        cls = f' class="{classes[i]}"' if classes and classes[i] else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{x}</td>" for x in r) + "</tr>")
    return f"<table><thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _swatch(c: str) -> str:
    return f'<span class="swatch" style="background:{_color(c)}"></span>{html.escape(c)}'


def _scenario_tables(sc: dict) -> str:
    """The scenario's sections as collapsible key/value tables."""
    out = []
    for sec, val in sc.items():
        if not isinstance(val, dict):
            out.append(f"<p><b>{html.escape(str(sec))}</b>: {html.escape(_short(val))}</p>")
            continue
        rows = []
        for k, x in _flat(val).items():
            rows.append(f"<tr><td>{html.escape(k)}</td><td>{html.escape(_short(x))}</td></tr>")
        out.append(f"<details><summary>{html.escape(sec)}</summary><table>{''.join(rows)}"
                   "</table></details>")
    return "".join(out)


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out |= _flat(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list | tuple):
        if len(v) > 8:
            return f"[{len(v)} values]"
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return str(v)


# ---------------------------------------------------------------------------------------------
# study pages (reproduce, run, replay)


def _read_series(folder: Path) -> dict[str, Any]:
    import pandas as pd

    out = {}
    for p in sorted(folder.glob("timeseries_*")):
        name = p.stem.removeprefix("timeseries_")
        out[name] = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
    return out


def _stride(n: int, limit: int = MAX_POINTS) -> int:
    return max(1, math.ceil(n / limit))


def _xy(t, y, limit: int = MAX_POINTS) -> dict[str, np.ndarray]:
    """``x``, ``y`` of a trace with at most ``limit`` points, as float32 (the files keep
    float64): the smallest and the largest sample of each of ``limit / 2`` buckets, in time
    order, so that a spike or a saturated stretch survives the downsampling."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= limit:
        return {"x": t.astype(np.float32), "y": y.astype(np.float32)}
    b = math.ceil(n / (limit // 2 - 1))  # full buckets, a partial one, and the last sample
    m = n // b * b
    pad = np.full(m + b - n if m < n else 0, np.nan)
    blocks = np.concatenate([y, pad]).reshape(-1, b)
    off = np.arange(0, len(blocks) * b, b)
    lo = np.where(np.isnan(blocks), np.inf, blocks).argmin(axis=1) + off
    hi = np.where(np.isnan(blocks), -np.inf, blocks).argmax(axis=1) + off
    idx = np.unique(np.concatenate([np.minimum(lo, n - 1), np.minimum(hi, n - 1), [0, n - 1]]))
    return {"x": t[idx].astype(np.float32), "y": y[idx].astype(np.float32)}


def _intervals(t: np.ndarray, mask: np.ndarray, min_gap: float) -> list[tuple[float, float]]:
    """[start, end] of the runs of ``mask`` (gaps shorter than ``min_gap`` merged)."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    out: list[list[float]] = []
    for s, e in zip(starts, ends, strict=True):
        a, b = float(t[s]), float(t[e])
        if out and a - out[-1][1] < min_gap:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _series_figures(series: dict[str, Any], doc: dict) -> dict[str, dict]:
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    ctrls = list(series)
    first = series[ctrls[0]]
    t_end = float(first["t"].iloc[-1])
    stage2 = doc.get("definitions", {}).get("stage2_s") or [0.0, t_end]
    buttons = [dict(label="whole flight", method="relayout",
                    args=[{"xaxis.autorange": True}]),
               dict(label="stage 2", method="relayout",
                    args=[{"xaxis.range": [stage2[0], min(stage2[1], t_end)]}])]

    def base_layout(fig, height, title, rows):
        fig.update_layout(
            # the title on the top line, the legend (left) and the zoom buttons (right) on the
            # line below it, above the plot: nothing overlaps
            height=height, template="plotly_white",
            title=dict(text=title, x=0.01, y=1.0, yref="container", yanchor="top",
                       pad=dict(t=10)),
            margin=dict(l=60, r=20, t=96, b=40), hovermode="x unified",
            legend=dict(orientation="h", x=0, xanchor="left", y=1.0, yanchor="bottom"),
            updatemenus=[dict(type="buttons", direction="right", x=1, xanchor="right", y=1.0,
                              yanchor="bottom", buttons=buttons, showactive=False,
                              pad=dict(b=6))])
        fig.add_vrect(x0=stage2[0], x1=min(stage2[1], t_end), fillcolor=_STAGE_FILL,
                      line_width=0, layer="below")
        fig.update_xaxes(title_text="t [s]", row=rows, col=1)

    figs = {}
    # position with reference
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    for i, ax in enumerate("xyz"):
        fig.add_trace(go.Scattergl(**_xy(first["t"], first[f"{ax}_ref"]),
                                   name="reference",
                                   legendgroup="reference", showlegend=i == 0,
                                   line=dict(color="black", dash="dash", width=1.2)),
                      row=i + 1, col=1)
        for c in ctrls:
            df = series[c]
            fig.add_trace(go.Scattergl(**_xy(df["t"], df[ax]),
                                       name=c, legendgroup=c, showlegend=i == 0,
                                       line=dict(color=_color(c), width=1.5)),
                          row=i + 1, col=1)
        fig.update_yaxes(title_text=f"{ax} [m]", row=i + 1, col=1)
    base_layout(fig, 620, "Position and reference (click a legend entry to hide a controller)",
                3)
    figs["fig-position"] = _fig(fig)
    # tracking errors
    fig = make_subplots(rows=4, cols=1, shared_xaxes=True, vertical_spacing=0.035)
    for c in ctrls:
        df = series[c]
        t = df["t"].to_numpy()
        for i, ax in enumerate("xyz"):
            fig.add_trace(go.Scattergl(**_xy(t, df[ax] - df[f"{ax}_ref"]),
                                       name=c, legendgroup=c, showlegend=i == 0,
                                       line=dict(color=_color(c), width=1.3)),
                          row=i + 1, col=1)
        e = np.degrees(np.angle(np.exp(1j * (df["psi"] - df["psi_ref"]).to_numpy())))
        fig.add_trace(go.Scattergl(**_xy(t, e), name=c, legendgroup=c, showlegend=False,
                                   line=dict(color=_color(c), width=1.3)), row=4, col=1)
    for i, lab in enumerate(("e_x [m]", "e_y [m]", "e_z [m]", "e_psi [deg]")):
        fig.update_yaxes(title_text=lab, row=i + 1, col=1)
    base_layout(fig, 700, "Tracking errors", 4)
    figs["fig-errors"] = _fig(fig)
    # attitude with desired
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    for c in ctrls:
        df = series[c]
        t = df["t"].to_numpy()
        for i, (ang, des) in enumerate((("phi", "phi_des"), ("theta", "theta_des"),
                                        ("psi", "psi_ref"))):
            fig.add_trace(go.Scattergl(**_xy(t, np.degrees(df[ang])), name=c,
                                       legendgroup=c, showlegend=i == 0,
                                       line=dict(color=_color(c), width=1.4)),
                          row=i + 1, col=1)
            if des in df:
                fig.add_trace(go.Scattergl(**_xy(t, np.degrees(df[des])),
                                           name=f"{c} desired", legendgroup=c,
                                           showlegend=False, opacity=0.7,
                                           line=dict(color=_color(c), width=1, dash="dot")),
                              row=i + 1, col=1)
    for i, lab in enumerate(("phi [deg]", "theta [deg]", "psi [deg]")):
        fig.update_yaxes(title_text=lab, row=i + 1, col=1)
    base_layout(fig, 600, "Attitude (dotted: desired)", 3)
    figs["fig-attitude"] = _fig(fig)
    # inputs: commanded against applied, saturation shaded
    fig = make_subplots(rows=4, cols=1, shared_xaxes=True, vertical_spacing=0.035)
    span = []  # per input, the range its shading covers: every controller's inputs
    for i in range(4):
        vals = np.concatenate([series[c][f"u{i + 1}{k}"].to_numpy(dtype=float)
                               for c in ctrls for k in ("", "_cmd")])
        vals = vals[np.isfinite(vals)]
        span.append((float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0))
    for c in ctrls:
        df = series[c]
        t_full = df["t"].to_numpy()
        t = t_full
        for i in range(4):
            cmd, app = df[f"u{i + 1}_cmd"].to_numpy(), df[f"u{i + 1}"].to_numpy()
            fig.add_trace(go.Scattergl(**_xy(t, app), name=c, legendgroup=c,
                                       showlegend=i == 0,
                                       line=dict(color=_color(c), width=1.4)),
                          row=i + 1, col=1)
            fig.add_trace(go.Scattergl(**_xy(t, cmd), name=f"{c} commanded",
                                       legendgroup=c, showlegend=False, opacity=0.6,
                                       line=dict(color=_color(c), width=1, dash="dot")),
                          row=i + 1, col=1)
            scale = max(1e-9, float(np.nanmax(np.abs(cmd))) if len(cmd) else 1.0)
            sat = np.abs(cmd - app) > 1e-9 * scale
            spans = _intervals(t_full, sat, min_gap=0.05 * t_end / 100)
            if spans:  # one filled trace of rectangles: linear in their count
                lo, hi = span[i]
                xs, ys = [], []
                for a, b in spans:
                    b = max(b, a + 1e-3)
                    xs += [a, a, b, b, a, None]
                    ys += [lo, hi, hi, lo, lo, None]
                fig.add_trace(go.Scatter(x=xs, y=ys,
                                         fill="toself", mode="lines", line=dict(width=0),
                                         fillcolor=_color(c), opacity=0.13, hoverinfo="skip",
                                         name=f"{c} saturated", legendgroup=c,
                                         showlegend=False),
                              row=i + 1, col=1)
    for i, lab in enumerate(("u1 [N]", "u2 [N]", "u3 [N]", "u4 [N]")):
        fig.update_yaxes(title_text=lab, row=i + 1, col=1)
    base_layout(fig, 720, "Inputs: applied (solid) and commanded (dotted); shaded where the "
                          "input saturated", 4)
    figs["fig-inputs"] = _fig(fig)
    return figs


def _rotation(phi, theta, psi) -> np.ndarray:
    """ZYX rotation matrices (body to world), stacked along the first axis."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    R = np.empty((len(phi), 3, 3))
    R[:, 0, 0] = cp * ct
    R[:, 0, 1] = cp * st * sf - sp * cf
    R[:, 0, 2] = cp * st * cf + sp * sf
    R[:, 1, 0] = sp * ct
    R[:, 1, 1] = sp * st * sf + cp * cf
    R[:, 1, 2] = sp * st * cf - cp * sf
    R[:, 2, 0] = -st
    R[:, 2, 1] = ct * sf
    R[:, 2, 2] = ct * cf
    return R


def _pts(a: np.ndarray, nd: int = 3) -> list:
    """Coordinates as short JSON numbers (``nd`` decimals; nan as null, a line break)."""
    return [None if not math.isfinite(v) else round(float(v), nd) for v in a]


def _body_points(arm: float) -> np.ndarray:
    """Body-frame polyline of the vehicle (nan rows break it): four arms of a '+' frame
    (eq. (1): rotors on the body x and y axes), a rotor disc at each end, the thrust axis."""
    pts: list[list[float]] = []
    nan = [math.nan] * 3
    for ax in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        pts += [[0, 0, 0], [ax[0] * arm, ax[1] * arm, 0], nan]
    r = 0.42 * arm
    th = np.linspace(0, 2 * np.pi, 13)
    for ax in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        cx, cy = ax[0] * arm, ax[1] * arm
        pts += [[cx + r * math.cos(a), cy + r * math.sin(a), 0] for a in th] + [nan]
    pts += [[0, 0, 0], [0, 0, 0.7 * arm], nan]
    return np.array(pts)


def _replay_figure(series: dict[str, Any], arm_length: float) -> dict:
    import plotly.graph_objects as go

    ctrls = list(series)
    first = series[ctrls[0]]
    t = first["t"].to_numpy()
    n_f = min(REPLAY_FRAMES, len(t))
    idx = np.unique(np.linspace(0, len(t) - 1, n_f).round().astype(int))
    ref = first[["x_ref", "y_ref", "z_ref"]].to_numpy()
    allp = np.concatenate([series[c][["x", "y", "z"]].to_numpy() for c in ctrls] + [ref])
    finite = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    extent = float(max(hi - lo)) or 1.0
    arm = max(arm_length, 0.035 * extent)  # drawn larger than life so it shows; attitude exact
    body = _body_points(arm)
    front = np.array([[0, 0, 0], [arm, 0, 0]])
    pad = 0.08 * extent + arm
    k = _stride(len(t))
    data = [go.Scatter3d(x=ref[::k, 0], y=ref[::k, 1], z=ref[::k, 2], mode="lines",
                         name="reference", line=dict(color="black", width=3, dash="dash"))]
    for c in ctrls:
        p = series[c][["x", "y", "z"]].to_numpy()
        data.append(go.Scatter3d(x=p[::k, 0], y=p[::k, 1], z=p[::k, 2], mode="lines",
                                 name=f"{c} path", legendgroup=c, opacity=0.35,
                                 line=dict(color=_color(c), width=2)))
    dyn_start = len(data)
    per_ctrl = {}
    for c in ctrls:
        df = series[c]
        n = len(df)
        j = np.minimum(idx, n - 1)
        R = _rotation(df["phi"].to_numpy()[j], df["theta"].to_numpy()[j],
                      df["psi"].to_numpy()[j])
        pos = df[["x", "y", "z"]].to_numpy()[j]
        per_ctrl[c] = (R, pos, df[["x", "y", "z"]].to_numpy())
    trail_s = 0.08 * (t[-1] - t[0])

    def dynamic(fi: int) -> list:
        out = []
        i = idx[fi]
        for c in ctrls:
            R, pos, full = per_ctrl[c]
            b = body @ R[fi].T + pos[fi]
            f = front @ R[fi].T + pos[fi]
            tt = series[c]["t"].to_numpy()
            m = (tt <= t[i]) & (tt >= t[i] - trail_s)
            tr = full[m][:: _stride(int(m.sum()), 40)]
            out += [dict(type="scatter3d", x=_pts(b[:, 0]), y=_pts(b[:, 1]), z=_pts(b[:, 2]),
                         mode="lines", line=dict(color=_color(c), width=5), name=c,
                         legendgroup=c),
                    dict(type="scatter3d", x=_pts(f[:, 0]), y=_pts(f[:, 1]), z=_pts(f[:, 2]),
                         mode="lines", line=dict(color="#d62728", width=7), name=f"{c} front",
                         legendgroup=c, showlegend=False),
                    dict(type="scatter3d", x=_pts(tr[:, 0]), y=_pts(tr[:, 1]),
                         z=_pts(tr[:, 2]), mode="lines", line=dict(color=_color(c), width=4),
                         name=f"{c} trail", legendgroup=c, showlegend=False)]
        return out

    fig = go.Figure(data=data + [go.Scatter3d(**{k: v for k, v in d.items() if k != "type"})
                                 for d in dynamic(0)])
    n_dyn = len(fig.data) - dyn_start
    frames = [dict(name=f"{t[i]:.2f}", data=dynamic(fi),
                   traces=list(range(dyn_start, dyn_start + n_dyn)))
              for fi, i in enumerate(idx)]
    dt_frame = (t[-1] - t[0]) / max(1, len(idx) - 1)

    def play(speed: float) -> dict:
        ms = max(30.0, 1000.0 * dt_frame / speed)
        return dict(label=f"▶ ×{speed:g}", method="animate",
                    args=[None, dict(frame=dict(duration=ms, redraw=True), fromcurrent=True,
                                     transition=dict(duration=0), mode="immediate")])

    speeds = (1, 5, 20) if t[-1] - t[0] > 30 else (0.5, 1, 4)
    fig.update_layout(
        height=680, template="plotly_white", margin=dict(l=0, r=0, t=40, b=0),
        title=dict(text="3-D replay: every controller on one timeline (drag to rotate)",
                   x=0.01),
        legend=dict(x=0.01, y=0.92),
        scene=dict(aspectmode="data", xaxis=dict(title="x [m]", range=[lo[0] - pad,
                                                                        hi[0] + pad]),
                   yaxis=dict(title="y [m]", range=[lo[1] - pad, hi[1] + pad]),
                   zaxis=dict(title="z [m]", range=[lo[2] - pad, hi[2] + pad])),
        updatemenus=[dict(type="buttons", direction="right", x=0.01, y=0.02,
                          xanchor="left", yanchor="bottom", showactive=False,
                          buttons=[*(play(s) for s in speeds),
                                   dict(label="❚❚ pause", method="animate",
                                        args=[[None], dict(frame=dict(duration=0,
                                                                      redraw=False),
                                                           mode="immediate")])])],
        sliders=[dict(x=0.3, len=0.68, y=0.02, yanchor="bottom", ticklen=0,
                      font=dict(color="rgba(0,0,0,0)"),
                      currentvalue=dict(prefix="t = ", suffix=" s", xanchor="right",
                                        font=dict(color="#1d2733", size=13)),
                      steps=[dict(label=f["name"], method="animate",
                                  args=[[f["name"]], dict(mode="immediate",
                                                          frame=dict(duration=0, redraw=True),
                                                          transition=dict(duration=0))])
                             for f in frames])])
    out = _fig(fig)
    out["frames"] = frames
    return out


def _metrics_section(doc: dict) -> str:
    ctrls = doc["controllers"]
    paper = doc.get("paper") or {}
    has_paper = any(c in paper for c in ctrls)

    def cell(v, p, nd):
        s = _fmt(v, nd)
        if p is not None:
            s += f'<span class="paper">({p:g})</span>'
        return s

    rows3, rows4, rowsm = [], [], []
    for c, m in ctrls.items():
        p = paper.get(c, {}) if has_paper else {}
        ct, pt = m.get("convergence_time_s", {}), p.get("convergence_time_s", {})
        rows3.append([_swatch(c), *(cell(ct.get(k), pt.get(k), 1)
                                    for k in ("x", "y", "z", "heading"))])
        pp, ppp = m.get("peak_to_peak", {}), p.get("peak_to_peak", {})
        rows4.append([_swatch(c), *(cell(pp.get(k), ppp.get(k), n) for k, n in
                                    (("x_m", 2), ("y_m", 2), ("z_m", 3), ("heading_deg", 2)))])
        r2 = m.get("rmse_stage2", {})
        sat = m.get("saturated_fraction", {})
        st = m.get("status", "ok")
        rowsm.append([_swatch(c), f'<span class="{"ok" if st == "ok" else "bad"}">'
                      f"{html.escape(str(st))}</span>",
                      *(_fmt(r2.get(k), 3) for k in ("x_m", "y_m", "z_m", "heading_deg")),
                      _fmt(m.get("max_tilt_deg"), 1),
                      " ".join(f"{100 * (sat.get(f'u{i}') or 0):.1f}%" for i in range(1, 5))])
    d = doc.get("definitions", {})
    out = []
    if has_paper:
        out.append('<p class="note">Simulated, with the paper\'s value in brackets.</p>')
    out.append(f"<h3>Table 3: convergence time in stage 1 [s]</h3>"
               f'<p class="note">{html.escape(str(d.get("criterion", "")))}</p>'
               + _table(["controller", "x", "y", "z", "heading"], rows3))
    out.append("<h3>Table 4: peak-to-peak error in stage 2</h3>"
               + _table(["controller", "x [m]", "y [m]", "z [m]", "heading [deg]"], rows4))
    out.append("<h3>Stage-2 RMSE, tilt and saturation</h3>"
               + _table(["controller", "status", "x [m]", "y [m]", "z [m]", "heading [deg]",
                         "max tilt [deg]", "saturated u1 u2 u3 u4"], rowsm))
    if "score_vs_paper" in doc:
        out.append(f'<p class="note">Mean |ln(simulated / paper)| over the 24 entries of '
                   f'Tables 3-4: <b>{doc["score_vs_paper"]:.3f}</b></p>')
    return "".join(out)


def _study_page(folder: Path) -> str:
    doc = json.loads((folder / "metrics.json").read_text())
    sc = json.loads((folder / "scenario.json").read_text())
    series = _read_series(folder)
    if not series:
        raise InputError("DIR", str(folder), "holds no time series (timeseries_*)")
    ctrls = list(series)
    t_end = float(series[ctrls[0]]["t"].iloc[-1])
    preset = doc.get("preset")
    title = ("Xuan-Mung & Hong (2019), Section 6 reproduced" if preset
             else f"quadtrack run: {sc.get('name', folder.name)}")
    subtitle = (f"scenario '{sc.get('name')}' · {sc.get('plant', {}).get('model', 'paper')} "
                f"plant · {sc.get('actuation', {}).get('model', '')} actuation · sensors "
                + ("on" if sc.get("sensors", {}).get("enabled") else "perfect")
                + (f" · preset '{preset}'" if preset else "") + f" · {folder.resolve().name}")
    cards = [("controllers", ", ".join(ctrls)), ("flight", f"{t_end:g} s")]
    if "score_vs_paper" in doc:
        cards.append(("score vs paper", f"{doc['score_vs_paper']:.3f}"))
    figs = _series_figures(series, doc)
    arm = float(sc.get("vehicle", {}).get("arm_length", 0.225))
    figs["fig-replay"] = _replay_figure(series, arm)
    sections = [
        ("metrics", "Metrics", _metrics_section(doc)),
        ("replay", "3-D replay", '<p class="note">Play, pause, change the speed or drag the '
                                 'time slider; the vehicle is drawn at its flown attitude (red: '
                                 'front arm), larger than life; the trail shows the last 8 % of '
                                 "the flight.</p>" + _div("fig-replay", 680)),
        ("position", "Position", _div("fig-position", 620)),
        ("errors", "Errors", _div("fig-errors", 700)),
        ("attitude", "Attitude", _div("fig-attitude", 600)),
        ("inputs", "Inputs and saturation", _div("fig-inputs", 720)),
        ("scenario", "Scenario and options", '<p class="note">Every field the flight used '
                                             "(scenario.json).</p>" + _scenario_tables(sc)),
    ]
    return _page(title, subtitle, cards, sections, figs, "study")


# ---------------------------------------------------------------------------------------------
# campaign pages


_CAMPAIGN_METRICS = (("rmse2_pos_m", "stage-2 3-D RMSE [m]"), ("max2_pos_m",
                                                                "largest stage-2 error [m]"),
                     ("rmse2_heading_deg", "stage-2 heading RMSE [deg]"),
                     ("max_tilt_deg", "largest tilt [deg]"))


def _campaign_page(folder: Path) -> str:
    import pandas as pd
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    df = pd.read_parquet(folder / "results.parquet")
    summary = json.loads((folder / "summary.json").read_text()) \
        if (folder / "summary.json").exists() else {}
    ctrls = list(dict.fromkeys(df["controller"]))
    n_runs = int(df["run"].nunique())
    fig = make_subplots(rows=1, cols=len(_CAMPAIGN_METRICS),
                        subplot_titles=[lab for _, lab in _CAMPAIGN_METRICS])
    for j, (col, _) in enumerate(_CAMPAIGN_METRICS):
        if col not in df:
            continue
        for c in ctrls:
            g = df.loc[(df["controller"] == c) & df["status"].isin(COMPLETED)]
            fig.add_trace(go.Box(y=g[col], name=c, legendgroup=c, showlegend=j == 0,
                                 marker_color=_color(c), boxpoints="outliers",
                                 customdata=g["run"], hovertemplate="run %{customdata}: "
                                 "%{y:.3f}<extra>" + _t(c) + "</extra>"), row=1, col=j + 1)
    fig.update_layout(height=460, template="plotly_white", margin=dict(l=50, r=20, t=60, b=40),
                      title=dict(text=f"Distributions over {n_runs} runs (runs that flew to "
                                      "the end)", x=0.01))
    figs = {"fig-dist": _fig(fig)}
    rows = []
    for c in ctrls:
        g = df.loc[df["controller"] == c]
        ok = g.loc[g["status"].isin(COMPLETED), "rmse2_pos_m"]
        q = ok.quantile([0.5, 0.95]) if len(ok) else pd.Series([np.nan, np.nan], [0.5, 0.95])
        rows.append([_swatch(c), str(len(g)),
                     str(int((~g["status"].isin((*COMPLETED, "invalid"))).sum())),
                     str(int((g["status"] == "lost_track").sum())),
                     _fmt(ok.mean()), _fmt(q[0.5]), _fmt(q[0.95]), _fmt(ok.max())])
    table = _table(["controller", "runs", "stopped", "lost track", "mean RMSE [m]", "median",
                    "95th pct", "worst"], rows)
    # the worst runs, each with its replay
    links = []
    worst = (df.loc[df["status"].isin(COMPLETED)].sort_values("rmse2_pos_m", ascending=False)
             .groupby("controller", sort=False).head(5))
    stopped = df.loc[~df["status"].isin((*COMPLETED, "invalid"))].head(20)
    for _, r in pd.concat([stopped, worst]).iterrows():
        i = int(r["run"])
        rp = folder / f"replay-{i:05d}" / "report.html"
        href = (f'<a href="replay-{i:05d}/report.html">replay</a>' if rp.exists() else
                f"<code>quadtrack replay {html.escape(str(folder))} {i} --html</code>")
        links.append([str(i), _swatch(str(r["controller"])), html.escape(str(r["status"])),
                      _fmt(r.get("rmse2_pos_m")), _fmt(r.get("max2_pos_m")), href])
    spec_name = summary.get("campaign", {}).get("name") if isinstance(
        summary.get("campaign"), dict) else summary.get("name", folder.name)
    sections = [("summary", "Summary", table),
                ("distributions", "Distributions", _div("fig-dist", 460)),
                ("runs", "Runs to look at", '<p class="note">Runs that stopped and each '
                 "controller's five worst; a run's replay re-flies it with full traces (the "
                 "command writes its page).</p>"
                 + _table(["run", "controller", "status", "RMSE [m]", "largest error [m]",
                           "replay"], links))]
    if (folder / "summary.json").exists():
        sections.append(("spec", "Campaign summary (summary.json)",
                         _scenario_tables({k: v for k, v in summary.items()
                                           if isinstance(v, dict)})))
    return _page(f"quadtrack campaign: {spec_name or folder.name}",
                 f"{n_runs} runs x {len(ctrls)} controllers · {folder.resolve().name}",
                 [("runs", str(n_runs)), ("controllers", ", ".join(ctrls))], sections, figs,
                 "campaign")


# ---------------------------------------------------------------------------------------------
# bench pages


def _bench_page(folder: Path) -> str:
    import pandas as pd
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    meta = json.loads((folder / "bench.json").read_text())
    board = pd.read_csv(folder / "leaderboard.csv")
    summary = pd.read_csv(folder / "summary.csv")
    fams = list(dict.fromkeys(summary["family"]))
    ctrls = list(dict.fromkeys(summary["controller"]))
    head = ["rank", "controller", "score", *fams, "failed runs"]
    rows = []
    for _, r in board.iterrows():
        rows.append([str(r["rank"]), _swatch(str(r["controller"])), f"<b>{_fmt(r['score'], 2)}"
                     "</b>", *(_fmt(r.get(f), 2) for f in fams),
                     f"{int(r['failures'])}/{int(r['runs'])}"])
    lb = ('<p class="note">Score: geometric mean over rungs of the penalised stage-2 RMSE '
          f"relative to {html.escape(str(meta.get('reference', 'RAS-BSC')))} (lower is "
          "better; a failed run counts ten typical errors). Per family the same over its "
          "rungs.</p>" + _table(head, rows))
    n = len(fams)
    cols = 3
    nrows = math.ceil(n / cols)
    axes = {f.get("name"): f.get("axis", "rung") for f in meta.get("families", [])}
    fig = make_subplots(rows=nrows, cols=cols, subplot_titles=fams, vertical_spacing=0.09,
                        horizontal_spacing=0.06)
    for k, fam in enumerate(fams):
        g = summary.loc[summary["family"] == fam]
        for c in ctrls:
            h = g.loc[g["controller"] == c].sort_values("x")
            fig.add_trace(go.Scatter(
                x=h["x"], y=h["rmse_m"], mode="lines+markers", name=c, legendgroup=c,
                showlegend=k == 0, line=dict(color=_color(c), width=1.6,
                                             dash="dash" if is_variant(c) else "solid"),
                error_y=dict(type="data", symmetric=False,
                             array=(h["rmse_hi"] - h["rmse_m"]).clip(lower=0),
                             arrayminus=(h["rmse_m"] - h["rmse_lo"]).clip(lower=0),
                             thickness=1),
                customdata=np.stack([h["label"], h["failures"], h["runs"]], axis=1),
                hovertemplate="%{customdata[0]}: %{y:.3f} m, %{customdata[1]}/"
                              "%{customdata[2]} failed<extra>" + _t(c) + "</extra>"),
                row=k // cols + 1, col=k % cols + 1)
        fig.update_yaxes(type="log", row=k // cols + 1, col=k % cols + 1,
                         title_text="RMSE [m]" if k % cols == 0 else None)
        fig.update_xaxes(title_text=axes.get(fam, "rung"), row=k // cols + 1, col=k % cols + 1)
    fig.update_layout(height=300 * nrows + 80, template="plotly_white",
                      margin=dict(l=50, r=20, t=60, b=40),
                      title=dict(text="Ladders: mean stage-2 RMSE with 95 % bootstrap "
                                      "intervals over seeds (runs that failed left out)",
                                 x=0.01))
    figs = {"fig-ladders": _fig(fig)}
    # failures heatmap
    piv = summary.pivot_table(index=["family", "label"], columns="controller",
                              values="failure_rate", sort=False)[ctrls]
    hm = go.Figure(go.Heatmap(z=piv.to_numpy(), x=ctrls,
                              y=[f"{f}: {lab}" for f, lab in piv.index], colorscale="Reds",
                              zmin=0, zmax=1, colorbar=dict(title="failed")))
    hm.update_layout(height=22 * len(piv) + 120, template="plotly_white",
                     margin=dict(l=200, r=20, t=50, b=40),
                     title=dict(text="Failure rate per rung", x=0.01))
    figs["fig-failures"] = _fig(hm)
    rung_rows = []
    for (fam, rung), g in summary.groupby(["family", "rung"], sort=False):
        key = f"{fam}-{rung}"
        k = html.escape(key, quote=True)
        link = (f'<a href="rungs/{k}/report.html">{k}</a>'
                if key == safe_name(key) and (folder / "rungs" / key / "report.html").exists()
                else f"<code>rungs/{k}</code>")
        cells = []
        for c in ctrls:
            h = g.loc[g["controller"] == c]
            nf = int(h["failures"].sum())
            cells.append(_fmt(h["rmse_m"].mean())
                         + (f' <span class="bad">{nf}✗</span>' if nf else ""))
        rung_rows.append([link, html.escape(str(g["label"].iloc[0])), *cells])
    sections = [("leaderboard", "Leaderboard", lb),
                ("ladders", "Ladders", _div("fig-ladders", 300 * nrows + 80)),
                ("failures", "Failures", _div("fig-failures", 22 * len(piv) + 120)),
                ("rungs", "Rungs", '<p class="note">Mean stage-2 RMSE [m] per rung (✗: failed '
                 "runs). Each rung is a campaign folder: <code>quadtrack report rungs/KEY"
                 "</code> draws its page, <code>quadtrack replay rungs/KEY RUN --html</code> "
                 "replays a run.</p>" + _table(["rung", "label", *ctrls], rung_rows))]
    return _page(f"quadtrack bench: {meta.get('suite', folder.name)}",
                 f"suite v{meta.get('suite_version', '?')} · digest "
                 f"{meta.get('suite_digest', '?')} · {folder.resolve().name}",
                 [("controllers", str(len(ctrls))), ("rungs", str(len(summary) // len(ctrls))),
                  ("leader", str(board["controller"].iloc[0]))], sections, figs, "bench")
