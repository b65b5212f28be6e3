// swarmplan watch: draws /api/mission once and every frame of /api/stream (Server-Sent Events).
// Read-only: this page only GETs; nothing here can command the swarm. No library, nothing
// loaded from elsewhere. Everything drawn is in SVG (the DOM), in the mission's ENU metres
// projected to pixels (east right, north up).
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const stats = { frames: 0, first_ms: null, last_ms: null, epochs: [], errors: 0 };
window.watchStats = stats;  // for tests and benchmarks: frames drawn and when

let scene = null;           // /api/mission
let colours = {};           // channel -> colour
let view = { s: 1, e0: 0, n1: 0, ox: 0, oy: 0 };
let lastState = null;
let lastEventSeq = 0;

function el(tag, attrs, parent) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

function px(p) {  // ENU [e, n] metres -> [x, y] pixels
  return [view.ox + (p[0] - view.e0) * view.s, view.oy + (view.n1 - p[1]) * view.s];
}

function fit() {
  const svg = $("map");
  const w = svg.clientWidth || 800, h = svg.clientHeight || 600;
  const pts = scene.geofence.polygon_enu.concat(
    scene.threats.flatMap((t) => [[t.center_enu[0] - t.radius_m, t.center_enu[1] - t.radius_m],
                                  [t.center_enu[0] + t.radius_m, t.center_enu[1] + t.radius_m]]));
  const es = pts.map((p) => p[0]), ns = pts.map((p) => p[1]);
  const e0 = Math.min(...es), e1 = Math.max(...es), n0 = Math.min(...ns), n1 = Math.max(...ns);
  const pad = 24;
  const s = Math.min((w - 2 * pad) / Math.max(e1 - e0, 1), (h - 2 * pad) / Math.max(n1 - n0, 1));
  view = { s, e0, n1, ox: pad + ((w - 2 * pad) - (e1 - e0) * s) / 2,
           oy: pad + ((h - 2 * pad) - (n1 - n0) * s) / 2 };
}

function pathOf(points) {
  return points.map((p, i) => (i ? "L" : "M") + px(p).map((v) => v.toFixed(1)).join(",")).join("");
}

function drawScene() {
  fit();
  const g = $("scene");
  g.replaceChildren();
  el("path", { d: pathOf(scene.geofence.polygon_enu) + "Z", class: "fence" }, g);
  for (const t of scene.threats) {
    const [x, y] = px(t.center_enu);
    el("circle", { cx: x, cy: y, r: t.radius_m * view.s, class: "threat" }, g);
    el("text", { x: x, y: y, class: "label", "text-anchor": "middle" }, g).textContent = t.name;
  }
  for (const c of scene.channels) {
    el("path", { d: pathOf(c.gate_enu), class: "gate", stroke: c.colour }, g);
    const [x, y] = px(c.gate_enu[1]);
    el("text", { x: x + 6, y: y, class: "label" }, g).textContent = c.name;
  }
  for (const [name, a] of [["start", scene.start_area], ["target", scene.target_area]]) {
    const [x, y] = px(a.center_enu);
    el("circle", { cx: x, cy: y, r: a.radius_m * view.s, class: "area" }, g);
    el("text", { x: x, y: y + a.radius_m * view.s + 14, class: "label", "text-anchor": "middle" },
       g).textContent = name;
  }
  for (const p of scene.target_slots_enu) {
    const [x, y] = px(p);
    el("path", { d: `M${x - 3},${y - 3}L${x + 3},${y + 3}M${x - 3},${y + 3}L${x + 3},${y - 3}`,
                 class: "slot" }, g);
  }
  for (const f of scene.fleet) {
    const [x, y] = px(f.start_enu);
    el("circle", { cx: x, cy: y, r: 3, class: "slot" }, g);
  }
  drawScale();
  for (const id of ["plans", "deviations", "closest-line", "ghosts", "markers"]) $(id).replaceChildren();
  if (lastState) update(lastState);
}

