"""The API functions the thin CLI calls (and the report may): request checks, table rows and files, output size
estimates.  Each is exercised directly here; the commands that call them are tested in test_cli.py."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.config import ConfigError
from ridechaos.control.study import METRIC_TABLE_KEYS, check_stability, controller_names, metrics_row
from ridechaos.io import write_table
from ridechaos.studies import sizes
from ridechaos.studies.maps import check_request, parse_axis, parse_quantities, parse_range


def test_controller_names_come_from_compare_then_controller_then_the_config():
    cfg = rc.default_config()
    assert controller_names(cfg) == [cfg.control.kind]
    assert controller_names(cfg, "skyhook") == ["skyhook"]
    assert controller_names(cfg, "skyhook", "passive, pyragas") == ["passive", "pyragas"]
    with pytest.raises(ConfigError, match="names a controller twice"):
        controller_names(cfg, compare="pyragas,pyragas")
    with pytest.raises(ConfigError, match="--compare"):
        controller_names(cfg, compare="pyragas,pyragos")


def test_a_metrics_row_has_one_column_per_side_and_names_the_undefined():
    m = {"settling_time_s": 3.5, "force_rms_n": {"front": 10.0, "rear": 20.0}, "chaos_removed": True,
         "undefined": {"power_paper_eq14_w.front": "the run failed", "not_a_column": "x"}, "extra": 1}
    row = metrics_row(m)
    assert row["force_rms_n_front"] == 10.0 and row["force_rms_n_rear"] == 20.0
    assert row["settling_time_s"] == 3.5 and "extra" not in row
    assert row["undefined"] == "power_paper_eq14_w.front"
    assert set(METRIC_TABLE_KEYS) - {"force_rms_n"} <= set(row)  # every other key gets a column (None if absent)


def test_a_table_is_written_as_csv_and_as_markdown(tmp_path):
    rows = [{"controller": "a", "x": 1.234567, "ok": True}, {"controller": "b", "x": float("nan"), "ok": False}]
    write_table(rows, tmp_path / "t.csv")
    write_table(rows, tmp_path / "t.md")
    with open(tmp_path / "t.csv", newline="") as fh:
        back = list(csv.DictReader(fh))
    assert [r["controller"] for r in back] == ["a", "b"] and float(back[0]["x"]) == 1.234567
    md = (tmp_path / "t.md").read_text().splitlines()
    assert md[0] == "| controller | x | ok |" and md[2] == "| a | 1.235 | True |" and len(md) == 4


def test_the_stability_check_counts_the_map_points():
    cfg = rc.default_config()
    assert check_stability(cfg, "pyragas") == 0
    assert check_stability(cfg, "pyragas", kv_heave=np.zeros(3), kv_pitch=np.zeros(4)) == 12
    assert check_stability(cfg, "pyragas", kv_pitch=np.zeros(4), tau_periods=np.ones(5)) == 20
    with pytest.raises(ConfigError, match="give both"):
        check_stability(cfg, "pyragas", kv_heave=np.zeros(3))


@pytest.mark.parametrize("text,fragment", [("1:2", "START:STOP:COUNT"), ("1:nan:3", "finite"),
                                           ("1:2:1", "one point"), ("2:2:3", "empty range"), ("0:1:0", "COUNT")])
def test_a_bad_range_is_refused(text, fragment):
    with pytest.raises(ConfigError, match=fragment):
        parse_range(text, "--kv-heave")


def test_a_map_request_is_checked_before_any_work():
    x, y = parse_axis("road.frequency=3:4:2", "--x"), parse_axis("road.amplitude=0.05:0.08:2", "--y")
    assert parse_quantities(" regime, lle ,") == ("regime", "lle")
    assert check_request(("regime",), "passive", 16, x=x, y=y) is None
    for qs, periods, kw, fragment in [(("regime", "regime"), 16, {}, "twice"), (("regime",), 15, {}, "periods >= 16"),
                                      (("regime",), 16, {"y": x}, "different keys")]:
        with pytest.raises(ConfigError, match=fragment):
            check_request(qs, None, periods, **({"x": x, "y": y} | kw))


def test_output_size_estimates_follow_the_written_layout():
    cfg = rc.default_config()
    h = 1.0 / cfg.road.frequency / cfg.solver.steps_per_period
    # time, 8 states and 8 outputs as float64 per kept step, plus the metadata allowance
    assert sizes.trajectory_bytes(cfg, 10, None, 1) == pytest.approx((10 / cfg.road.frequency / h + 1) * 136
                                                                     + sizes.SMALL_BYTES)
    assert sizes.trajectory_bytes(cfg, 10, None, 4) < sizes.trajectory_bytes(cfg, 10, None, 1)
    assert sizes.trajectory_bytes(cfg, None, float("nan"), 1) == sizes.SMALL_BYTES  # simulate names the problem
    assert sizes.sweep_bytes(cfg.replace({"sweep.num": 20})) == 2 * sizes.sweep_bytes(cfg.replace({"sweep.num": 10})) \
        - sizes.SMALL_BYTES
    assert sizes.robustness_bytes(cfg, 0) == sizes.SMALL_BYTES
