"""An external plant FMU with ridechaos's law in the loop (fmu/plant.py, `control --plant`): ridechaos's own
exported passive FMU as the plant, Pyragas in the loop, against the internal closed loop."""

import json

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.errors import ConfigError

pytest.importorskip("fmpy")


def exact(cfg):
    """The configuration on the exact single-trajectory kernel: the FMU's C is bit for bit with it (the
    default ``solver.trajectory = "fast"`` rounds otherwise, tests/test_registers.py)."""
    return cfg.replace({"solver.trajectory": "exact"})


def _fmu(tmp_path, cfg, name="plant.fmu"):
    from ridechaos.fmu.export import export_fmu

    return export_fmu(cfg, tmp_path / name)


@pytest.mark.slow  # two runs through fmpy at 40-50 us a step (about 6 s); .ci/run's slow stage runs it
def test_own_fmu_as_plant_holds_the_internal_loops_orbit(tmp_path):
    """The passive FMU as the plant, Pyragas sampled at each step (4.2 Hz, 20 periods off, 60 on), against
    `simulate_controlled`:

    * until the switch-on the loop applies no force: the states equal the internal run's bit for bit;
    * the law acts on samples held over each step where the internal loop evaluates it at every RK4 stage, so the
      transients differ at first order in the step: halving it (400 -> 800 steps a period) halves the largest
      difference (measured 1.2e-3 -> 5.9e-4 of max |state|);
    * both end on the same orbit (non-invasive: the force vanishes on it): the last stroboscopic samples agree to
      1e-8 (measured 4e-10 and 3e-11, the orbits' own settling)."""
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.fmu.plant import simulate_plant

    diffs = []
    for spp in (400, 800):
        cfg = rc.default_config().replace({"road.frequency": 4.2, "control.on_periods": 20, "control.periods": 60,
                                           "solver.steps_per_period": spp, "control.output_stride": 1})
        pr = simulate_plant(cfg, "pyragas", _fmu(tmp_path, cfg, f"p{spp}.fmu"))
        run = simulate_controlled(exact(cfg), "pyragas", metrics=False)
        assert pr.success and pr.y.shape == run.y[:, :8].shape
        n_on = 20 * spp
        assert np.array_equal(pr.y[:n_on + 1], run.y[:n_on + 1, :8])
        assert np.all(pr.u[:n_on] == 0.0)
        diffs.append(np.max(np.abs(pr.y - run.y[:, :8]) / np.max(np.abs(run.y[:, :8]), axis=0)))
        assert np.max(np.abs(pr.strobe_y[-1] - run.strobe_y[-1, :8])) < 1e-8
    assert 1.7 < diffs[0] / diffs[1] < 2.3, diffs


def test_plant_map_and_refusals(tmp_path):
    """The mapping file's checks, and the FMUs refused as plants, each a ConfigError (one line, exit 2 from the
    CLI): a missing variable, a controller with states, a file that is not an FMU, ridechaos's full car, an FMU
    of ridechaos's with a controller inside, an FMU without a binary for this platform."""
    from ridechaos.fmu.plant import PlantMap, read_plant_map, simulate_plant

    m = tmp_path / "map.toml"
    m.write_text('[states]\nx_b = "x_b"\n[inputs]\nu_f = "u_f"\nu_r = "u_r"\n')
    with pytest.raises(ConfigError, match="theta"):
        read_plant_map(m)
    names = ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")
    m.write_text("[states]\n" + "".join(f'{n} = "{n}"\n' for n in names) + '[inputs]\nu_f = "u_f"\nu_r = "u_r"\n'
                 '[parameters]\n"road.frequency" = 4.2\n')
    pm = read_plant_map(m)
    assert pm.states == names and pm.parameters == {"road.frequency": 4.2}
    cfg = rc.default_config()
    path = _fmu(tmp_path, cfg)
    with pytest.raises(ConfigError, match="no variable 'nope'"):
        simulate_plant(cfg, "pyragas", path, PlantMap(inputs=("nope", "u_r")))
    with pytest.raises(ConfigError, match="sliding-delayed"):
        simulate_plant(cfg, "sliding-delayed", path)
    (tmp_path / "bad.fmu").write_text("not a zip")
    with pytest.raises(ConfigError, match="not an FMU"):
        simulate_plant(cfg, "pyragas", tmp_path / "bad.fmu")
    from ridechaos.fmu.export import export_fmu

    full = export_fmu(cfg, tmp_path / "full.fmu", model="fullcar")
    with pytest.raises(ConfigError, match="full car; the plant loop drives a half car"):
        simulate_plant(cfg, "pyragas", full)
    sky = export_fmu(cfg, tmp_path / "sky.fmu", controller="skyhook")  # its law would override u_f, u_r
    with pytest.raises(ConfigError, match="carries its own controller"):
        simulate_plant(cfg, "pyragas", sky)
    import zipfile

    with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp_path / "nobin.fmu", "w") as dst:
        for item in src.infolist():  # the FMU without its binary: it cannot be loaded here
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(ConfigError, match="cannot be loaded here"):
        simulate_plant(cfg, "pyragas", tmp_path / "nobin.fmu")


