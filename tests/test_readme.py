"""The README's commands are the ones that work, and its shown output is what they print."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks() -> list[str]:
    return re.findall(r"```(?:bash)?\n(.*?)```", README, flags=re.S)


def test_ci_runs_the_readme_test_command() -> None:
    test_cmd = next(b.strip() for b in _blocks() if "pytest" in b)
    assert test_cmd.endswith("python -m pytest -q")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert re.search(r"^python -m pytest -q$", ci, flags=re.M)


def test_the_readme_demo_output_is_what_the_demo_prints() -> None:
    shown = next(b for b in _blocks() if b.startswith("flexprod demo — services"))
    flexprod = Path(sys.executable).with_name("flexprod")
    done = subprocess.run([str(flexprod), "demo", "--time-scale", "instant"],
                          capture_output=True, text=True, timeout=120, env={
                              "COLUMNS": "400", "PATH": str(flexprod.parent), "TERM": "dumb"})
    assert done.returncode == 0, done.stderr
    out = done.stdout
    lines = [ln.strip() for ln in shown.splitlines()]
    # lines that do not depend on ports, timing or the speed of the demo
    stable = [ln for ln in lines if ln.startswith(("Manager agent", "Order 1", "✓ Step 9",
                                                   "Operator agent of storage_1"))]
    assert len(stable) >= 4
    for ln in stable:
        assert ln in out, ln
    for row in ("wp-steel-1", "drilled", "quality_tested, raw_material_checked"):
        assert row in out
    assert "Outcome: done  (29 functionality calls" in out
