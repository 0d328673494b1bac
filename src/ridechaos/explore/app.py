"""`ridechaos explore`: a local panel/bokeh app over :mod:`ridechaos.explore.compute`.

One page: the overview (an orbit diagram over the frequency, or a sweep file or map store given with
``--open``; a click selects the value), the detail of the selected configuration (time series, phase portrait,
Poincare section, spectrum, the regime and validity flags, the largest exponent on request), the sliders and
inputs of the main keys, and the exports (the configuration as TOML, the detail as the command line's NetCDF).

Each browser session has one worker thread: a change starts a computation with a new generation number, a
computation whose number is no longer the latest is skipped or its result dropped, so a new request cancels the
old (a compiled kernel already running finishes its ~0.1 s first).  Bad input (a value out of range, an unknown
key) shows a message on the page; the server keeps going.  The page loads bokeh's and panel's scripts from the
server itself (``BOKEH_RESOURCES=server``), so it needs no network.
"""

from __future__ import annotations

import io
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np

from ..config import Config, ConfigError

__all__ = ["SLIDERS", "build_app", "serve"]

#: The sliders: (key, label, start, end, step).  Stop and controller keys show when they apply.
SLIDERS = (
    ("road.frequency", "frequency f [Hz]", 0.5, 10.0, 0.005),
    ("road.amplitude", "amplitude A [m]", 0.0, 0.15, 0.001),
    ("road.phase", "front/rear phase [rad]", 0.0, 2 * math.pi, 0.01),
    ("nonlinear.kf2_cubic", "front cubic stiffness [N/m^3]", 0.0, 3e6, 1e4),
    ("nonlinear.kr2_cubic", "rear cubic stiffness [N/m^3]", 0.0, 3e6, 1e4),
    ("nonlinear.cf2_cubic", "front cubic damping [N s^3/m^3]", 0.0, 2e4, 100.0),
    ("nonlinear.cr2_cubic", "rear cubic damping [N s^3/m^3]", 0.0, 2e4, 100.0),
)
STOP_SLIDERS = (
    ("stops.jounce_clearance", "bump-stop clearance [m]", 0.005, 0.2, 0.005),
    ("stops.rebound_clearance", "rebound-stop clearance [m]", 0.005, 0.3, 0.005),
    ("stops.damping", "stop damping [N s/m]", 0.0, 2e4, 100.0),
)