function drawScale() {
  const g = $("scalebar");
  g.replaceChildren();
  const svg = $("map");
  const target = 120 / view.s;  // metres in about 120 px
  const m = [10, 20, 50, 100, 200, 500, 1000, 2000, 5000].find((v) => v >= target) || 5000;
  const x = 16, y = (svg.clientHeight || 600) - 14;
  const sg = el("g", { class: "scale" }, g);
  el("line", { x1: x, y1: y, x2: x + m * view.s, y2: y }, sg);
  el("text", { x: x, y: y - 5 }, sg).textContent = `${m} m (ENU, north up)`;
}

function child(parent, selector, make) {
  let node = parent.querySelector(selector);
  if (!node) node = make();
  return node;
}

function marker(parent, cls, u) {
  return child(parent, `g.${cls}[data-uav="${u.id}"]`, () => {
    const g = el("g", { class: cls, "data-uav": u.id }, parent);
    el("path", { d: "M0,-11L7,8L0,4L-7,8Z", class: "body" }, g);
    el("text", cls === "ghost" ? { x: 10, y: 18 } : { x: 10, y: -8 }, g);
    return g;
  });
}

function place(g, p, heading, label) {
  const [x, y] = px(p);
  const body = g.querySelector(".body");
  body.setAttribute("transform", `rotate(${(heading || 0).toFixed(1)})`);
  g.setAttribute("transform", `translate(${x.toFixed(1)},${y.toFixed(1)})`);
  g.setAttribute("data-e", p[0].toFixed(2));
  g.setAttribute("data-n", p[1].toFixed(2));
  g.querySelector("text").textContent = label;
}

function update(st) {
  lastState = st;
  const seen = new Set();
  for (const u of st.uavs) {
    seen.add(u.id);
    const colour = colours[u.channel] || "#666";
    const lost = u.state === "lost";
    // the committed plan, dashed, in its channel's colour
    if (u.plan) {
      const path = child($("plans"), `path[data-uav="${u.id}"]`,
                         () => el("path", { class: "plan", "data-uav": u.id }, $("plans")));
      path.setAttribute("d", pathOf(u.plan.waypoints_enu));
      path.setAttribute("stroke", colours[u.plan.channel] || colour);
      path.setAttribute("class", lost ? "plan lost" : "plan");
      path.setAttribute("data-epoch", u.plan.epoch);
      path.setAttribute("data-revision", u.plan.revision);
    }
    // the UAV where it said it is
    if (u.position_enu) {
      const g = marker($("markers"), "uav", u);
      g.querySelector(".body").setAttribute("fill", colour);
      g.setAttribute("class", lost ? "uav lost" : "uav");
      g.setAttribute("data-state", u.state);
      g.setAttribute("data-epoch", u.epoch);
      place(g, u.position_enu, u.heading_deg, `${u.id} ${u.state}`);
    }
    // a lost UAV's ghost: where its last plan puts it now
    const ghost = $("ghosts").querySelector(`g.ghost[data-uav="${u.id}"]`);
    if (lost && u.ghost_enu) {
      const g = ghost || marker($("ghosts"), "ghost", u);
      place(g, u.ghost_enu, u.heading_deg, `${u.id} ghost`);
    } else if (ghost) {
      ghost.remove();
    }
    // its deviation from plan, as a line to where the plan puts it
    const dev = $("deviations").querySelector(`line[data-uav="${u.id}"]`);
    if (!lost && u.position_enu && u.planned_enu && u.deviation_m !== null) {
      const line = dev || el("line", { class: "deviation", "data-uav": u.id }, $("deviations"));
      const [x1, y1] = px(u.position_enu), [x2, y2] = px(u.planned_enu);
      Object.entries({ x1, y1, x2, y2 }).forEach(([k, v]) => line.setAttribute(k, v.toFixed(1)));
    } else if (dev) {
      dev.remove();
    }
  }
  for (const layer of ["plans", "markers", "ghosts", "deviations"]) {
    for (const node of [...$(layer).children]) {
      if (!seen.has(node.getAttribute("data-uav"))) node.remove();
    }
  }
  drawClosest(st);
  drawPanel(st);
  stats.frames += 1;
  const now = performance.now();
  if (stats.first_ms === null) stats.first_ms = now;
  stats.last_ms = now;
  if (!stats.epochs.length || stats.epochs[stats.epochs.length - 1] !== st.epoch) stats.epochs.push(st.epoch);
  document.body.setAttribute("data-frames", stats.frames);
}

