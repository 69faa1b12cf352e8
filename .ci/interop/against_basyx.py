"""flexprod against the Eclipse BaSyx Python SDK's HTTP server (not ours): the server serves
our JSON export; `twin show`, `plan --aas` and one full MES order (`serve --aas`, `run`) go
through it, with the plant's control services in a process of their own. One line is printed;
exit 1 if anything fails.

    python against_basyx.py FLEXPROD BASYX_PYTHON
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
TASK = "produce a steel sheet with a hole"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(url: str, proc: subprocess.Popen[bytes], log: Path) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{proc.args} exited: {log.read_text()[-2000:]}")
        try:
            urllib.request.urlopen(url, timeout=1)
            return
        except urllib.error.HTTPError:
            return  # it answers (401 without a token is an answer)
        except OSError:
            time.sleep(0.2)
    raise RuntimeError(f"{url} did not answer within 60 s")


def run(cmd: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[1:3])} exited {done.returncode}: "
                           f"{(done.stdout + done.stderr)[-2000:]}")
    return done


def main(flexprod: str, basyx_python: str) -> int:
    work = Path(tempfile.mkdtemp(prefix="flexprod-basyx-"))
    env = {**os.environ, "FLEXPROD_RUNTIME_DIR": str(work / "runtime"), "COLUMNS": "200"}
    env.pop("FLEXPROD_TOKEN", None)
    control, basyx, mes = free_port(), free_port(), free_port()
    control_url, aas_url = f"http://127.0.0.1:{control}", f"http://127.0.0.1:{basyx}/api/v3.0"
    procs: list[subprocess.Popen[bytes]] = []

    def start(cmd: list[str], name: str, probe: str) -> None:
        log = work / f"{name}.log"
        procs.append(subprocess.Popen(cmd, stdout=log.open("wb"), stderr=subprocess.STDOUT,
                                      env=env))
        wait_for(probe, procs[-1], log)

    try:
        run([flexprod, "twin", "export", "--format", "json", str(work / "twin.json"),
             "--control-url", control_url], env)
        start([flexprod, "plant", "serve", "--port", str(control), "--time-scale", "instant"],
              "plant", control_url + "/events")
        start([basyx_python, str(HERE / "basyx_serve.py"), str(work / "twin.json"),
               str(basyx)], "basyx", aas_url + "/shells")
        shown = json.loads(run([flexprod, "twin", "show", aas_url], env).stdout)
        plan = json.loads(run([flexprod, "plan", TASK, "--aas", aas_url, "--json"],
                              env).stdout)
        start([flexprod, "serve", "--aas", aas_url, "--db", str(work / "mes.db"),
               "--mes-port", str(mes)], "mes", f"http://127.0.0.1:{mes}/")
        order = json.loads(run([flexprod, "run", TASK, "--mes", f"http://127.0.0.1:{mes}",
                                "--json"], env).stdout)
        steps = sum(len(w["steps"]) for w in plan["workpieces"]) if "workpieces" in plan \
            else len(plan.get("steps", []))
        ok = order.get("outcome") == "done" and len(shown["modules"]) > 0 and steps > 0
        print(f"{'PASS' if ok else 'FAIL'} basyx-python-sdk 1.2.1 server: twin show "
              f"{len(shown['modules'])} modules; plan --aas {steps} steps; MES order "
              f"{order.get('outcome')} ({order.get('calls', '?')} calls)")
        return 0 if ok else 1
    except (RuntimeError, ValueError, KeyError, subprocess.TimeoutExpired) as exc:
        print(f"FAIL basyx-python-sdk 1.2.1 server: {exc}")
        print(f"  (logs: {work})")
        return 1
    finally:
        for proc in reversed(procs):
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1], sys.argv[2]))
