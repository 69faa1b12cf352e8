// The console's actions: each one is a call of the MES API from this page (same origin; the
// session cookie carries the token, the X-Flexprod-Console header marks it as the console's).
"use strict";
const flexprod = (() => {
  const HEADERS = {"Content-Type": "application/json", "X-Flexprod-Console": "1"};

  function toast(text, bad) {
    const el = document.getElementById("toast") || document.getElementById("new-problem");
    if (!el) return;
    el.textContent = text;
    el.className = bad ? "bad shown" : "shown";
    setTimeout(() => { el.className = ""; }, 6000);
  }

  async function call(method, path, body) {
    const r = await fetch(path, {method, headers: HEADERS, credentials: "same-origin",
                                 body: body === undefined ? undefined : JSON.stringify(body)});
    let answer = null;
    try { answer = await r.json(); } catch (e) { answer = null; }
    if (!r.ok) {
      const m = answer && answer.error ? answer.error.message : `HTTP ${r.status}`;
      throw new Error(m);
    }
    return answer;
  }

  async function post(path) {
    try {
      await call("POST", path);
      refreshSoon();
    } catch (e) { toast(e.message, true); }
  }

  async function signIn(event) {
    event.preventDefault();
    const token = new FormData(event.target).get("token");
    await exchange(token);
  }

  async function exchange(token) {
    const problem = document.getElementById("login-problem");
    try {
      await call("POST", "/console/session", {token});
      location.replace("/console/plant");
    } catch (e) { if (problem) problem.textContent = e.message; }
  }

  async function signOut() {
    await call("DELETE", "/console/session").catch(() => null);
    location.replace("/console/login");
  }

  async function submitOrder(body) {
    const problem = document.getElementById("new-problem");
    problem.textContent = "";
    try {
      const order = await call("POST", "/orders", {...body, approval: "manual"});
      location.assign(`/console/orders/${order.id}`);
    } catch (e) { problem.textContent = e.message; }
  }

  function submitTask(event) {
    event.preventDefault();
    submitOrder({task: new FormData(event.target).get("task")});
  }

  function submitForm(event) {
    event.preventDefault();
    const form = event.target, product = {};
    for (const el of form.querySelectorAll("select[name], input[name]")) {
      if (el.dataset.group) continue;
      if (el.type === "checkbox") {
        if (el.value === "on") { if (el.checked) product[el.name] = true; }
        else if (el.checked) (product[el.name] = product[el.name] || []).push(el.value);
      } else if (el.value !== "") {
        product[el.name] = el.type === "number" ? Number(el.value) : el.value;
      }
    }
    for (const box of form.querySelectorAll("input[data-group]:checked")) {
      const group = (product[box.dataset.group] = product[box.dataset.group] || {});
      const params = {};
      for (const p of form.querySelectorAll(`input[data-param^="${box.dataset.group}.${box.value}."]`)) {
        if (p.value !== "") params[p.dataset.param.split(".")[2]] = Number(p.value);
      }
      group[box.value] = params;
    }
    submitOrder({order: {products: [product]}});
  }

  function showFunctionalities(select) {
    const names = select.selectedOptions[0].dataset.functionalities.split(",").filter(Boolean);
    const target = select.form.elements.functionality;
    target.innerHTML = '<option value="">(any: offline, recharge)</option>' +
      names.map((n) => `<option>${n}</option>`).join("");
  }

  async function injectFault(event) {
    event.preventDefault();
    const f = new FormData(event.target), spec = {module: f.get("module"), mode: f.get("mode")};
    if (f.get("functionality")) spec.functionality = f.get("functionality");
    if (f.get("message")) spec.message = f.get("message");
    try {
      const armed = await call("POST", "/plant/faults", spec);
      toast(`armed: ${armed.mode} on ${armed.module}${armed.functionality ? "." + armed.functionality : ""}`);
    } catch (e) { toast(e.message, true); }
    refreshSoon();
  }

  async function clearFaults() {
    try { const r = await call("DELETE", "/plant/faults"); toast(`removed ${r.removed}`); }
    catch (e) { toast(e.message, true); }
    refreshSoon();
  }

  // live pages: the MES's event stream says something happened; every [data-live] part is
  // fetched again once per 400 ms burst of events (the last event of a burst always counts)
  let pending = null;
  function refreshSoon() {
    if (pending) return;
    pending = setTimeout(() => {
      pending = null;
      document.querySelectorAll("[data-live]").forEach((el) => htmx.trigger(el, "refresh"));
    }, 400);
  }
  if (document.body && document.body.dataset.stream) {
    const stream = new EventSource(document.body.dataset.stream);
    // what happened between the page's rendering and the stream's (re)connection is in no
    // event of the stream: catch up once on every open
    stream.addEventListener("open", refreshSoon);
    stream.addEventListener("plant", refreshSoon);
    stream.addEventListener("order", refreshSoon);
  }

  // a sign-in link carries the token after "#": it never reaches a server log
  if (location.pathname === "/console/login" && location.hash.length > 1) {
    const token = decodeURIComponent(location.hash.slice(1));
    history.replaceState(null, "", location.pathname);
    exchange(token);
  }
  return {post, signIn, signOut, submitTask, submitForm, showFunctionalities, injectFault,
          clearFaults};
})();
