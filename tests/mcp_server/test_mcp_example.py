"""examples/mcp_client.py, as a newcomer first runs it: with the MES not up it says so in one
line and exits 1 (it printed a 40-line exception group: its exit happened inside the SDK's
task group)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from flexprod.stack import free_port

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "mcp_client.py"


def test_an_unreachable_mes_is_one_line_and_exit_1() -> None:
    mes = f"http://127.0.0.1:{free_port()}"
    done = subprocess.run([sys.executable, str(EXAMPLE), "--mes", mes], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1, done.stderr[-2000:]
    assert "Traceback" not in done.stderr and "ExceptionGroup" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("refused: ") and f"cannot reach the MES at {mes}" in last
