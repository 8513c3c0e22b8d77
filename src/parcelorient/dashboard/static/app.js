// parcelorient dashboard: live state over a WebSocket, camera pictures fetched one at a time
// (the next only once the last is drawn, so a slow browser simply gets fewer), overlays drawn here
// from the parcels of that very frame, regions of interest drawn with the mouse and sent back.
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const withToken = (path) => path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token);
const VIEWS = ["top", "side"];
const STALLED_S = 1.0;
let state = null;
const views = {};
for (const v of VIEWS) {  // a figure per camera from the page's template
  const figure = document.getElementById("view-template").content.firstElementChild.cloneNode(true);
  figure.dataset.view = v;
  figure.querySelector(".name").textContent = v;
  figure.querySelector("canvas").id = "canvas-" + v;
  figure.querySelector(".meta").id = "meta-" + v;
  figure.querySelector(".roi-help").id = "help-" + v;
  document.getElementById("views").appendChild(figure);
  views[v] = { canvas: figure.querySelector("canvas"), image: null, shown: null, loading: false,
               parcels: [], roi: [], size: null, mode: null, points: [], drag: null };
}
const $ = (id) => document.getElementById(id);
const text = (x, digits) => (x === null || x === undefined || x === "") ? "-"
  : (typeof x === "number" && digits !== undefined ? x.toFixed(digits) : String(x));

// ---- live state -------------------------------------------------------------------------------
function connect() {
  const scheme = location.protocol === "https:" ? "wss://" : "ws://";
  const ws = new WebSocket(withToken(scheme + location.host + "/ws"));
  ws.onmessage = (e) => { state = JSON.parse(e.data); render(); };
  ws.onclose = () => { $("state").textContent = "reconnecting"; $("state").className = "state failed";
                       setTimeout(connect, 1000); };
}

function render() {
  const h = state.header;
  $("line").textContent = h.line;
  $("source").textContent = h.source;
  $("belt").textContent = h.belt_speed_m_s === null ? "-" : h.belt_speed_m_s.toFixed(2) + " m/s";
  $("state").textContent = h.state;
  $("state").className = "state " + h.state;
  $("error").textContent = h.error || "";
  $("cameras").innerHTML = VIEWS.map((v) => {
    const c = h.cameras[v];
    return `<span class="cam">${v} <b>${escape(c.source || "-")}</b>${c.serial ? " serial " + escape(c.serial) : ""}</span>`;
  }).join("");
  renderHealth(state.health);
  renderRecords(state.records);
  renderRows(state.rows);
  for (const v of VIEWS) nextPicture(v, state.views[v]);
}

function escape(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}

function renderHealth(hl) {
  $("health").querySelector("tbody").innerHTML = VIEWS.map((v) => {
    const c = hl.cameras[v];
    const age = c.last_frame_age_s;
    const cls = age === null || age === undefined || age > STALLED_S ? "stalled" : "fresh";
    return `<tr data-camera="${v}"><td>${v}</td><td>${text(c.fps, 1)}</td><td>${text(c.process_ms, 1)}</td>
      <td>${text(c.latency_ms, 1)}</td><td>${text(c.frames)}</td><td>${text(c.dropped)}</td>
      <td class="${cls}">${age === null || age === undefined ? "none yet" : age.toFixed(1) + " s ago"}</td></tr>`;
  }).join("");
  $("queue").textContent = text(hl.queue_depth);
  $("in-view").textContent = text(hl.in_view);
  $("parcels").textContent = text(hl.parcels);
  $("per-min").textContent = text(hl.parcels_per_min, 1);
  $("rows-count").textContent = text(hl.rows);
  const types = Object.entries(hl.types).sort((a, b) => b[1] - a[1]);
  $("types").innerHTML = types.map(([t, n]) => `<span>${escape(t)} <b>${n}</b></span>`).join("");
  const select = $("filter-type");
  for (const [t] of types) {
    if (![...select.options].some((o) => o.value === t)) select.add(new Option(t, t));
  }
}

