"""``report/explorer.html``: one self-contained page (no network, no script from elsewhere) with the report's
sweep as an orbit diagram, the regime map, and the precomputed detail of every swept frequency (time series,
phase portrait, Poincare section, spectrum, regime, validity).  A click on the sweep switches the detail.

The pictures are inline SVG drawn by a few dozen lines of plain JavaScript from the JSON embedded in the page:
an interactive plotting library inlined would be megabytes, and the page has only four kinds of line and
scatter plot to draw.
"""

from __future__ import annotations

import html
import json

import numpy as np

__all__ = ["explorer_data", "explorer_html", "write_explorer"]


def _r(a, digits=5):
    """A list of floats rounded to ``digits`` significant figures (None for non-finite)."""
    a = np.asarray(a, dtype=float).ravel()
    return [float(f"{v:.{digits}g}") if np.isfinite(v) else None for v in a]


def explorer_data(config, frequencies, *, periods: int = 200, y0s=None, progress=None) -> dict:
    """The detail of every frequency (:func:`ridechaos.explore.compute.detail` of the passive car, from rest or
    from the state ``y0s[i]`` at phase 0), thinned for the page: the last 5 periods of x_b and theta, the phase
    portrait of the last 20 periods, the stroboscopic samples of the last half, log10 of the spectrum of x_b up
    to 5 times the largest frequency."""
    from ..explore.compute import detail

    out = []
    cfg0 = config.replace({"control.kind": "passive"})
    for i, f in enumerate(frequencies):
        y0 = None if y0s is None or not np.all(np.isfinite(y0s[i])) else np.asarray(y0s[i], float)
        d = detail(cfg0.replace({"road.frequency": float(f)}), periods=periods, y0=y0)
        item = {"f": float(f), "regime": d.regime, "flags": list(d.flags), "success": bool(d.success),
                "reason": d.reasons[0] if d.reasons else ""}
        if d.success and d.t.size > 10:
            n = max(1, round(d.period / (d.t[1] - d.t[0])))
            last = slice(max(0, d.t.size - 5 * n), None, max(1, n // 50))
            ph = slice(max(0, d.t.size - 20 * n), None, max(1, n // 25))
            k = d.strobe.shape[0] // 2
            fr, p = d.spectrum
            keep = (fr > 0) & (p > 0) & (fr <= 5 * float(np.max(frequencies))) if fr.size else np.zeros(0, bool)
            item.update(t=_r(d.t[last] - d.t[last][0]), x_b=_r(d.y[last, 0]), theta=_r(d.y[last, 1]),
                        px=_r(d.y[ph, 0]), pv=_r(d.y[ph, 4]), sx=_r(d.strobe[k:, 0]), sv=_r(d.strobe[k:, 4]),
                        sf=_r(fr[keep]), sp=_r(np.log10(p[keep])))
        out.append(item)
        if progress is not None:
            progress(i + 1, len(frequencies))
    return {"details": out}


_SCRIPT = r"""
const D = JSON.parse(document.getElementById('rc-data').textContent);
const NS = 'http://www.w3.org/2000/svg';
function el(tag, attrs, parent) { const e = document.createElementNS(NS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]); if (parent) parent.appendChild(e); return e; }
function range(vs) { let lo = Infinity, hi = -Infinity; for (const v of vs) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  if (!(hi > lo)) { lo -= 1; hi += 1; } const pad = 0.05 * (hi - lo); return [lo - pad, hi + pad]; }
function plot(id, series, xl, yl) {
  const svg = document.getElementById(id); while (svg.firstChild) svg.removeChild(svg.firstChild);
  const W = 460, H = 250, L = 62, R = 10, T = 10, B = 38;
  const xs = [].concat(...series.map(s => s.x)), ys = [].concat(...series.map(s => s.y));
  const [x0, x1] = range(xs), [y0, y1] = range(ys);
  const sx = v => L + (v - x0) / (x1 - x0) * (W - L - R), sy = v => H - B - (v - y0) / (y1 - y0) * (H - T - B);
  el('rect', {x: L, y: T, width: W - L - R, height: H - T - B, fill: '#fff', stroke: '#999'}, svg);
  for (let i = 0; i <= 4; i++) { const xv = x0 + i * (x1 - x0) / 4, yv = y0 + i * (y1 - y0) / 4;
    el('text', {x: sx(xv), y: H - B + 14, 'font-size': 10, 'text-anchor': 'middle'}, svg).textContent = xv.toPrecision(3);
    el('text', {x: L - 4, y: sy(yv) + 3, 'font-size': 10, 'text-anchor': 'end'}, svg).textContent = yv.toPrecision(3); }
  el('text', {x: (L + W) / 2, y: H - 4, 'font-size': 11, 'text-anchor': 'middle'}, svg).textContent = xl;
  el('text', {x: 12, y: (T + H - B) / 2, 'font-size': 11, 'text-anchor': 'middle',
              transform: `rotate(-90 12 ${(T + H - B) / 2})`}, svg).textContent = yl;
  const out = [];
  for (const s of series) {
    if (s.dots) { s.x.forEach((v, i) => { if (v !== null && s.y[i] !== null) {
        const c = el('circle', {cx: sx(v), cy: sy(s.y[i]), r: s.r || 2, fill: s.color}, svg);
        if (s.index) c.setAttribute('data-i', s.index[i]);
        out.push(c); } }); }
    else { let d = ''; s.x.forEach((v, i) => { if (v !== null && s.y[i] !== null) d += (d ? 'L' : 'M') + sx(v).toFixed(1) + ',' + sy(s.y[i]).toFixed(1); });
      el('path', {d: d, fill: 'none', stroke: s.color, 'stroke-width': 1}, svg); } }
  return out; }
function show(i) {
  const d = D.details[i];
  document.getElementById('rc-title').textContent = `f = ${d.f.toPrecision(4)} Hz: ${d.regime}`;
  document.getElementById('rc-flags').textContent = d.flags.length ? 'validity: ' + d.flags.join('; ') : 'validity: within the model\u2019s range';
  document.getElementById('rc-reason').textContent = d.reason;
  if (!d.t) { ['rc-time', 'rc-phase', 'rc-section', 'rc-spectrum'].forEach(id => plot(id, [], '', '')); return; }
  plot('rc-time', [{x: d.t, y: d.x_b, color: '#1f77b4'}, {x: d.t, y: d.theta, color: '#d62728'}], 't [s] (last 5 periods)', 'x_b [m], theta [rad]');
  plot('rc-phase', [{x: d.px, y: d.pv, color: '#555'}], 'x_b [m]', 'v_b [m/s]');
  plot('rc-section', [{x: d.sx, y: d.sv, color: '#2ca02c', dots: true, r: 2.5}], 'x_b [m] (stroboscopic)', 'v_b [m/s]');
  plot('rc-spectrum', [{x: d.sf, y: d.sp, color: '#9467bd'}], 'f [Hz]', 'log10 PSD of x_b [m^2/Hz]');
  document.querySelectorAll('#rc-sweep circle').forEach(c => c.setAttribute('stroke', +c.getAttribute('data-i') === i ? 'red' : 'none'));
}
const S = D.sweep, xs = [], ys = [], idx = [];
S.f.forEach((f, i) => S.samples[i].forEach(v => { xs.push(f); ys.push(v); idx.push(i); }));
plot('rc-sweep', [{x: xs, y: ys, color: '#000', dots: true, r: 2.2, index: idx}], S.key, S.quantity);
// a click anywhere on the sweep selects the swept frequency nearest it (its points are closer than a pointer)
(function () {
  const svg = document.getElementById('rc-sweep'), W = 460, L = 62, R = 10;
  const [x0, x1] = range(xs);
  svg.querySelectorAll('circle').forEach(c => { c.style.pointerEvents = 'none'; });
  svg.style.cursor = 'crosshair';
  svg.addEventListener('click', ev => {
    const p = svg.createSVGPoint(); p.x = ev.clientX; p.y = ev.clientY;
    const q = p.matrixTransform(svg.getScreenCTM().inverse());
    const f = x0 + (q.x - L) / (W - L - R) * (x1 - x0);
    let best = 0;
    S.f.forEach((v, i) => { if (Math.abs(v - f) < Math.abs(S.f[best] - f)) best = i; });
    show(best);
  });
})();
if (D.map) {
  const M = D.map, svg = document.getElementById('rc-map'), W = 460, H = 250, L = 62, B = 38, T = 10, R = 10;
  const nx = M.x.length, ny = M.y.length, cw = (W - L - R) / nx, ch = (H - T - B) / ny;
  const pal = ['#1f77b4','#aec7e8','#ff7f0e','#ffbb78','#2ca02c','#98df8a','#d62728','#ff9896','#9467bd','#c5b0d5','#8c564b','#c49c94','#e377c2','#f7b6d2','#7f7f7f','#c7c7c7','#bcbd22','#dbdb8d','#17becf','#9edae5'];
  for (let j = 0; j < ny; j++) for (let i = 0; i < nx; i++) { const v = M.regime[j][i];
    if (v !== null && v >= 0) el('rect', {x: L + i * cw, y: H - B - (j + 1) * ch, width: cw + 0.5, height: ch + 0.5, fill: pal[v % 20]}, svg); }
  el('text', {x: (L + W) / 2, y: H - 4, 'font-size': 11, 'text-anchor': 'middle'}, svg).textContent = M.xkey + ` ${M.x[0].toPrecision(3)} .. ${M.x[nx - 1].toPrecision(3)}`;
  el('text', {x: 12, y: (T + H - B) / 2, 'font-size': 11, 'text-anchor': 'middle', transform: `rotate(-90 12 ${(T + H - B) / 2})`}, svg).textContent = M.ykey + ` ${M.y[0].toPrecision(3)} .. ${M.y[ny - 1].toPrecision(3)}`;
  const present = [...new Set(M.regime.flat().filter(v => v !== null && v >= 0))];
  document.getElementById('rc-map-legend').textContent = present.map(v => `${M.labels[v]}`).join(' \u00b7 ');
}
show(0);
"""


def explorer_html(data: dict, *, title: str = "ridechaos explorer") -> str:
    """The page for ``data``: ``{"sweep": {"key", "quantity", "f": [...], "samples": [[...], ...]}, "details":
    [...] (:func:`explorer_data`), "map": {"xkey", "ykey", "x", "y", "regime" (ny x nx), "labels"} or None}``."""
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'">
<style>body{{font-family:sans-serif;margin:16px;color:#222}} .grid{{display:grid;grid-template-columns:repeat(2,470px);gap:8px}}
svg{{width:460px;height:250px;background:#fafafa}} h1{{font-size:20px}} #rc-title{{font-size:18px;font-weight:bold}}</style>
</head><body>
<h1>{html.escape(title)}</h1>
<p>Click the sweep to see the run at the swept frequency nearest the click. Everything on this page is in this file: it needs no
network. The live version with sliders is <code>ridechaos explore</code>.</p>
<div class="grid"><div><b>sweep</b><svg id="rc-sweep"></svg></div>
<div><b>regime map</b><svg id="rc-map"></svg><div id="rc-map-legend" style="font-size:11px"></div></div></div>
<p id="rc-title"></p><p id="rc-flags"></p><p id="rc-reason" style="font-size:12px;color:#555"></p>
<div class="grid"><svg id="rc-time"></svg><svg id="rc-phase"></svg><svg id="rc-section"></svg><svg id="rc-spectrum"></svg></div>
<script type="application/json" id="rc-data">{blob}</script>
<script>{_SCRIPT}</script>
</body></html>
"""


def write_explorer(path, data: dict, **kw) -> None:
    """Write :func:`explorer_html` atomically."""
    from pathlib import Path

    from ..io import atomic_path

    with atomic_path(Path(path)) as tmp:
        Path(tmp).write_text(explorer_html(data, **kw), encoding="utf-8")
