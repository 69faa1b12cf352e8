"""Once for real: the whole stack on loopback sockets, through the CLI (demo, run)."""

from __future__ import annotations

import json

from mes_helpers import RETURNED_WOOD, stock_with
from typer.testing import CliRunner

from flexprod.cli import app
from flexprod.stack import Stack
from testkit import authed

runner = CliRunner()


def test_demo_json_makes_the_papers_product() -> None:
    result = runner.invoke(app, ["demo", "--json", "--time-scale", "instant"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert set(out) == {"outcome", "reason", "plan", "workpiece", "makespan_s", "calls",
                        "kind", "order", "products"}
    assert [p["id"] for p in out["products"]] == [out["workpiece"]["id"]]
    assert out["outcome"] == "done"
    assert [s["skill"] for s in out["plan"]] == ["S1", "T1", "I1", "T1", "M1", "T1", "I3",
                                                 "T1", "S2"]
    assert out["workpiece"]["features"] == ["drilled"]
    assert out["workpiece"]["location"]["module"] == "storage_1"
    assert out["calls"] == 29 and out["makespan_s"] > 0


def test_demo_over_opc_ua_makes_the_same_product() -> None:
    """``--protocol opcua``: a plant whose modules speak only OPC UA (issue 15)."""
    result = runner.invoke(app, ["demo", "--json", "--time-scale", "instant",
                                 "--protocol", "opcua"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["outcome"] == "done" and out["calls"] == 29
    assert out["workpiece"]["features"] == ["drilled"]
    wrong = runner.invoke(app, ["demo", "--protocol", "modbus"])
    assert wrong.exit_code == 64 and "expected rest or opcua" in wrong.output


def test_demo_refused_exits_2_with_the_reason() -> None:
    result = runner.invoke(app, ["demo", "polish a wooden board", "--json", "--time-scale",
                                 "instant"])
    assert result.exit_code == 2
    out = json.loads(result.stdout)
    assert out["outcome"] == "refused" and "polish" in out["reason"].lower()
    assert out["calls"] == 0


def test_run_against_a_running_stack_with_a_returned_product() -> None:
    with Stack(time_scale="instant") as stack:
        assert stack.urls is not None
        reset = authed.post(stack.urls.control_url + "/admin/reset",
                           json={"stock": stock_with(RETURNED_WOOD)})
        assert reset.status_code == 200
        task = ("the customer returned a wood nameplate and said there should be a painted "
                "customer logo on the backside. The wood nameplate is now in the storage module.")
        result = runner.invoke(app, ["run", task, "--mes", stack.urls.mes_url, "--json"])
        assert result.exit_code == 0, result.output
        out = json.loads(result.stdout)
        assert [s["skill"] for s in out["plan"]] == ["S1", "T1", "I2", "T1", "P2", "T1", "I3",
                                                     "T1", "S2"]
        assert out["workpiece"]["id"] == "wp-returned-1"
        assert out["workpiece"]["features"] == ["milled", "painted_pattern"]
        place = out["workpiece"]["location"]["place"]
        state = authed.get(stack.urls.control_url + "/state").json()
        assert state["places"]["storage_1"][place] == "wp-returned-1"
        # the human-readable form shows the plan table and the paper-like event log
        human = runner.invoke(app, ["run", "produce a steel sheet with a hole", "--mes",
                                    stack.urls.mes_url])
        assert human.exit_code == 0
        assert "Process plan" in human.stdout and "[robotino_7] [" in human.stdout
        assert "Final workpiece" in human.stdout


def test_call_timeout_fits_the_longest_duration_a_parameter_allows() -> None:
    from flexprod.model import load_description
    from flexprod.stack import call_timeout_for

    desc = load_description()
    # painting_1.dry takes up to 600 s (its duration_s parameter); at real time the MES must wait
    assert call_timeout_for(desc, "realtime") >= 600
    assert call_timeout_for(desc, "instant") == 30.0


def test_plan_reads_the_live_state_of_an_opc_ua_plant() -> None:
    """``plan --aas`` on a twin whose status services are OPC UA variables."""
    with Stack(time_scale="instant", protocol="opcua") as stack:
        assert stack.urls is not None
        result = runner.invoke(app, ["plan", "produce a steel sheet with a hole", "--json",
                                     "--aas", stack.urls.aas_url])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["outcome"] == "planned", out
    assert [s["skill"] for s in out["steps"]] == ["S1", "T1", "I1", "T1", "M1", "T1", "I3",
                                                  "T1", "S2"]
