"""Where a compiled kernel spends its time, by instruction: perf's software clock samples a workload's process,
the process dumps its JIT code (the executable anonymous mappings of /proc/self/maps) when it ends, and the
samples are counted per instruction of the disassembled code.  Prints the share of samples on vector (ymm),
scalar-double and other instructions and the hottest 256-byte windows; ``--show N`` prints the N hottest
windows' instructions with their samples (the code's addresses change from run to run).  This is how the lanes' scalar loops were found (docs/performance.md, "The
lanes' element-wise loops vectorised"); it needs no hardware counters (this VM has none), only ``perf`` and
``objdump`` on the PATH.  Workloads: ``w3`` (bench_ensemble's lane ensemble), ``w3c`` (the Pyragas controlled
ensemble in lanes), ``w3s``, ``w3fs`` (sliding-delayed and fuzzy-sliding-delayed in lanes), ``w4`` (bench_control's Pyragas loop in registers, 20 runs at a time), ``control`` (one default run of the paper's controller, fuzzy-sliding-delayed, on the scalar
loop kernel).

Run: python benchmarks/profile_jit.py [--workload w3|w3c|w3s|w3fs|w4|control] [--seconds 8] [--top 20] [--show 0]
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _workload(name: str, ready: Path, dump: Path) -> None:
    """In the child: warm up, say ready, run the workload until told to stop, dump the JIT code."""
    import numpy as np

    import ridechaos as rc
    from ridechaos.analysis.ensemble import ensemble, grid_updates
    from ridechaos.control.ensemble import controlled_ensemble

    cfg = rc.default_config()
    ups = grid_updates({"road.frequency": np.linspace(1, 6, 32), "road.amplitude": np.linspace(0.01, 0.1, 32)})
    if name == "control":  # the paper's controller, one trajectory (``ridechaos control`` at its defaults)
        from ridechaos.control.closedloop import simulate_controlled

        def run(u, p):
            simulate_controlled(cfg, "fuzzy-sliding-delayed")
        sample = None
    elif name == "w4":  # bench_control's W4 on the register loop: Pyragas, 200 periods x 400 steps, 20 runs
        from ridechaos.control.closedloop import closed_loop
        from ridechaos.control.history import delay_observer, history_start
        from ridechaos.integrate.observers import Recorder
        from ridechaos.integrate.registers import integrate_registers
        from ridechaos.integrate.tableau import RK4

        c4 = cfg.replace({"nonlinear.tire_contact": "bilateral", "road.frequency": 2.5, "road.amplitude": 0.08,
                          "control.on_periods": 0})

        def run(u, p):
            for _ in range(20 if p > 5 else 1):
                loop = closed_loop(c4, "pyragas")
                y = np.zeros(loop.n)
                history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
                loop.cp[0] = 1.0
                obs = delay_observer(loop.H, Recorder(n_states=loop.n).state)
                integrate_registers(loop.system, obs, RK4, y, 0.0, loop.h, 200 * 400)
        sample = None
    else:
        law = {"w3c": "pyragas", "w3s": "sliding-delayed", "w3fs": "fuzzy-sliding-delayed"}.get(name)
        run = (lambda u, p: ensemble(cfg, u, periods=p)) if name == "w3" else \
            (lambda u, p: controlled_ensemble(cfg, law, u, on_periods=1, periods=p - 1))
        sample = ups[:2]
        if name == "w3fs":  # the paper's controller in lanes, 64 members
            ups = ups[:64]
    run(sample, 5)  # warm-up (the controlled ensemble needs >= 4 controlled periods)
    ready.write_text(str(os.getpid()))
    t, runs = time.perf_counter(), 0
    while not (dump / "stop").exists():  # until the sampling is over
        run(ups, 100)
        runs += 1
    print(f"{name}: {runs} runs, {(time.perf_counter() - t) / runs:.2f} s each", file=sys.stderr)
    regions = []
    for line in Path("/proc/self/maps").read_text().splitlines():
        parts = line.split()
        path = parts[5] if len(parts) > 5 else ""
        if "x" in parts[1] and path in ("", "[heap]"):
            lo, hi = (int(x, 16) for x in parts[0].split("-"))
            if hi - lo <= 64 << 20:
                out = dump / f"region_{lo:x}.bin"
                out.write_bytes(bytes((ctypes.c_char * (hi - lo)).from_address(lo)))
                regions.append((lo, hi, str(out)))
    (dump / "regions.json").write_text(json.dumps(regions))


def _instructions(lo: int, path: str) -> dict[int, str]:
    asm = subprocess.run(["objdump", "-D", "-b", "binary", "-mi386:x86-64", f"--adjust-vma={lo:#x}", path],
                         capture_output=True, text=True, check=True).stdout
    ins = {}
    for line in asm.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\t(?:[0-9a-f]{2} )+\s*\t?(.*)", line)
        if m and m.group(2).strip():
            ins[int(m.group(1), 16)] = m.group(2).strip()
    return ins


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workload", choices=("w3", "w3c", "w3s", "w3fs", "w4", "control"), default="w3")
    ap.add_argument("--seconds", type=float, default=8.0, help="how long perf samples")
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--show", type=int, default=0, help="print the instructions of the N hottest windows")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _workload(args.workload, Path(args.child[0]), Path(args.child[1]))
        return 0
    for tool in ("perf", "objdump"):
        if shutil.which(tool) is None:
            sys.exit(f"profile_jit: {tool} not found")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        ready = d / "ready"
        child = subprocess.Popen([sys.executable, __file__, "--workload", args.workload, "--child", str(ready), str(d)])
        while not ready.exists():
            if child.poll() is not None:
                sys.exit("profile_jit: the workload ended before it was ready")
            time.sleep(0.2)
        data = d / "perf.data"
        subprocess.run(["perf", "record", "-e", "cpu-clock", "-F", "2000", "-p", ready.read_text(), "-o", str(data),
                        "--", "sleep", str(args.seconds)], capture_output=True, check=True)
        (d / "stop").touch()
        if child.wait() != 0:
            sys.exit("profile_jit: the workload failed")
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip"], capture_output=True, text=True).stdout
        ips = [int(x, 16) for x in script.split()]
        regions = json.loads((d / "regions.json").read_text())
        inside = collections.Counter()
        for ip in ips:
            for lo, hi, path in regions:
                if lo <= ip < hi:
                    inside[(lo, hi, path)] += 1
                    break
        if not inside:
            sys.exit("profile_jit: no sample fell in the JIT code")
        (lo, hi, path), n_jit = inside.most_common(1)[0]
        ins = _instructions(lo, path)
        hits = collections.Counter(ip for ip in ips if lo <= ip < hi)
        total = len(ips)
        print(f"{args.workload}: {total} samples, {n_jit / total:.1%} in the JIT code region of {hi - lo} bytes")
        kinds = collections.Counter()
        for a, n in hits.items():
            s = ins.get(a, "")
            kinds["vector (ymm/zmm)" if ("ymm" in s or "zmm" in s) else
                  "scalar double" if re.search(r"\bv\w+sd\b", s) else "other"] += n
        for k, n in kinds.most_common():
            print(f"  {k:<18} {n / total:6.1%}")
        windows = collections.Counter()
        for a, n in hits.items():
            windows[a // 256 * 256] += n
        print("  hottest 256-byte windows (samples, vector / scalar-double instructions in the window):")
        for w, n in windows.most_common(args.top):
            seg = [s for a, s in ins.items() if w <= a < w + 256]
            nv = sum("ymm" in s or "zmm" in s for s in seg)
            ns = sum(bool(re.search(r"\bv\w+sd\b", s)) for s in seg)
            print(f"    {w:x} {n / total:6.1%}  {nv:3d} / {ns:3d}")
        for w, _ in windows.most_common(args.show):
            print(f"--- {w:x}")
            for a in sorted(a for a in ins if w <= a < w + 256):
                print(f"  {a:x} {hits.get(a, 0):6d}  {ins[a]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