function renderRecords(records) {
  const type = $("filter-type").value;
  const find = $("filter-text").value.trim().toLowerCase();
  const shown = records.slice().reverse().filter((r) => (!type || r.orientation_type === type)
    && (!find || Object.values(r).join(" ").toLowerCase().includes(find)));
  $("records").querySelector("tbody").innerHTML = shown.map((r) => {
    const on = Number(r.resting_on_mm) > 0 ? ` on ${r.resting_on_mm}` : "";  // stacked: on the parcel below
    const size = r.length_mm ? `${r.length_mm} x ${r.width_mm} x ${r.height_mm}${on}` : "-";
    return `<tr><td>#${escape(r.parcel_id)}</td><td>${escape(r.orientation_type)}</td><td>${escape(r.rotate_angle || "-")}</td>
      <td>${escape(r.angle_type)}</td><td>${escape(r.arrow_position)}</td><td>${escape(r.arrow_direction)}</td>
      <td>${escape(r.up)}</td><td>${size}</td><td>${escape(r.last_seen_s)}</td></tr>`;
  }).join("");
}

function renderRows(rows) {
  $("rows").querySelector("tbody").innerHTML = rows.slice().reverse().map((r) =>
    `<tr><td>${escape(r.box_number)}</td><td>${escape(r.rotate_angle || "-")}</td><td>${escape(r.angle_type)}</td>
     <td>${escape(r.arrow_position)}</td><td>${escape(r.arrow_direction)}</td><td>${escape(r.orientation_type)}</td>
     <td>${escape((r.data_write_time || "").slice(11, 23))}</td></tr>`).join("");
}

// ---- camera pictures and their overlays -----------------------------------------------------
function nextPicture(v, info) {
  const view = views[v];
  if (info.frame_index !== null && info.frame_index === view.shown && info.parcels.length !== view.parcels.length) {
    view.parcels = info.parcels;  // the frame's parcels came after its picture was shown
    view.canvas.dataset.parcels = String(info.parcels.length);
    caption(v, info);
    draw(v);
  }
  if (view.loading || info.frame_index === null || info.frame_index === view.shown) {
    if (info.frame_index === null) $("meta-" + v).textContent = "no picture yet";
    return;
  }
  view.loading = true;
  const image = new Image();
  image.onload = () => {
    view.loading = false;
    view.image = image;
    view.shown = info.frame_index;
    view.parcels = info.parcels;
    view.roi = info.roi;
    view.size = info.size;
    view.canvas.dataset.frame = String(info.frame_index);
    view.canvas.dataset.parcels = String(info.parcels.length);
    view.canvas.dataset.roi = JSON.stringify(info.roi);
    caption(v, info);
    draw(v);
  };
  image.onerror = () => { view.loading = false; };
  image.src = withToken(`/api/frame/${v}?i=${info.frame_index}`);
}

function caption(v, info) {
  $("meta-" + v).textContent = `frame ${info.frame_index}, t = ${info.timestamp_s.toFixed(2)} s, ` +
    `${info.parcels.length} parcel${info.parcels.length === 1 ? "" : "s"}`;
}

function draw(v) {
  const view = views[v];
  const c = view.canvas;
  if (!view.image) return;
  if (c.width !== view.image.naturalWidth || c.height !== view.image.naturalHeight) {
    c.width = view.image.naturalWidth;
    c.height = view.image.naturalHeight;
  }
  const g = c.getContext("2d");
  g.drawImage(view.image, 0, 0);
  const k = c.width / view.size[0];  // frame pixels -> picture pixels
  g.lineWidth = 2;
  g.font = "12px system-ui, sans-serif";
  for (const p of view.parcels) {
    const [x0, y0, x1, y1] = p.box.map((x) => x * k);
    g.strokeStyle = "#3cdc3c";
    g.strokeRect(x0, y0, x1 - x0, y1 - y0);
    if (p.outline.length > 2) polygon(g, p.outline, k, "#e62828", true);
    let label = `#${p.id}`;
    if (p.angle !== null) label += ` ${p.angle.toFixed(1)}° ${p.angle_type}`;
    if (p.arrow) label += ` ${p.arrow.position}-${p.arrow.direction}`;
    const w = g.measureText(label).width;
    g.fillStyle = "rgba(0,0,0,0.65)";
    g.fillRect(x0, Math.max(0, y0 - 16), w + 8, 16);
    g.fillStyle = "#fff";
    g.fillText(label, x0 + 4, Math.max(12, y0 - 4));
    if (p.arrow && p.arrow.tip && p.arrow.deg !== null) arrow(g, p.arrow.tip, p.arrow.deg, k);
  }
  if (view.roi.length > 2) polygon(g, view.roi, k, "#ffa000", true);
  if (view.mode && view.points.length) polygon(g, view.points, k, "#00c8ff", false);
}

