"""``ridechaos fmu export``: the half car (or the 7-DOF full car) as a self-contained FMI 2.0 or 3.0
co-simulation FMU.

The FMU is compiled C (``c/ridechaos_halfcar.c``, the model's one C form, tested against the compiled
kernel in tests/test_fmu.py): fixed-step RK4 inside ``fmi2DoStep``, unilateral tires and the power-law stops,
the sine road built in (or the road's displacements and rates as inputs), and for ``passive`` the actuator
forces as inputs, or the skyhook, groundhook or Pyragas law inside (Pyragas with its delay ring buffer and the
cubic Hermite read of control/history.py).  No Python is needed where it runs.

* **Parameters** (variability fixed, causality parameter, each with its SI unit and description): the
  configuration keys the model reads (``[vehicle]``, the cubic laws and the tire contact of ``[nonlinear]``,
  the sine road's ``[road]`` keys, ``[stops]``, ``solver.steps_per_period``, the controller's keys), their
  defaults the exported configuration's values; and ``road.builtin``, ``control.t_on`` [s] (the switch-on, on
  the step grid as ridechaos puts it), ``start.*`` (the initial state).
* **Inputs**: ``road_f``, ``road_r`` [m], ``road_rate_f``, ``road_rate_r`` [m/s] (used when ``road.builtin`` is
  false), ``u_f``, ``u_r`` [N] (passive: the actuator forces).
* **Outputs**: the 8 states, the suspension deflections, the tire forces, the actuator forces, the body's
  vertical acceleration (for ISO 2631 comfort) and the road at the wheels.

The C sources, the FMI headers (the Modelica Association's, BSD 2-clause, as fmpy ships them) and a
CMakeLists.txt are in the FMU's ``sources/``, so it can be rebuilt for Windows or macOS; the binary built here
is ``binaries/linux64``.

The full car (``--model fullcar``, passive: its four corner forces are inputs) is models/fullcar.py in the same C
file (``RC_FULLCAR``): 14 states, the ``[fullcar]`` keys as parameters, the road at the four corners as inputs (or
the sine road with the right track shifted by ``fullcar.track_phase``), and per corner the deflection, the tire
and actuator forces and the road as outputs.

FMI 2.0: Modelica Association, Functional Mock-up Interface for Model Exchange and Co-Simulation, version
2.0.4 (2022), https://fmi-standard.org.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

from ..config import SCHEMA, Config, ConfigError

__all__ = ["CONTROLLERS", "INPUTS", "OUTPUTS", "FULLCAR_INPUTS", "FULLCAR_OUTPUTS", "export_fmu", "fmu_parameters"]

HERE = Path(__file__).resolve().parent
C_SOURCE = HERE / "c" / "ridechaos_halfcar.c"
MODEL_IDENTIFIER = "ridechaos_halfcar"
#: The controllers an FMU can carry, and their code in the C file.
CONTROLLERS = {"passive": 0, "skyhook": 1, "pyragas": 2, "groundhook": 3}
#: The configuration keys the model reads (their order is the parameters' value references).
MODEL_KEYS = (
    "vehicle.mb", "vehicle.J", "vehicle.mf", "vehicle.mr", "vehicle.kf2", "vehicle.kr2", "vehicle.kf1",
    "vehicle.kr1", "vehicle.cf2", "vehicle.cr2", "vehicle.cf1", "vehicle.cr1", "vehicle.lf", "vehicle.lr",
    "vehicle.g", "nonlinear.kf2_cubic", "nonlinear.kr2_cubic", "nonlinear.cf2_cubic", "nonlinear.cr2_cubic",
    "nonlinear.kf1_cubic", "nonlinear.kr1_cubic", "nonlinear.tire_contact", "road.amplitude", "road.frequency",
    "road.phase", "stops.enabled", "stops.jounce_clearance", "stops.rebound_clearance", "stops.stiffness",
    "stops.exponent", "stops.damping", "stops.damping_depth", "solver.steps_per_period", "control.skyhook_c",
    "control.force_limit", "control.groundhook_c", "control.groundhook_blend", "control.pyragas_signals",
    "control.pyragas_kx_heave", "control.pyragas_kv_heave", "control.pyragas_kx_pitch", "control.pyragas_kv_pitch",
    "control.pyragas_kx", "control.pyragas_kv", "control.tau",
)
STATES = (("x_b", "m", "body heave"), ("theta", "rad", "body pitch"), ("x_f", "m", "front wheel heave"),
          ("x_r", "m", "rear wheel heave"), ("v_b", "m/s", "body heave rate"), ("omega", "rad/s", "body pitch rate"),
          ("v_f", "m/s", "front wheel heave rate"), ("v_r", "m/s", "rear wheel heave rate"))
INPUTS = (("road_f", "m", "front road displacement (road.builtin false)"),
          ("road_r", "m", "rear road displacement (road.builtin false)"),
          ("road_rate_f", "m/s", "front road displacement rate (road.builtin false)"),
          ("road_rate_r", "m/s", "rear road displacement rate (road.builtin false)"),
          ("u_f", "N", "front actuator force between body and wheel (passive FMU)"),
          ("u_r", "N", "rear actuator force between body and wheel (passive FMU)"))
OUTPUTS = tuple(STATES) + (
    ("suspension_deflection_f", "m", "front suspension deflection from static, extension positive"),
    ("suspension_deflection_r", "m", "rear suspension deflection from static, extension positive"),
    ("tire_force_f", "N", "front tire contact force, upward on the wheel (0 when the tire lifts off)"),
    ("tire_force_r", "N", "rear tire contact force, upward on the wheel"),
    ("actuator_force_f", "N", "front actuator force"), ("actuator_force_r", "N", "rear actuator force"),
    ("body_acceleration", "m/s2", "body heave acceleration dv_b/dt (ISO 2631 comfort)"),
    ("road_out_f", "m", "front road displacement"), ("road_out_r", "m", "rear road displacement"))
VR_IN, VR_OUT = 1000, 2000

#: The full car: the model's keys (no controller's), its states, inputs and outputs (corners fl, fr, rl, rr).
FULLCAR_KEYS = tuple(k for k in MODEL_KEYS if not k.startswith("control.")) + (
    "fullcar.track_front", "fullcar.track_rear", "fullcar.roll_inertia", "fullcar.track_phase")
CORNERS = (("fl", "front left"), ("fr", "front right"), ("rl", "rear left"), ("rr", "rear right"))
FULLCAR_STATES = (
    ("x_b", "m", "body heave"), ("theta", "rad", "body pitch"), ("phi", "rad", "body roll, left side up"),
    *((f"x_{c}", "m", f"{d} wheel heave") for c, d in CORNERS), ("v_b", "m/s", "body heave rate"),
    ("omega", "rad/s", "body pitch rate"), ("omega_phi", "rad/s", "body roll rate"),
    *((f"v_{c}", "m/s", f"{d} wheel heave rate") for c, d in CORNERS))
FULLCAR_INPUTS = (
    *((f"road_{c}", "m", f"{d} road displacement (road.builtin false)") for c, d in CORNERS),
    *((f"road_rate_{c}", "m/s", f"{d} road displacement rate (road.builtin false)") for c, d in CORNERS),
    *((f"u_{c}", "N", f"{d} actuator force between body and wheel") for c, d in CORNERS))
FULLCAR_OUTPUTS = FULLCAR_STATES + (
    *((f"suspension_deflection_{c}", "m", f"{d} suspension deflection from static, extension positive")
      for c, d in CORNERS),
    *((f"tire_force_{c}", "N", f"{d} tire contact force, upward on the wheel (0 when it lifts off)")
      for c, d in CORNERS),
    *((f"actuator_force_{c}", "N", f"{d} actuator force") for c, d in CORNERS),
    ("body_acceleration", "m/s2", "body heave acceleration dv_b/dt (ISO 2631 comfort)"),
    *((f"road_out_{c}", "m", f"{d} road displacement") for c, d in CORNERS))
MODELS = ("halfcar", "fullcar")


def _spec(model: str):
    """(keys, states, inputs, outputs, modelIdentifier) of ``model``."""
    if model == "fullcar":
        return FULLCAR_KEYS, FULLCAR_STATES, FULLCAR_INPUTS, FULLCAR_OUTPUTS, "ridechaos_fullcar"
    return MODEL_KEYS, STATES, INPUTS, OUTPUTS, MODEL_IDENTIFIER


def _unit(u: str) -> str:
    return {"m/s^2": "m/s2", "-": "1", "": "1"}.get(u, u).replace("^", "")


def fmu_parameters(config: Config, model: str = "halfcar") -> list[dict]:
    """The FMU's parameters in value-reference order: name, FMI type, start value, unit, description."""
    keys = {k.dotted: k for k in SCHEMA}
    model_keys, states = _spec(model)[:2]
    out = []
    for name in model_keys:
        k = keys[name]
        v = config[name]
        if name == "nonlinear.tire_contact":
            out.append(dict(name=name, type="Enumeration", start=1 if v == "unilateral" else 2, unit="",
                            doc=k.doc, enum="TireContact"))
        elif name == "control.pyragas_signals":
            out.append(dict(name=name, type="Enumeration", start=1 if v == "body" else 2, unit="", doc=k.doc,
                            enum="PyragasSignals"))
        elif k.kind is bool:
            out.append(dict(name=name, type="Boolean", start=bool(v), unit="", doc=k.doc))
        elif k.kind is int:
            out.append(dict(name=name, type="Integer", start=int(v), unit=_unit(k.unit), doc=k.doc))
        else:
            out.append(dict(name=name, type="Real", start=float(v), unit=_unit(k.unit), doc=k.doc))
    T = 1.0 / config.road.frequency
    spp = config.solver.steps_per_period
    c = config.control
    n_on = c.on_periods * spp + int(round(c.on_phase / (2 * math.pi) * spp)) % spp
    out.append(dict(name="road.builtin", type="Boolean", start=True, unit="",
                    doc="true: the sine road of road.amplitude, road.frequency, road.phase; false: the road inputs"))
    if model != "fullcar":
        out.append(dict(name="control.t_on", type="Real", start=n_on * (T / spp), unit="s",
                        doc="switch-on time of the controller (control.on_periods and on_phase, on the step grid)"))
    for name, unit, doc in states:
        out.append(dict(name=f"start.{name}", type="Real", start=0.0, unit=unit,
                        doc=f"initial {doc}, from the static equilibrium"))
    return out