def _value(text: str):
    """A TOML value (number, boolean, quoted string), or the bare text as a string."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _snap(slider, v: float) -> None:
    """Set ``slider`` to the value of its step grid nearest v (inside its range)."""
    k = round((min(max(v, slider.start), slider.end) - slider.start) / slider.step)
    slider.value = float(round(slider.start + k * slider.step, 12))


def _bokeh():
    from bokeh.models import ColumnDataSource, Span
    from bokeh.plotting import figure

    return ColumnDataSource, Span, figure


class Explorer:
    """The state and widgets of one browser session."""

    def __init__(self, config: Config, overview=None, *, doc=None, autorun: bool = True):
        import panel as pn

        ColumnDataSource, Span, figure = _bokeh()
        self.pn = pn
        self.base = config
        self.doc = doc
        self.autorun = autorun  # a change reruns the detail (off: only submit() does, as the tests drive it)
        self.generation = 0
        self.lock = threading.Lock()
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ridechaos-explore")
        self.current = None  # the last Detail shown
        self.last_wall = math.nan

        # -- inputs --------------------------------------------------------------------------------------
        self.sliders = {}
        for key, label, lo, hi, step in SLIDERS + STOP_SLIDERS:
            v = float(config[key])
            digits = max(0, -math.floor(math.log10(step))) if step < 1 else 0
            self.sliders[key] = pn.widgets.FloatSlider(label=label, start=min(lo, v), end=max(hi, v), step=step,
                                                       value=v, sizing_mode="stretch_width",
                                                       format="0." + "0" * digits if digits else "0")
        self.contact = pn.widgets.Select(label="tire contact", options=["unilateral", "bilateral"],
                                         value=config.nonlinear.tire_contact)
        self.stops = pn.widgets.Checkbox(label="bump and rebound stops", value=bool(config.stops.enabled))
        from ..registry import controllers

        names = ["passive"] + [n for n in controllers() if n != "passive"]
        # the passive car first (the configuration's controller is one choice away)
        self.controller = pn.widgets.Select(label="controller", options=names, value="passive")
        self.on_periods = pn.widgets.IntSlider(label="switch-on after [periods]", start=0, end=400, step=10,
                                               value=int(config.control.on_periods))
        self.extra = pn.widgets.TextAreaInput(label="more settings (key = value, one a line)", height=80,
                                              placeholder="vehicle.mb = 1250", value="")
        self.message = pn.pane.Alert("", alert_type="danger", visible=False, css_classes=["rc-message"])
        for w in list(self.sliders.values()) + [self.contact, self.stops, self.controller, self.on_periods,
                                                 self.extra]:
            w.param.watch(self._changed, "value")
        self.stop_box = pn.Column(*(self.sliders[k] for k, *_ in STOP_SLIDERS), visible=self.stops.value)
        self.gains = {}  # the selected controller's own real keys, as inputs (rebuilt when it changes)
        self.gain_box = pn.Column(self.on_periods, visible=False)
        self._gain_inputs()

        # -- overview ------------------------------------------------------------------------------------
        self.overview = overview
        self.ov_source = ColumnDataSource(dict(x=[], y=[]))
        ov = figure(height=260, sizing_mode="stretch_width", tools="tap,pan,wheel_zoom,box_zoom,reset",
                    title="overview: click a value", x_axis_label="road.frequency [Hz]", name="rc-overview")
        self.ov_fig = ov
        self.ov_mark = Span(location=float(config.road.frequency), dimension="height", line_color="red",
                            line_width=1.5)
        ov.add_layout(self.ov_mark)
        from bokeh.events import Tap

        ov.on_event(Tap, self._tapped)
        self._draw_overview(ov)

        # -- detail --------------------------------------------------------------------------------------
        self.src_t = ColumnDataSource(dict(t=[], x_b=[], theta=[]))
        self.src_ph = ColumnDataSource(dict(x=[], v=[]))
        self.src_pc = ColumnDataSource(dict(x=[], v=[]))
        self.src_sp = ColumnDataSource(dict(f=[], p=[]))
        ft = figure(height=230, sizing_mode="stretch_width", title="time series (last periods)",
                    x_axis_label="t [s]", y_axis_label="x_b [m]")
        ft.line("t", "x_b", source=self.src_t, color="#1f77b4", legend_label="x_b [m]")
        ft.line("t", "theta", source=self.src_t, color="#d62728", legend_label="theta [rad]")
        ft.legend.location = "top_left"
        fp = figure(height=230, sizing_mode="stretch_width", title="phase portrait (last half)",
                    x_axis_label="x_b [m]", y_axis_label="v_b [m/s]")
        fp.line("x", "v", source=self.src_ph, color="#555555", line_width=0.6)
        fc = figure(height=230, sizing_mode="stretch_width", title="Poincare section (stroboscopic)",
                    x_axis_label="x_b [m]", y_axis_label="v_b [m/s]")
        fc.scatter("x", "v", source=self.src_pc, size=4, color="#2ca02c")
        fs = figure(height=230, sizing_mode="stretch_width", title="spectrum of x_b (Welch)", y_axis_type="log",
                    x_axis_label="f [Hz]", y_axis_label="PSD [m^2/Hz]")
        fs.line("f", "p", source=self.src_sp, color="#9467bd")
        self.figs = (ft, fp, fc, fs)
        self.title = pn.pane.Markdown("", css_classes=["rc-title"])
        self.flags = pn.pane.Markdown("", css_classes=["rc-flags"])
        self.timing = pn.pane.Markdown("", css_classes=["rc-timing"])
        self.busy = pn.indicators.LoadingSpinner(value=False, size=24)
        self.lle_button = pn.widgets.Button(label="largest Lyapunov exponent (about 5 s)", color="primary")
        self.lle_button.on_click(self._lle)
        self.lle_text = pn.pane.Markdown("", css_classes=["rc-lle"])
        self.toml_download = pn.widgets.FileDownload(callback=self._toml_file, filename="explore.toml",
                                                     label="configuration (TOML)", color="default")
        self.nc_download = pn.widgets.FileDownload(callback=self._netcdf_file, filename="explore.nc",
                                                   label="detail (NetCDF)", color="default")
        self.command = pn.pane.Markdown("", css_classes=["rc-command"])

    # -- layout ---------------------------------------------------------------------------------------------
    def layout(self):
        pn = self.pn
        controls = pn.Column(
            pn.pane.Markdown("### ridechaos explore"), *(self.sliders[k] for k, *_ in SLIDERS), self.contact,
            self.stops, self.stop_box, self.controller, self.gain_box, self.extra, width=330)
        detail = pn.Column(
            self.message, pn.Row(self.title, self.busy), self.flags, self.timing,
            pn.GridBox(*(pn.pane.Bokeh(f, sizing_mode="stretch_width") for f in self.figs), ncols=2,
                       sizing_mode="stretch_width"),
            pn.Row(self.lle_button, self.lle_text), pn.Row(self.toml_download, self.nc_download), self.command,
            sizing_mode="stretch_width")
        return pn.Row(controls, pn.Column(pn.pane.Bokeh(self.ov_fig, sizing_mode="stretch_width"), detail,
                                          sizing_mode="stretch_width"), sizing_mode="stretch_width")

    def _gain_inputs(self):
        """One input per real ``[control]`` key the selected controller declares (its gains), the switch-on."""
        from ..registry import controller

        pn = self.pn
        name = self.controller.value
        self.gains = {}
        if name != "passive":
            for k in controller(name).keys:
                if k[1] != "float":
                    continue
                key = f"control.{k[0]}"
                w = pn.widgets.FloatInput(label=f"{k[0]} [{k[3]}]" if k[3] else k[0], value=float(self.base[key]),
                                          sizing_mode="stretch_width")
                w.param.watch(self._changed, "value")
                self.gains[key] = w
        note = [] if self.gains or name == "passive" else [
            pn.pane.Markdown(f"{name} declares no gains of its own: set its keys below (`ridechaos config`).")]
        self.gain_box.objects = [*self.gains.values(), *note, self.on_periods]
        self.gain_box.visible = name != "passive"

    # -- the configuration ----------------------------------------------------------------------------------
    def config(self) -> Config:
        """The configuration the inputs describe; ConfigError names what is wrong."""
        updates = {k: float(w.value) for k, w in self.sliders.items()}
        updates["nonlinear.tire_contact"] = self.contact.value
        updates["stops.enabled"] = bool(self.stops.value)
        updates["control.kind"] = self.controller.value
        updates["control.on_periods"] = int(self.on_periods.value)
        for key, w in self.gains.items():
            if w.value is None:
                raise ConfigError(f"{key}: give a number")
            updates[key] = float(w.value)
        for i, line in enumerate(self.extra.value.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            key, sep, value = line.partition("=")
            if not sep:
                raise ConfigError(f"more settings, line {i}: expected key = value, got {line!r}")
            updates[key.strip()] = _value(value.strip())
        return self.base.replace(updates)

    # -- events ---------------------------------------------------------------------------------------------
    def _changed(self, event=None):
        self.stop_box.visible = bool(self.stops.value)
        if event is not None and event.obj is self.controller:
            self._gain_inputs()
        if self.autorun:
            self.submit()

    def _tapped(self, event):
        if event.x is None:
            return
        key = self.overview.key if self.overview is not None else "road.frequency"
        if key in self.sliders:
            _snap(self.sliders[key], event.x)  # reruns through the watcher
        if self.overview is not None and self.overview.key2 in self.sliders and event.y is not None:
            _snap(self.sliders[self.overview.key2], event.y)

    def submit(self):
        """Start the detail of the current inputs; any computation still queued or running is cancelled."""
        try:
            cfg = self.config()
        except (ConfigError, ValueError) as exc:
            self._show_error(str(exc))
            return
        with self.lock:
            self.generation += 1
            gen = self.generation
        self.busy.value = True
        self.pool.submit(self._work, gen, cfg)

    def _work(self, gen, cfg):
        from .compute import detail

        if gen != self.generation:
            return  # a newer request came in while this one waited
        try:
            d = detail(cfg)
        except (ConfigError, ValueError, ArithmeticError) as exc:
            self._later(self._show_error, str(exc), gen)
            return
        except Exception as exc:  # the page must stay alive: any failure is a message
            self._later(self._show_error, f"{type(exc).__name__}: {exc}", gen)
            return
        if gen == self.generation:
            self._later(self._show, d, gen)

    def _later(self, fn, *args):
        if self.doc is not None:
            self.doc.add_next_tick_callback(partial(fn, *args))
        else:
            fn(*args)

    def _show_error(self, text, gen=None):
        if gen is not None and gen != self.generation:
            return
        self.message.object = text
        self.message.visible = True
        self.busy.value = False

    def _show(self, d, gen):
        if gen != self.generation:
            return
        self.current = d
        self.message.visible = False
        self.busy.value = False
        n = max(1, round(d.period / (d.t[1] - d.t[0]))) if d.t.size > 1 else 1
        last = slice(max(0, d.t.size - 10 * n), None)
        half = slice(d.t.size // 2, None)
        self.src_t.data = dict(t=d.t[last], x_b=d.y[last, 0], theta=d.y[last, 1])
        self.src_ph.data = dict(x=d.y[half, 0], v=d.y[half, 4])
        k = d.strobe.shape[0] // 2
        self.src_pc.data = dict(x=d.strobe[k:, 0], v=d.strobe[k:, 4])
        f, p = d.spectrum
        keep = (f > 0) & (p > 0) if f.size else np.zeros(0, bool)
        self.src_sp.data = dict(f=f[keep], p=p[keep])
        self.title.object = f"## {d.title}"
        self.flags.object = ("**validity:** " + "; ".join(d.flags)) if d.flags else "**validity:** within the " \
                                                                                    "model's range"
        self.timing.object = f"computed in {d.wall_s:.3f} s ({d.t.size} samples); " + \
                             ("; ".join(d.reasons[:1]) if d.reasons else "")
        self.last_wall = d.wall_s
        self.command.object = f"reproduce: `{d.command()}`"
        self.ov_mark.location = float(d.config[self.overview.key]) if self.overview is not None and \
            self.overview.key in d.config.as_dict() else float(d.config.road.frequency)
        self.lle_text.object = ""

    def _lle(self, *_):
        from .compute import lyapunov_of

        try:
            cfg = self.config()
        except (ConfigError, ValueError) as exc:
            self._show_error(str(exc))
            return
        gen = self.generation
        self.lle_text.object = "computing the largest exponent ..."
        self.busy.value = True

        def run():
            try:
                lam, lo, hi = lyapunov_of(cfg)
                text = f"largest exponent {lam:.4g} 1/s (band [{lo:.4g}, {hi:.4g}])"
            except Exception as exc:  # shown, never raised into the server
                text = f"the exponent failed: {exc}"
            self._later(self._lle_done, text, gen)

        self.pool.submit(run)

    def _lle_done(self, text, gen):
        if gen == self.generation:  # a newer detail would have its own spinner and result
            self.lle_text.object = text
            self.busy.value = False

    # -- exports --------------------------------------------------------------------------------------------
    def _toml_file(self):
        try:
            return io.StringIO(self.config().to_toml())
        except (ConfigError, ValueError) as exc:
            self._show_error(str(exc))
            return io.StringIO("")

    def _netcdf_file(self):
        import tempfile
        from pathlib import Path

        from ..io import write_netcdf

        if self.current is None:
            return io.BytesIO(b"")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "explore.nc"
            write_netcdf(self.current.to_dataset(), path, command_line=["ridechaos", "explore"],
                         config=self.current.config)
            return io.BytesIO(path.read_bytes())

    def _draw_overview(self, fig):
        ov = self.overview
        if ov is None:
            return
        fig.xaxis.axis_label = ov.key
        if ov.image is not None:
            from bokeh.palettes import Category20

            pal = list(Category20[20])
            img = np.where(ov.image >= 0, ov.image, np.nan).astype(float)
            from bokeh.models import LinearColorMapper

            cm = LinearColorMapper(palette=pal, low=-0.5, high=19.5)
            dx, dy = ov.x[-1] - ov.x[0], ov.y2[-1] - ov.y2[0]
            fig.image(image=[img], x=ov.x[0], y=ov.y2[0], dw=dx, dh=dy, color_mapper=cm)
            fig.yaxis.axis_label = ov.key2
            fig.title.text = f"overview: regime map ({ov.source}); click a point"
            return
        xs = np.repeat(ov.x, ov.y.shape[1])
        ys = ov.y.ravel()
        ok = np.isfinite(ys)
        self.ov_source.data = dict(x=xs[ok], y=ys[ok])
        fig.scatter("x", "y", source=self.ov_source, size=2, color="black", alpha=0.6)
        fig.yaxis.axis_label = ov.quantity
        fig.title.text = f"overview: {ov.quantity} over {ov.key} ({ov.source}); click a value"


def build_app(config: Config, overview=None):
    """The page of one session (a panel layout); starts its first detail."""
    import panel as pn

    ex = Explorer(config, overview, doc=pn.state.curdoc)
    page = ex.layout()
    # the session's worker goes with the session (a closed tab leaves no thread behind)
    pn.state.on_session_destroyed(lambda _ctx: ex.pool.shutdown(wait=False, cancel_futures=True))
    ex.submit()
    page.explorer = ex
    return page


def serve(config: Config, *, port: int = 5006, host: str = "127.0.0.1", show: bool = True, overview=None,
          echo=print) -> None:
    """Serve the explorer on ``host``:``port`` until interrupted (prints its URL first)."""
    os.environ.setdefault("BOKEH_RESOURCES", "server")  # bokeh's scripts from this server: no CDN
    import panel as pn

    pn.extension(inline=True)
    url = f"http://{host}:{port}/"
    def page():
        return build_app(config, overview)

    local = host in ("127.0.0.1", "localhost", "::1")
    # on another address the page is meant for other machines, whose browsers send their own origin
    origins = [f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"] if local else ["*"]
    server = pn.serve({"/": page}, port=port, address=host, show=False, start=False, title="ridechaos explore",
                      websocket_origin=origins)
    echo(f"ridechaos explore: {url}  (Ctrl-C stops it)", flush=True) if echo is print else echo(url)
    if show:
        import webbrowser

        webbrowser.open(url)
    try:
        server.start()
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
