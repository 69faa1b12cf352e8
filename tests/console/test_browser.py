"""The web console in a real browser (Playwright driving Debian's chromium, never a downloaded
one) against a real stack on loopback: sign in with the link the CLI prints, place an order,
see its understanding and plan before it runs, approve it, watch it reach done and see the
workpiece in storage; a refused task shows its reason; a fault injected from the page holds
an order and the page says where its workpiece is.

``FLEXPROD_CHROMIUM`` names the browser (default /usr/bin/chromium); without one the tests
are skipped, unless ``FLEXPROD_REQUIRE_BROWSER=1`` (CI) makes that a failure.
``FLEXPROD_SCREENSHOTS=DIR`` saves the main pages there (docs/screenshots is made so).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from flexprod.stack import Stack

CHROMIUM = os.environ.get("FLEXPROD_CHROMIUM", "/usr/bin/chromium")
SHOTS = os.environ.get("FLEXPROD_SCREENSHOTS")
TASK = "produce a steel sheet with a hole"

if not Path(CHROMIUM).exists():
    if os.environ.get("FLEXPROD_REQUIRE_BROWSER") == "1":
        raise RuntimeError(f"no browser at {CHROMIUM} (apt-get install chromium)")
    pytest.skip(f"no browser at {CHROMIUM} (apt-get install chromium; FLEXPROD_CHROMIUM)",
                allow_module_level=True)

from playwright.sync_api import Page, expect, sync_playwright  # noqa: E402


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    with Stack(time_scale="50") as running:
        yield running


@pytest.fixture
def browser(stack: Stack) -> Iterator[Any]:
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM,
                                     args=["--no-sandbox", "--disable-gpu"])
        yield chromium
        chromium.close()


@pytest.fixture
def page(browser: Any, stack: Stack) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    tab = context.new_page()
    tab.set_default_timeout(30_000)
    assert stack.urls is not None
    tab.goto(f"{stack.urls.mes_url}/console/login#{stack.token}")  # the link serve prints
    tab.wait_for_url(re.compile(r"/console/plant$"))
    yield tab
    context.close()


def shot(page: Page, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / f"{name}.png"), full_page=True)


def place(page: Page, stack: Stack, task: str) -> str:
    """Type a task on the new-order page; returns the order page's URL."""
    assert stack.urls is not None
    page.goto(f"{stack.urls.mes_url}/console/new")
    page.get_by_test_id("task").fill(task)
    page.get_by_test_id("submit-task").click()
    page.wait_for_url(re.compile(r"/console/orders/\d+$"))
    return page.url


def test_sign_in_is_needed_and_a_wrong_token_is_refused(browser: Any, stack: Stack) -> None:
    assert stack.urls is not None
    context = browser.new_context()
    tab = context.new_page()
    tab.goto(f"{stack.urls.mes_url}/console/orders")
    expect(tab).to_have_url(re.compile(r"/console/login$"))  # no session: the sign-in page
    tab.locator("input[name=token]").fill("not-a-token")
    tab.get_by_role("button", name="Sign in").click()
    expect(tab.locator("#login-problem")).to_contain_text("not valid")
    context.close()


def test_plan_before_it_runs_approve_watch_it_reach_done(page: Page, stack: Stack) -> None:
    expect(page.get_by_test_id("module-storage_1")).to_be_visible()
    shot(page, "console-plant")
    place(page, stack, TASK)
    state = page.get_by_test_id("order-state")
    expect(state).to_have_text("awaiting_approval")  # understood and planned, not running
    expect(page.get_by_test_id("understood")).to_contain_text("steel sheet")
    expect(page.get_by_test_id("chain")).to_contain_text("(S1)")
    expect(page.get_by_test_id("chain").locator("li")).to_have_count(9)
    shot(page, "console-approval")
    page.get_by_test_id("approve").click()
    expect(state).to_have_text("done", timeout=60_000)
    where = page.locator("[data-testid^=where-wp-]").first
    expect(where).to_contain_text("storage_1")
    expect(page.get_by_test_id("log")).to_contain_text("[robotino_7]")
    expect(page.locator("svg.gantt rect.bar").first).to_be_visible()
    shot(page, "console-order")
    workpiece = where.locator("b").inner_text()
    page.get_by_role("link", name="Plant").click()
    expect(page.get_by_test_id("module-storage_1")).to_contain_text(workpiece)
    page.get_by_role("link", name="Orders").click()
    expect(page.locator("table.orders")).to_contain_text("done")
    shot(page, "console-orders")