function drawClosest(st) {
  const g = $("closest-line");
  g.replaceChildren();
  const box = $("closest");
  const c = st.closest;
  if (!c) {
    box.textContent = "closest pair: -";
    box.setAttribute("data-ok", "");
    return;
  }
  const where = (id) => {
    const u = st.uavs.find((v) => v.id === id);
    return u.state === "lost" ? u.ghost_enu : u.position_enu;
  };
  const [x1, y1] = px(where(c.uavs[0])), [x2, y2] = px(where(c.uavs[1]));
  el("line", { x1, y1, x2, y2, class: c.ok ? "closest" : "closest bad" }, g);
  box.textContent = `closest pair: ${c.uavs[0]}-${c.uavs[1]} ${c.distance_m.toFixed(1)} m ` +
    `(d_s ${c.safe_distance_m} m) ${c.ok ? "ok" : "BELOW d_s"}${c.ghost ? " (with a ghost)" : ""}`;
  box.setAttribute("data-ok", String(c.ok));
  box.setAttribute("data-distance", c.distance_m);
}

function cell(tr, text, cls, attrs) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  for (const [k, v] of Object.entries(attrs || {})) td.setAttribute(k, v);
  tr.appendChild(td);
}

function drawPanel(st) {
  $("mission").textContent = `swarmplan watch: ${st.mission}`;
  $("clock").textContent = `t=${st.t_s.toFixed(1)} s  x${st.speedup}`;
  $("epoch").textContent = st.epoch;
  $("epoch").setAttribute("data-epoch", st.epoch);
  $("announcer").textContent = st.announcer || "-";
  const drops = Object.entries(st.drops).map(([k, v]) => `${v} ${k}`).join(", ");
  $("drops").textContent = `messages ${st.messages}; dropped ${st.drops_total}${drops ? ": " + drops : ""}`;
  const rows = [];
  for (const u of st.uavs) {
    const tr = document.createElement("tr");
    tr.setAttribute("data-uav", u.id);
    tr.setAttribute("data-state", u.state);
    cell(tr, u.id);
    cell(tr, u.state, "state", { "data-state": u.state });
    cell(tr, u.epoch === null ? "-" : u.epoch);
    cell(tr, u.channel || "-");
    cell(tr, u.deviation_m === null ? "-" : u.deviation_m.toFixed(1));
    cell(tr, u.age_s === null ? "-" : u.age_s.toFixed(1));
    rows.push(tr);
  }
  document.querySelector("#uavs tbody").replaceChildren(...rows);
  const rrows = [];
  for (const r of [...st.rounds].reverse()) {
    const tr = document.createElement("tr");
    tr.setAttribute("data-epoch", r.epoch);
    cell(tr, r.epoch);
    cell(tr, r.announcer || "(missed)");
    cell(tr, r.members.length ? r.members.length : "-");
    const n = r.digests.reduce((sum, g) => sum + g.uavs.length, 0);
    cell(tr, `${r.agreement} (${n}/${r.members.length || n})`, "agreement",
         { "data-agreement": r.agreement, title: r.digests.map((g) => `${g.digest}: ${g.uavs.join(" ")}`).join("\n") });
    rrows.push(tr);
  }
  document.querySelector("#rounds tbody").replaceChildren(...rrows);
  const list = $("events");
  for (const e of st.events) {
    if (e.seq <= lastEventSeq) continue;
    lastEventSeq = e.seq;
    const li = document.createElement("li");
    li.setAttribute("data-kind", e.kind);
    li.textContent = `t=${e.t_s.toFixed(1)} ${e.text}`;
    list.prepend(li);
  }
  while (list.children.length > 200) list.lastChild.remove();
}

async function start() {
  scene = await (await fetch("/api/mission")).json();
  for (const c of scene.channels) colours[c.name] = c.colour;
  drawScene();
  window.addEventListener("resize", drawScene);
  const source = new EventSource("/api/stream");
  source.onopen = () => { $("link").textContent = "live"; $("link").dataset.state = "live"; };
  source.onerror = () => { stats.errors += 1; $("link").textContent = "reconnecting";
                           $("link").dataset.state = "stale"; };
  source.onmessage = (msg) => update(JSON.parse(msg.data));
}

start();