function polygon(g, pts, k, colour, closed) {
  g.strokeStyle = colour;
  g.beginPath();
  pts.forEach(([u, v], i) => (i ? g.lineTo(u * k, v * k) : g.moveTo(u * k, v * k)));
  if (closed) g.closePath();
  g.stroke();
}

function arrow(g, tip, deg, k) {
  const a = (deg * Math.PI) / 180;
  const [tx, ty] = [tip[0] * k, tip[1] * k];
  const [sx, sy] = [tx - 40 * Math.cos(a), ty + 40 * Math.sin(a)];
  g.strokeStyle = g.fillStyle = "#ffdc00";
  g.lineWidth = 3;
  g.beginPath(); g.moveTo(sx, sy); g.lineTo(tx, ty); g.stroke();
  g.beginPath(); g.arc(tx, ty, 4, 0, 2 * Math.PI); g.fill();
  g.lineWidth = 2;
}

// ---- regions of interest -------------------------------------------------------------------
function framePoint(v, event) {
  const view = views[v];
  const r = view.canvas.getBoundingClientRect();
  const k = view.size[0] / r.width;  // css pixels -> frame pixels
  const clamp = (x, hi) => Math.round(Math.min(Math.max(x, 0), hi) * 10) / 10;
  return [clamp((event.clientX - r.left) * k, view.size[0]), clamp((event.clientY - r.top) * k, view.size[1])];
}

function setMode(v, mode) {
  const view = views[v];
  view.mode = mode;
  view.points = [];
  view.canvas.classList.toggle("drawing", !!mode);
  for (const b of view.canvas.parentElement.querySelectorAll("button[data-roi]")) {
    b.classList.toggle("active", b.dataset.roi === mode);
  }
  $("help-" + v).textContent = mode === "polygon" ? "click the corners; double-click (or click the first) to finish"
    : mode === "rect" ? "drag a rectangle" : "";
  draw(v);
}

async function sendRoi(v, points) {
  setMode(v, null);
  const response = await fetch(withToken(`/api/roi/${v}`), {
    method: "POST", headers: { "Content-Type": "application/json", "Authorization": "Bearer " + token },
    body: JSON.stringify({ points }) });
  const answer = await response.json();
  $("help-" + v).textContent = response.ok
    ? (points.length ? `region set (${points.length} points), saved to ${answer.saved_to}` : `region cleared, saved to ${answer.saved_to}`)
    : `not set: ${answer.error}`;
}

for (const v of VIEWS) {
  const view = views[v];
  const c = view.canvas;
  for (const b of c.parentElement.querySelectorAll("button[data-roi]")) {
    b.addEventListener("click", () => {
      if (!view.size) return;
      if (b.dataset.roi === "clear") sendRoi(v, []);
      else setMode(v, view.mode === b.dataset.roi ? null : b.dataset.roi);
    });
  }
  c.addEventListener("mousedown", (e) => {
    if (view.mode === "rect") { view.drag = framePoint(v, e); view.points = [view.drag]; }
  });
  c.addEventListener("mousemove", (e) => {
    if (view.mode === "rect" && view.drag) {
      const [u0, v0] = view.drag; const [u1, v1] = framePoint(v, e);
      view.points = [[u0, v0], [u1, v0], [u1, v1], [u0, v1]];
      draw(v);
    }
  });
  c.addEventListener("mouseup", (e) => {
    if (view.mode === "rect" && view.drag) {
      const [u0, v0] = view.drag; const [u1, v1] = framePoint(v, e);
      view.drag = null;
      sendRoi(v, [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]);
    }
  });
  c.addEventListener("click", (e) => {
    if (view.mode !== "polygon") return;
    const p = framePoint(v, e);
    const last = view.points[view.points.length - 1];
    if (last && Math.hypot(p[0] - last[0], p[1] - last[1]) < 1) return;  // the second click of a double-click
    const first = view.points[0];
    const near = first && Math.hypot(p[0] - first[0], p[1] - first[1]) < view.size[0] / 60;
    if (near && view.points.length >= 3) { sendRoi(v, view.points); return; }
    view.points.push(p);
    draw(v);
  });
  c.addEventListener("dblclick", () => {
    if (view.mode === "polygon" && view.points.length >= 3) sendRoi(v, view.points);
  });
}

// ---- filters and downloads ------------------------------------------------------------------
$("filter-type").addEventListener("change", () => state && renderRecords(state.records));
$("filter-text").addEventListener("input", () => state && renderRecords(state.records));
$("download-history").href = withToken("/api/history.csv");
$("download-parcels").href = withToken("/api/parcels.csv");
connect();
