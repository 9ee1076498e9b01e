// Roost's ground-station page: draws what gcs/web.py sends (snapshots of gcs/web_state.py).
// Plain canvas, no library, no network but this server. Mission frame: x north (up on the page),
// y east (right), z up; metres and sim seconds. The values shown are also written, unrounded, as
// data-* attributes of #values, so that a test can compare them with the bus.
"use strict";

const C = {
  history: "#e08a00", aircraft: "#6b6f76", predicted: "#2b6cb0", band: "rgba(43,108,176,0.13)",
  drone: "#1a7f37", nav: "#0b4f2a", pad: "#c62828", rendezvous: "#7b1fa2", grid: "#e6e8ec", text: "#1d232b",
};
const $ = (id) => document.getElementById(id);
const fmt = (v, d = 1) => (v === null || v === undefined || !Number.isFinite(v) ? "-" : v.toFixed(d));
const xyz = (p, d = 1) => (p ? p.map((c) => fmt(c, d)).join(", ") : "-");

let bounds = null;          // plan view extent, grown (never shrunk) while a run is live
let boundsRun = null;
let replay = null;          // {frames, tracks} of a run directory

// --- values ------------------------------------------------------------------------------------
// Only what changed is written: an unchanged text or attribute written again still costs the browser
// a style, layout and paint pass at every frame, in a process that shares the run's cores.

const written = new Map();   // element id + field → the value last written

function setText(id, text) {
  if (written.get(id) === text) return;
  written.set(id, text);
  $(id).textContent = text;
}

function setData(el, name, v) {
  const text = v === null || v === undefined ? "" : String(v);
  const k = el.id + "." + name;
  if (written.get(k) === text) return;
  written.set(k, text);
  el.dataset[name] = text;
}

function setRows(id, rows, build) {
  // a list rebuilt only when its rows changed
  const text = JSON.stringify(rows);
  if (written.get(id) === text) return;
  written.set(id, text);
  $(id).replaceChildren(...rows.map(build));
}

let linkCells = new Map();   // "process ↔ peer" → its counts' cell

function setLinks(links) {
  // The counters change at every frame: the rows are built when the processes and peers change, and
  // otherwise only the cells whose counts changed are rewritten (not the table rebuilt).
  const names = links.map(([name]) => name).join("\n");
  if (written.get("links") !== names) {
    written.set("links", names);
    linkCells = new Map();
    $("links").replaceChildren(...links.map(([name]) => {
      const tr = document.createElement("tr"), th = document.createElement("th"), td = document.createElement("td");
      th.textContent = name;
      tr.append(th, td);
      linkCells.set(name, td);
      written.delete("link " + name);   // a new cell: written below
      return tr;
    }));
  }
  for (const [name, text] of links) {
    const k = "link " + name;
    if (written.get(k) !== text) { written.set(k, text); linkCells.get(name).textContent = text; }
  }
}