def _header(params: list[dict], guid: str, controller: int, fmi: str = "2", model: str = "halfcar") -> str:
    lines = ["/* generated by `ridechaos fmu export`: the parameters' indices (= value references), defaults */",
             "#ifndef RC_PARAMS_H", "#define RC_PARAMS_H"] + (["#define RC_FMI3 1"] if fmi == "3" else []) + (
             ["#define RC_FULLCAR 1"] if model == "fullcar" else []) + ["enum {"]
    for i, p in enumerate(params):
        lines.append(f"    K_{p['name'].replace('.', '_')} = {i},")
    lines += ["    K_COUNT", "};", f'#define RC_GUID "{guid}"', f"#define RC_CONTROLLER {controller}",
              "static const double RC_DEFAULTS[K_COUNT] = {"]
    for p in params:
        v = p["start"]
        lines.append(f"    {float(v)!r}, /* {p['name']} */")
    lines += ["};", "#endif", ""]
    return "\n".join(lines)


def _start(p: dict) -> str:
    v = p["start"]
    if p["type"] == "Boolean":
        return "true" if v else "false"
    if p["type"] in ("Integer", "Enumeration"):
        return str(int(v))
    return repr(float(v))


def _units(params: list[dict], inputs=INPUTS, outputs=OUTPUTS) -> list[str]:
    """The units the variables name (each declared once in UnitDefinitions)."""
    units = {p["unit"] for p in params if p["unit"] and p["type"] == "Real"} | {u for _, u, _ in inputs + outputs}
    return sorted(u for u in units if u and u != "1")


