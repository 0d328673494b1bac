"""Bad input, fuzzed: generated configurations and command lines end either in a run (exit 0, or 1 for a
run that failed and is flagged) or in exit code 2 with one line on stderr naming the offending key or
argument; never a traceback.  Outputs that cannot be written and degenerate ranges are among the bad
inputs (refused before any computation).  1000 generated cases over every analysis command (config, modes, simulate,
sweep, bifurcation, lyapunov, poincare, spectrum, classify, upo, continue, control, stability, robustness,
map, info), with the adaptive solver's edge values among them.
"""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ridechaos.cli import main
from ridechaos.config import SCHEMA

KEYS = [k.dotted for k in SCHEMA]
#: values that are wrong for most keys (some are valid for some keys: then the case is a valid run)
VALUES = ["-1", "0", "-0.0", "nan", "inf", "-inf", "1e400", "1e308", "abc", "", "1/0", "[1, 2]", "true",
          "0x10", "--", "pi/0", "sqrt(-1)", "1e-320", "-1e9", "None", "'text'", "3.5.1", "__import__('os')",
          "9" * 40, "\u00e9\u00e8", "1,2"]
OPTIONS = {  # option -> (values, the names an error message may use for it)
    "--periods": (["-5", "0", "abc", "1e3", "2.5", "", "99999999999999999999"], ("--periods", "periods")),
    "--duration": (["-1", "0", "nan", "inf", "x"], ("--duration", "duration")),
    "--stride": (["0", "-3", "q", "1.5"], ("--stride", "stride")),
}
#: per command: the options that keep a valid run short, and generated bad options with the names a message
#: may use for them
SHORT = {
    "sweep": ["--set", "sweep.num=3", "--set", "sweep.transient_periods=4", "--set", "sweep.record_periods=8",
              "--set", "solver.steps_per_period=40"],
    "bifurcation": ["--set", "sweep.num=3", "--set", "sweep.transient_periods=4", "--set", "sweep.record_periods=8",
                    "--set", "solver.steps_per_period=40"],
    "poincare": ["--transient", "4", "--periods", "20", "--set", "solver.steps_per_period=40"],
    "spectrum": ["--transient", "4", "--periods", "20", "--set", "solver.steps_per_period=40"],
    "classify": ["--transient", "4", "--periods", "40", "--set", "solver.steps_per_period=40"],
    "upo": ["--max-period", "1", "--transient", "4", "--periods", "20", "--set", "solver.steps_per_period=40"],
    "continue": ["--start", "2", "--stop", "2.2", "--set", "solver.steps_per_period=40"],
    "stability": ["--controller", "pyragas", "--set", "solver.steps_per_period=40"],
    "robustness": ["--samples", "2", "--no-lle", "--no-fullcar", "--set", "control.on_periods=3",
                   "--set", "control.periods=8", "--set", "solver.steps_per_period=40"],
}
COMMAND_OPTIONS = {
    "sweep": {"--param": ["road.nope", "vehicle.mb", "road.kind", ""]},
    "bifurcation": {"--state": ["nope", "", "x_b "], "--param": ["road.nope"]},
    "poincare": {"--plane": ["v_b", "nope=0", "v_b=abc", "=1"], "--direction": ["5", "x"], "--phase": ["nan", "inf"]},
    "control": {"--compare": ["pyragas,pyragas", "nope", ",", "passive,nope"]},
    "spectrum": {"--state": ["nope", ""], "--periods": ["0", "-2"]},
    "classify": {"--periods": ["0", "-1", "x"], "--transient": ["-3"]},
    "upo": {"--max-period": ["0", "-1", "100000"], "--periods": ["0"]},
    "continue": {"--k": ["0", "-2"], "--start": ["nan", "inf", "-1", "2.2"], "--stop": ["2", "nan"],
                 "--param": ["road.nope", "road.kind"]},
    "stability": {"--controller": ["nope", ""], "--kv-heave": ["1:2", "a:b:3", "0:1:0", "1:1:3", "0:1:1"],
                  "--tau": ["0:1:-1", "1:1:4"]},
    "robustness": {"--samples": ["-1", "0", "x"], "--controller": ["nope"]},
}
#: adaptive-solver edge values (the run must end, flagged if it fails, within solver.max_steps)
ADAPTIVE = {"solver.rtol": ["1e-300", "1e-16", "0.9", "1e-3"], "solver.atol": ["1e-300", "1e-20", "10"],
            "solver.max_steps": ["1", "10", "0"], "solver.dt": ["1e-12", "10", "0.5"],
            "solver.divergence_bound": ["1e-9", "0.01"]}
