// elastic-mocap player (issue #18): plain JavaScript, a 2-D canvas, no libraries, no network.
// The scene is the JSON in #player-data (pipeline/viz/player/scenes.py); positions are float32, byte-shuffled,
// gzipped, base64 (pipeline/viz/player/encoding.py), decoded here with the browser's DecompressionStream.
"use strict";
(function () {
  const SCENE = JSON.parse(document.getElementById("player-data").textContent);
  const CLIPS = SCENE.clips;
  const HUES = ["#2f6fd0", "#e07b22", "#2a9d5b", "#b0389b", "#7a5cd6", "#c23b3b", "#2d9fb3", "#8a7a21",
    "#5b6b8c", "#d05f8a", "#3f8f2f", "#a0522d", "#4b4bb8", "#2f8f8f"];
  const SVGNS = "http://www.w3.org/2000/svg"; // the SVG namespace: a name, never fetched
  const S = { time: 0, playing: false, speed: 1, loop: true, layout: "side", follow: true, focus: null,
    current: SCENE.current, visible: new Set(), ready: false, dirty: true, lastHash: 0 };
  let duration = 0, baseDt = 1 / 30;

  function el(tag, attrs, parent, text) {
    const e = tag.startsWith("svg:") ? document.createElementNS(SVGNS, tag.slice(4)) : document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function fmt(x, d) { return x === null || x === undefined ? "n/a" : Number(x).toFixed(d); }

  async function decode(blob) {
    const bin = atob(blob.data);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    const planes = new Uint8Array(await new Response(stream).arrayBuffer());
    const n = blob.n, out = new Uint8Array(n * 4);
    for (let b = 0; b < 4; b++) { const off = b * n; for (let i = 0; i < n; i++) out[i * 4 + b] = planes[off + i]; }
    return new Float32Array(out.buffer);
  }

  // ---- clip geometry ------------------------------------------------------------------------------------
  function frameOf(c, t) { return Math.min(Math.max((t - c.t0_s) / c.frame_time_s, 0), c.n_frames - 1); }
  function inRange(c, t) { return t >= c.t0_s - 1e-9 && t <= c.t0_s + (c.n_frames - 1) * c.frame_time_s + 1e-9; }
  function pointAt(c, p, f) { // world position of point p at fractional frame f (display offset applied)
    const F = c.n_frames, f0 = Math.floor(f), f1 = Math.min(f0 + 1, F - 1), u = f - f0, P = c.pos, o = c.offset;
    const i = p * 3 * F;
    const x = P[i + f0] * (1 - u) + P[i + f1] * u, y = P[i + F + f0] * (1 - u) + P[i + F + f1] * u;
    const z = P[i + 2 * F + f0] * (1 - u) + P[i + 2 * F + f1] * u;
    const dx = x - c.start[0], dz = z - c.start[2]; // turned about the vertical through the clip's start
    return [c.cos * dx - c.sin * dz + o[0], y - c.ground_y, c.sin * dx + c.cos * dz + o[2]];
  }
  function travelOf(c) { // unit horizontal travel of the root over the clip, null if it hardly moves
    const F = c.n_frames, i = rootIndex(c) * 3 * F, P = c.pos;
    const dx = P[i + F - 1] - P[i], dz = P[i + 2 * F + F - 1] - P[i + 2 * F], len = Math.hypot(dx, dz);
    return len < 0.3 ? null : [dx / len, dz / len];
  }
  function rootIndex(c) { return Math.max(0, c.parents.indexOf(-1)); }
  // Layouts: "side" (side by side) and "overlay" start every clip at one spot, turned to walk the way the first
  // shown clip walks; "world" shows the clips where they were captured.
  function layout() {
    const vis = CLIPS.map((c, i) => i).filter(i => S.visible.has(i));
    const ref = CLIPS[vis.length ? vis[0] : 0];
    const tr = travelOf(ref) || [0, 1];
    S.travel = tr;
    const lane = [tr[1], -tr[0]], spacing = 1.25, aligned = S.layout !== "world";
    vis.forEach((ci, k) => {
      const c = CLIPS[ci], j = rootIndex(c) * 3 * c.n_frames, own = travelOf(c);
      const a = aligned && own ? Math.atan2(tr[1], tr[0]) - Math.atan2(own[1], own[0]) : 0;
      c.cos = Math.cos(a); c.sin = Math.sin(a);
      c.start = aligned ? [c.pos[j], 0, c.pos[j + 2 * c.n_frames]] : [0, 0, 0];
      const s = S.layout === "side" ? (k - (vis.length - 1) / 2) * spacing : 0;
      c.offset = [lane[0] * s, 0, lane[1] * s];
      c.lane = k;
    });
    S.dirty = true;
  }

  // ---- camera -------------------------------------------------------------------------------------------
  const cam = { yaw: 0, pitch: 0.22, dist: 4.5, target: [0, 0.9, 0], pan: [0, 0, 0] };
  function followTarget() {
    let x = 0, z = 0, n = 0;
    for (const ci of S.visible) {
      const c = CLIPS[ci], p = pointAt(c, rootIndex(c), frameOf(c, S.time));
      x += p[0]; z += p[2]; n++;
    }
    return n ? [x / n, 0.9, z / n] : [0, 0.9, 0];
  }
  function basis() {
    const t = S.follow ? followTarget() : cam.target;
    const tg = [t[0] + cam.pan[0], t[1] + cam.pan[1], t[2] + cam.pan[2]];
    const cp = Math.cos(cam.pitch);
    const eye = [tg[0] + cam.dist * cp * Math.sin(cam.yaw), tg[1] + cam.dist * Math.sin(cam.pitch),
      tg[2] + cam.dist * cp * Math.cos(cam.yaw)];
    const fw = norm([tg[0] - eye[0], tg[1] - eye[1], tg[2] - eye[2]]);
    const rt = norm(cross(fw, [0, 1, 0])), up = cross(rt, fw);
    return { eye, fw, rt, up, tg };
  }
  function norm(v) { const l = Math.hypot(v[0], v[1], v[2]) || 1; return [v[0] / l, v[1] / l, v[2] / l]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function toCam(B, p) {
    const d = [p[0] - B.eye[0], p[1] - B.eye[1], p[2] - B.eye[2]];
    return [d[0] * B.rt[0] + d[1] * B.rt[1] + d[2] * B.rt[2], d[0] * B.up[0] + d[1] * B.up[1] + d[2] * B.up[2],
      d[0] * B.fw[0] + d[1] * B.fw[1] + d[2] * B.fw[2]];
  }
  const NEAR = 0.05;
  function proj(V, q) { return [V.cx + V.f * q[0] / q[2], V.cy - V.f * q[1] / q[2], q[2]]; }
  function segment(V, a, b) { // camera-space segment clipped to the near plane, projected; null if behind
    if (a[2] < NEAR && b[2] < NEAR) return null;
    if (a[2] < NEAR || b[2] < NEAR) {
      const u = (NEAR - a[2]) / (b[2] - a[2]), m = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), NEAR];
      if (a[2] < NEAR) a = m; else b = m;
    }
    return [proj(V, a), proj(V, b)];
  }

  // ---- drawing ------------------------------------------------------------------------------------------
  const canvas = document.createElement("canvas");
  canvas.id = "view";
  function shade(hex, k) { // k > 0 lighter, k < 0 darker
    const n = parseInt(hex.slice(1), 16), r = n >> 16, g = (n >> 8) & 255, b = n & 255;
    const f = v => Math.round(k > 0 ? v + (255 - v) * k : v * (1 + k));
    return `rgb(${f(r)},${f(g)},${f(b)})`;
  }
  function draw() {
    const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    }
    const g = canvas.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const sky = g.createLinearGradient(0, 0, 0, h);
    sky.addColorStop(0, "#dfe4ea"); sky.addColorStop(1, "#ecebe6");
    g.fillStyle = sky; g.fillRect(0, 0, w, h);
    const B = basis(), V = { cx: w / 2, cy: h / 2, f: h / (2 * Math.tan(0.42)) };
    // ground grid, 0.5 m, around the target
    const step = 0.5, R = Math.min(40, Math.ceil((cam.dist * 2.2 + 4) / step));
    const gx = Math.round(B.tg[0] / step) * step, gz = Math.round(B.tg[2] / step) * step;
    g.lineWidth = 1;
    for (let k = -R; k <= R; k++) {
      const major = Math.abs(Math.round((gx + k * step) / step)) % 2 === 0;
      g.strokeStyle = major ? "rgba(80,80,80,0.28)" : "rgba(80,80,80,0.14)";
      for (const [a, b] of [[[gx + k * step, 0, gz - R * step], [gx + k * step, 0, gz + R * step]],
        [[gx - R * step, 0, gz + k * step], [gx + R * step, 0, gz + k * step]]]) {
        const s = segment(V, toCam(B, a), toCam(B, b));
        if (s) { g.beginPath(); g.moveTo(s[0][0], s[0][1]); g.lineTo(s[1][0], s[1][1]); g.stroke(); }
      }
    }
    const bones = [], extras = [];
    const order = [...S.visible];
    for (const ci of order) {
      const c = CLIPS[ci], f = frameOf(c, S.time), live = inRange(c, S.time);
      const pts = []; for (let p = 0; p < c.n_points; p++) pts.push(pointAt(c, p, f));
      const cp = pts.map(p => toCam(B, p));
      const col = HUES[ci % HUES.length], alpha = live ? 1 : 0.35;
      // shadow on the ground and foot contacts
      const segs = [];
      for (let p = 0; p < c.n_points; p++) {
        const q = c.parents[p]; if (q < 0) continue;
        const s = segment(V, toCam(B, [pts[q][0], 0, pts[q][2]]), toCam(B, [pts[p][0], 0, pts[p][2]]));
        if (s) segs.push(s);
      }
      const rz = cp[rootIndex(c)][2];
      if (segs.length && rz > NEAR) extras.push({ kind: "shadow", segs, w: Math.max(2, 0.07 * V.f / rz) });
      if (c.contacts) {
        for (const side of ["left", "right"]) {
          const tl = S.time - c.t0_s;
          if (!(c.contacts[side] || []).some(iv => tl >= iv[0] - 1e-9 && tl <= iv[1] + 1e-9)) continue;
          const foot = c.feet[side]; if (!foot.length) continue;
          let x = 0, z = 0; for (const p of foot) { x += pts[p][0]; z += pts[p][2]; } x /= foot.length; z /= foot.length;
          const ring = []; for (let k = 0; k <= 16; k++) {
            const a = k / 16 * 2 * Math.PI, q = toCam(B, [x + 0.09 * Math.cos(a), 0.002, z + 0.09 * Math.sin(a)]);
            if (q[2] < NEAR) { ring.length = 0; break; } ring.push(proj(V, q));
          }
          if (ring.length) extras.push({ z: 1e9 - 1, kind: "ring", ring, col, side });
        }
      }
      for (let p = 0; p < c.n_points; p++) {
        const q = c.parents[p]; if (q < 0) continue;
        const s = segment(V, cp[q], cp[p]); if (!s) continue;
        const side = c.sides[p], z = (cp[q][2] + cp[p][2]) / 2;
        const stroke = side === "left" ? shade(col, 0.35) : side === "right" ? shade(col, -0.3) : col;
        bones.push({ z, s, stroke, alpha, w: Math.max(1.5, 0.045 * V.f / z) });
      }
      if (c.head >= 0 && cp[c.head][2] > NEAR) {
        const hp = proj(V, cp[c.head]);
        bones.push({ z: cp[c.head][2] - 0.01, head: hp, r: Math.max(3, c.headR * V.f / cp[c.head][2]), stroke: col, alpha });
      }
      let top = 0; for (const p of pts) top = Math.max(top, p[1]);
      const r0 = pts[rootIndex(c)], lq = toCam(B, [r0[0], top + 0.2 + 0.15 * (c.lane || 0), r0[2]]);
      if (lq[2] > NEAR) extras.push({ z: -1, kind: "label", at: proj(V, lq), text: c.label + (live ? "" : " (held)"), col });
    }
    // one path per clip, stroked once: overlapping bones do not darken the shadow
    g.strokeStyle = "rgba(40,40,40,0.16)"; g.lineCap = "round"; g.lineJoin = "round";
    for (const sh of extras.filter(e => e.kind === "shadow")) {
      g.lineWidth = sh.w; g.beginPath();
      for (const s of sh.segs) { g.moveTo(s[0][0], s[0][1]); g.lineTo(s[1][0], s[1][1]); }
      g.stroke();
    }
    for (const e of extras.filter(e => e.kind === "ring")) {
      g.beginPath(); e.ring.forEach((p, k) => k ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]));
      g.fillStyle = e.side === "left" ? "rgba(255,255,255,0.55)" : "rgba(30,30,30,0.22)"; g.fill();
      g.strokeStyle = e.col; g.lineWidth = 2; g.stroke();
    }
    bones.sort((a, b) => b.z - a.z);
    for (const b of bones) {
      g.globalAlpha = b.alpha;
      if (b.head) {
        g.beginPath(); g.arc(b.head[0], b.head[1], b.r, 0, 2 * Math.PI); g.fillStyle = b.stroke; g.fill();
        g.lineWidth = 1; g.strokeStyle = "rgba(0,0,0,0.35)"; g.stroke();
      } else {
        g.strokeStyle = b.stroke; g.lineWidth = b.w; g.lineCap = "round";
        g.beginPath(); g.moveTo(b.s[0][0], b.s[0][1]); g.lineTo(b.s[1][0], b.s[1][1]); g.stroke();
      }
    }
    g.globalAlpha = 1;
    g.font = "600 13px system-ui, sans-serif"; g.textAlign = "center";
    // labels: nearest figure first; a label that would cover one already placed moves up
    const placed = [];
    for (const e of extras.filter(e => e.kind === "label").sort((a, b) => a.at[2] - b.at[2])) {
      const tw = g.measureText(e.text).width;
      let x = e.at[0], y = e.at[1];
      for (let k = 0; k < 12; k++) {
        const hit = placed.find(r => Math.abs(r.x - x) < (r.w + tw) / 2 + 6 && Math.abs(r.y - y) < 20);
        if (!hit) break;
        y = hit.y - 21;
      }
      placed.push({ x, y, w: tw });
      g.fillStyle = "rgba(255,255,255,0.82)"; g.fillRect(x - tw / 2 - 4, y - 14, tw + 8, 18);
      g.fillStyle = e.col; g.fillText(e.text, x, y);
    }
    g.textAlign = "left"; g.font = "12px system-ui, sans-serif"; g.fillStyle = "#444";
    const how = { side: "side by side, starts and headings aligned", overlay: "overlaid, starts and headings aligned",
      world: "as captured" }[S.layout];
    g.fillText(`${how} \u00b7 camera ${S.follow ? "follows" : "fixed"}`, 10, h - 10);
  }

  // ---- timeline, strips, warp, table -------------------------------------------------------------------
  let ui = {};
  function setTime(t, fromUser) {
    S.time = Math.min(Math.max(t, 0), duration);
    S.dirty = true;
    if (fromUser) writeHash();
  }
  function frameLabel() {
    const parts = [];
    for (const ci of S.visible) { const c = CLIPS[ci]; parts.push(`${c.name} ${Math.round(frameOf(c, S.time))}`); }
    return parts.slice(0, 3).join(", ");
  }
  function refreshUi() {
    ui.play.textContent = S.playing ? "Pause" : "Play";
    ui.play.classList.toggle("on", S.playing);
    if (document.activeElement !== ui.scrub || !ui.scrubbing) ui.scrub.value = S.time.toFixed(4);
    ui.time.textContent = `${S.time.toFixed(3)} s / ${duration.toFixed(2)} s  (${frameLabel()})`;
    ui.layout.textContent = { side: "Side by side", overlay: "Overlaid", world: "As captured" }[S.layout];
    ui.follow.textContent = S.follow ? "Camera follows" : "Camera fixed";
    ui.follow.classList.toggle("on", S.follow);
    const x = 1000 * S.time / (duration || 1);
    for (const cur of document.querySelectorAll(".strip .cursor")) { cur.setAttribute("x1", x); cur.setAttribute("x2", x); }
    drawWarpCursor();
  }
  const SHAPES = { // event kinds other than knee crossings (circles)
    clearance: (x, y) => `M${x},${y - 5}L${x + 4.5},${y}L${x},${y + 5}L${x - 4.5},${y}Z`,
    turn: (x, y) => `M${x - 4},${y - 4}h8v8h-8Z`,
    start: (x, y) => `M${x - 4},${y - 5}L${x + 5},${y}L${x - 4},${y + 5}Z`,
    stop: (x, y) => `M${x + 4},${y - 5}L${x - 5},${y}L${x + 4},${y + 5}Z`,
  };
  function stripX(t) { return 1000 * t / (duration || 1); }
  function buildStrips() {
    const box = document.getElementById("strips");
    el("div", { class: "legend" }, box).innerHTML =
      "<span>filled, numbered: a landmark the match used</span><span>hollow: detected, not used</span>" +
      "<span>\u25cb knee crossing (upper: left leads) \u25c7 clearance \u25a1 turn \u25b7 start \u25c1 stop</span>" +
      "<span style=\"color:#c0392b\">\u2715 rejected knee crossing</span><span>\u2506 target landmark time</span>" +
      "<span>bars: foot contacts (top left, bottom right)</span>";
    CLIPS.forEach((c, ci) => {
      const row = el("div", { class: "strip", "data-clip": ci }, box);
      el("div", { class: "name", title: c.source || c.label }, row, c.label).style.color = HUES[ci % HUES.length];
      const svg = el("svg:svg", { viewBox: "0 0 1000 46", preserveAspectRatio: "none" }, row);
      const t0 = c.t0_s, t1 = c.t0_s + (c.n_frames - 1) * c.frame_time_s;
      el("svg:rect", { x: stripX(t0), y: 2, width: Math.max(1, stripX(t1) - stripX(t0)), height: 42, fill: "#f3f6fb" }, svg);
      if (c.contacts) {
        ["left", "right"].forEach((side, k) => {
          for (const iv of c.contacts[side] || []) {
            el("svg:rect", { class: "contact " + side, x: stripX(t0 + iv[0]), y: k ? 36 : 4, height: 6,
              width: Math.max(0.8, stripX(t0 + iv[1]) - stripX(t0 + iv[0])),
              fill: k ? shade(HUES[ci % HUES.length], -0.3) : shade(HUES[ci % HUES.length], 0.45) }, svg);
          }
        });
      }
      for (const t of c.targets_s || []) {
        el("svg:line", { class: "target", x1: stripX(t0 + t), x2: stripX(t0 + t), y1: 10, y2: 36, stroke: "#555",
          "stroke-width": 1.5, "stroke-dasharray": "3 2", "vector-effect": "non-scaling-stroke" }, svg);
      }
      const knee = m => m.kind === "knee" || m.kind === "manual";
      for (const m of [...c.marks.filter(m => !knee(m)), ...c.marks.filter(knee)]) { // crossings on top
        const x = stripX(t0 + m.t), y = !knee(m) ? 23 : m.side === "right" ? 30 : 16;
        const gm = el("svg:g", { class: "mark " + m.state, "data-t": (t0 + m.t).toFixed(6) }, svg);
        el("svg:title", {}, gm, `${m.kind}${m.side ? " " + m.side : ""} at ${m.t.toFixed(3)} s: ${m.state}` +
          (m.n ? ` #${m.n}` : "") + ` (${m.why})`);
        if (m.state === "rejected") {
          el("svg:path", { d: `M${x - 3},${y - 4}L${x + 3},${y + 4}M${x - 3},${y + 4}L${x + 3},${y - 4}`, stroke: "#c0392b",
            "stroke-width": 2, fill: "none", "vector-effect": "non-scaling-stroke" }, gm);
        } else {
          const col = HUES[ci % HUES.length], fill = m.state === "landmark" ? col : "#fff";
          const st = { fill, stroke: col, "stroke-width": 1.5, "vector-effect": "non-scaling-stroke" };
          if (knee(m)) el("svg:ellipse", { cx: x, cy: y, rx: 4, ry: 4.5, ...st }, gm);
          else el("svg:path", { d: SHAPES[m.kind] ? SHAPES[m.kind](x, y) : SHAPES.clearance(x, y), ...st }, gm);
          if (m.n) el("svg:text", { x: x - 2.5, y: m.side === "right" ? 44 : 10, fill: "#333" }, gm, String(m.n));
        }
      }
      el("svg:line", { class: "cursor", x1: 0, x2: 0, y1: 0, y2: 46, stroke: "#d22", "stroke-width": 1.5,
        "vector-effect": "non-scaling-stroke" }, svg);
      svg.addEventListener("click", ev => {
        const g = ev.target.closest ? ev.target.closest(".mark") : null;
        if (g) { setTime(parseFloat(g.getAttribute("data-t")), true); return; }
        const r = svg.getBoundingClientRect();
        setTime((ev.clientX - r.left) / r.width * duration, true);
      });
    });
  }
  function refreshStrips() {
    for (const row of document.querySelectorAll(".strip")) {
      row.classList.toggle("hidden", !S.visible.has(+row.getAttribute("data-clip")));
    }
    for (const chip of document.querySelectorAll(".chip")) {
      chip.classList.toggle("off", !S.visible.has(+chip.getAttribute("data-clip")));
    }
  }
  function currentWarp() {
    let best = null;
    for (const ci of S.visible) if (CLIPS[ci].warp !== undefined) best = ci;
    if (S.current !== null && S.current !== undefined && CLIPS[S.current] && CLIPS[S.current].warp !== undefined) best = S.current;
    return best === null ? null : { clip: best, w: SCENE.warps[CLIPS[best].warp] };
  }
  const WP = { l: 42, r: 10, t: 22, b: 34, W: 320, H: 300 };
  function buildWarp() {
    const svg = document.getElementById("warp");
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    ui.wc = null;
    const cw = currentWarp();
    if (!cw) { svg.style.display = SCENE.warps.length ? "block" : "none";
      if (SCENE.warps.length) el("svg:text", { x: 20, y: 40 }, svg, "this result has no warp (identity: linear, elastic)");
      return; }
    svg.style.display = "block";
    const w = cw.w, sx = t => WP.l + (WP.W - WP.l - WP.r) * t / w.duration_a_s,
      sy = t => WP.H - WP.b - (WP.H - WP.t - WP.b) * t / w.duration_b_s;
    el("svg:rect", { x: WP.l, y: WP.t, width: WP.W - WP.l - WP.r, height: WP.H - WP.t - WP.b, fill: "#fafafa", stroke: "#bbb" }, svg);
    el("svg:text", { x: WP.l, y: 14, fill: "#222" }, svg, `warp phi: B's time at A's time (${w.method})`);
    el("svg:text", { x: WP.W / 2, y: WP.H - 6, "text-anchor": "middle" }, svg, "A time (s)");
    const yl = el("svg:text", { x: 12, y: WP.H / 2, "text-anchor": "middle", transform: `rotate(-90 12 ${WP.H / 2})` }, svg, "B time (s)");
    yl.setAttribute("fill", "#222");
    for (const [v, ax] of [[w.duration_a_s, "x"], [w.duration_b_s, "y"]]) {
      const n = Math.max(1, Math.floor(v)), stepT = v > 8 ? Math.ceil(v / 8) : 1;
      for (let t = 0; t <= n; t += stepT) {
        if (ax === "x") el("svg:text", { x: sx(t), y: WP.H - WP.b + 12, "text-anchor": "middle", fill: "#666" }, svg, String(t));
        else el("svg:text", { x: WP.l - 4, y: sy(t) + 3, "text-anchor": "end", fill: "#666" }, svg, String(t));
      }
    }
    el("svg:line", { x1: sx(0), y1: sy(0), x2: sx(w.duration_a_s), y2: sy(w.duration_b_s), stroke: "#aaa", "stroke-dasharray": "4 3" }, svg);
    for (const other of SCENE.warps) {
      if (other === w) continue;
      el("svg:polyline", { points: other.t_a.map((t, k) => `${sx(t).toFixed(1)},${sy(other.t_b[k]).toFixed(1)}`).join(" "),
        fill: "none", stroke: "#bbb", "stroke-width": 1 }, svg);
    }
    el("svg:polyline", { points: w.t_a.map((t, k) => `${sx(t).toFixed(1)},${sy(w.t_b[k]).toFixed(1)}`).join(" "),
      fill: "none", stroke: HUES[cw.clip % HUES.length], "stroke-width": 2 }, svg);
    w.pairs.forEach((p, k) => {
      const c = el("svg:circle", { class: "pair", cx: sx(p[0]), cy: sy(p[1]), r: 3.5, fill: "#fff", stroke: "#222" }, svg);
      el("svg:title", {}, c, `landmark ${k + 1}: A ${p[0].toFixed(3)} s, B ${p[1].toFixed(3)} s`);
    });
    ui.wc = { v: el("svg:line", { stroke: "#d22" }, svg), h: el("svg:line", { stroke: "#d22", "stroke-dasharray": "2 2" }, svg),
      dot: el("svg:circle", { r: 4, fill: "#d22" }, svg), sx, sy, w };
    drawWarpCursor();
  }
  function interp(xs, ys, x) {
    if (x <= xs[0]) return ys[0];
    if (x >= xs[xs.length - 1]) return ys[ys.length - 1];
    let lo = 0, hi = xs.length - 1;
    while (hi - lo > 1) { const m = (lo + hi) >> 1; if (xs[m] <= x) lo = m; else hi = m; }
    const u = (x - xs[lo]) / ((xs[hi] - xs[lo]) || 1);
    return ys[lo] + u * (ys[hi] - ys[lo]);
  }
  function drawWarpCursor() {
    const c = ui.wc; if (!c || !c.w) return;
    const ta = Math.min(S.time, c.w.duration_a_s), tb = interp(c.w.t_a, c.w.t_b, ta);
    const x = c.sx(ta), y = c.sy(tb);
    c.v.setAttribute("x1", x); c.v.setAttribute("x2", x); c.v.setAttribute("y1", WP.t); c.v.setAttribute("y2", WP.H - WP.b);
    c.h.setAttribute("x1", WP.l); c.h.setAttribute("x2", x); c.h.setAttribute("y1", y); c.h.setAttribute("y2", y);
    c.dot.setAttribute("cx", x); c.dot.setAttribute("cy", y);
  }
  function buildMetrics() {
    const box = document.getElementById("metrics");
    if (!SCENE.metrics) { box.style.display = "none"; return; }
    el("div", { style: "font-weight:600;margin:4px 0" }, box, "metrics (click a row to show that result)");
    const wrap = el("div", { id: "metrics-wrap" }, box), tb = el("table", {}, wrap);
    const hr = el("tr", {}, el("thead", {}, tb));
    el("th", {}, hr, "method"); el("th", {}, hr, "tau");
    for (const col of SCENE.metrics.columns) el("th", {}, hr, col.replace(/_/g, " "));
    const body = el("tbody", {}, tb);
    for (const r of SCENE.metrics.rows) {
      const tr = el("tr", { class: "row", "data-clip": r.clip, "data-method": r.method }, body);
      el("td", {}, tr, r.method); el("td", {}, tr, fmt(r.tau, 2));
      for (const v of r.values) el("td", {}, tr, v === null ? "n/a" : Number.isInteger(v) ? String(v) : Number(v).toPrecision(4));
      tr.addEventListener("click", () => { showCurrent(r.clip); });
    }
  }
  function refreshMetrics() {
    const cur = S.current, m = cur !== null && cur !== undefined && CLIPS[cur] ? CLIPS[cur].method : null;
    for (const tr of document.querySelectorAll("#metrics tr.row")) {
      tr.classList.toggle("current", +tr.getAttribute("data-clip") === cur);
      tr.classList.toggle("same-method", m !== null && tr.getAttribute("data-method") === m);
    }
  }
  function showCurrent(ci) {
    if (SCENE.kind === "compare") {
      S.current = ci;
      if (CLIPS[ci].role === "result") { S.visible = new Set([0, 1, ci]); }
      else S.visible.add(ci);
    } else S.visible.add(ci);
    S.focus = null;
    layout(); refreshStrips(); refreshMetrics(); buildWarp(); writeHash();
  }
  function buildChips() {
    const box = document.getElementById("chips");
    CLIPS.forEach((c, ci) => {
      const chip = el("span", { class: "chip", "data-clip": ci, title: "show or hide " + c.label }, box);
      el("span", { class: "sw" }, chip).style.background = HUES[ci % HUES.length];
      el("span", {}, chip, c.label);
      chip.addEventListener("click", () => {
        if (S.visible.has(ci) && S.visible.size > 1) S.visible.delete(ci); else S.visible.add(ci);
        if (CLIPS[ci].role === "result" && S.visible.has(ci)) S.current = ci;
        S.focus = null; layout(); refreshStrips(); refreshMetrics(); buildWarp(); writeHash();
      });
    });
  }

  // ---- URL fragment ---------------------------------------------------------------------------------------
  function readHash() {
    const h = new URLSearchParams(location.hash.replace(/^#/, ""));
    if (h.has("t")) { const t = parseFloat(h.get("t")); if (isFinite(t)) S.time = Math.min(Math.max(t, 0), duration); }
    S.playing = h.has("play");
    if (h.has("result") && SCENE.kind === "compare") {  // the compare page's chosen result (a clicked row)
      const ci = parseInt(h.get("result"), 10);
      if (ci >= 0 && ci < CLIPS.length && CLIPS[ci].role === "result") { S.current = ci; S.visible = new Set([0, 1, ci]); }
    }
    if (h.has("clip")) {
      const ci = parseInt(h.get("clip"), 10);
      if (ci >= 0 && ci < CLIPS.length) { S.focus = ci; S.visible = new Set([ci]); if (CLIPS[ci].role === "result") S.current = ci; }
    }
    S.dirty = true;
  }
  function writeHash() {
    let h = `#t=${S.time.toFixed(3)}`;
    if (SCENE.kind === "compare" && S.current !== null && S.current !== undefined) h += `&result=${S.current}`;
    if (S.focus !== null) h += `&clip=${S.focus}`;
    if (S.playing) h += "&play";
    if (h !== location.hash) history.replaceState(null, "", h);
    S.lastHash = performance.now();
  }

  // ---- controls ---------------------------------------------------------------------------------------
  function buildUi() {
    const header = el("header", {}, document.body);
    el("h1", {}, header, SCENE.title);
    el("span", { class: "hint" }, header, "drag: orbit \u00b7 shift- or right-drag: pan \u00b7 wheel: zoom \u00b7 \u2190 \u2192: one frame \u00b7 space: play/pause");
    const stage = el("div", { id: "stage" }, document.body);
    stage.appendChild(canvas);
    el("div", { id: "msg" }, stage);
    const bar = el("div", { class: "bar" }, document.body);
    ui.play = el("button", { id: "play", type: "button" }, bar, "Play");
    ui.scrub = el("input", { id: "scrub", type: "range", min: 0, max: duration.toFixed(4), step: "0.0005", value: 0 }, bar);
    ui.time = el("span", { id: "time" }, bar);
    ui.speed = el("select", { id: "speed", title: "playback speed" }, bar);
    for (const v of [0.25, 0.5, 1, 1.5, 2]) { const o = el("option", { value: v }, ui.speed, v + "x"); if (v === 1) o.selected = true; }
    const lp = el("label", {}, bar); ui.loop = el("input", { id: "loop", type: "checkbox" }, lp); ui.loop.checked = true;
    lp.appendChild(document.createTextNode(" loop"));
    ui.layout = el("button", { id: "layout", type: "button" }, bar);
    ui.follow = el("button", { id: "follow", type: "button" }, bar);
    el("div", { class: "chips", id: "chips" }, document.body);
    const lower = el("div", { id: "lower" }, document.body);
    el("div", { id: "strips" }, lower);
    const side = el("div", { id: "side" }, lower);
    el("svg:svg", { id: "warp", viewBox: `0 0 ${WP.W} ${WP.H}` }, side);
    el("div", { id: "metrics", style: "padding:0 12px 16px" }, document.body);

    ui.play.addEventListener("click", () => { togglePlay(); });
    ui.scrub.addEventListener("input", () => { ui.scrubbing = true; S.playing = false; setTime(parseFloat(ui.scrub.value), true); });
    ui.scrub.addEventListener("change", () => { ui.scrubbing = false; setTime(parseFloat(ui.scrub.value), true); });
    ui.speed.addEventListener("change", () => { S.speed = parseFloat(ui.speed.value); });
    ui.loop.addEventListener("change", () => { S.loop = ui.loop.checked; });
    ui.layout.addEventListener("click", () => {
      S.layout = { side: "overlay", overlay: "world", world: "side" }[S.layout]; layout();
    });
    ui.follow.addEventListener("click", () => {
      if (S.follow) cam.target = followTarget(); S.follow = !S.follow; S.dirty = true;
    });
    window.addEventListener("keydown", ev => {
      if (ev.target && ev.target.tagName === "SELECT") return;
      if (ev.key === "ArrowRight" || ev.key === "ArrowLeft") {
        ev.preventDefault(); S.playing = false;
        const k = Math.round(S.time / baseDt) + (ev.key === "ArrowRight" ? 1 : -1);
        setTime(k * baseDt, true);
      } else if (ev.key === " " && ev.target.tagName !== "BUTTON") { ev.preventDefault(); togglePlay(); }
      else if (ev.key === "Home") setTime(0, true); else if (ev.key === "End") setTime(duration, true);
    });
    window.addEventListener("hashchange", () => { readHash(); layout(); refreshStrips(); refreshMetrics(); buildWarp(); });
    window.addEventListener("resize", () => { S.dirty = true; });
    let drag = null;
    canvas.addEventListener("contextmenu", ev => ev.preventDefault());
    canvas.addEventListener("mousedown", ev => { drag = { x: ev.clientX, y: ev.clientY, pan: ev.shiftKey || ev.button === 2 }; canvas.classList.add("dragging"); });
    window.addEventListener("mouseup", () => { drag = null; canvas.classList.remove("dragging"); });
    window.addEventListener("mousemove", ev => {
      if (!drag) return;
      const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y; drag.x = ev.clientX; drag.y = ev.clientY;
      if (drag.pan) {
        const B = basis(), k = cam.dist / canvas.clientHeight * 0.85;
        for (let i = 0; i < 3; i++) cam.pan[i] += (-dx * B.rt[i] + dy * B.up[i]) * k;
      } else {
        cam.yaw -= dx * 0.008; cam.pitch = Math.min(1.45, Math.max(-0.05, cam.pitch + dy * 0.006));
      }
      S.dirty = true;
    });
    canvas.addEventListener("wheel", ev => { ev.preventDefault(); cam.dist = Math.min(60, Math.max(0.8, cam.dist * Math.exp(ev.deltaY * 0.0012))); S.dirty = true; }, { passive: false });
  }
  function togglePlay() {
    if (!S.playing && S.time >= duration - 1e-9) S.time = 0;
    S.playing = !S.playing; S.dirty = true; writeHash();
  }
  let last = null;
  function tick(now) {
    if (last !== null && S.playing) {
      let t = S.time + (now - last) / 1000 * S.speed;
      if (t > duration) { if (S.loop) t = duration > 0 ? t % duration : 0; else { t = duration; S.playing = false; writeHash(); } }
      S.time = t; S.dirty = true;
      if (now - S.lastHash > 500) writeHash();
    }
    last = now;
    if (S.dirty) { S.dirty = false; draw(); refreshUi(); }
    requestAnimationFrame(tick);
  }

  async function start() {
    for (const c of CLIPS) {
      c.pos = await decode(c.positions);
      c.feet = { left: [], right: [] };
      c.point_names.forEach((n, p) => { if (/foot|ankle|toe/i.test(n) && c.feet[c.sides[p]]) c.feet[c.sides[p]].push(p); });
      c.head = c.point_names.findIndex(n => /head/i.test(n) && !/end$/i.test(n));
      const he = c.point_names.findIndex(n => /head/i.test(n) && /end$/i.test(n));
      c.headR = 0.1;
      if (c.head >= 0 && he >= 0) {
        const F = c.n_frames, a = c.head * 3 * F, b = he * 3 * F, P = c.pos;
        c.headR = Math.max(0.06, 0.5 * Math.hypot(P[a] - P[b], P[a + F] - P[b + F], P[a + 2 * F] - P[b + 2 * F]));
      }
      duration = Math.max(duration, c.t0_s + (c.n_frames - 1) * c.frame_time_s);
    }
    baseDt = CLIPS.length ? CLIPS[0].frame_time_s : baseDt;
    if (SCENE.kind === "compare") {
      S.visible = new Set([0, 1]); if (S.current !== null && S.current !== undefined) S.visible.add(S.current);
    } else S.visible = new Set(CLIPS.map((c, i) => i));
    buildUi(); buildStrips(); buildChips(); buildMetrics();
    readHash();
    layout();
    const tr = S.travel; cam.yaw = Math.atan2(tr[0], tr[1]) + 0.75; // three-quarter front view: lanes apart on screen
    cam.dist = 2.6 + 0.7 * S.visible.size;
    refreshStrips(); refreshMetrics(); buildWarp();
    S.ready = true;
    requestAnimationFrame(tick);
  }

  // Read-only hook for tests and the console: the state, and a decoded position (metres, Y up, as embedded).
  window.player = {
    point(ci, p, f) { const c = CLIPS[ci], F = c.n_frames, i = p * 3 * F + f; return [c.pos[i], c.pos[i + F], c.pos[i + 2 * F]]; },
    state() {
      return {
        ready: S.ready, time_s: S.time, playing: S.playing, speed: S.speed, loop: S.loop, layout: S.layout,
        follow: S.follow, duration_s: duration, visible: [...S.visible].sort((a, b) => a - b), focus: S.focus,
        current: S.current,
        n_landmark_markers: CLIPS.map((c, i) => document.querySelectorAll(`.strip[data-clip="${i}"] .mark`).length),
      };
    },
  };
  start().catch(err => {
    const m = document.getElementById("msg") || el("div", { id: "msg" }, document.body);
    m.textContent = "cannot show the motion: " + err;
    throw err;
  });
})();