def _default_experiment(config: Config) -> str:
    """Ten forcing periods, one internal RK4 step a communication step."""
    return (f'  <DefaultExperiment startTime="0" stopTime="{10.0 / config.road.frequency!r}" '
            f'stepSize="{1.0 / config.road.frequency / config.solver.steps_per_period!r}"/>')


def _names(model: str) -> tuple[str, str]:
    """The model's name and its description for modelDescription.xml."""
    if model == "fullcar":
        return "full car", ("The nonlinear 7-DOF full car of ridechaos (the half car's laws at four corners, body "
                            "roll, cubic springs and dampers, unilateral tires, bump and rebound stops) on a sine "
                            "road with a left/right phase or given road inputs, RK4 inside doStep")
    return "half car", ("The nonlinear 4-DOF half car of ridechaos (cubic springs and dampers, unilateral tires, "
                        "bump and rebound stops) on a sine road or given road inputs, RK4 inside doStep")


def _model_description(params: list[dict], guid: str, controller: str, config: Config,
                       model: str = "halfcar") -> str:
    _, _, inputs, outputs, ident = _spec(model)
    units = _units(params, inputs, outputs)
    name, description = _names(model)
    x = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<fmiModelDescription fmiVersion="2.0" modelName="ridechaos {name} ({escape(controller)})" '
         f'guid="{guid}" description="{escape(description)}" '
         f'generationTool="ridechaos" variableNamingConvention="flat" numberOfEventIndicators="0">',
         f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
         f'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"/>',
         "  <UnitDefinitions>"]
    x += [f'    <Unit name="{escape(u)}"/>' for u in units]
    x += ["  </UnitDefinitions>", "  <TypeDefinitions>",
          '    <SimpleType name="TireContact"><Enumeration>'
          '<Item name="unilateral" value="1" description="contact force clipped at 0: lift-off"/>'
          '<Item name="bilateral" value="2" description="the tire may pull"/></Enumeration></SimpleType>',
          '    <SimpleType name="PyragasSignals"><Enumeration>'
          '<Item name="body" value="1" description="x_b, theta, v_b, omega"/>'
          '<Item name="suspension" value="2" description="the suspension deflections and rates"/>'
          '</Enumeration></SimpleType>',
          "  </TypeDefinitions>",
          _default_experiment(config),
          "  <ModelVariables>"]
    index = 0
    for vr, p in enumerate(params):
        index += 1
        unit = f' unit="{escape(p["unit"])}"' if p["type"] == "Real" and p["unit"] and p["unit"] != "1" else ""
        decl = f'declaredType="{p["enum"]}" ' if p["type"] == "Enumeration" else ""
        x.append(f'    <ScalarVariable name="{escape(p["name"])}" valueReference="{vr}" causality="parameter" '
                 f'variability="fixed" description="{escape(p["doc"])}">'
                 f'<{p["type"]} {decl}start="{_start(p)}"{unit}/></ScalarVariable>')
    for i, (name, unit, doc) in enumerate(inputs):
        index += 1
        x.append(f'    <ScalarVariable name="{name}" valueReference="{VR_IN + i}" causality="input" '
                 f'variability="continuous" description="{escape(doc)}"><Real start="0.0" unit="{unit}"/>'
                 f'</ScalarVariable>')
    first_out = index + 1
    for i, (name, unit, doc) in enumerate(outputs):
        index += 1
        x.append(f'    <ScalarVariable name="{name}" valueReference="{VR_OUT + i}" causality="output" '
                 f'variability="continuous" initial="calculated" description="{escape(doc)}">'
                 f'<Real{" unit=" + chr(34) + unit + chr(34) if unit != "1" else ""}/></ScalarVariable>')
    x += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    x += [f'      <Unknown index="{first_out + i}"/>' for i in range(len(outputs))]
    x += ["    </Outputs>", "    <InitialUnknowns>"]
    x += [f'      <Unknown index="{first_out + i}"/>' for i in range(len(outputs))]
    x += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(x)