function showValues(f, tracks) {
  const el = $("values");
  setText("v-run", f.run || "-");
  setText("v-t", fmt(f.t, 2) + " s");
  setText("v-phase", (f.phase || "-").toUpperCase());
  setText("v-comms", f.comms || "-");
  const a = f.aircraft, d = f.drone, n = f.nav;
  setText("v-aircraft", a ? `${xyz(a.position)}  ${fmt(a.speed, 1)} m/s` : "-");
  setText("v-drone", d ? `${xyz(d.position)}  ${fmt(d.speed, 1)} m/s` : "-");
  setText("v-nav", n ? `${xyz(n.position)}  σ ${fmt(f.nav_sigma, 2)} m, error ${fmt(f.nav_error, 2)} m` : "-");
  setText("v-battery", f.battery === null ? "-" : `${fmt(f.battery, 0)} %` + (f.failsafe ? "  FAILSAFE" : ""));
  const e = f.estimate;
  setText("v-estimate", e
    ? `${e.model}, ${e.samples ?? "?"} samples: ρ ${fmt(e.q[5], 1)}±${fmt(e.sigma && e.sigma[5], 1)} m, v ${fmt(e.q[4], 2)}±${fmt(e.sigma && e.sigma[4], 2)} m/s`
    : "none yet");
  setText("v-pad", xyz(f.pad));
  setText("v-miss", `${fmt(f.distance_to_pad, 2)} m / ${fmt(f.predicted_miss_sigma, 2)} m`);
  setText("v-touchdown", f.touchdown_time === null ? "-" : `t = ${fmt(f.touchdown_time, 1)} s`);
  setText("v-pad-error", `${fmt(f.pad_error, 2)} m`);
  const ts = f.target_sensor;
  setText("v-sensor", ts
    ? `${ts.frames} frames (${ts.outliers} false), ${ts.accepted ?? "?"} taken, latency ${fmt(ts.age, 3)} s`
    : "none");
  setData(el, "t", f.t);
  setData(el, "run", f.run);
  setData(el, "phase", f.phase);
  setData(el, "planT", f.t_plan);      // the guidance/plan sample the phase comes from
  for (const [name, v] of [["aircraft", a], ["drone", d], ["nav", n]]) {
    setData(el, name + "T", v && v.t);
    ["X", "Y", "Z"].forEach((c, i) => setData(el, name + c, v && v.position[i]));
  }
  setData(el, "navSigma", f.nav_sigma);
  setData(el, "predictedMissSigma", f.predicted_miss_sigma);
  setData(el, "tCommsLost", f.t_comms_lost);
  const pred = f.prediction || [];
  setData(el, "predictionN", pred.length);
  setData(el, "sigmaFirst", pred.length ? pred[0][4] : null);
  setData(el, "sigmaLast", pred.length ? pred[pred.length - 1][4] : null);
  for (const k of ["aircraft", "drone", "nav", "history"]) setData(el, k + "N", (tracks[k] || []).length);
  const v = f.verdict;
  const ve = $("verdict");
  setData(ve, "outcome", v ? v.outcome || "" : "");
  setData(ve, "t", v && v.t);
  setData(ve, "missDistance", v && v.miss_distance);
  setText("verdict", v
    ? `${(v.outcome || "-").toUpperCase()} at t = ${fmt(v.t, 1)} s: miss ${fmt(v.miss_distance, 2)} m, relative speed ${fmt(v.relative_speed, 2)} m/s`
    : "no verdict yet");
  const links = [];
  for (const [proc, peers] of Object.entries(f.links || {}).sort()) {
    for (const [peer, c] of Object.entries(peers).sort()) {
      links.push([`${proc} ↔ ${peer}`, `${c.sent ?? "-"} sent, ${c.received ?? "-"} received, ${c.rejected} rejected`]);
    }
  }
  setLinks(links);
  setRows("events", f.events || [], ([t, src, name, text]) => {
    const li = document.createElement("li");
    li.textContent = `t=${fmt(t, 2)} ${src} ${name}: ${text}`;
    li.dataset.name = name;
    return li;
  });
}

// --- drawing only what changed ----------------------------------------------------------------
// Without a GPU every path stroked is CPU taken from the cores the run shares, at every frame. The
// tracks only grow, so each canvas keeps what it has drawn of them and adds only their new segments;
// it is redrawn whole only when what lies under them (its scale or axes, the prediction, the events)
// has changed, or when a track no longer begins with the rows drawn (the replay's slider moved back,
// a long track thinned by the monitor's state, another run).

class Drawn {
  constructor() { this.key = null; this.tracks = {}; }

  // true when the canvas must be redrawn whole (then call reset)
  stale(key, tracks, names) {
    return key !== this.key || names.some((k) => {
      const d = this.tracks[k], rows = tracks[k] || [];
      return d && (d.n > rows.length || (d.n > 0 && rows[d.n - 1][0] !== d.t));
    });
  }

  reset(key) { this.key = key; this.tracks = {}; }

  // the rows of track `name` not drawn yet: a line continues from its last point drawn, its dashes
  // in phase (lineDashOffset: the length drawn so far); dots are one path, filled once
  append(ctx, name, rows, map, style) {
    const d = this.tracks[name] || (this.tracks[name] = { n: 0, t: null, len: 0 });
    if (rows.length <= d.n) return;
    if (style.dot) {
      ctx.beginPath();
      for (let i = d.n; i < rows.length; i++) {
        const [u, v] = map(rows[i]);
        ctx.moveTo(u + style.dot, v);
        ctx.arc(u, v, style.dot, 0, 2 * Math.PI);
      }
      ctx.fillStyle = style.color;
      ctx.fill();
    } else if (rows.length >= 2) {
      const i0 = Math.max(d.n - 1, 0), drawn = d.len;
      let [pu, pv] = map(rows[i0]);
      ctx.beginPath();
      ctx.moveTo(pu, pv);
      for (let i = i0 + 1; i < rows.length; i++) {
        const [u, v] = map(rows[i]);
        ctx.lineTo(u, v);
        d.len += Math.hypot(u - pu, v - pv);
        pu = u; pv = v;
      }
      ctx.setLineDash(style.dash || []);
      ctx.lineDashOffset = drawn;
      ctx.strokeStyle = style.color;
      ctx.lineWidth = style.width;
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.lineDashOffset = 0;
    }
    d.n = rows.length;
    d.t = rows[rows.length - 1][0];
  }
}