AXES = ["road.frequency=1:6", "road.frequency=6:1:0", "road.frequency=a:b:3", "road.nope=1:2:3", "road.kind=1:2:3",
        "road.frequency=1:2:-4", "road.frequency=", "=1:2:3", "road.frequency=nan,1", "road.frequency=1:inf:3",
        "road.frequency", "road.frequency=1::3", "road.frequency=1:2:3:4", "road.frequency=1,,2",
        "road.frequency=3:4:1", "road.frequency=3:3:5", "road.frequency=3,3", "road.frequency=1:6:100000000"]
#: outputs that cannot be written (issue 19): refused before any computation, naming the option
OUTPUTS = ["/proc/fuzz.nc", "/sys/fuzz.nc", "/dev/null", "junk.nc/x.nc", "out.txt", "directory", "", "/proc/a/b/c.nc"]
WRITERS = {"simulate": ("--out", "--plot"), "sweep": ("--out", "--plot"), "lyapunov": ("--out", "--plot"),
           "control": ("--out", "--plot"), "classify": ("--out",), "poincare": ("--out", "--plot"),
           "spectrum": ("--out", "--plot"), "continue": ("--out", "--plot"), "bifurcation": ("--out", "--plot"),
           "robustness": ("--out",), "map": ("--store", "--plot")}
CONFIG_FILES = {
    "truncated": "[vehicle]\nmb = ",
    "wrong_type": "[vehicle]\nmb = 'heavy'\n",
    "unknown_section": "[nonsense]\nx = 1\n",
    "unknown_key": "[vehicle]\nmass = 1\n",
    "negative": "[vehicle]\nmb = -1180.0\n",
    "binary": "\x00\x01\x02\xff",
    "array": "[road]\nfrequency = [1, 2]\n",
    "nested": "[vehicle.sub]\nx = 1\n",
}


def _check(argv, capsys, names):
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, argv
    assert rc in (0, 1, 2), (argv, rc)
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)
        assert any(n in lines[0] for n in names), (argv, lines[0], names)
    return rc