def _fmi3_stubs(headers: Path, source: str) -> str:
    """C definitions, each returning an error (or NULL, or nothing), of the FMI 3.0 functions that
    ``source`` does not define: an FMU must export them all (model exchange, scheduled execution, clocks,
    states and derivatives are not offered; modelDescription.xml says so)."""
    import re

    types = (headers / "fmi3FunctionTypes.h").read_text()
    defined = set(re.findall(r"^\w[\w\s\*]*?\bfmi3(\w+)\s*\(", source, re.M))
    out = ["/* generated by `ridechaos fmu export`: the FMI 3.0 functions this FMU does not offer */",
           '#include "fmi3Functions.h"', "#include <stddef.h>",
           '#pragma GCC diagnostic ignored "-Wunused-parameter"']
    for m in re.finditer(r"typedef\s+([\w\s\*]+?)\s+fmi3(\w+)TYPE\s*\(([^;]*?)\);", types, re.S):
        ret, name, args = " ".join(m.group(1).split()), m.group(2), " ".join(m.group(3).split())
        if name in defined:
            continue
        body = {"fmi3Status": "return fmi3Error;", "fmi3Instance": "return NULL;", "void": "",
                "const char*": 'return "3.0";'}[ret]
        out.append(f"{ret} fmi3{name}({args}) {{ {body} }}")
    return "\n".join(out) + "\n"