def test_a_refused_task_shows_its_reason(page: Page, stack: Stack) -> None:
    place(page, stack, "produce a gold sheet with a hole")
    expect(page.get_by_test_id("order-state")).to_have_text("refused")
    expect(page.get_by_test_id("order-reason")).to_contain_text("gold")
    expect(page.get_by_test_id("approve")).to_have_count(0)


def test_a_fault_from_the_page_holds_an_order_and_says_where_the_piece_is(
        page: Page, stack: Stack) -> None:
    assert stack.urls is not None
    page.goto(f"{stack.urls.mes_url}/console/faults")
    page.get_by_test_id("fault-module").select_option("cnc_1")
    page.get_by_test_id("fault-functionality").select_option("drill")
    page.get_by_test_id("fault-mode").select_option("always")
    page.get_by_test_id("inject").click()
    expect(page.get_by_test_id("armed")).to_contain_text('"drill"')
    shot(page, "console-disturbances")
    try:
        place(page, stack, TASK)
        page.get_by_test_id("approve").click()
        expect(page.get_by_test_id("order-state")).to_have_text("held", timeout=60_000)
        reason = page.get_by_test_id("order-reason")
        expect(reason).to_contain_text("drill")
        # the held order names its workpiece and the exact place it is (the MES's recovery
        # policy may have brought it back to storage first)
        expect(reason).to_contain_text(re.compile(r"wp-[a-z]+-\d+ is at [a-z0-9_]+/\w+"))
        said = re.search(r"(wp-[a-z]+-\d+) is at ([a-z0-9_]+)/(\w+)", reason.inner_text())
        assert said is not None
        where = page.get_by_test_id(f"where-{said.group(1)}")
        expect(where).to_contain_text(f"{said.group(2)}/{said.group(3)}")
        shot(page, "console-held")
    finally:
        page.goto(f"{stack.urls.mes_url}/console/faults")
        page.get_by_test_id("clear-faults").click()
        expect(page.get_by_test_id("armed")).to_have_text("[]")


#: the page's event stream opens 2 s late (a slow network, a busy machine): what happens
#: meanwhile is in no event the page will get
LATE_STREAM = """
const RealEventSource = window.EventSource;
window.EventSource = function (url) {
  const listeners = [];
  setTimeout(() => {
    const real = new RealEventSource(url);
    for (const [kind, fn] of listeners) real.addEventListener(kind, fn);
  }, 2000);
  return {addEventListener: (kind, fn) => listeners.push([kind, fn])};
};
"""


def test_what_happens_before_the_stream_opens_is_not_missed(page: Page, stack: Stack) -> None:
    """Found in CI under load: an order page rendered before the order was planned never
    showed its approve button. A page catches up when its stream opens."""
    import httpx

    assert stack.urls is not None
    page.add_init_script(LATE_STREAM)
    made = httpx.post(f"{stack.urls.mes_url}/orders", json={"task": TASK, "approval": "manual"},
                      headers={"Authorization": f"Bearer {stack.token}"}, timeout=30)
    assert made.status_code == 201, made.text
    page.goto(f"{stack.urls.mes_url}/console/orders/{made.json()['id']}")
    expect(page.get_by_test_id("order-state")).to_have_text("awaiting_approval")
    # discarded at once, before the stream is open: its one event is never streamed
    discarded = httpx.post(f"{stack.urls.mes_url}/orders/{made.json()['id']}/cancel",
                           headers={"Authorization": f"Bearer {stack.token}"}, timeout=30)
    assert discarded.status_code == 200, discarded.text
    expect(page.get_by_test_id("order-state")).to_have_text("cancelled", timeout=10_000)
