// report.html: draws the page's sections from the JSON in #data. Sections: "table", "replay"
// (the robot replayed on a canvas, orthographic, mouse orbit), "figure" (uPlot charts). A new
// section kind gets a renderer in RENDER; a sweep's page adds "heat_maps" and "links".
(function () {
  "use strict";
  const page = JSON.parse(document.getElementById("data").textContent);
  const root = document.getElementById("sections");

  function el(tag, attrs, text) {
    const e = document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }
  function rgb(c, a) {
    return a === undefined ? `rgb(${c[0]},${c[1]},${c[2]})` : `rgba(${c[0]},${c[1]},${c[2]},${a})`;
  }

  function renderTable(s) {
    root.appendChild(el("h2", {}, s.title));
    const t = el("table", { class: "summary" });
    const head = el("tr");
    s.table.header.forEach((h) => head.appendChild(el("th", {}, h)));
    t.appendChild(head);
    s.table.rows.forEach((r) => {
      const tr = el("tr");
      r.forEach((c) => tr.appendChild(el("td", {}, c)));
      t.appendChild(tr);
    });
    root.appendChild(t);
  }

  // ---- figure: one uPlot chart per panel --------------------------------------------------
  function renderFigure(fig) {
    root.appendChild(el("h2", {}, "Plots"));
    root.appendChild(el("p", { class: "note" },
      "Drag to zoom (double-click resets), hover for values, click a legend entry to hide it."));
    const grid = el("div", { class: "charts" });
    root.appendChild(grid);
    fig.panels.forEach((p) => {
      const box = el("div", { class: "chart" });
      grid.appendChild(box);
      chart(p, box);
    });
  }

  function chart(p, box) {
    const data = uPlot.join(p.series.map((s) => [s.x, s.y]));
    p.lines.forEach((l) => data.push(data[0].map(() => l.value)));
    const series = [{ label: p.x_label }];
    p.series.forEach((s) => series.push({
      label: s.label,
      stroke: rgb(s.colour),
      width: s.colour.every((v) => v === 0) ? 1 : 2,
      spanGaps: true,
      paths: s.stairs ? uPlot.paths.stepped({ align: 1 }) : undefined,
    }));
    p.lines.forEach((l) => series.push({ label: l.label, stroke: rgb(l.colour), width: 1, dash: [6, 4] }));
    const opts = {
      title: p.title,
      width: 640,
      height: 300,
      series,
      scales: { x: { time: false }, y: p.log_y ? { distr: 3, log: 10 } : {} },
      axes: [{ label: p.x_label }, { label: p.y_label, size: 70 }],
      cursor: { drag: { x: true, y: true, uni: 20 } },
    };
    new uPlot(opts, data, box);
    if (p.note) box.appendChild(el("div", { class: "note" }, p.note));
  }

  // ---- replay ------------------------------------------------------------------------------
  function rotate(q, v) {
    // v' = q v q*, q = [w, x, y, z]
    const [w, x, y, z] = q;
    const tx = 2 * (y * v[2] - z * v[1]);
    const ty = 2 * (z * v[0] - x * v[2]);
    const tz = 2 * (x * v[1] - y * v[0]);
    return [v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)];
  }
  function apply(pose, v) {
    const r = rotate(pose.slice(3), v);
    return [r[0] + pose[0], r[1] + pose[1], r[2] + pose[2]];
  }
  function compose(a, b) {
    const p = apply(a, b.slice(0, 3));
    const [w1, x1, y1, z1] = a.slice(3);
    const [w2, x2, y2, z2] = b.slice(3);
    return [p[0], p[1], p[2],
      w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
      w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
      w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2];
  }
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const n = Math.hypot(a[0], a[1], a[2]); return [a[0] / n, a[1] / n, a[2] / n]; };

  // Faces of a part in world coordinates: {pts: [[x,y,z]...]} polygons or {centre, r} circles.
  function faces(part, pose) {
    const w = compose(pose, part.origin);
    const P = (x, y, z) => apply(w, [x, y, z]);
    const out = [];
    if (part.kind === "box") {
      const [a, b, c] = part.size.map((s) => s / 2);
      const v = [P(-a, -b, -c), P(a, -b, -c), P(a, b, -c), P(-a, b, -c), P(-a, -b, c), P(a, -b, c), P(a, b, c), P(-a, b, c)];
      [[0, 1, 2, 3], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
        .forEach((f) => out.push({ pts: f.map((i) => v[i]) }));
    } else if (part.kind === "cylinder" || part.kind === "capsule") {
      const [r, len] = part.size;
      const n = 18;
      const ring = (z) => Array.from({ length: n }, (_, i) => P(r * Math.cos(2 * Math.PI * i / n), r * Math.sin(2 * Math.PI * i / n), z));
      const lo = ring(-len / 2), hi = ring(len / 2);
      out.push({ pts: lo }, { pts: hi });
      for (let i = 0; i < n; i++) out.push({ pts: [lo[i], lo[(i + 1) % n], hi[(i + 1) % n], hi[i]] });
      if (part.kind === "capsule") out.push({ centre: P(0, 0, -len / 2), r }, { centre: P(0, 0, len / 2), r });
    } else if (part.kind === "sphere") {
      out.push({ centre: P(0, 0, 0), r: part.size[0] });
    }
    return out;
  }

  function renderReplay(rp) {
    root.appendChild(el("h2", {}, "Replay"));
    const wrap = el("div", { class: "replay" });
    const left = el("div");
    const canvas = el("canvas", { id: "replay", width: 820, height: 520 });
    const controls = el("div", { class: "controls" });
    const play = el("button", { id: "play", type: "button" }, "Play");
    const scrub = el("input", { id: "scrub", type: "range", min: 0, max: Math.max(rp.t.length - 1, 0), value: 0, step: 1 });
    const speed = el("select", { id: "speed" });
    [0.25, 0.5, 1, 2, 4].forEach((s) => {
      const o = el("option", { value: s }, `x${s}`);
      if (s === 1) o.selected = true;
      speed.appendChild(o);
    });
    const time = el("span", { id: "time" });
    const frameOut = el("output", { id: "frame", "data-frame": "0" }, "0");
    const reset = el("button", { type: "button" }, "Reset view");
    [play, scrub, speed, time, el("span", {}, "frame"), frameOut, reset].forEach((c) => controls.appendChild(c));
    left.appendChild(controls);
    left.appendChild(canvas);
    left.appendChild(el("div", { class: "note" }, "Drag to orbit, wheel to zoom. Dashed black: reference path; grey: base trail; thin colour: tracked frame trail."));
    const legend = el("div", { class: "legend" });
    rp.runs.forEach((r) => {
      const d = el("div");
      const sw = el("span", { class: "swatch" });
      sw.style.background = rgb(r.colour);
      d.appendChild(sw);
      d.appendChild(document.createTextNode(r.label));
      legend.appendChild(d);
    });
    wrap.appendChild(left);
    wrap.appendChild(legend);
    root.appendChild(wrap);
    const ctx = canvas.getContext("2d");

    // Bounds of everything drawn, and the axis of least motion (the default view direction).
    const pts = [];
    rp.runs.forEach((r) => r.poses.forEach((f) => f.forEach((p) => pts.push(p.slice(0, 3)))));
    rp.reference_path.forEach((p) => pts.push(p));
    let reach = 0;
    rp.links.forEach((l) => l.parts.forEach((p) => { reach = Math.max(reach, 0.5 * Math.max(...p.size)); }));
    const lo = [0, 1, 2].map((a) => Math.min(...pts.map((p) => p[a])));
    const hi = [0, 1, 2].map((a) => Math.max(...pts.map((p) => p[a])));
    const centre = [0, 1, 2].map((a) => (lo[a] + hi[a]) / 2 || 0);
    const spread = [0, 1, 2].map((a) => (hi[a] - lo[a]) || 0);
    const least = rp.planar ? 2 : spread.indexOf(Math.min(...spread));
    const home = [[0, 0], [-Math.PI / 2, 0], [0, Math.PI / 2]][least]; // yaw, pitch of the view direction
    const view = { yaw: home[0], pitch: home[1], zoom: 1 };
    if (least === 0) { view.yaw = 0; view.pitch = 0; }

    function basis() {
      const d = [Math.cos(view.pitch) * Math.cos(view.yaw), Math.cos(view.pitch) * Math.sin(view.yaw), Math.sin(view.pitch)];
      const zc = cross([0, 0, 1], d);
      const right = Math.hypot(zc[0], zc[1], zc[2]) > 1e-6 ? norm(zc) : [1, 0, 0];
      return { d, right, up: cross(d, right) };
    }
    // Scale: what the home view shows fills 90 % of the canvas.
    const fit = (function () {
      const b = basis();
      const span = (axis) => {
        const v = pts.map((p) => dot(p, axis));
        return Math.max(...v) - Math.min(...v) + 2 * reach;
      };
      return 0.9 * Math.min(canvas.width / Math.max(span(b.right), 1e-3), canvas.height / Math.max(span(b.up), 1e-3));
    })();
    const extent = Math.min(canvas.width, canvas.height) / fit;
    function projector() {
      const b = basis();
      const s = view.zoom * fit;
      return (p) => {
        const q = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
        return [canvas.width / 2 + s * dot(q, b.right), canvas.height / 2 - s * dot(q, b.up), dot(q, b.d), s];
      };
    }
    const root_moves = rp.runs.some((r) => r.poses.length > 1 &&
      Math.hypot(...[0, 1, 2].map((a) => r.poses[r.poses.length - 1][rp.root][a] - r.poses[0][rp.root][a])) > 1e-6);

    function polyline(proj, points, style, width, dash) {
      if (points.length < 2) return;
      ctx.beginPath();
      points.forEach((p, i) => { const s = proj(p); if (i) ctx.lineTo(s[0], s[1]); else ctx.moveTo(s[0], s[1]); });
      ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash || []);
      ctx.stroke(); ctx.setLineDash([]);
    }

    let frame = 0;
    function draw() {
      const proj = projector();
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      // World axes at the origin, 0.1 of the scene.
      const o = proj([0, 0, 0]);
      [[1, 0, 0], [0, 1, 0], [0, 0, 1]].forEach((a, i) => {
        const e = proj(a.map((v) => v * extent * 0.1));
        ctx.beginPath(); ctx.moveTo(o[0], o[1]); ctx.lineTo(e[0], e[1]);
        ctx.strokeStyle = ["#d33", "#3a3", "#33d"][i]; ctx.lineWidth = 1.5; ctx.stroke();
      });
      polyline(proj, rp.reference_path, "#000", 1.2, [6, 4]);
      const all = [];
      rp.runs.forEach((r) => {
        const f = Math.min(frame, r.poses.length - 1);
        if (f < 0) return;
        if (root_moves) polyline(proj, r.poses.slice(0, f + 1).map((p) => p[rp.root]), "rgba(120,120,120,0.9)", 1.5);
        polyline(proj, r.poses.slice(0, f + 1).map((p) => p[rp.tracked]), rgb(r.colour, 0.8), 1);
        r.poses[f].forEach((pose, li) => rp.links[li].parts.forEach((part) => faces(part, pose).forEach((fc) => {
          fc.colour = r.colour;
          if (fc.pts) { fc.s = fc.pts.map(proj); fc.depth = fc.s.reduce((m, s) => m + s[2], 0) / fc.s.length; }
          else { fc.s = proj(fc.centre); fc.depth = fc.s[2]; }
          all.push(fc);
        })));
      });
      all.sort((a, b) => a.depth - b.depth);
      all.forEach((fc) => {
        ctx.beginPath();
        if (fc.pts) { fc.s.forEach((s, i) => (i ? ctx.lineTo(s[0], s[1]) : ctx.moveTo(s[0], s[1]))); ctx.closePath(); }
        else ctx.arc(fc.s[0], fc.s[1], fc.r * fc.s[3], 0, 2 * Math.PI);
        ctx.fillStyle = rgb(fc.colour, 0.35); ctx.fill();
        ctx.strokeStyle = rgb(fc.colour.map((v) => Math.round(v * 0.6)), 0.5); ctx.lineWidth = 0.7; ctx.stroke();
      });
      time.textContent = `t = ${(rp.t[frame] || 0).toFixed(3)} s`;
      frameOut.textContent = String(frame);
      frameOut.dataset.frame = String(frame);
      scrub.value = String(frame);
    }

    let playing = false, clock = 0, last = null;
    function setFrame(f) { frame = Math.max(0, Math.min(rp.t.length - 1, f)); clock = rp.t[frame] || 0; draw(); }
    function tick(now) {
      if (!playing) { last = null; return; }
      if (last !== null) clock += (now - last) / 1000 * Number(speed.value);
      last = now;
      let f = frame;
      while (f + 1 < rp.t.length && rp.t[f + 1] <= clock) f++;
      frame = f; draw();
      if (frame + 1 >= rp.t.length) { playing = false; play.textContent = "Play"; return; }
      requestAnimationFrame(tick);
    }
    function toggle() {
      if (!playing && frame + 1 >= rp.t.length) setFrame(0);
      playing = !playing;
      play.textContent = playing ? "Pause" : "Play";
      if (playing) requestAnimationFrame(tick);
    }
    play.addEventListener("click", toggle);
    scrub.addEventListener("input", () => setFrame(Number(scrub.value)));
    reset.addEventListener("click", () => { view.yaw = home[0]; view.pitch = home[1]; view.zoom = 1; if (least === 0) view.yaw = view.pitch = 0; draw(); });
    let drag = null;
    canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
    window.addEventListener("mouseup", () => { drag = null; });
    window.addEventListener("mousemove", (e) => {
      if (!drag) return;
      view.yaw -= (e.clientX - drag[0]) * 0.01;
      view.pitch = Math.max(-Math.PI / 2, Math.min(Math.PI / 2, view.pitch + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      draw();
    });
    canvas.addEventListener("wheel", (e) => { e.preventDefault(); view.zoom *= e.deltaY < 0 ? 1.1 : 1 / 1.1; draw(); }, { passive: false });
    setFrame(0);
    if (location.hash === "#play") toggle();
  }

  // ---- sweep: heat maps (cells link to their runs) and linked tables -----------------------
  function renderHeatMaps(h) {
    root.appendChild(el("h2", {}, "Heat maps"));
    const wrap = el("div", { class: "heatmaps" });
    root.appendChild(wrap);
    h.maps.forEach((m) => {
      const box = el("div", { class: "heatmap" });
      box.appendChild(el("h3", {}, m.title));
      const t = el("table", { class: "heat" });
      // Rows from the largest y down, so y grows upwards as in the picture.
      for (let j = m.y.length - 1; j >= 0; j--) {
        const tr = el("tr");
        tr.appendChild(el("th", {}, m.y[j]));
        m.x.forEach((_, i) => {
          const td = el("td");
          td.style.background = rgb(m.colours[j][i]);
          const v = m.z[j][i];
          const text = v === null ? "no value" : v.toExponential(2);
          td.title = `${m.x_label}=${m.x[i]}, ${m.y_label}=${m.y[j]}: ${text}`;
          const href = m.links[j][i];
          td.appendChild(href ? el("a", { href }, text) : el("span", {}, text));
          tr.appendChild(td);
        });
        t.appendChild(tr);
      }
      const foot = el("tr");
      foot.appendChild(el("th", {}, ""));
      m.x.forEach((x) => foot.appendChild(el("th", {}, x)));
      t.appendChild(foot);
      box.appendChild(t);
      box.appendChild(el("div", { class: "note" }, `x: ${m.x_label}; y: ${m.y_label}. ${m.scale}. A cell opens its run.`));
      wrap.appendChild(box);
    });
  }

  function renderLinks(s) {
    root.appendChild(el("h2", {}, s.title));
    const t = el("table", { class: "summary" });
    const head = el("tr");
    s.table.header.forEach((h) => head.appendChild(el("th", {}, h)));
    t.appendChild(head);
    s.table.rows.forEach((r, i) => {
      const tr = el("tr");
      r.forEach((c, k) => {
        const td = el("td");
        td.appendChild(k === 0 && s.links[i] ? el("a", { href: s.links[i] }, c) : document.createTextNode(c));
        tr.appendChild(td);
      });
      t.appendChild(tr);
    });
    root.appendChild(t);
  }

  const RENDER = {
    table: renderTable, replay: renderReplay, figure: renderFigure,
    heat_maps: renderHeatMaps, links: renderLinks,
  };
  page.sections.forEach((s) => {
    const f = RENDER[s.kind];
    if (f) f(s); else console.error(`report: unknown section kind ${s.kind}`);
  });
  document.documentElement.dataset.ready = "1";
})();