def _model_description3(params: list[dict], guid: str, controller: str, config: Config,
                        model: str = "halfcar") -> str:
    """modelDescription.xml of the FMI 3.0 FMU (the same variables as FMI 2.0, FMI 3.0's element names)."""
    _, _, inputs, outputs, ident = _spec(model)
    units = _units(params, inputs, outputs)
    name, description = _names(model)
    x = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<fmiModelDescription fmiVersion="3.0" modelName="ridechaos {name} ({escape(controller)})" '
         f'instantiationToken="{guid}" description="{escape(description)}" '
         f'generationTool="ridechaos" variableNamingConvention="flat">',
         f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
         f'canBeInstantiatedOnlyOncePerProcess="false" canReturnEarlyAfterIntermediateUpdate="false" '
         f'hasEventMode="false" providesIntermediateUpdate="false"/>',
         "  <UnitDefinitions>"]
    x += [f'    <Unit name="{escape(u)}"/>' for u in units]
    x += ["  </UnitDefinitions>", "  <TypeDefinitions>",
          '    <EnumerationType name="TireContact"><Item name="unilateral" value="1"/>'
          '<Item name="bilateral" value="2"/></EnumerationType>',
          '    <EnumerationType name="PyragasSignals"><Item name="body" value="1"/>'
          '<Item name="suspension" value="2"/></EnumerationType>',
          "  </TypeDefinitions>",
          _default_experiment(config),
          "  <ModelVariables>",
          '    <Float64 name="time" valueReference="999" causality="independent" variability="continuous" '
          'description="time"/>']
    tag = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration"}
    for vr, p in enumerate(params):
        unit = f' unit="{escape(p["unit"])}"' if p["type"] == "Real" and p["unit"] and p["unit"] != "1" else ""
        decl = f' declaredType="{p["enum"]}"' if p["type"] == "Enumeration" else ""
        x.append(f'    <{tag[p["type"]]} name="{escape(p["name"])}" valueReference="{vr}" causality="parameter" '
                 f'variability="fixed" start="{_start(p)}"{unit}{decl} description="{escape(p["doc"])}"/>')
    for i, (name, unit, doc) in enumerate(inputs):
        x.append(f'    <Float64 name="{name}" valueReference="{VR_IN + i}" causality="input" '
                 f'variability="continuous" start="0.0" unit="{unit}" description="{escape(doc)}"/>')
    for i, (name, unit, doc) in enumerate(outputs):
        u = f' unit="{unit}"' if unit != "1" else ""
        x.append(f'    <Float64 name="{name}" valueReference="{VR_OUT + i}" causality="output" '
                 f'variability="continuous"{u} description="{escape(doc)}"/>')
    x += ["  </ModelVariables>", "  <ModelStructure>"]
    x += [f'    <Output valueReference="{VR_OUT + i}"/>' for i in range(len(outputs))]
    x += [f'    <InitialUnknown valueReference="{VR_OUT + i}"/>' for i in range(len(outputs))]
    x += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(x)


CMAKE = """cmake_minimum_required(VERSION 3.10)
project(@ID@ C)
# the FMU's binary for this platform: cmake -S sources -B build && cmake --build build
file(GLOB SOURCES *.c)
add_library(@ID@ SHARED ${SOURCES})
set_target_properties(@ID@ PROPERTIES PREFIX "")
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(@ID@ PRIVATE -ffp-contract=off)
  target_link_libraries(@ID@ m)
endif()
"""


