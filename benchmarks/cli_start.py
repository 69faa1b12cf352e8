"""How fast the command line starts: wall time of whole ``flexprod`` processes, and where
their imports go.

Each command runs ``--runs`` times as a fresh process (after one unmeasured run that warms
the file cache), the way a user or a script starts it; the figures are min, median, mean and
max of the wall time, stdout thrown away. Then one run of the first command under
``python -X importtime`` gives the import time of the modules it loaded, heaviest first.

``--src DIR`` puts a checkout's ``src`` folder first on ``PYTHONPATH``, so one machine
measures two versions side by side, e.g. the last commit against the working tree:

    git archive HEAD src | tar -x -C /tmp/head
    python benchmarks/cli_start.py --src /tmp/head/src     # before
    python benchmarks/cli_start.py                         # after (the installed tree)

    python benchmarks/cli_start.py [--runs 10] [--src DIR] [--top 15] [--json]

Run it from the repository root (``plant check`` reads the shipped plant by its path there).

The processes start as ``python -c "from flexprod.cli import main; main()" ARGS`` (the
console script's code path; ``python -m flexprod`` is newer than some versions measured).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

COMMANDS: list[list[str]] = [
    ["plan", "produce a steel sheet with a hole"],
    ["--help"],
    ["version"],
    ["plant", "check", "src/flexprod/plants/ias_lab.yaml"],
]
ENTRY = "from flexprod.cli import main; main()"


def _env(src: str | None, runtime: str) -> dict[str, str]:
    env = dict(os.environ, COLUMNS="100", FLEXPROD_RUNTIME_DIR=runtime)
    env.pop("FLEXPROD_TOKEN", None)
    if src:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
    return env


def wall_times(args: list[str], runs: int, env: dict[str, str]) -> list[float]:
    """Seconds each of ``runs`` fresh processes took (one more, first, not counted)."""
    out = []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", ENTRY, *args], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        elapsed = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"flexprod {' '.join(args)} exited {proc.returncode}: "
                             f"{proc.stderr.strip()[-500:]}")
        if i:
            out.append(elapsed)
    return out


def import_times(args: list[str], env: dict[str, str]) -> dict[str, Any]:
    """``-X importtime`` of one run: the total and every module's cumulative microseconds."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-c", ENTRY, *args], env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    modules: dict[str, int] = {}
    total = 0
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line[len("import time:"):].split("|")
        if not cumulative.strip().isdigit():
            continue  # the header line
        level = (len(name) - len(name.lstrip())) // 2
        modules[name.strip()] = int(cumulative)
        if level == 0:
            total += int(cumulative)
    return {"total_us": total, "modules": modules}


def _stats(times: list[float]) -> dict[str, float]:
    return {"min": min(times), "median": statistics.median(times),
            "mean": statistics.fmean(times), "max": max(times)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10, help="processes per command")
    parser.add_argument("--src", help="a checkout's src folder to measure instead")
    parser.add_argument("--top", type=int, default=15, help="heaviest imports to list")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="flexprod-start-") as runtime:
        env = _env(args.src, runtime)
        where = subprocess.run([sys.executable, "-c", "import flexprod; print(flexprod.__file__)"],
                               env=env, capture_output=True, text=True).stdout.strip()
        rows = [{"command": " ".join(cmd), **_stats(wall_times(cmd, args.runs, env))}
                for cmd in COMMANDS]
        imports = import_times(COMMANDS[0], env)
    heavy = sorted(imports["modules"].items(), key=lambda kv: -kv[1])[:args.top]
    result = {"flexprod": where, "python": platform.python_version(),
              "cores": os.cpu_count(), "runs": args.runs, "commands": rows,
              "imports_of_plan_ms": round(imports["total_us"] / 1000, 1),
              "heaviest_imports_ms": {name: round(us / 1000, 1) for name, us in heavy}}
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"flexprod from {where}; Python {result['python']}, {result['cores']} cores, "
          f"{args.runs} runs per command (wall time, s)")
    print(f"{'command':52s} {'min':>6s} {'median':>7s} {'mean':>6s} {'max':>6s}")
    for row in rows:
        print(f"{row['command'][:52]:52s} {row['min']:6.3f} {row['median']:7.3f} "
              f"{row['mean']:6.3f} {row['max']:6.3f}")
    print(f"\nimports of `flexprod {' '.join(COMMANDS[0])}`: {result['imports_of_plan_ms']} ms "
          "(-X importtime, one run); heaviest, cumulative:")
    for name, ms in result["heaviest_imports_ms"].items():
        print(f"  {ms:8.1f} ms  {name}")


if __name__ == "__main__":
    main()