const TRACKS = ["aircraft", "history", "drone", "nav"];   // in the order drawn, each over the one before
const STYLE = {
  aircraft: { color: C.aircraft, width: 1.2, dash: [5, 4] }, drone: { color: C.drone, width: 2 },
  nav: { color: C.nav, width: 1, dash: [2, 3] },
};

const held = {};   // live axis ranges: name → {run, lo, hi}

function range(name, lo, hi, margin, run) {
  // Replayed: [lo, hi]. Live: the range held so far, widened past [lo, hi] by `margin` of its span
  // only when [lo, hi] leaves it, so that an axis (and all that is drawn against it) changes seldom.
  if (replay) return [lo, hi];
  let h = held[name];
  if (!h || h.run !== run) h = held[name] = { run, lo, hi };
  const span = Math.max(hi - lo, h.hi - h.lo, 1e-9);
  if (lo < h.lo) h.lo = lo - margin * span;
  if (hi > h.hi) h.hi = hi + margin * span;
  return [h.lo, h.hi];
}

function offscreen(cv) {
  // a canvas of cv's size, not in the page: a layer drawn once and copied
  if (!cv.layer) { cv.layer = document.createElement("canvas"); cv.layer.width = cv.width; cv.layer.height = cv.height; }
  return cv.layer;
}

// --- the plan view -------------------------------------------------------------------------------

function extent(f, tracks) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  const add = (x, y) => {
    if (Number.isFinite(x) && Number.isFinite(y)) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  };
  for (const k of ["aircraft", "drone", "history"]) for (const r of tracks[k] || []) add(r[1], r[2]);
  for (const r of f.prediction || []) add(r[1], r[2]);
  for (const v of [f.aircraft, f.drone]) if (v) add(v.position[0], v.position[1]);
  if (f.pad) add(f.pad[0], f.pad[1]);
  return x0 <= x1 ? { x0, x1, y0, y1 } : null;
}

function grow(b, e) {
  // Outgrown, the view is widened by a twentieth of its span beyond the new extent, on that side: the
  // view (and so every track drawn in it) changes a few times in a run, not at every frame.
  if (!b) return e;
  if (!e || (e.x0 >= b.x0 && e.x1 <= b.x1 && e.y0 >= b.y0 && e.y1 <= b.y1)) return b;
  const g = { x0: Math.min(b.x0, e.x0), x1: Math.max(b.x1, e.x1), y0: Math.min(b.y0, e.y0), y1: Math.max(b.y1, e.y1) };
  const mx = 0.05 * (g.x1 - g.x0), my = 0.05 * (g.y1 - g.y0);
  return { x0: e.x0 < b.x0 ? g.x0 - mx : g.x0, x1: e.x1 > b.x1 ? g.x1 + mx : g.x1,
    y0: e.y0 < b.y0 ? g.y0 - my : g.y0, y1: e.y1 > b.y1 ? g.y1 + my : g.y1 };
}

function projector(canvas, b) {
  const W = canvas.width, H = canvas.height, m = 30;
  const cx = (b.y0 + b.y1) / 2, cy = (b.x0 + b.x1) / 2;
  const span = Math.max(b.y1 - b.y0, (b.x1 - b.x0) * (W / H), 50) * 1.08;
  const s = (W - 2 * m) / span;
  return { s, key: `${s}|${cx}|${cy}`, px: (x, y) => [W / 2 + (y - cx) * s, H / 2 - (x - cy) * s] };
}

function line(ctx, pts, color, width = 1.5, dash = []) {
  if (pts.length < 2) return;
  ctx.beginPath();
  ctx.setLineDash(dash);
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  pts.forEach(([u, v], i) => (i ? ctx.lineTo(u, v) : ctx.moveTo(u, v)));
  ctx.stroke();
  ctx.setLineDash([]);
}