@st.composite
def cases(draw, tmp):
    cmd = draw(st.sampled_from(["config", "modes", "simulate", "simulate", "lyapunov", "control", "map", "info",
                                *sorted(SHORT)]))
    argv, names = ["-q", cmd], []
    kind = draw(st.sampled_from(["set", "set", "set", "badset", "config", "option", "axis", "adaptive", "output"]))
    if kind == "set":
        key = draw(st.sampled_from(KEYS + ["vehicle.nope", "nope.mb", "road", "road.frequency.x"]))
        argv += ["--set", f"{key}={draw(st.sampled_from(VALUES))}"]
        names += [key, "--set"]
    elif kind == "badset":
        argv += ["--set", draw(st.sampled_from(["road.frequency", "=3", "", "road.frequency==2", "a=b=c", "."]))]
        names += ["--set", "road.frequency"]
    elif kind == "config":
        name = draw(st.sampled_from(sorted(CONFIG_FILES) + ["missing", "directory"]))
        path = tmp / name
        argv += ["--config", str(path)]
        names += ["--config", "vehicle.mb", "vehicle.mass", "nonsense", "road.frequency", "vehicle.sub", str(path)]
    elif kind == "option" and cmd == "simulate":
        opt = draw(st.sampled_from(sorted(OPTIONS)))
        vals, nm = OPTIONS[opt]
        argv += [opt, draw(st.sampled_from(vals))]
        names += list(nm)
    elif kind == "option" and cmd in COMMAND_OPTIONS:
        opt = draw(st.sampled_from(sorted(COMMAND_OPTIONS[cmd])))
        argv += [opt, draw(st.sampled_from(COMMAND_OPTIONS[cmd][opt]))]
        names += [opt, opt.lstrip("-"), opt.lstrip("-").replace("-", "_"), "Invalid value", "road.", "control.",
                  "--param", "--state"]
    elif kind == "adaptive" and cmd not in ("config", "info", "modes"):
        key = draw(st.sampled_from(sorted(ADAPTIVE)))
        argv += ["--set", "solver.method=dopri5", "--set", f"{key}={draw(st.sampled_from(ADAPTIVE[key]))}"]
        if key != "solver.max_steps":
            argv += ["--set", "solver.max_steps=20000"]
        names += [key, "solver.method", "solver.max_steps", "--set"]
    elif kind == "output" and cmd in WRITERS:
        opt = draw(st.sampled_from(WRITERS[cmd]))
        target = draw(st.sampled_from(OUTPUTS))
        if opt == "--plot" and target == "out.txt":
            target = "fig.nc"
        path = target if target.startswith("/") or target == "" else str(tmp / target)
        argv += [opt, path]
        names += [opt]
    if cmd in SHORT:  # a generated option given again overrides these (the last one wins)
        argv[2:2] = SHORT[cmd]
    if cmd == "simulate":
        if "--periods" not in argv and "--duration" not in argv:
            argv += ["--periods", "2"]
        argv += ["--set", "solver.steps_per_period=40"]  # keeps a valid run short; a generated key may override
    if cmd == "lyapunov":
        argv += ["--periods", "20", "--transient", "5", "--set", "solver.steps_per_period=40"]
    if cmd == "control":
        argv += ["--set", "control.on_periods=3", "--set", "control.periods=8", "--set", "solver.steps_per_period=40"]
    if cmd == "map":
        ax = draw(st.sampled_from(AXES)) if kind == "axis" else "road.frequency=3,4"
        argv += ["--x", ax, "--y", "road.amplitude=0.05", "--periods", "16", "--transient", "0"]
        if "--store" not in argv:
            argv += ["--store", str(tmp / "fuzz_map.zarr")]
        names += ["--x", "--y", "--store", "--quantity"]
    if cmd == "info":  # info takes no --set / --config: the message names the option
        argv += [str(tmp / draw(st.sampled_from(["missing.nc", "junk.nc", "fuzz_map.zarr", "."])))]
        names += ["FILE", "No such option"]
    if cmd == "modes" and kind == "option":
        argv += ["--bogus-option"]
        names += ["--bogus-option", "No such option"]
    return argv, names


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    for name, text in CONFIG_FILES.items():
        (d / f"{name}").write_bytes(text.encode("latin-1"))
    (d / "directory").mkdir()
    (d / "junk.nc").write_text("junk")
    return d


@pytest.mark.filterwarnings("ignore:Consolidated metadata")
@pytest.mark.parametrize("n", [pytest.param(1000, marks=pytest.mark.slow), 50])
def test_generated_inputs_end_in_a_run_or_one_line_exit_2(fuzz_dir, capsys, n):
    """1000 cases in CI's slow stage, 50 in the default suite."""
    seen = {0: 0, 1: 0, 2: 0}

    @settings(max_examples=n, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
    @given(cases(fuzz_dir))
    def run(case):
        argv, names = case
        store = fuzz_dir / "fuzz_map.zarr"
        if "map" in argv and store.exists():
            import shutil

            shutil.rmtree(store)  # each case starts its own map
        seen[_check(argv, capsys, names)] += 1

    run()
    assert sum(seen.values()) >= n
    assert seen[2] > 0.3 * n and seen[0] > 0.05 * n  # both outcomes are exercised