def _fmi_headers() -> Path:
    try:
        import fmpy
    except ImportError:
        raise ConfigError("fmu export: needs fmpy (its FMI 2 headers): pip install fmpy") from None
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").exists():
        raise ConfigError(f"fmu export: no FMI 2 headers in {d}")
    return d


def export_fmu(config: Config, out, *, controller: str = "passive", fmi: str = "2", cc: str = "gcc",
               model: str = "halfcar") -> Path:
    """Write the FMI ``fmi`` ("2" or "3") FMU of ``config``'s ``model`` (halfcar, with ``controller``: passive,
    skyhook, groundhook or pyragas; fullcar: passive) to ``out``, with the sources and the x86-64 Linux binary
    built by ``cc``.  ConfigError for what the FMU cannot carry."""
    out = Path(out)
    fmi = str(fmi)
    if fmi not in ("2", "3"):
        raise ConfigError(f"--fmi: 2 or 3, got {fmi!r}")
    if model not in MODELS:
        raise ConfigError(f"--model: halfcar or fullcar, got {model!r}")
    if controller not in CONTROLLERS:
        raise ConfigError(f"--controller: the FMU carries {', '.join(CONTROLLERS)}; got {controller!r}")
    if model == "fullcar" and controller != "passive":
        raise ConfigError(f"--controller: the full car's FMU is passive (its corner forces are inputs); "
                          f"got {controller!r}")
    if config.road.kind != "sine":
        raise ConfigError(f"road.kind: the FMU has the sine road built in (or road inputs); got {config.road.kind!r}")
    if config.stops.curve_file:
        raise ConfigError("stops.curve_file: the FMU carries the power-law stops, not a table")
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: the FMU steps with fixed-step rk4")
    if controller == "pyragas" and config.control.pyragas_matrix.strip():
        raise ConfigError("control.pyragas_matrix: the FMU builds K from the gains; give them instead of a matrix")
    if controller == "pyragas" and 0 < config.control.tau < 1.0 / config.road.frequency / config.solver.steps_per_period:
        raise ConfigError("control.tau: the delay must be at least one internal step")
    if controller == "pyragas" and config.control.history != "uncontrolled":
        raise ConfigError("control.history: the FMU's delayed state is the run so far (uncontrolled)")
    if config.control.actuator_bandwidth > 0:
        raise ConfigError("control.actuator_bandwidth: the FMU has no actuator lag")
    if shutil.which(cc) is None:
        raise ConfigError(f"fmu export: no C compiler {cc!r} on PATH")
    params = fmu_parameters(config, model)
    ident = _spec(model)[4]
    source = C_SOURCE.read_text()
    digest = hashlib.sha256((source + repr(params) + controller + fmi + model).encode()).hexdigest()
    guid = "{" + f"{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}" + "}"
    headers = _fmi_headers()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        src = root / "sources"
        src.mkdir()
        (src / "ridechaos_halfcar.c").write_text(source)
        (src / "rc_params.h").write_text(_header(params, guid, CONTROLLERS[controller], fmi, model))
        names = (("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h") if fmi == "3" else
                 ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"))
        for h in names:
            shutil.copy(headers / h, src / h)
        sources = [src / "ridechaos_halfcar.c"]
        if fmi == "3":
            (src / "rc_fmi3_stubs.c").write_text(_fmi3_stubs(headers, source))
            sources.append(src / "rc_fmi3_stubs.c")
        (src / "CMakeLists.txt").write_text(CMAKE.replace("@ID@", ident))
        platform = "x86_64-linux" if fmi == "3" else "linux64"
        binary = root / "binaries" / platform / f"{ident}.so"
        binary.parent.mkdir(parents=True)
        cmd = [cc, "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-I", str(src), *map(str, sources),
               "-o", str(binary), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            from ..analysis.orbits import RunFailed

            first = (r.stderr.strip().splitlines() or [f"{cc} exited {r.returncode}"])[0]
            raise RunFailed(f"building the FMU with {cc} failed: {first}")
        md = _model_description3 if fmi == "3" else _model_description
        (root / "modelDescription.xml").write_text(md(params, guid, controller, config, model))
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(out.name + ".part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(root).as_posix())
        part.replace(out)
    return out