function dot(ctx, u, v, r, color, fill = true) {
  ctx.beginPath();
  ctx.arc(u, v, r, 0, 2 * Math.PI);
  if (fill) { ctx.fillStyle = color; ctx.fill(); } else { ctx.strokeStyle = color; ctx.stroke(); }
}

function label(ctx, text, u, v, color = C.text) {
  ctx.fillStyle = color;
  ctx.font = "12px system-ui, sans-serif";
  ctx.fillText(text, u + 7, v - 6);
}

function scaleBar(ctx, P, H) {
  const nice = [10, 20, 50, 100, 200, 500, 1000, 2000];
  const m = nice.find((n) => n * P.s > 80) || 5000;
  ctx.strokeStyle = C.text; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(20, H - 18); ctx.lineTo(20 + m * P.s, H - 18); ctx.stroke();
  ctx.fillStyle = C.text; ctx.fillText(`${m} m`, 24, H - 24);
  ctx.fillText("N ↑  E →  (mission frame)", ctx.canvas.width - 170, H - 12);
}

function atTime(rows, t) {
  // the row of a time-sorted track at t, linearly interpolated
  if (!rows.length || t < rows[0][0] || t > rows[rows.length - 1][0]) return null;
  let i = rows.findIndex((r) => r[0] >= t);
  if (i <= 0) return rows[Math.max(i, 0)];
  const a = rows[i - 1], b = rows[i], w = (t - a[0]) / (b[0] - a[0] || 1);
  return a.map((x, k) => x + w * (b[k] - x));
}

const planDrawn = new Drawn();
const LEGEND = [["broadcasts received", C.history], ["aircraft, judge's truth", C.aircraft],
  ["predicted path, 1σ ellipses", C.predicted], ["drone (truth)", C.drone], ["drone filter, 1σ", C.nav],
  ["predicted pad, miss σ", C.pad], ["rendezvous", C.rendezvous]];

function drawPlan(f, tracks, predKey) {
  const cv = $("plan"), ctx = cv.getContext("2d");
  if (boundsRun !== f.run || replay) { bounds = null; boundsRun = f.run; }
  bounds = grow(bounds, extent(f, replay ? replay.tracks : tracks));
  if (!bounds) { ctx.clearRect(0, 0, cv.width, cv.height); planDrawn.reset(null); label(ctx, "waiting for a run…", 20, 30); return; }
  const P = projector(cv, bounds);
  const pred = f.prediction || [];
  // Under the markers: a layer of the predicted path with its 1σ ellipses (the band widens with the
  // time since the last broadcast), and over it the tracks, added to as they grow.
  const base = offscreen(cv), bx = base.getContext("2d");
  const key = `${f.run}|${P.key}|${predKey}`;
  if (planDrawn.stale(key, tracks, TRACKS)) {
    planDrawn.reset(key);
    bx.clearRect(0, 0, base.width, base.height);
    for (const [, x, y, , a, b, th] of pred) {
      const [u, v] = P.px(x, y);
      bx.beginPath();
      // canvas angle from the screen's x axis (east) clockwise; θ is from north towards east
      bx.ellipse(u, v, Math.max(a * P.s, 0.5), Math.max(b * P.s, 0.5), th - Math.PI / 2, 0, 2 * Math.PI);
      bx.fillStyle = C.band; bx.fill();
      bx.strokeStyle = "rgba(43,108,176,0.35)"; bx.lineWidth = 1; bx.stroke();
    }
    line(bx, pred.map((r) => P.px(r[1], r[2])), C.predicted, 2);
  }
  const map = (r) => P.px(r[1], r[2]);
  for (const k of TRACKS) planDrawn.append(bx, k, tracks[k] || [], map, k === "history" ? { color: C.history, dot: 2.2 } : STYLE[k]);
  ctx.globalCompositeOperation = "copy";   // the layer replaces the picture: no clearing pass
  ctx.drawImage(base, 0, 0);
  ctx.globalCompositeOperation = "source-over";
  if (f.aircraft) {
    const [u, v] = P.px(f.aircraft.position[0], f.aircraft.position[1]);
    dot(ctx, u, v, 5, C.aircraft);
    label(ctx, "aircraft: judge's truth", u, v, C.aircraft);
  }
  if (f.nav && f.nav_sigma !== null) {
    const [u, v] = P.px(f.nav.position[0], f.nav.position[1]);
    dot(ctx, u, v, Math.max(f.nav_sigma * P.s, 3), C.nav, false);
  }
  if (f.drone) {
    const [u, v] = P.px(f.drone.position[0], f.drone.position[1]);
    dot(ctx, u, v, 4, C.drone);
    label(ctx, "drone", u, v + 16, C.drone);
  }
  if (f.pad) {
    const [u, v] = P.px(f.pad[0], f.pad[1]);
    ctx.strokeStyle = C.pad; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(u - 6, v - 6); ctx.lineTo(u + 6, v + 6); ctx.moveTo(u + 6, v - 6); ctx.lineTo(u - 6, v + 6); ctx.stroke();
    if (f.predicted_miss_sigma !== null) dot(ctx, u, v, Math.max(f.predicted_miss_sigma * P.s, 2), C.pad, false);
    label(ctx, "predicted pad", u, v + 30, C.pad);
  }
  const rv = f.touchdown_time !== null ? atTime(pred, f.touchdown_time) : null;
  if (rv) {
    const [u, v] = P.px(rv[1], rv[2]);
    ctx.fillStyle = C.rendezvous; ctx.font = "16px system-ui"; ctx.fillText("✶", u - 6, v + 6);
    label(ctx, `rendezvous t=${fmt(f.touchdown_time, 1)} s`, u, v - 10, C.rendezvous);
  }
  ctx.drawImage(legend(), 0, 0);
  scaleBar(ctx, P, cv.height);
}

