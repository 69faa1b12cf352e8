"""aas-test-engines' ``check_file`` on every export in a folder (JSON, XML, AASX): one line,
exit 1 if a file fails.

    python check_files.py AAS_TEST_ENGINES FOLDER
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

ERROR = 2  # aas-test-engines levels: 0 info, 1 warning, 2 error, 3 critical


def failures(node: dict[str, Any], path: str = "") -> list[str]:
    here = f"{path} > {node['m']}" if path else str(node["m"])
    bad = [k for k in node.get("s", []) if k.get("l", 0) >= ERROR]
    if node.get("l", 0) < ERROR:
        return []
    return [f for k in bad for f in failures(k, here)] if bad else [here]


def main(ate: str, folder: Path) -> int:
    files = sorted(p for p in folder.iterdir() if p.suffix in (".json", ".xml", ".aasx"))
    problems: list[str] = []
    for path in files:
        done = subprocess.run([ate, "check_file", str(path), "--format", path.suffix[1:],
                               "--output", "json"], capture_output=True, text=True, timeout=600)
        try:
            problems += [f"{path.name}: {f}" for f in failures(json.loads(done.stdout))]
        except (ValueError, KeyError):
            problems.append(f"{path.name}: no report (exit {done.returncode}) "
                            f"{done.stderr[-300:]}")
    formats = ", ".join(sorted({p.suffix[1:] for p in files}))
    ok = bool(files) and not problems
    print(f"{'PASS' if ok else 'FAIL'} aas-test-engines check_file: {len(files)} files "
          f"({formats}), {len(files) - len({p.split(':')[0] for p in problems})} passed")
    for problem in problems[:20]:
        print("  " + problem)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1], Path(sys.argv[2])))
