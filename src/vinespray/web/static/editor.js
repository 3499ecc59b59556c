// vinespray edit: the canopy editor's page. Plain JavaScript, no libraries, no network beyond
// the editor's own API. World coordinates: x [m] along the row, z [m] height above the ground.
"use strict";

(function () {
  const TOKEN = new URLSearchParams(location.search).get("token") || "";
  const SVG_NS = "http://www.w3.org/2000/svg";
  const FIELDS = ["x", "lower", "upper"];
  const MM = 1000; // values snap to millimetres when drawn or dragged

  const $ = (id) => document.getElementById(id);
  const stage = $("stage");
  const svg = $("plot");
  const canvas = $("background");
  const bubbles = $("bubbles");

  const S = {
    row: { name: "", segments: [] },
    undo: [],
    redo: [],
    view: { x0: -0.5, z0: -0.3, ppm: 150 },
    sel: null, // {seg, index?, field?}
    mode: "edit", // edit | draw | calibrate
    draft: [], // draw mode: [{x, a, b?}] a/b the two heights clicked at a post
    status: { valid: false, error: null, at: null, warnings: [] },
    reference: null,
    path: null,
    modified: false,
    background: { kind: "none" },
    image: null,
    place: null, // photo placement {s [m/px], xLeft [m], zTop [m]}
    calib: [], // calibration clicks in image pixels
    drag: null,
    pan: null,
    checkSeq: 0,
    pending: 0,
    job: null,
  };

  // ------------------------------------------------------------------------------ helpers

  const snap = (v) => Math.round(v * MM) / MM;
  const clone = (o) => JSON.parse(JSON.stringify(o));
  const fmt = (v, digits = 3) =>
    typeof v === "number" && isFinite(v) ? v.toFixed(digits) : String(v);

  function busy(delta) {
    S.pending += delta;
    document.body.dataset.busy = String(S.pending);
  }

  async function api(method, path, body) {
    const opts = { method, headers: { Authorization: "Bearer " + TOKEN } };
    if (body !== undefined) {
      opts.headers["Content-Type"] = "application/json";
      opts.body = JSON.stringify(body);
    }
    busy(1);
    try {
      const res = await fetch(path, opts);
      let data;
      try {
        data = await res.json();
      } catch (e) {
        data = { error: res.status + " " + res.statusText };
      }
      return { ok: res.ok, status: res.status, data };
    } catch (e) {
      return { ok: false, status: 0, data: { error: "the editor is not answering: " + e } };
    } finally {
      busy(-1);
    }
  }

  function say(text, kind) {
    const bar = $("statusbar");
    bar.textContent = text;
    bar.className = kind || "";
  }

  function el(name, attrs, parent) {
    const node = document.createElementNS(SVG_NS, name);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
    if (parent) parent.appendChild(node);
    return node;
  }

  // ---------------------------------------------------------------------- view and mapping

  function size() {
    return { w: stage.clientWidth, h: stage.clientHeight };
  }

  function toScreen(x, z) {
    const v = S.view;
    return [(x - v.x0) * v.ppm, size().h - (z - v.z0) * v.ppm];
  }

  function toWorld(sx, sy) {
    const v = S.view;
    return [sx / v.ppm + v.x0, (size().h - sy) / v.ppm + v.z0];
  }

  function eventWorld(ev) {
    const r = svg.getBoundingClientRect();
    return toWorld(ev.clientX - r.left, ev.clientY - r.top);
  }

  function bounds() {
    let x0 = Infinity, x1 = -Infinity, z1 = 0;
    for (const seg of S.row.segments) {
      for (let j = 0; j < seg.x.length; j++) {
        const x = Number(seg.x[j]), up = Number(seg.upper[j]);
        if (isFinite(x)) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); }
        if (isFinite(up)) z1 = Math.max(z1, up);
      }
    }
    for (const v of (S.reference && S.reference.vertices) || []) {
      x0 = Math.min(x0, v[0]); x1 = Math.max(x1, v[0]);
    }
    const bg = S.background;
    if (bg.kind === "scan" && bg.points && bg.points.x.length) {
      for (const x of [Math.min(...bg.points.x), Math.max(...bg.points.x)]) {
        x0 = Math.min(x0, x); x1 = Math.max(x1, x);
      }
    }
    if (S.place && S.image) {
      x0 = Math.min(x0, S.place.xLeft);
      x1 = Math.max(x1, S.place.xLeft + S.image.naturalWidth * S.place.s);
      z1 = Math.max(z1, S.place.zTop);
    }
    if (!isFinite(x0)) { x0 = 0; x1 = 3; }
    return { x0, x1, z1: Math.max(z1, 1.5) };
  }

  function fit() {
    const b = bounds();
    const { w, h } = size();
    const pad = 60;
    const ppm = Math.min((w - 2 * pad) / Math.max(b.x1 - b.x0, 0.5), (h - 2 * pad) / (b.z1 + 0.2));
    S.view = { ppm, x0: b.x0 - pad / ppm, z0: -(pad * 0.6) / ppm };
    render();
  }

  function setView(x0, z0, ppm) {
    S.view = { x0, z0, ppm };
    render();
  }

  // ----------------------------------------------------------------------------- history

  function commit(before) {
    if (JSON.stringify(before) === JSON.stringify(S.row)) return;
    S.undo.push(before);
    if (S.undo.length > 500) S.undo.shift();
    S.redo = [];
    S.modified = true;
    changed();
  }

  function undo() {
    if (!S.undo.length) return say("Nothing to undo.");
    S.redo.push(clone(S.row));
    S.row = S.undo.pop();
    S.modified = true;
    fixSelection();
    changed();
    say("Undone.");
  }

  function redo() {
    if (!S.redo.length) return say("Nothing to redo.");
    S.undo.push(clone(S.row));
    S.row = S.redo.pop();
    S.modified = true;
    fixSelection();
    changed();
    say("Redone.");
  }

  function fixSelection() {
    const sel = S.sel;
    if (!sel) return;
    const seg = S.row.segments[sel.seg];
    if (!seg) S.sel = null;
    else if (sel.index !== undefined && sel.index >= seg.x.length) S.sel = { seg: sel.seg };
  }

  function changed() {
    render();
    renderPanel();
    check();
  }

  // -------------------------------------------------------------------------- validation

  let checkTimer = null;
  function checkSoon() {
    if (checkTimer) return;
    checkTimer = setTimeout(() => { checkTimer = null; check(); }, 120);
  }

  async function check() {
    const seq = ++S.checkSeq;
    const res = await api("PUT", "/api/row", S.row);
    if (seq !== S.checkSeq) return;
    if (res.ok) {
      S.status = { valid: true, error: null, at: null, warnings: res.data.warnings || [] };
      const ref = await api("GET", "/api/reference");
      if (seq !== S.checkSeq) return;
      S.reference = ref.ok ? ref.data : null;
    } else if (res.status === 422) {
      S.status = { valid: false, error: res.data.error, at: res.data.at, warnings: [] };
    } else {
      S.status = { valid: false, error: res.data.error, at: null, warnings: [] };
    }
    render();
    renderPanel();
  }

  // ------------------------------------------------------------------------------- drawing

  function niceStep(target) {
    const p = Math.pow(10, Math.floor(Math.log10(target)));
    for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= target) return m * p;
    return 10 * p;
  }

  function renderGrid(g) {
    const { w, h } = size();
    const step = niceStep(70 / S.view.ppm);
    const [xa] = toWorld(0, 0), [xb] = toWorld(w, 0);
    const [, za] = toWorld(0, h), [, zb] = toWorld(0, 0);
    const tick = (v) => String(parseFloat(v.toFixed(3)));
    for (let x = Math.ceil(xa / step) * step; x <= xb; x += step) {
      const [sx] = toScreen(x, 0);
      el("line", { x1: sx, y1: 0, x2: sx, y2: h, class: "grid" }, g);
      el("text", { x: sx + 3, y: h - 6, class: "axis" }, g).textContent = tick(x);
    }
    for (let z = Math.ceil(za / step) * step; z <= zb; z += step) {
      const [, sy] = toScreen(0, z);
      el("line", { x1: 0, y1: sy, x2: w, y2: sy, class: "grid" }, g);
      el("text", { x: 4, y: sy - 3, class: "axis" }, g).textContent = tick(z);
    }
    const [, gy] = toScreen(0, 0);
    el("line", { x1: 0, y1: gy, x2: w, y2: gy, class: "ground" }, g);
    el("text", { x: 40, y: gy - 5, class: "axis" }, g).textContent = "ground, z = 0";
    el("text", { x: 34, y: 14, class: "axis" }, g).textContent = "z [m]";
    el("text", { x: w - 8, y: h - 22, class: "axis end" }, g).textContent = "x [m]";
    // scale bar
    const len = niceStep(110 / S.view.ppm);
    const px = len * S.view.ppm;
    const x1 = w - 24, x0 = x1 - px, y = 40;
    const bar = el("g", { class: "scalebar" }, g);
    el("rect", { x: x0 - 8, y: y - 20, width: px + 16, height: 30, rx: 4, class: "scalebox" }, bar);
    el("line", { x1: x0, y1: y, x2: x1, y2: y }, bar);
    el("line", { x1: x0, y1: y - 5, x2: x0, y2: y + 5 }, bar);
    el("line", { x1: x1, y1: y - 5, x2: x1, y2: y + 5 }, bar);
    const label = len >= 1 ? len + " m" : Math.round(len * 100) + " cm";
    el("text", { x: (x0 + x1) / 2, y: y - 7, class: "scalelabel" }, bar).textContent = label;
  }

  function outline(seg) {
    const pts = [];
    for (let j = 0; j < seg.x.length; j++) pts.push(toScreen(Number(seg.x[j]), Number(seg.upper[j])));
    for (let j = seg.x.length - 1; j >= 0; j--) pts.push(toScreen(Number(seg.x[j]), Number(seg.lower[j])));
    return pts.filter((p) => isFinite(p[0]) && isFinite(p[1])).map((p) => p.join(",")).join(" ");
  }

  function renderReference(g) {
    const ref = S.reference;
    if (!ref || !ref.vertices || ref.vertices.length < 2) return;
    const cls = S.status.valid ? "" : " stale";
    let start = 0;
    for (let i = 1; i <= ref.pump.length; i++) {
      if (i === ref.pump.length || ref.pump[i] !== ref.pump[start]) {
        const pts = ref.vertices.slice(start, i + 1).map((v) => toScreen(v[0], v[1]).join(","));
        el("polyline", { points: pts.join(" "), class: (ref.pump[start] ? "ref on" : "ref off") + cls }, g);
        start = i;
      }
    }
  }

  function renderDetected(g) {
    const det = S.background.detected;
    if (!det) return;
    for (const seg of det.segments) el("polygon", { points: outline(seg), class: "detected" }, g);
  }

  function handleAt(seg, j, field) {
    const f = field === "x" ? "upper" : field;
    return toScreen(Number(seg.x[j]), Number(seg[f][j]));
  }

  function renderVines(g, handles) {
    const warned = new Set(S.status.warnings.map((w) => (w.at ? w.at.segment : -1)));
    S.row.segments.forEach((seg, i) => {
      const selected = S.sel && S.sel.seg === i;
      const cls = "vine" + (selected ? " selected" : "") + (warned.has(i) ? " warned" : "");
      const poly = el("polygon", { points: outline(seg), class: cls, "data-seg": i }, g);
      poly.addEventListener("pointerdown", (ev) => {
        if (S.mode !== "edit") return;
        ev.stopPropagation();
        S.sel = { seg: i };
        render();
        renderPanel();
      });
      const [lx, ly] = toScreen(Number(seg.x[0]), Number(seg.upper[0]));
      if (isFinite(lx) && isFinite(ly))
        el("text", { x: lx + 8, y: ly - 14, class: "vinelabel" }, g).textContent = "vine " + i;
    });
    const at = S.status.at;
    S.row.segments.forEach((seg, i) => {
      for (let j = 0; j < seg.x.length; j++) {
        for (const field of ["lower", "upper"]) {
          const [sx, sy] = handleAt(seg, j, field);
          if (!isFinite(sx) || !isFinite(sy)) continue;
          const sel = S.sel && S.sel.seg === i && S.sel.index === j && S.sel.field === field;
          const bad = at && at.segment === i && at.index === j &&
            (at.field === field || (at.field === "x" && field === "upper"));
          const c = el("circle", {
            cx: sx, cy: sy, r: sel ? 7 : 5.5,
            class: "handle " + field + (sel ? " sel" : "") + (bad ? " bad" : ""),
            "data-seg": i, "data-index": j, "data-field": field,
          }, handles);
          c.addEventListener("pointerdown", (ev) => startDrag(ev, i, j, field));
        }
      }
    });
  }

  function vineAt(x, z) {
    return S.row.segments.findIndex((seg) => {
      const xs = seg.x.map(Number);
      const k = xs.findIndex((v) => v >= x);
      if (k <= 0) return false;
      const t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
      const lo = Number(seg.lower[k - 1]) + t * (Number(seg.lower[k]) - Number(seg.lower[k - 1]));
      const up = Number(seg.upper[k - 1]) + t * (Number(seg.upper[k]) - Number(seg.upper[k - 1]));
      return z >= lo - 0.02 && z <= up + 0.02;
    });
  }

  function renderDraft(g) {
    if (S.mode !== "draw" || !S.draft.length) return;
    const tops = [], bottoms = [];
    for (const c of S.draft) {
      const hi = c.b === undefined ? c.a : Math.max(c.a, c.b);
      const lo = c.b === undefined ? c.a : Math.min(c.a, c.b);
      tops.push(toScreen(c.x, hi));
      bottoms.push(toScreen(c.x, lo));
      el("line", { x1: tops.at(-1)[0], y1: tops.at(-1)[1], x2: bottoms.at(-1)[0], y2: bottoms.at(-1)[1], class: "draft" }, g);
    }
    el("polyline", { points: tops.map((p) => p.join(",")).join(" "), class: "draft" }, g);
    el("polyline", { points: bottoms.map((p) => p.join(",")).join(" "), class: "draft" }, g);
    for (const p of tops.concat(bottoms)) el("circle", { cx: p[0], cy: p[1], r: 4, class: "draftpt" }, g);
  }

  function renderCalibration(g) {
    if (S.mode !== "calibrate" || !S.place) return;
    for (const [u, v] of S.calib) {
      const [sx, sy] = toScreen(S.place.xLeft + u * S.place.s, S.place.zTop - v * S.place.s);
      el("circle", { cx: sx, cy: sy, r: 6, class: "calibpt" }, g);
    }
  }

  function renderBubbles() {
    bubbles.textContent = "";
    const at = S.status.at, msg = S.status.error;
    if (!msg || !S.row.segments.length) return; // an empty row is said in the panel
    const div = document.createElement("div");
    div.className = "bubble";
    div.id = "error-bubble";
    div.textContent = msg;
    let pos = null;
    const seg = at ? S.row.segments[at.segment] : null;
    if (seg && at.index !== undefined && at.index < seg.x.length) {
      pos = handleAt(seg, at.index, at.field || "upper");
    } else if (seg && seg.x.length) {
      pos = handleAt(seg, 0, "upper");
    }
    const { w, h } = size();
    if (!pos || !isFinite(pos[0]) || !isFinite(pos[1])) pos = [w / 2 - 150, 40];
    div.style.left = Math.max(8, Math.min(pos[0] + 12, w - 340)) + "px";
    div.style.top = Math.max(8, Math.min(pos[1] - 12, h - 80)) + "px";
    bubbles.appendChild(div);
  }

  function renderBackground() {
    const { w, h } = size();
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(h * dpr);
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const bg = S.background;
    if (bg.kind === "image" && S.image && S.place) {
      const [sx, sy] = toScreen(S.place.xLeft, S.place.zTop);
      const scale = S.place.s * S.view.ppm;
      ctx.globalAlpha = 0.85;
      ctx.drawImage(S.image, sx, sy, S.image.naturalWidth * scale, S.image.naturalHeight * scale);
      ctx.globalAlpha = 1;
    } else if (bg.kind === "scan" && bg.points) {
      ctx.fillStyle = "rgba(60, 110, 40, 0.35)";
      const xs = bg.points.x, zs = bg.points.z;
      for (let k = 0; k < xs.length; k++) {
        const [sx, sy] = toScreen(xs[k], zs[k]);
        if (sx >= 0 && sx <= w && sy >= 0 && sy <= h) ctx.fillRect(sx - 1, sy - 1, 2, 2);
      }
    }
  }

  function render() {
    const { w, h } = size();
    svg.setAttribute("width", w);
    svg.setAttribute("height", h);
    svg.textContent = "";
    renderBackground();
    renderGrid(el("g", {}, svg));
    renderDetected(el("g", {}, svg));
    const vines = el("g", {}, svg);
    renderReference(el("g", {}, svg)); // above the foliage, below the handles
    renderVines(vines, el("g", {}, svg));
    renderDraft(el("g", {}, svg));
    renderCalibration(el("g", {}, svg));
    renderBubbles();
  }

  // ------------------------------------------------------------------------------- panel

  function renderPanel() {
    $("file-name").textContent = S.path || "new row";
    $("modified").hidden = !S.modified;
    if (document.activeElement !== $("row-name")) $("row-name").value = S.row.name || "";
    const n = S.row.segments.length;
    let points = 0;
    for (const seg of S.row.segments) points += seg.x.length;
    $("summary").textContent = n ? `${n} vine(s), ${points} points` : "No vines yet: draw one.";

    const ref = S.reference;
    const stale = !S.status.valid;
    $("row-time").textContent = ref && ref.row_time_s != null ? fmt(ref.row_time_s, 1) + " s" : "–";
    $("liquid").textContent = ref && ref.liquid_l != null ? fmt(ref.liquid_l, 3) + " L" : "–";
    $("path-length").textContent = ref && ref.length_m != null ? fmt(ref.length_m, 2) + " m" : "–";
    for (const id of ["row-time", "liquid", "path-length"]) $(id).classList.toggle("stale", stale);

    const v = $("validity");
    if (S.status.valid) {
      v.className = "validity ok";
      v.textContent = "Valid: can be saved and simulated.";
    } else if (S.status.error && !n) {
      v.className = "validity";
      v.textContent = "An empty row: draw a vine to save it (" + S.status.error + ").";
    } else if (S.status.error) {
      v.className = "validity bad";
      v.textContent = S.status.error;
    } else {
      v.className = "validity";
      v.textContent = "";
    }
    const ul = $("warnings");
    ul.textContent = "";
    for (const wmsg of S.status.warnings) {
      const li = document.createElement("li");
      li.textContent = wmsg.message;
      ul.appendChild(li);
    }
    $("save").disabled = !S.status.valid;
    $("simulate").disabled = !S.status.valid || (S.job && S.job.state === "running");
    $("undo").disabled = !S.undo.length;
    $("redo").disabled = !S.redo.length;
    $("delete-vine").disabled = !S.sel;
    $("remove-point").disabled = !(S.sel && S.sel.index !== undefined);
    $("draw").classList.toggle("active", S.mode === "draw");
    $("draw").textContent = S.mode === "draw" ? "Finish vine" : "Draw vine";
    renderTable();
  }

  let tableKey = "";

  function renderTable() {
    const sel = S.sel;
    const seg = sel ? S.row.segments[sel.seg] : null;
    $("points").hidden = !seg;
    $("add-point").hidden = !seg;
    $("vine-empty").hidden = !!seg;
    $("vine-index").textContent = seg ? String(sel.seg) : "";
    const body = $("points").querySelector("tbody");
    if (!seg) { body.textContent = ""; tableKey = ""; return; }
    const key = `${sel.seg}:${seg.x.length}`;
    if (key !== tableKey) {
      // rebuilt only when the vine or its number of points changes, so typing is never lost
      tableKey = key;
      body.textContent = "";
      for (let j = 0; j < seg.x.length; j++) body.appendChild(tableRow(sel.seg, j));
    }
    const at = S.status.at;
    for (let j = 0; j < seg.x.length; j++) {
      body.children[j].className = sel.index === j ? "sel" : "";
      for (const f of FIELDS) {
        const input = $(`pt-${j}-${f}`);
        const value = seg[f][j] === null ? "" : String(seg[f][j]);
        if (document.activeElement !== input && input.value !== value) input.value = value;
        const bad = at && at.segment === sel.seg && at.index === j && at.field === f;
        input.classList.toggle("bad", !!bad);
      }
    }
  }

  function tableRow(i, j) {
    const tr = document.createElement("tr");
    const th = document.createElement("td");
    th.textContent = String(j);
    tr.appendChild(th);
    for (const f of FIELDS) {
      const td = document.createElement("td");
      const input = document.createElement("input");
      input.type = "text";
      input.inputMode = "decimal";
      input.id = `pt-${j}-${f}`;
      input.addEventListener("focus", () => {
        S.sel = { seg: i, index: j, field: f === "lower" ? "lower" : "upper" };
        render();
        renderPanel();
      });
      input.addEventListener("change", () => setValue(i, j, f, input.value));
      td.appendChild(input);
      tr.appendChild(td);
    }
    const td = document.createElement("td");
    const del = document.createElement("button");
    del.className = "small";
    del.textContent = "×";
    del.title = "remove this point";
    del.addEventListener("click", () => removePoint(i, j));
    td.appendChild(del);
    tr.appendChild(td);
    return tr;
  }

  // ------------------------------------------------------------------------------ editing

  function setValue(i, j, f, text) {
    const before = clone(S.row);
    const t = String(text).trim();
    const n = Number(t);
    S.row.segments[i][f][j] = t !== "" && isFinite(n) ? n : t === "" ? null : t;
    commit(before);
  }

  function startDrag(ev, i, j, field) {
    if (S.mode !== "edit") return;
    ev.stopPropagation();
    ev.preventDefault();
    svg.setPointerCapture(ev.pointerId);
    S.sel = { seg: i, index: j, field };
    S.drag = { i, j, field, before: clone(S.row) };
    render();
    renderPanel();
  }

  function moveDrag(ev) {
    const d = S.drag;
    const [x, z] = eventWorld(ev);
    const seg = S.row.segments[d.i];
    seg.x[d.j] = snap(x);
    seg[d.field][d.j] = snap(z);
    S.modified = true;
    render();
    renderTable();
    checkSoon();
  }

  function endDrag() {
    const d = S.drag;
    S.drag = null;
    commit(d.before);
    render();
  }

  function insertPointAt(i, x) {
    const seg = S.row.segments[i];
    const xs = seg.x.map(Number);
    let k = xs.findIndex((v) => v > x);
    if (k <= 0) return say("Double-click inside a vine, between two of its points, to add one.");
    const t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
    const lerp = (a) => snap(Number(a[k - 1]) + t * (Number(a[k]) - Number(a[k - 1])));
    const before = clone(S.row);
    seg.lower.splice(k, 0, lerp(seg.lower));
    seg.upper.splice(k, 0, lerp(seg.upper));
    seg.x.splice(k, 0, snap(x));
    S.sel = { seg: i, index: k, field: "upper" };
    commit(before);
    say(`Point ${k} added to vine ${i}.`);
  }

  function addPointAfterSelected() {
    if (!S.sel) return;
    const seg = S.row.segments[S.sel.seg];
    const n = seg.x.length;
    const j = S.sel.index === undefined ? n - 1 : S.sel.index;
    if (j < n - 1) {
      insertPointAt(S.sel.seg, (Number(seg.x[j]) + Number(seg.x[j + 1])) / 2);
      return;
    }
    const before = clone(S.row);
    const step = n > 1 ? Number(seg.x[n - 1]) - Number(seg.x[n - 2]) : 0.5;
    seg.x.push(snap(Number(seg.x[n - 1]) + step));
    seg.lower.push(seg.lower[n - 1]);
    seg.upper.push(seg.upper[n - 1]);
    S.sel = { seg: S.sel.seg, index: n, field: "upper" };
    commit(before);
  }

  function removePoint(i, j) {
    const seg = S.row.segments[i];
    if (seg.x.length <= 2) return say("A vine needs at least two points: delete the vine instead.", "warn");
    const before = clone(S.row);
    for (const f of FIELDS) seg[f].splice(j, 1);
    S.sel = { seg: i };
    commit(before);
    say(`Point ${j} of vine ${i} removed.`);
  }

  function deleteVine() {
    if (!S.sel) return;
    const before = clone(S.row);
    S.row.segments.splice(S.sel.seg, 1);
    say(`Vine ${S.sel.seg} deleted.`);
    S.sel = null;
    commit(before);
  }

  // ----------------------------------------------------------------------------- drawing

  function setMode(mode) {
    S.mode = mode;
    S.draft = [];
    S.calib = [];
    stage.classList.toggle("drawing", mode === "draw" || mode === "calibrate");
    const hints = {
      edit: "",
      draw: "Click the top and then the bottom of the foliage at each post, left to right. Enter or Draw vine again to finish, Esc to cancel.",
      calibrate: "Click the first of two points a known distance apart.",
    };
    $("hint").textContent = hints[mode];
    $("hint").hidden = !hints[mode];
    render();
    renderPanel();
  }

  function drawClick(x, z) {
    const last = S.draft.at(-1);
    if (last && last.b === undefined) last.b = snap(z);
    else S.draft.push({ x: snap(x), a: snap(z) });
    render();
  }

  function finishDraw() {
    const cols = S.draft.filter((c) => c.b !== undefined);
    setMode("edit");
    if (cols.length < 2) return say("A vine needs at least two posts (two clicks each).", "warn");
    const seg = {
      x: cols.map((c) => c.x),
      lower: cols.map((c) => Math.min(c.a, c.b)),
      upper: cols.map((c) => Math.max(c.a, c.b)),
    };
    const before = clone(S.row);
    let k = S.row.segments.findIndex((s) => Number(s.x[0]) > seg.x[0]);
    if (k < 0) k = S.row.segments.length;
    S.row.segments.splice(k, 0, seg);
    S.sel = { seg: k };
    commit(before);
    say(`Vine ${k} added with ${cols.length} points.`);
  }

  // ------------------------------------------------------------------------------ photo

  function defaultPlacement() {
    const w = S.image.naturalWidth, h = S.image.naturalHeight;
    const s = 5.0 / w;
    return { s, xLeft: 0, zTop: h * s };
  }

  function calibrateClick(x, z) {
    const p = S.place;
    S.calib.push([(x - p.xLeft) / p.s, (p.zTop - z) / p.s]);
    const steps = ["Click the second point.", "Click the ground line (any point on it)."];
    if (S.calib.length < 3) {
      $("hint").textContent = steps[S.calib.length - 1];
      render();
      return;
    }
    const [a, b, g] = S.calib;
    const d = Number($("calib-distance").value), xa = Number($("calib-x").value);
    const px = Math.hypot(b[0] - a[0], b[1] - a[1]);
    setMode("edit");
    if (!(d > 0) || !isFinite(xa) || px < 2) {
      return say("Calibration: give a positive distance and click two distinct points.", "warn");
    }
    const s = d / px;
    S.place = { s, xLeft: xa - a[0] * s, zTop: g[1] * s };
    localStorage.setItem("vinespray.photo." + S.background.name, JSON.stringify(S.place));
    $("calib-state").textContent = `${fmt(1000 * s, 2)} mm per pixel, ground set.`;
    fit();
    say("Photo scale and ground set.");
  }

  // ------------------------------------------------------------------------ pointer input

  svg.addEventListener("pointerdown", (ev) => {
    if (ev.button !== 0) return;
    const [x, z] = eventWorld(ev);
    if (S.mode === "draw") return drawClick(x, z);
    if (S.mode === "calibrate") return calibrateClick(x, z);
    S.sel = null;
    S.pan = { sx: ev.clientX, sy: ev.clientY, view: { ...S.view } };
    svg.setPointerCapture(ev.pointerId);
    render();
    renderPanel();
  });

  svg.addEventListener("pointermove", (ev) => {
    if (S.drag) return moveDrag(ev);
    if (S.pan) {
      const p = S.pan;
      S.view = {
        ppm: p.view.ppm,
        x0: p.view.x0 - (ev.clientX - p.sx) / p.view.ppm,
        z0: p.view.z0 + (ev.clientY - p.sy) / p.view.ppm,
      };
      render();
    }
  });

  function pointerUp() {
    if (S.drag) endDrag();
    S.pan = null;
  }
  svg.addEventListener("pointerup", pointerUp);
  svg.addEventListener("pointercancel", pointerUp);

  svg.addEventListener("dblclick", (ev) => {
    if (S.mode !== "edit") return;
    const [x, z] = eventWorld(ev);
    const i = vineAt(x, z);
    if (i >= 0) insertPointAt(i, x);
  });

  svg.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const r = svg.getBoundingClientRect();
    const sx = ev.clientX - r.left, sy = ev.clientY - r.top;
    const [x, z] = toWorld(sx, sy);
    const k = Math.exp(-ev.deltaY * 0.0015);
    const ppm = Math.min(Math.max(S.view.ppm * k, 5), 5000);
    S.view = { ppm, x0: x - sx / ppm, z0: z - (size().h - sy) / ppm };
    render();
  }, { passive: false });

  document.addEventListener("keydown", (ev) => {
    const typing = ev.target instanceof HTMLInputElement;
    const ctrl = ev.ctrlKey || ev.metaKey;
    if (ctrl && ev.key.toLowerCase() === "s") { ev.preventDefault(); save(); return; }
    if (typing) return;
    if (ctrl && ev.key.toLowerCase() === "z" && !ev.shiftKey) { ev.preventDefault(); undo(); }
    else if (ctrl && (ev.key.toLowerCase() === "y" || (ev.key.toLowerCase() === "z" && ev.shiftKey))) { ev.preventDefault(); redo(); }
    else if (ev.key === "Enter" && S.mode === "draw") finishDraw();
    else if (ev.key === "Escape") setMode("edit");
    else if (ev.key === "Delete" || ev.key === "Backspace") {
      if (S.sel && S.sel.index !== undefined) removePoint(S.sel.seg, S.sel.index);
      else if (S.sel) deleteVine();
    }
  });

  // ---------------------------------------------------------------------------- files

  async function loadFiles() {
    const res = await api("GET", "/api/files");
    const select = $("open-path");
    select.textContent = "";
    const files = res.ok ? res.data.files : [];
    if (!files.length) {
      const o = document.createElement("option");
      o.textContent = "(no row files)";
      o.value = "";
      select.appendChild(o);
    }
    for (const f of files) {
      const o = document.createElement("option");
      o.value = o.textContent = f;
      if (f === S.path) o.selected = true;
      select.appendChild(o);
    }
  }

  async function loadRow() {
    const [row, status] = await Promise.all([api("GET", "/api/row"), api("GET", "/api/status")]);
    S.row = row.data;
    S.path = status.data.path;
    S.status = status.data;
    S.modified = false;
    S.undo = [];
    S.redo = [];
    // a file opened with a broken point: its vine's table is shown, to fix it there
    const at = status.data.at;
    S.sel = at && at.segment !== undefined && at.segment < S.row.segments.length ? { seg: at.segment } : null;
    const stem = S.background.kind === "scan" ? S.background.name.replace(/\.[^.]*$/, "") : "";
    $("save-path").value = S.path || (stem ? stem + ".yaml" : "row.yaml");
    fit();
    renderPanel();
    await check(); // the server's row and validity are the page's from here on
  }

  async function openFile() {
    const path = $("open-path").value;
    if (!path) return;
    if (S.modified && !confirm("Discard the unsaved changes?")) return;
    const res = await api("POST", "/api/open", { path });
    if (!res.ok) return say(res.data.error, "bad");
    await loadRow();
    say(`Opened ${path}.`);
  }

  async function save() {
    if (!S.status.valid) return say("The row is invalid and cannot be saved: " + (S.status.error || ""), "bad");
    const path = $("save-path").value.trim() || null;
    const res = await api("POST", "/api/save", path ? { path } : {});
    if (!res.ok) return say(res.data.error, "bad");
    S.path = res.data.path;
    S.modified = false;
    $("save-path").value = S.path;
    renderPanel();
    await loadFiles();
    // messages name the file from now on
    await check();
    say(`Saved ${S.path}.`, "ok");
  }

  // ------------------------------------------------------------------------- simulation

  const METRICS = [
    ["finished", (m) => (m.finished ? "yes" : "NO")],
    ["row time", (m) => fmt(m.duration_s, 1) + " s"],
    ["tracking vs p_S* RMS / max", (m) => `${fmt(m.tracking_mm.vs_optimal.rms.total, 2)} / ${fmt(m.tracking_mm.vs_optimal.max.total, 2)} mm`],
    ["tracking vs reference RMS", (m) => fmt(m.tracking_mm.vs_reference.rms.total, 1) + " mm"],
    ["base speed gaps / foliage", (m) => `${fmt(m.base_speed_mps.gaps_mean, 3)} / ${fmt(m.base_speed_mps.foliage_mean, 3)} m/s`],
    ["coverage", (m) => fmt(100 * m.spray.coverage, 1) + " %"],
    ["waste", (m) => fmt(100 * m.spray.waste, 1) + " %"],
    ["liquid", (m) => fmt(m.spray.liquid_l, 3) + " L"],
    ["real time", (m) => fmt(m.realtime_factor, 0) + "x"],
  ];

  function showMetrics(m) {
    const body = $("metrics").querySelector("tbody");
    body.textContent = "";
    for (const [label, get] of METRICS) {
      let value;
      try { value = get(m); } catch (e) { continue; }
      const tr = document.createElement("tr");
      const a = document.createElement("th"), b = document.createElement("td");
      a.textContent = label;
      b.textContent = value;
      tr.append(a, b);
      body.appendChild(tr);
    }
    $("metrics").hidden = false;
  }

  function showFigures(urls) {
    const box = $("figures");
    box.textContent = "";
    for (const url of urls) {
      const fig = document.createElement("figure");
      const img = document.createElement("img");
      img.src = url;
      const name = decodeURIComponent(url.split("?")[0].split("/").pop());
      img.alt = name;
      const cap = document.createElement("figcaption");
      cap.textContent = name;
      fig.append(img, cap);
      box.appendChild(fig);
    }
    $("results").hidden = !urls.length;
  }

  async function simulate() {
    if (!S.status.valid) return;
    const res = await api("POST", "/api/simulate", {});
    if (!res.ok) return say(res.data.error, "bad");
    S.job = { id: res.data.id, state: "running" };
    $("sim-progress").hidden = false;
    $("sim-progress").value = 0;
    $("sim-state").textContent = "Running…";
    $("metrics").hidden = true;
    renderPanel();
    poll(res.data.id);
  }

  async function poll(id) {
    const res = await api("GET", "/api/simulate/" + encodeURIComponent(id));
    if (!res.ok) {
      S.job = null;
      $("sim-state").textContent = res.data.error;
      renderPanel();
      return;
    }
    const job = res.data;
    S.job = job;
    $("sim-progress").value = job.progress;
    if (job.state === "running") {
      $("sim-state").textContent = `Running… ${Math.round(100 * job.progress)} %`;
      setTimeout(() => poll(id), 400);
      return;
    }
    $("sim-progress").hidden = true;
    if (job.state === "done") {
      $("sim-state").textContent = `Run ${id} done.`;
      $("sim-state").className = "ok";
    } else {
      $("sim-state").textContent = `Run ${id} failed: ${job.error}`;
      $("sim-state").className = "bad";
    }
    if (job.metrics) showMetrics(job.metrics);
    showFigures(job.figures || []);
    renderPanel();
  }

  // ------------------------------------------------------------------------- background

  async function loadBackground() {
    const res = await api("GET", "/api/background");
    if (!res.ok) return;
    S.background = res.data;
    if (S.background.kind === "image") {
      $("photo-section").hidden = false;
      const img = new Image();
      await new Promise((resolve) => {
        img.onload = resolve;
        img.onerror = resolve;
        img.src = S.background.image_url;
      });
      if (img.naturalWidth) {
        S.image = img;
        const saved = localStorage.getItem("vinespray.photo." + S.background.name);
        S.place = saved ? JSON.parse(saved) : defaultPlacement();
        $("calib-state").textContent = saved
          ? `${fmt(1000 * S.place.s, 2)} mm per pixel (from the last calibration).`
          : "Not calibrated yet: set the scale and the ground.";
      }
    }
  }

  // ---------------------------------------------------------------------------- wiring

  $("open").addEventListener("click", openFile);
  $("save").addEventListener("click", save);
  $("draw").addEventListener("click", () => (S.mode === "draw" ? finishDraw() : setMode("draw")));
  $("delete-vine").addEventListener("click", deleteVine);
  $("remove-point").addEventListener("click", () => S.sel && S.sel.index !== undefined && removePoint(S.sel.seg, S.sel.index));
  $("add-point").addEventListener("click", addPointAfterSelected);
  $("undo").addEventListener("click", undo);
  $("redo").addEventListener("click", redo);
  $("fit").addEventListener("click", fit);
  $("simulate").addEventListener("click", simulate);
  $("calibrate").addEventListener("click", () => S.image && setMode("calibrate"));
  $("row-name").addEventListener("change", () => {
    const before = clone(S.row);
    S.row.name = $("row-name").value;
    commit(before);
  });
  new ResizeObserver(() => render()).observe(stage);
  window.addEventListener("beforeunload", (ev) => {
    if (S.modified) ev.preventDefault(); // the browser asks before unsaved changes are lost
  });

  async function init() {
    $("hint").hidden = true;
    await loadBackground();
    await loadFiles();
    await loadRow();
    document.body.dataset.ready = "1";
  }

  // for scripts and tests driving the page
  window.editor = { state: S, setView, toScreen, toWorld, fit, check };
  init();
})();
