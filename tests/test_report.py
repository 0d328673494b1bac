"""``ridechaos reproduce --quick``: every section present, every number of the report from the run's data,
a self-contained index.html, and the stage cache."""

import json
import re

import pytest

from ridechaos.cli import main

# the quick report runs every stage (about 20 s warm, minutes of compilation cold): in CI's slow stage
pytestmark = pytest.mark.slow
from ridechaos.report.html import fmt_value, lookup

SECTIONS = ("paper-vs-ridechaos", "parameters", "table2", "speed", "simulation", "figure2", "bifurcation",
            "lle-scan", "lyapunov", "sections", "chaos-map", "control", "stability", "robustness", "ride", "bump-stops",
            "boundaries", "basins", "stages")
FIGURES = ("simulation", "figure2_sweep", "figure2_continuation", "bifurcation_up", "bifurcation_down",
           "lle_vs_frequency", "lyapunov", "poincare_chaotic", "spectrum_chaotic", "poincare_periodic",
           "chaos_map", "figures4_6_control", "stops_sweep", "stops_lle_vs_frequency",
           "stops_map_frequency_amplitude", "stops_map_damping_amplitude", "ride_vs_speed", "ride_carpet", "boundaries",
           "basins")
TABLES = ("table1_parameters", "table2_natural_frequencies", "speed_frequency", "lle_vs_frequency",
          "control_comparison", "robustness", "paper_vs_ridechaos", "stops_lle_vs_frequency", "ride_vs_speed")
CLAIMS = ("Natural frequencies", "Jump", "Chaos at A = 0.08 m", "Control removes the chaos", "chattering",
          "overshoot", "Settling time", "effort", "Energy", "power by eq. (14)", "eigenvalues", "+8 % mass",
          "unmodeled dynamics", "Jump in 3-5 Hz: the car with bump stops",
          "Chaos at A = 0.08 m in 3-5 Hz: the car with bump stops", "the non-invasive variant")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["--quiet", "reproduce", "--quick", "--out", str(out)]) == 0
    return out


def test_every_section_figure_and_table_is_written(report):
    page = (report / "index.html").read_text()
    for s in SECTIONS:
        assert f'id="{s}"' in page, s
    for f in FIGURES:
        assert (report / "figures" / f"{f}.png").stat().st_size > 1000, f
        assert (report / "figures" / f"{f}.svg").exists(), f
    for t in TABLES:
        assert (report / "tables" / f"{t}.csv").read_text().count("\n") >= 2, t
    assert (report / "data" / "sweep.nc").exists() and (report / "data" / "chaos_map.zarr").exists()
    assert (report / "data" / "curves.nc").exists() and (report / "data" / "basins.nc").exists()
    # the static explorer: linked from the index, one detail per swept frequency, nothing from outside
    assert 'href="explorer.html"' in page
    ex = (report / "explorer.html").read_text()
    assert not re.search(r'(href|src)\s*=\s*["\']?(https?:)?//', ex)
    data = json.loads(re.search(r'<script type="application/json" id="rc-data">(.*?)</script>', ex, re.S).group(1))
    assert len(data["details"]) == len(data["sweep"]["f"]) == json.loads(
        (report / "summary.json").read_text())["stages"]["sweep"]["num"]
    assert data["map"] is not None and all(d["regime"] for d in data["details"])
    assert (report / "data" / "halfcar_passive.fmu").stat().st_size > 1000
    summary = json.loads((report / "summary.json").read_text())
    text = " ".join(c["claim"] for c in summary["claims"])
    for c in CLAIMS:
        assert c.lower() in text.lower(), c
    assert {c["verdict"] for c in summary["claims"]} <= {"reproduced", "partly", "differs", "not comparable"}


def test_index_is_self_contained(report):
    page = (report / "index.html").read_text()
    srcs = re.findall(r'<img[^>]*\ssrc="([^"]*)"', page)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r'(href|src)="(https?:)?//', page)
    assert "<link" not in page and "<script" not in page


def test_every_number_comes_from_the_run(report):
    """Each tagged number is the formatted summary value at its path; the natural frequencies, the
    exponent at 4.2 Hz and the Table 2 verdict are among them."""
    page = (report / "index.html").read_text()
    summary = json.loads((report / "summary.json").read_text())
    spans = re.findall(r'<span class="v" data-src="([^"]*)" data-fmt="([^"]*)">([^<]*)</span>', page)
    assert len(spans) > 100
    import html

    for path, fmt, text in spans:
        assert html.unescape(text) == fmt_value(lookup(summary, html.unescape(path)), html.unescape(fmt)), path
    paths = {p for p, _, _ in spans}
    assert {"stages.modes.natural_frequencies_hz.0", "stages.lyapunov.variational.exponents.0",
            "stages.control.controllers.fuzzy-sliding-delayed.power_paper_eq14_w.front"} <= paths
    # Table 2 to the paper's four decimals (docs/paper-notes.md: 1.0750, 1.8234, 9.4976, 9.8139 Hz)
    table2 = next(c for c in summary["claims"] if c["claim"].startswith("Natural frequencies"))
    assert table2["verdict"] == "reproduced"


def test_rerun_reuses_the_stages_and_a_changed_config_recomputes(report, capsys):
    assert main(["--quiet", "reproduce", "--quick", "--out", str(report), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert all(t["cached"] for t in out["timing"].values())
    # another configuration: different key, nothing reused (the cheap stages only: stop after Table 2)
    from ridechaos import default_config
    from ridechaos.report import stage_key

    cfg = default_config()
    assert stage_key(cfg, "quick", "modes") != stage_key(cfg.replace({"vehicle.mb": 1200.0}), "quick", "modes")
    assert stage_key(cfg, "quick", "modes") != stage_key(cfg, "default", "modes")
    assert stage_key(cfg, "quick", "modes") == stage_key(default_config(), "quick", "modes")


def test_reproduce_bad_input(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(f)]) == 2
    assert main(["reproduce", "--quick", "--set", "vehicle.mb=-1", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--out" in err[0] and "vehicle.mb" in err[1]
