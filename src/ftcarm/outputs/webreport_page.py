"""The pieces of report.html (:mod:`ftcarm.outputs.webreport`): colours and names of the
controllers, subsampling, arrays as plotly.js typed arrays, escaped HTML tables, a plot's
div and its figure as JSON, fault marks on plotly subplots, and the page around them
(plotly.js embedded once, the script that renders and links the plots)."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ftcarm.outputs.display import OTHER_COLORS, display_name, own_colour

REFERENCE = "#000000"
TAB_COLORS = {
    "tab:blue": "#1f77b4", "tab:orange": "#ff7f0e", "tab:green": "#2ca02c",
    "tab:red": "#d62728", "tab:purple": "#9467bd", "tab:brown": "#8c564b",
    "tab:olive": "#bcbd22", "tab:cyan": "#17becf",
}  # fmt: skip
_FAULT_LINE = {"color": "#7f7f7f", "dash": "dash", "width": 1}


def nothing(count: int) -> None:
    """The default progress callback: nothing to report to."""


def color(controller: str, index: int) -> str:
    name = own_colour(controller) or OTHER_COLORS[index % len(OTHER_COLORS)]
    return TAB_COLORS.get(name, name)


def display(controller: str) -> str:
    return display_name(controller)


def subsample(n: int, most: int) -> np.ndarray:
    """Indices of evenly strided samples of ``n``, at most ``most + 1`` (``most`` intervals),
    the first and the last included: 3001 samples (30 s at 10 ms) stay 3001 for 3000."""
    step = max(1, math.ceil((n - 1) / most))
    idx = np.arange(0, n, step)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def f4(a: Any) -> np.ndarray:
    """Float32 for the page: half the bytes, still 7 digits for hover."""
    return np.ascontiguousarray(a, dtype=np.float32)


def typed(a: Any) -> dict[str, str]:
    """``a`` as float32 in plotly.js's base64 typed-array form, as plotly.py embeds arrays."""
    return {"dtype": "f4", "bdata": base64.b64encode(f4(a).tobytes()).decode("ascii")}


def esc(text: Any) -> str:
    return html.escape(str(text), quote=True)


