"""What an MCP host is shown of addresses in the MES's answers: the MES's and the AAS
server's origins as they are, every other one as <plant>, the text around them intact."""

from __future__ import annotations

import pytest

from flexprod.mcp_server.redact import only_known_origins

MES = "http://127.0.0.1:8000"


@pytest.mark.parametrize(("text", "shown"), [
    # the review found a known origin swallowed with its ":" and "." (and so hidden)
    ("the MES at http://127.0.0.1:8000: refused", "the MES at http://127.0.0.1:8000: refused"),
    ("see http://127.0.0.1:8000.", "see http://127.0.0.1:8000."),
    ("cannot read http://127.0.0.1:5510/events: ConnectError", "cannot read <plant>/events: "
     "ConnectError"),
    ("opc.tcp://[::1]:4840/flexprod/ is down", "<plant>/flexprod/ is down"),
    ("at http://plant.example.com.", "at <plant>."),
])
def test_only_the_known_origins_are_shown(text: str, shown: str) -> None:
    assert only_known_origins(text, {MES}) == shown


def test_answers_are_scrubbed_all_the_way_down() -> None:
    answer = {"reason": "http://10.0.0.5:5010/x", "steps": [{"url": "http://10.0.0.5:5010"}],
              "n": 3}
    assert only_known_origins(answer, {MES}) == {"reason": "<plant>/x",
                                                 "steps": [{"url": "<plant>"}], "n": 3}
