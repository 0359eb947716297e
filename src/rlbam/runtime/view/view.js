// rlbam live view: draws each frame pushed on /ws as SVG, the room seen from above.
// Robot frame: x forward (up on the page), y left (left on the page), metres.
"use strict";
const NS = "http://www.w3.org/2000/svg";
const room = document.getElementById("room");
const facts = document.getElementById("facts");
const status = document.getElementById("status");
// what the page shows, for whoever inspects it (the browser test reads it)
window.rlbamView = { frames: 0, last: null };

function el(name, attrs, parent, text) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  if (parent) parent.appendChild(e);
  return e;
}
// page coordinates of a robot-frame point: page x = -y, page y = 5 - x (robot at the bottom)
const px = (x, y) => [-y, 5 - x];

// Persons standing close wrote their labels over each other: from the top of the page down,
// each label is moved down the least it takes to clear the labels above it (boxes as drawn, with
// a gap), and a moved label is tied to its person by a thin leader line.
function unstack(labels) {
  const gap = 0.04, placed = [];
  labels.sort((a, b) => a.y - b.y || a.x - b.x);
  for (const l of labels) {
    const box = l.label.getBBox();
    let dy = 0, moved = true;
    while (moved) {
      moved = false;
      for (const o of placed) {
        if (box.x < o.x + o.width + gap && o.x < box.x + box.width + gap &&
            box.y + dy < o.y + o.height + gap && o.y < box.y + box.height + dy + gap) {
          dy = o.y + o.height + gap - box.y;
          moved = true;
        }
      }
    }
    if (dy) {
      l.label.setAttribute("transform", `translate(0 ${dy})`);
      el("line", { class: "leader", x1: l.x + 0.18, y1: l.y, x2: l.x + 0.24, y2: l.y + dy - 0.12 }, l.pg);
    }
    placed.push({ x: box.x, y: box.y + dy, width: box.width, height: box.height });
  }
}

function draw(f) {
  while (room.firstChild) room.removeChild(room.firstChild);
  const g = el("g", {}, room);
  const [rx, ry] = px(0, 0);
  f.zones.forEach((r, i) => {
    el("circle", { class: "zone", cx: rx, cy: ry, r: r }, g);
    el("text", { class: "zone-label", x: rx + 0.05, y: ry - r - 0.03 }, g, i === 0 ? `personal < ${r} m` : `social < ${r} m`);
  });
  el("path", { class: "robot", d: `M ${rx} ${ry - 0.2} L ${rx - 0.15} ${ry + 0.1} L ${rx + 0.15} ${ry + 0.1} Z` }, g);
  const scanning = ["stale", "empty", "invalid_q"].includes(f.source);
  const [lx, ly] = px(f.look_at[0], f.look_at[1]);
  el("line", { class: "gaze" + (scanning ? " scanning" : ""), x1: rx, y1: ry, x2: lx, y2: ly }, g);
  const held = f.source === "hold" && f.proposal && f.proposal !== f.target;
  if (f.object) {
    const [ox, oy] = px(f.object.x, f.object.y);
    const o = el("g", { class: "object" + (f.target === "object" ? " is-target" : ""), "data-target": "object" }, g);
    el("rect", { x: ox - 0.12, y: oy - 0.12, width: 0.24, height: 0.24 }, o);
    if (f.truth === "object") el("circle", { class: "ring-truth", cx: ox, cy: oy, r: 0.3 }, o);
    if (held && f.proposal === "object") el("circle", { class: "ring-proposal", cx: ox, cy: oy, r: 0.36 }, o);
  }
  const maxEa = Math.max(1, ...f.persons.map(p => p.ea));
  const labels = [];
  for (const p of f.persons) {
    const [x, y] = px(p.x, p.y);
    const isTarget = f.target === p.target;
    const pg = el("g", { class: "person" + (isTarget ? " is-target" : ""), "data-slot": p.slot, "data-target": p.target,
                         "data-activity": p.activity }, g);
    el("circle", { class: "body", cx: x, cy: y, r: 0.18 }, pg);
    // the direction the person faces: towards the robot, turned by theta
    const yaw = Math.atan2(-p.y, -p.x) - p.theta * Math.PI / 180;
    const [hx, hy] = px(p.x + 0.35 * Math.cos(yaw), p.y + 0.35 * Math.sin(yaw));
    el("line", { class: "heading", x1: x, y1: y, x2: hx, y2: hy }, pg);
    if (isTarget) el("circle", { class: "ring-target", cx: x, cy: y, r: 0.27 }, pg);
    if (f.truth === p.target) el("circle", { class: "ring-truth", cx: x, cy: y, r: 0.33 }, pg);
    if (held && f.proposal === p.target) el("circle", { class: "ring-proposal", cx: x, cy: y, r: 0.39 }, pg);
    const label = el("g", { class: "label" }, pg);
    el("text", { x: x + 0.24, y: y - 0.12 }, label, `slot ${p.slot}${p.id ? " (" + p.id + ")" : ""}: ${p.activity}`);
    el("rect", { class: "ea-back", x: x + 0.24, y: y - 0.05, width: 0.8, height: 0.08 }, label);
    el("rect", { class: "ea-bar", x: x + 0.24, y: y - 0.05, width: 0.8 * p.ea / maxEa, height: 0.08 }, label);
    el("text", { x: x + 0.24, y: y + 0.2 }, label, `EA ${p.ea >= 10 ? p.ea.toFixed(0) : p.ea.toFixed(2)}  EAM ${p.eam.toFixed(0)}`);
    labels.push({ label, pg, x, y });
  }
  unstack(labels);
  let by = -1.2;
  if (f.source === "stale") { el("text", { class: "banner stale", x: -4.8, y: by += 0.35 }, g, "STALE: no perception, scanning"); }
  if (f.source === "empty") { el("text", { class: "banner stale", x: -4.8, y: by += 0.35 }, g, "nobody there: scanning"); }
  if (f.oversight) { el("text", { class: "banner oversight", x: -4.8, y: by += 0.35 }, g, "OVERSIGHT: low confidence or margin"); }
  const rows = [["tick", f.tick], ["t", f.t.toFixed(2) + " s"], ["target", f.target], ["source", f.source],
                ["proposal", f.proposal || "-"],
                ["confidence", f.confidence === null ? "-" : f.confidence.toFixed(2)],
                ["margin", f.margin === null ? "-" : f.margin.toFixed(2)], ["oversight", f.oversight ? "yes" : "no"]];
  if (f.truth !== null) rows.push(["true target", f.truth]);
  if (f.accuracy) rows.push(["running accuracy", (100 * f.accuracy.correct / f.accuracy.n).toFixed(1) + " % of " + f.accuracy.n + " ticks"]);
  facts.replaceChildren(...rows.flatMap(([k, v]) => {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v; dd.dataset.fact = k;
    return [dt, dd];
  }));
}

function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  ws.onopen = () => { status.textContent = "live"; status.dataset.state = "live"; };
  ws.onmessage = (msg) => {
    const f = JSON.parse(msg.data);
    draw(f);
    window.rlbamView.frames += 1;
    window.rlbamView.last = f;
  };
  ws.onclose = () => { status.textContent = "disconnected, retrying"; status.dataset.state = "closed"; setTimeout(connect, 1000); };
}
connect();