let legendCanvas = null;

function legend() {
  // drawn once, copied at every frame
  if (legendCanvas) return legendCanvas;
  legendCanvas = document.createElement("canvas");
  legendCanvas.width = 220; legendCanvas.height = 24 + 16 * LEGEND.length;
  const ctx = legendCanvas.getContext("2d");
  ctx.font = "12px system-ui, sans-serif";
  LEGEND.forEach(([text, color], i) => {
    ctx.fillStyle = color; ctx.fillRect(12, 12 + 16 * i, 12, 10);
    ctx.fillStyle = C.text; ctx.fillText(text, 30, 21 + 16 * i);
  });
  return legendCanvas;
}

// --- altitude and events against time -------------------------------------------------------------

function timeAxis(f) {
  // to the prediction's end, or (before there is one) to now, held live with half of it to spare: at
  // --speedup max a frame comes every 10-25 s of sim time, and an axis outgrown redraws its canvas whole
  let t1 = 0;
  for (const r of f.prediction || []) t1 = Math.max(t1, r[0]);
  return [0, Math.max(t1, range("t", 0, f.t || 1, 0.5, f.run)[1])];
}

function eventsKey(f) {
  const ev = f.events || [];
  return ev.length ? `${ev.length}|${ev[ev.length - 1][0]}` : "0";
}

const altDrawn = new Drawn();