def test_cli_control_plant(tmp_path, capsys):
    from ridechaos.cli import main

    cfg = rc.default_config().replace({"road.frequency": 4.2})
    path = _fmu(tmp_path, cfg)
    sets = ["--set", "road.frequency=4.2", "--set", "control.on_periods=10", "--set", "control.periods=30"]
    assert main(["control", "--plant", str(path), "--controller", "pyragas", *sets, "--out", str(tmp_path / "r.nc"),
                 "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] and out["steps"] == 40 * 400 and out["last_period_max_force_n"][0] < 100
    assert (tmp_path / "r.nc").exists()
    assert main(["control", "--plant", str(tmp_path / "nope.fmu")]) == 2
    assert main(["control", "--plant", str(path), "--compare", "passive,pyragas"]) == 2
    assert main(["control", "--plant-map", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--plant" in err[0] and "--compare" in err[1] and "--plant-map" in err[2]


def test_own_fmu_gets_the_configuration(tmp_path):
    """ridechaos's FMU without a mapping: its parameters that are configuration keys get the configuration's
    values.  Exported at the defaults (2.5 Hz), run by `simulate_plant` at 4.2 Hz with a heavier body: until the
    switch-on it equals `ridechaos simulate` of that configuration bit for bit, and the run carries the loop's
    metrics and output channels."""
    from ridechaos.fmu.plant import simulate_plant

    path = _fmu(tmp_path, rc.default_config())
    cfg = rc.default_config().replace({"road.frequency": 4.2, "vehicle.mb": 1300.0, "control.on_periods": 3,
                                       "control.periods": 2})
    pr = simulate_plant(cfg, "pyragas", path)
    ref = rc.simulate(exact(cfg), periods=3)
    assert pr.success and np.array_equal(pr.y[:3 * 400 + 1], ref.states)
    assert pr.start["road.frequency"] == 4.2 and pr.start["vehicle.mb"] == 1300.0
    ref_defl = ref.outputs[:, ref.output_names.index("suspension_deflection_f")]
    assert np.allclose(pr.output("suspension_deflection_f")[:1201], ref_defl, rtol=0, atol=1e-15)
    assert set(pr.metrics) >= {"settling_time_s", "power_paper_eq14_w", "strobe_converged", "undefined"}


@pytest.mark.slow  # 8 runs through fmpy (about 30 s); .ci/run's slow stage runs it
def test_robustness_on_own_fmu_agrees_with_the_internal_study(tmp_path):
    """`robustness --plant` with ridechaos's passive FMU as the plant against `robustness` (4.2 Hz, Pyragas, 10
    periods off, 40 on, 2 Monte Carlo plants, the same seed): the same factors, the same verdicts (chaos removed,
    uncontrolled periodic) in every case; the settling times within 0.02 s (the sampled loop's transient differs
    at first order in h; measured 3-6 ms) and the eq.-14 powers within 3 % or 5 mW (measured 0.1-0.4 %)."""
    from ridechaos.fmu.plant import robustness_plant
    from ridechaos.control.robustness import robustness

    cfg = rc.default_config().replace({"road.frequency": 4.2, "control.on_periods": 10, "control.periods": 40})
    path = _fmu(tmp_path, rc.default_config())
    got = robustness_plant(cfg, "pyragas", path, samples=2)
    ref = robustness(cfg, "pyragas", samples=2, fullcar=False)
    assert np.array_equal(got.factors, ref.factors) and len(got.perturbed) == got.factors.shape[1]
    for a, b in zip([got.nominal, got.mass, *got.cases], [ref.nominal, ref.mass, *ref.cases]):
        assert a["run_completed"] and a["success"] == b["success"]
        assert a["uncontrolled_periodic"] == b["uncontrolled_periodic"]
        assert abs(a["settling_time_s"] - b["settling_time_s"]) < 0.02
        for side in ("front", "rear"):
            pa, pb = a["power_paper_eq14_w"][side], b["power_paper_eq14_w"][side]
            assert abs(pa - pb) < max(0.03 * abs(pb), 5e-3), (side, pa, pb)
    assert got.mass["plant_start_values"]["vehicle.mb"] == pytest.approx(cfg.vehicle.mb * 1.08, rel=1e-15)


def test_robustness_plant_mapping_and_cli(tmp_path, capsys):
    """[perturb] in the mapping: a key the study does not scale, or a name that is not a real parameter, is
    refused, one FMU parameter may not stand for two keys, and an external mapping must name the masses; the
    command runs on ridechaos's FMU (--samples 0) and refuses --plant-map alone and --lle with --plant, each in
    one line with exit 2."""
    from ridechaos.cli import main
    from ridechaos.fmu.plant import read_plant_map, robustness_plant

    names = ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")
    body = "[states]\n" + "".join(f'{n} = "{n}"\n' for n in names) + '[inputs]\nu_f = "u_f"\nu_r = "u_r"\n'
    m = tmp_path / "map.toml"
    m.write_text(body + '[perturb]\n"road.frequency" = "road.frequency"\n')
    with pytest.raises(ConfigError, match="road.frequency"):
        read_plant_map(m)
    cfg = rc.default_config()
    path = _fmu(tmp_path, cfg)
    m.write_text(body + '[perturb]\n"vehicle.mb" = "x_b"\n')
    with pytest.raises(ConfigError, match="not a real parameter"):
        robustness_plant(cfg, "pyragas", path, read_plant_map(m), samples=0)
    m.write_text(body + '[perturb]\n"vehicle.mb" = "vehicle.mb"\n')
    with pytest.raises(ConfigError, match="vehicle.J"):
        robustness_plant(cfg, "pyragas", path, read_plant_map(m), samples=0)
    m.write_text(body + '[perturb]\n"vehicle.mb" = "vehicle.mb"\n"vehicle.J" = "vehicle.mb"\n')
    with pytest.raises(ConfigError, match="for two keys"):
        robustness_plant(cfg, "pyragas", path, read_plant_map(m), samples=0)
    sets = ["--set", "road.frequency=4.2", "--set", "control.on_periods=5", "--set", "control.periods=10"]
    assert main(["robustness", "--controller", "pyragas", "--plant", str(path), "-n", "0", *sets,
                 "--out", str(tmp_path / "r.nc"), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant_fmu"] == str(path) and out["nominal"]["run_completed"] and out["fullcar"] == []
    assert "vehicle.mb" in out["perturbed_keys"] and (tmp_path / "r.nc").exists()
    assert main(["robustness", "--plant-map", str(m)]) == 2
    assert main(["robustness", "--plant", str(path), "--lle"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--plant-map" in err[0] and "--lle" in err[1]