def html_table(head: Sequence[str], rows: Sequence[Sequence[str]], cls: str = "") -> str:
    th = "".join(f"<th>{esc(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>'


def details(title: str, text: str) -> str:
    return f"<details><summary>{esc(title)}</summary><pre>{esc(text)}</pre></details>"


def plot(
    div_id: str,
    fig: Any,
    extra: dict[str, Any] | None = None,
    height: int = 0,
    share_x: bool = False,
    frames: list[dict[str, Any]] | None = None,
) -> str:
    """A div and its figure as JSON in a script tag, rendered by the page's script.

    ``share_x``: the first trace's ``x`` (the time axis) is embedded once, as ``extra.x``,
    and the page's script gives it back to every trace that had the same (half the bytes).
    ``frames``: the figure's animation frames as plain dicts (arrays as :func:`typed`),
    set beside the figure, not validated by plotly.py."""
    from plotly.io.json import to_json_plotly

    data = fig.to_plotly_json()  # arrays as base64 typed-array specs already
    if frames is not None:
        data["frames"] = frames
    extra = dict(extra or {})
    if share_x and data["data"]:
        x = data["data"][0].get("x")
        for trace in data["data"]:
            if trace.get("x") == x:
                del trace["x"]
        extra["x"] = x
    spec = to_json_plotly({"fig": data, "extra": extra})
    spec = spec.replace("</", "<\\/")  # no "</script>" inside the tag (valid JSON escape)
    style = f' style="height:{height}px"' if height else ""
    return (
        f'<div class="plot" id="{div_id}"{style}></div>\n'
        f'<script type="application/json" data-plot="{div_id}">{spec}</script>'
    )


def mark_faults(
    fig: Any, marks: Sequence[Any], rows: int, cols: int, t_end: float, joints: bool
) -> None:
    """Vertical lines at the fault onsets (dashed) and ends (dotted) in [0, t_end], labels
    on the top row (``"friction"``, ``"torque_bias ends"``). ``joints``: the columns are
    the joints (column c is joint c), and a fault is marked only in those it acts on.

    The lines and labels are what ``fig.add_vline(..., row, col, annotation_text=...)``
    makes, set in one go: each ``add_vline`` validates every shape already there, which
    made the marks of a 6-joint arm's report take seconds (quadratic in their number)."""
    shapes, notes = [], []
    for m in marks:
        for t, dash, label in ((m.onset, "dash", m.label), (m.end, "dot", f"{m.label} ends")):
            if not (math.isfinite(t) and 0.0 <= t <= t_end):
                continue
            for r in range(1, rows + 1):
                for c in range(1, cols + 1):
                    if joints and not m.acts_on(c):
                        continue
                    sub = fig.get_subplot(r, c)
                    x, y = (a.plotly_name.replace("axis", "") for a in (sub.xaxis, sub.yaxis))
                    line = {**_FAULT_LINE, "dash": dash}
                    shapes.append({"type": "line", "x0": t, "x1": t, "xref": x, "y0": 0, "y1": 1,
                                   "yref": f"{y} domain", "line": line})  # fmt: skip
                    if r == 1:
                        notes.append({"text": label, "x": t, "xref": x, "xanchor": "left",
                                      "y": 1, "yref": f"{y} domain", "yanchor": "top",
                                      "showarrow": False, "font": {"size": 10}})  # fmt: skip
    fig.update_layout(shapes=[*fig.layout.shapes, *shapes],
                      annotations=[*fig.layout.annotations, *notes])  # fmt: skip


# --------------------------------------------------------------------------- the page

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;
max-width:1500px;padding:8px 24px 40px;color:#222}
h1{font-size:1.5em;margin:.6em 0 .2em} h2{font-size:1.15em;margin:1.6em 0 .4em;
border-bottom:1px solid #ddd;padding-bottom:.2em} .lead{margin:.2em 0 .8em;color:#444}
table{border-collapse:collapse;margin:.4em 0;font-size:.9em}
td,th{border:1px solid #ddd;padding:3px 8px} th{background:#f4f4f8}
table.num td{text-align:right;font-variant-numeric:tabular-nums}
table.facts th{display:none} table.facts td:first-child{font-weight:600;background:#fafafa}
pre{background:#f7f7f7;padding:8px;overflow:auto;font-size:.82em;max-height:480px}
details{margin:.3em 0} summary{cursor:pointer;color:#1f4f8f}
.hint{color:#666;font-size:.85em;margin:.2em 0} .plot{width:100%}
#ftcarm-status{position:fixed;right:6px;bottom:4px;font-size:11px;color:#999}
"""

# Renders every figure, counts the ones drawn, links the time plots to the 3D view, and
# records errors: the browser test reads #ftcarm-status (data-rendered, data-errors).
_APP_JS = r"""
(function () {
  var status = document.getElementById("ftcarm-status");
  var config = {responsive: true, displaylogo: false};
  var specs = Array.prototype.slice.call(document.querySelectorAll("script[data-plot]"));
  var scene = null, frameTimes = null, current = null;
  function drawn(gd) {
    var fl = gd && gd._fullLayout;
    if (!fl) return false;
    if (fl.scene) return !!(fl.scene._scene && fl.scene._scene.glplot);  // WebGL context made
    if (gd.querySelector(".main-svg .trace")) return true;  // SVG traces drawn
    return !!(fl._glcanvas && fl._glcanvas.size() && gd.querySelector("canvas"));  // scattergl
  }
  function nearest(t) {
    var lo = 0, hi = frameTimes.length - 1;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (frameTimes[mid] <= t) lo = mid; else hi = mid;
    }
    return (Math.abs(frameTimes[hi] - t) < Math.abs(frameTimes[lo] - t)) ? hi : lo;
  }
  function goTo(t) {
    if (!scene || !frameTimes || typeof t !== "number" || !isFinite(t)) return Promise.resolve();
    var k = String(nearest(t));
    if (k === current) return Promise.resolve();
    current = k;
    return Plotly.animate(scene, [k], {mode: "immediate", frame: {duration: 0, redraw: true},
                                       transition: {duration: 0}})
      .then(function () { status.dataset.frame = k; });
  }
  window.ftcarmGoTo = goTo;
  var jobs = specs.map(function (el) {
    var spec = JSON.parse(el.textContent), div = document.getElementById(el.dataset.plot);
    var fig = spec.fig, extra = spec.extra || {};
    if (extra.x) fig.data.forEach(function (tr) { if (tr.x === undefined) tr.x = extra.x; });
    return Plotly.newPlot(div, fig.data, fig.layout || {}, config).then(function (gd) {
      if (extra.frame_times && fig.frames) {
        scene = gd; frameTimes = extra.frame_times;
        return Plotly.addFrames(gd, fig.frames).then(function () { return gd; });
      }
      if (extra.link) {
        var follow = function (ev) {
          var p = ev && ev.points && ev.points[0];
          if (p) goTo(typeof p.x === "number" ? p.x : Number(p.x));
        };
        gd.on("plotly_hover", follow);
        gd.on("plotly_click", follow);
      }
      return gd;
    });
  });
  Promise.all(jobs).then(function (gds) {
    var n = gds.filter(drawn).length;
    status.dataset.rendered = String(n);
    status.dataset.rects = JSON.stringify(gds.map(function (gd) {
      var r = gd.getBoundingClientRect();
      return [gd.id, Math.round(r.left + window.scrollX), Math.round(r.top + window.scrollY),
              Math.round(r.width), Math.round(r.height)];
    }));
    status.textContent = n + " of " + specs.length + " plots rendered";
    var m = /[#&]t=([0-9.eE+-]+)/.exec(window.location.hash);
    return m ? goTo(parseFloat(m[1])) : null;
  }).catch(function (e) {
    window.ftcarmErrors.push("render: " + (e && e.stack || e));
  }).then(function () {
    status.dataset.errors = window.ftcarmErrors.join(" | ");
    status.dataset.done = "1";
  });
})();
"""

# First in <head>: catches errors of everything after it, plotly.js included.
_ERRORS_JS = r"""
window.ftcarmErrors = [];
window.addEventListener("error", function (e) {
  window.ftcarmErrors.push(String(e.message || e));
});
window.addEventListener("unhandledrejection", function (e) {
  window.ftcarmErrors.push("unhandled rejection: " + String(e.reason));
});
(function () {
  var original = console.error;
  console.error = function () {
    window.ftcarmErrors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    return original.apply(console, arguments);
  };
})();
"""


def page(title: str, body: str) -> str:
    from plotly.offline import get_plotlyjs

    n_plots = body.count('<div class="plot"')
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>ftcarm report: {esc(title)}</title>\n"
        f"<script>{_ERRORS_JS}</script>\n"
        f"<style>{_CSS}</style>\n"
        f"<script>{get_plotlyjs()}</script>\n"
        "</head>\n<body>\n"
        f'<div id="ftcarm-status" data-expected="{n_plots}" data-rendered="0" data-errors="">'
        "rendering…</div>\n"
        f"{body}\n"
        f"<script>{_APP_JS}</script>\n"
        "</body>\n</html>\n"
    )