function drawAlt(f, tracks, predKey, axis) {
  const cv = $("alt"), ctx = cv.getContext("2d"), W = cv.width, H = cv.height, m = 36;
  const [t0, t1] = axis;
  let lo = Infinity, hi = -Infinity;
  for (const k of ["aircraft", "drone", "history"]) for (const r of tracks[k] || []) { lo = Math.min(lo, r[3]); hi = Math.max(hi, r[3]); }
  for (const r of f.prediction || []) { lo = Math.min(lo, r[3] - r[7]); hi = Math.max(hi, r[3] + r[7]); }
  if (!(lo <= hi)) { ctx.clearRect(0, 0, W, H); altDrawn.reset(null); return; }
  const [z0, z1] = range("z", lo - 2, hi + 2, 0.1, f.run);
  const px = (t, z) => [m + (t - t0) / (t1 - t0 || 1) * (W - m - 8), H - 18 - (z - z0) / (z1 - z0 || 1) * (H - 30)];
  const key = `${f.run}|${t0}|${t1}|${z0}|${z1}|${predKey}|${eventsKey(f)}`;
  if (altDrawn.stale(key, tracks, TRACKS)) {
    altDrawn.reset(key);
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = C.text; ctx.font = "11px system-ui";
    ctx.fillText(`z up (m) ${fmt(z1, 0)}`, 4, 12); ctx.fillText(fmt(z0, 0), 4, H - 20);
    ctx.fillText(`sim t (s) ${fmt(t0, 0)} … ${fmt(t1, 0)}`, W - 130, H - 4);
    const pred = f.prediction || [];
    if (pred.length > 1) {
      ctx.beginPath();
      pred.forEach((r, i) => { const [u, v] = px(r[0], r[3] + r[7]); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
      [...pred].reverse().forEach((r) => { const [u, v] = px(r[0], r[3] - r[7]); ctx.lineTo(u, v); });
      ctx.fillStyle = C.band; ctx.fill();
    }
    line(ctx, pred.map((r) => px(r[0], r[3])), C.predicted, 1.5);
    for (const [t] of f.events || []) {
      if (t === null) continue;
      const [u] = px(t, z0);
      line(ctx, [[u, 14], [u, H - 18]], "rgba(0,0,0,0.25)", 1, [3, 3]);
    }
  }
  const map = (r) => px(r[0], r[3]);
  for (const k of TRACKS) altDrawn.append(ctx, k, tracks[k] || [], map, k === "history" ? { color: C.history, dot: 1.8 } : STYLE[k]);
}

const sigmaDrawn = new Drawn();

function drawSigma(f, tracks, predKey, axis) {
  // the horizontal 1σ (major semi-axis) of the predicted aircraft position, and the drone filter's σ
  const cv = $("sigma"), ctx = cv.getContext("2d"), W = cv.width, H = cv.height, m = 36;
  const [t0, t1] = axis;
  const pred = f.prediction || [], nav = tracks.nav || [];
  let peak = Math.max(1, f.predicted_miss_sigma || 0);
  for (const r of pred) peak = Math.max(peak, r[4]);
  for (const r of nav) peak = Math.max(peak, r[4]);
  const top = range("sigma", 0, peak * 1.1, 0.1, f.run)[1];
  const px = (t, s) => [m + (t - t0) / (t1 - t0 || 1) * (W - m - 8), H - 16 - s / top * (H - 30)];
  const key = `${f.run}|${t0}|${t1}|${top}|${predKey}|${f.t_comms_lost}`;
  if (sigmaDrawn.stale(key, tracks, ["nav"])) {
    sigmaDrawn.reset(key);
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = C.text; ctx.font = "11px system-ui";
    ctx.fillText(`1σ (m) ${fmt(top, 1)}`, 4, 12); ctx.fillText("0", 4, H - 18);
    line(ctx, pred.map((r) => px(r[0], r[4])), C.predicted, 2);
    if (f.t_comms_lost !== null) { const [u] = px(f.t_comms_lost, 0); line(ctx, [[u, 14], [u, H - 16]], C.history, 1, [3, 3]); }
    ctx.fillStyle = C.predicted; ctx.fillText("predicted aircraft position, horizontal 1σ (grows after comms loss)", m + 80, 14);
    ctx.fillStyle = C.nav; ctx.fillText("drone filter position σ", m + 80, 28);
  }
  sigmaDrawn.append(ctx, "nav", nav, (r) => px(r[0], r[4]), { color: C.nav, width: 1.5 });
}

function drawTimeline(f, tracks, predKey, axis) {
  const cv = $("timeline"), ctx = cv.getContext("2d"), W = cv.width, H = cv.height, m = 36;
  ctx.clearRect(0, 0, W, H);
  const [t0, t1] = axis;
  const u = (t) => m + (t - t0) / (t1 - t0 || 1) * (W - m - 8);
  line(ctx, [[m, H - 14], [W - 8, H - 14]], C.text, 1);
  if (f.t !== null) line(ctx, [[u(f.t), 4], [u(f.t), H - 10]], C.drone, 2);
  ctx.font = "11px system-ui";
  (f.events || []).forEach(([t, , name], i) => {
    if (t === null) return;
    const x = u(t), color = name === "comms_loss" ? C.history : name === "verdict" ? C.pad : C.predicted;
    dot(ctx, x, H - 14, 3.5, color);
    ctx.fillStyle = color;
    ctx.fillText(name, Math.min(x + 3, W - 90), 12 + (i % 3) * 13);
  });
}

function render(f, tracks) {
  showValues(f, tracks);
  // the prediction as text: what the canvases drawn under the tracks depend on (equal text, same path)
  const predKey = JSON.stringify(f.prediction || []);
  const axis = timeAxis(f);
  drawPlan(f, tracks, predKey);
  drawAlt(f, tracks, predKey, axis);
  drawSigma(f, tracks, predKey, axis);
  drawTimeline(f, tracks, predKey, axis);
}

// --- live ------------------------------------------------------------------------------------------

let socket = null;
let liveTracks = {};
let hiddenFrame = null;
let newest = null;          // the newest frame not drawn yet
const RECONNECT_MS = 1000;
document.addEventListener("visibilitychange", () => {
  if (!document.hidden && hiddenFrame && !replay) { render(hiddenFrame, liveTracks); hiddenFrame = null; }
});

function merge(f) {
  // a full frame replaces the tracks; the others carry the rows since the latest full one
  if (f.full) { liveTracks = f.tracks || {}; return; }
  for (const [k, rows] of Object.entries(f.tracks || {})) {
    if (!rows.length) continue;
    const have = liveTracks[k] || [];
    let i = have.length;
    while (i > 0 && have[i - 1][0] >= rows[0][0]) i--;
    liveTracks[k] = have.slice(0, i).concat(rows);
  }
}

function live() {
  replay = null;
  setText("source", "live");
  $("slider-row").hidden = true;
  showRunView(true);
  connect();
}

function connect() {
  socket = new WebSocket(`ws://${location.host}/ws`);
  socket.onopen = () => setText("conn", "live: connected");
  socket.onmessage = (msg) => {
    if (replay) return;
    const f = JSON.parse(msg.data);
    if (f.run === null) { liveTracks = {}; setText("conn", "live: waiting for a run"); return; }
    merge(f);
    setText("conn", "live: connected");
    // a page nobody can see draws nothing, and the newest frame when it is shown again
    if (document.hidden) { hiddenFrame = f; return; }
    // drawn at the browser's next paint: frames that come faster than it paints are drawn once
    if (newest === null) requestAnimationFrame(() => { const g = newest; newest = null; if (!replay) render(g, liveTracks); });
    newest = f;
  };
  // The last frame stays; a server that comes back on this port (the next roost up --web) is
  // reconnected to, and its first frame (a full one) replaces the tracks.
  socket.onclose = () => {
    setText("conn", "live: disconnected (the run has ended or the server stopped); retrying");
    setTimeout(connect, RECONNECT_MS);
  };
}

// --- replay of a run directory ----------------------------------------------------------------------

function cut(tracks, t) {
  const out = {};
  for (const [k, rows] of Object.entries(tracks)) {
    let i = rows.length;
    while (i > 0 && rows[i - 1][0] > t) i--;
    out[k] = rows.slice(0, i);
  }
  return out;
}

function showReplay(data) {
  replay = data;
  setText("source", `replay: ${data.run_dir}`);
  setText("conn", data.summary && data.summary.outcome ? `recorded outcome: ${data.summary.outcome}` : "");
  const s = $("slider");
  s.max = String(data.frames.length - 1);
  s.value = s.max;
  $("slider-row").hidden = false;
  const show = () => {
    const f = data.frames[Number(s.value)];
    setText("slider-t", `t = ${fmt(f.t, 1)} s`);
    $("slider").dataset.t = String(f.t);
    render(f, cut(data.tracks, f.t === null ? Infinity : f.t));
  };
  s.oninput = show;
  show();
}

// --- a campaign directory ------------------------------------------------------------------------

function showCampaign(data) {
  setText("source", `campaign: ${data.campaign_dir}`);
  $("c-title").textContent = `${data.scenario}: ${data.points.length} grid point(s)` + (data.keys.length ? ` over ${data.keys.join(", ")}` : "");
  // landed fraction with its Wilson 95 % interval, per point
  let cv = $("c-landed"), ctx = cv.getContext("2d"), W = cv.width, H = cv.height, m = 40;
  ctx.clearRect(0, 0, W, H);
  const n = data.points.length, bw = (W - m - 10) / Math.max(n, 1);
  const py = (y) => H - 40 - y * (H - 60);
  ctx.font = "11px system-ui"; ctx.fillStyle = C.text;
  ctx.fillText("landed fraction (Wilson 95 %)", 4, 12);
  for (const y of [0, 0.5, 1]) { line(ctx, [[m, py(y)], [W - 10, py(y)]], C.grid, 1); ctx.fillStyle = C.text; ctx.fillText(String(y), 12, py(y) + 4); }
  data.points.forEach((p, i) => {
    const x = m + i * bw + bw * 0.2, w = bw * 0.6;
    ctx.fillStyle = C.drone; ctx.fillRect(x, py(p.landed_fraction), w, py(0) - py(p.landed_fraction));
    if (p.landed_interval) line(ctx, [[x + w / 2, py(p.landed_interval[0])], [x + w / 2, py(p.landed_interval[1])]], C.text, 2);
    ctx.fillStyle = C.text; ctx.fillText(p.label.slice(0, 40), x, H - 24); ctx.fillText(`${fmt(p.landed_fraction, 3)} of ${p.runs}`, x, H - 10);
  });
  // miss against predicted σ, seed by seed
  cv = $("c-miss"); ctx = cv.getContext("2d"); W = cv.width; H = cv.height;
  ctx.clearRect(0, 0, W, H);
  const pairs = data.runs.filter((r) => r[3] !== null);
  const top = Math.max(1e-3, data.pad_radius || 0, ...pairs.map((r) => Math.max(r[2], 2 * r[3]))) * 1.05;
  const P = (s, miss) => [m + s / top * (W - m - 10), H - 30 - miss / top * (H - 50)];
  ctx.fillStyle = C.text; ctx.fillText("miss at contact (m) against the guidance's predicted σ (m)", 4, 12);
  line(ctx, [P(0, 0), P(top, top)], C.predicted, 1, [4, 3]);
  line(ctx, [P(0, 0), P(top / 2, top)], C.predicted, 1, [1, 3]);
  if (data.pad_radius) line(ctx, [P(0, data.pad_radius), P(top, data.pad_radius)], C.pad, 1);
  ctx.fillStyle = C.predicted; ctx.fillText("miss = σ", ...P(top * 0.85, top * 0.8)); ctx.fillText("miss = 2σ", ...P(top * 0.4, top * 0.85));
  if (data.pad_radius) { ctx.fillStyle = C.pad; ctx.fillText(`pad radius ${data.pad_radius} m`, ...P(top * 0.7, data.pad_radius * 1.03)); }
  for (const [, , miss, s, landed] of pairs) { const [u, v] = P(s, miss); dot(ctx, u, v, 3, landed ? C.drone : C.pad, landed); }
  ctx.fillStyle = C.text; ctx.fillText(`${fmt(0, 0)} … ${fmt(top, 2)} m`, W - 90, H - 8);
  const tb = $("c-points");
  tb.innerHTML = "<tr><th>point</th><th>runs</th><th>landed</th><th>Wilson 95 %</th><th>miss RMS (m)</th><th>predicted σ RMS (m)</th></tr>";
  for (const p of data.points) {
    const tr = document.createElement("tr");
    tr.dataset.landedFraction = String(p.landed_fraction);
    [p.label, p.runs, fmt(p.landed_fraction, 3), p.landed_interval ? `${fmt(p.landed_interval[0], 3)} … ${fmt(p.landed_interval[1], 3)}` : "-",
      fmt(p.miss_rms, 3), fmt(p.predicted_sigma_rms, 3)].forEach((v) => { const td = document.createElement("td"); td.textContent = String(v); tr.appendChild(td); });
    tb.appendChild(tr);
  }
  $("campaign-view").dataset.points = String(data.points.length);
  $("campaign-view").dataset.runs = String(data.runs.length);
}

function showRunView(run) {
  $("run-view").hidden = !run;
  $("campaign-view").hidden = run;
}

async function openDir(i, kind) {
  const r = await fetch(`/api/dir/${i}`);
  const data = await r.json();
  if (data.error) { setText("conn", data.error); return; }
  if (kind === "campaign") { replay = null; showRunView(false); showCampaign(data); }
  else { showRunView(true); showReplay(data); }
}

async function start() {
  const r = await fetch("/api/dirs");
  const info = await r.json();
  const sel = $("dirs");
  if (info.live) sel.add(new Option("live run", "live"));
  for (const d of info.dirs) sel.add(new Option(`${d.kind}: ${d.path}`, `${d.i}:${d.kind}`));
  sel.hidden = sel.options.length < 2;
  sel.onchange = () => {
    if (sel.value === "live") { showRunView(true); replay = null; $("slider-row").hidden = true; setText("source", "live"); return; }
    const [i, kind] = sel.value.split(":");
    openDir(Number(i), kind);
  };
  const want = new URLSearchParams(location.search).get("open");
  if (info.live) live();
  if (want !== null) {
    const d = info.dirs[Number(want)];
    if (d) { sel.value = `${d.i}:${d.kind}`; openDir(d.i, d.kind); }
  } else if (!info.live && info.dirs.length) {
    sel.value = `0:${info.dirs[0].kind}`;
    openDir(0, info.dirs[0].kind);
  }
}

start();
