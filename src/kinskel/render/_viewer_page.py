"""The HTML, CSS and JavaScript of the viewer page (a small WebGL 1 renderer, no library, no network).

``PAGE`` has two placeholders: ``__TITLE__`` and ``__DATA__`` (a JSON document, see
:func:`kinskel.render.viewer.viewer_data`).
"""

PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<style>
  html, body { margin: 0; height: 100%; font: 14px system-ui, sans-serif; background: #f4f4f4; }
  body { display: flex; flex-direction: column; }
  #bar { display: flex; flex-wrap: wrap; gap: 14px; align-items: center; padding: 8px 12px;
         background: #fff; border-bottom: 1px solid #ccc; }
  #bar label { white-space: nowrap; }
  #frame { width: 260px; vertical-align: middle; }
  #frame-label { font-variant-numeric: tabular-nums; min-width: 8em; display: inline-block; }
  #view { display: block; width: 100%; flex: 1 1 auto; min-height: 0; cursor: grab; touch-action: none; }
  #legend { position: absolute; right: 12px; bottom: 12px; background: rgba(255,255,255,.85);
            padding: 6px 10px; border-radius: 4px; line-height: 1.6; }
  .dot { display: inline-block; width: 10px; height: 10px; border-radius: 50%; margin-right: 5px;
         box-sizing: border-box; vertical-align: -1px; }
  .ring { background: #fff; border: 3px solid #e0201b; }
  #message { position: absolute; left: 20px; top: 70px; color: #a00; }
</style>
</head>
<body>
<div id="bar">
  <strong>__TITLE__</strong>
  <button id="play" type="button">&#9654; play</button>
  <input id="frame" type="range" min="0" max="0" value="0" step="1" aria-label="frame">
  <span id="frame-label">frame 0</span>
  <label>colour <select id="color"><option value="deviation">L_d (edge-length deviation)</option>
    <option value="segments">segments</option></select></label>
  <label><input id="show-mesh" type="checkbox" checked> mesh</label>
  <label><input id="show-skeleton" type="checkbox" checked> skeleton</label>
  <span style="color:#666">drag: rotate &middot; wheel: zoom &middot; double-click: reset</span>
</div>
<canvas id="view"></canvas>
<div id="legend"><span class="dot" style="background:#1f4fe0"></span>topological node<br>
  <span class="dot" style="background:#e0201b"></span>fitted joint centre<br>
  <span class="dot ring"></span>motion node at its contour barycenter</div>
<div id="message"></div>
<script id="kinskel-data" type="application/json">__DATA__</script>
<script>
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("kinskel-data").textContent);
  function bytes(b64) {
    const s = atob(b64), out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out;
  }
  const n = D.n_vertices, T = D.frames.length;
  const faces = new Uint32Array(bytes(D.faces).buffer);
  const q = new Uint16Array(bytes(D.positions).buffer);          // (T, n, 3) quantized
  const colors = { deviation: bytes(D.colors.deviation), segments: bytes(D.colors.segments) };
  const nodePos = new Float32Array(bytes(D.skeleton.positions).buffer);  // (T, N, 3), as drawn
  const baryPos = new Float32Array(bytes(D.skeleton.barycenters).buffer);  // (T, N, 3), contours
  const N = D.skeleton.kinds.length;
  const edges = D.skeleton.edges;
  // Dots: topological nodes and fitted joint centres; rings: every motion node's contour barycenter,
  // tied to its fitted centre by a red line where there is one.
  const motion = [], dots = [], ties = [];
  for (let i = 0; i < N; i++) {
    const isMotion = D.skeleton.kinds[i] === "motion";
    if (isMotion) motion.push(i);
    if (!isMotion || D.skeleton.fitted[i]) dots.push(i);
    if (isMotion && D.skeleton.fitted[i]) ties.push(i);
  }
  const lo = D.lo, step = D.step;

  const canvas = document.getElementById("view");
  const gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true });
  if (!gl) { document.getElementById("message").textContent = "WebGL is not available in this browser."; return; }
  const bigIndex = n > 65535;
  if (bigIndex && !gl.getExtension("OES_element_index_uint")) {
    document.getElementById("message").textContent = "This mesh needs 32-bit indices, which this WebGL lacks.";
    return;
  }

  function shader(type, src) {
    const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  function program(vs, fs) {
    const p = gl.createProgram();
    gl.attachShader(p, shader(gl.VERTEX_SHADER, vs)); gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    return p;
  }
  const meshProg = program(
    "attribute vec3 pos; attribute vec3 nrm; attribute vec3 col; uniform mat4 mvp; uniform mat3 rot;" +
    "varying vec3 vn; varying vec3 vc;" +
    "void main() { gl_Position = mvp * vec4(pos, 1.0); vn = rot * nrm; vc = col; }",
    "precision mediump float; varying vec3 vn; varying vec3 vc;" +
    "void main() { vec3 L = normalize(vec3(-0.35, 0.55, 1.0));" +
    "  float d = abs(dot(normalize(vn), L)); gl_FragColor = vec4(vc * (0.38 + 0.62 * d), 1.0); }");
  const lineProg = program(
    "attribute vec3 pos; attribute vec3 col; uniform mat4 mvp; uniform float size; uniform vec2 offset;" +
    "varying vec3 vc;" +
    "void main() { gl_Position = mvp * vec4(pos, 1.0); gl_Position.xy += offset * gl_Position.w;" +
    "  gl_PointSize = size; vc = col; }",
    "precision mediump float; varying vec3 vc; uniform float round;" +
    "void main() { if (round > 0.5) { vec2 c = gl_PointCoord - 0.5; float r = length(c);" +
    "  if (r > 0.5) discard;" +
    "  if (round > 1.5) { if (r < 0.26) { gl_FragColor = vec4(1.0); return; } }" +  // a ring
    "  else if (r > 0.36) { gl_FragColor = vec4(1.0); return; } }" +               // a dot, white rim
    "  gl_FragColor = vec4(vc, 1.0); }");

  const index = bigIndex ? faces : new Uint16Array(faces);
  const buf = { pos: gl.createBuffer(), nrm: gl.createBuffer(), idx: gl.createBuffer(),
                deviation: gl.createBuffer(), segments: gl.createBuffer(),
                nodes: gl.createBuffer(), nodeCol: gl.createBuffer(), lines: gl.createBuffer(),
                lineCol: gl.createBuffer(), rings: gl.createBuffer(), ringCol: gl.createBuffer(),
                ties: gl.createBuffer(), tieCol: gl.createBuffer() };
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buf.idx); gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, index, gl.STATIC_DRAW);
  for (const key of ["deviation", "segments"]) {
    const c = new Float32Array(n * 3);
    for (let i = 0; i < n * 3; i++) c[i] = colors[key][i] / 255;
    gl.bindBuffer(gl.ARRAY_BUFFER, buf[key]); gl.bufferData(gl.ARRAY_BUFFER, c, gl.STATIC_DRAW);
  }
  const RED = [0.88, 0.125, 0.106], BLUE = [0.12, 0.31, 0.88];
  function solid(count, rgb) { const c = new Float32Array(count * 3); for (let i = 0; i < count; i++) c.set(rgb, 3 * i); return c; }
  const nodeColors = new Float32Array(dots.length * 3);
  dots.forEach((i, k) => nodeColors.set(D.skeleton.kinds[i] === "motion" ? RED : BLUE, 3 * k));
  gl.bindBuffer(gl.ARRAY_BUFFER, buf.nodeCol); gl.bufferData(gl.ARRAY_BUFFER, nodeColors, gl.STATIC_DRAW);
  gl.bindBuffer(gl.ARRAY_BUFFER, buf.lineCol); gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(edges.length * 6), gl.STATIC_DRAW);
  gl.bindBuffer(gl.ARRAY_BUFFER, buf.ringCol); gl.bufferData(gl.ARRAY_BUFFER, solid(motion.length, RED), gl.STATIC_DRAW);
  gl.bindBuffer(gl.ARRAY_BUFFER, buf.tieCol); gl.bufferData(gl.ARRAY_BUFFER, solid(2 * ties.length, RED), gl.STATIC_DRAW);
  function gather(source, ids) {
    const out = new Float32Array(ids.length * 3);
    ids.forEach((i, k) => out.set(source.subarray(3 * i, 3 * i + 3), 3 * k));
    return out;
  }

  const P = new Float32Array(n * 3), Nrm = new Float32Array(n * 3);
  function loadFrame(k) {
    const base = k * n * 3;
    for (let i = 0; i < n * 3; i++) P[i] = lo[i % 3] + step[i % 3] * q[base + i];
    Nrm.fill(0);
    for (let f = 0; f < faces.length; f += 3) {
      const a = 3 * faces[f], b = 3 * faces[f + 1], c = 3 * faces[f + 2];
      const ux = P[b] - P[a], uy = P[b + 1] - P[a + 1], uz = P[b + 2] - P[a + 2];
      const vx = P[c] - P[a], vy = P[c + 1] - P[a + 1], vz = P[c + 2] - P[a + 2];
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      for (const v of [a, b, c]) { Nrm[v] += nx; Nrm[v + 1] += ny; Nrm[v + 2] += nz; }
    }
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.pos); gl.bufferData(gl.ARRAY_BUFFER, P, gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.nrm); gl.bufferData(gl.ARRAY_BUFFER, Nrm, gl.DYNAMIC_DRAW);
    const nodes = nodePos.subarray(k * N * 3, (k + 1) * N * 3);
    const bary = baryPos.subarray(k * N * 3, (k + 1) * N * 3);
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.nodes); gl.bufferData(gl.ARRAY_BUFFER, gather(nodes, dots), gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.rings); gl.bufferData(gl.ARRAY_BUFFER, gather(bary, motion), gl.DYNAMIC_DRAW);
    const tie = new Float32Array(ties.length * 6);
    ties.forEach((i, e) => { tie.set(bary.subarray(3 * i, 3 * i + 3), 6 * e); tie.set(nodes.subarray(3 * i, 3 * i + 3), 6 * e + 3); });
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.ties); gl.bufferData(gl.ARRAY_BUFFER, tie, gl.DYNAMIC_DRAW);
    const seg = new Float32Array(edges.length * 6);
    edges.forEach(([i, j], e) => { seg.set(nodes.subarray(3 * i, 3 * i + 3), 6 * e); seg.set(nodes.subarray(3 * j, 3 * j + 3), 6 * e + 3); });
    gl.bindBuffer(gl.ARRAY_BUFFER, buf.lines); gl.bufferData(gl.ARRAY_BUFFER, seg, gl.DYNAMIC_DRAW);
  }

  // --- camera: a rotation (rows right, up, toward), a zoom, orthographic ---
  const R0 = D.view.slice();
  const ZOOM0 = 1.3;
  let R = R0.slice(), zoom = ZOOM0;
  const centre = D.centre, radius = D.radius;
  function mul3(a, b) {
    const o = new Array(9);
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++)
      o[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
    return o;
  }
  function axisRot(axis, angle) {  // about a screen axis: 0 = x (right), 1 = y (up)
    const c = Math.cos(angle), s = Math.sin(angle);
    return axis === 0 ? [1, 0, 0, 0, c, -s, 0, s, c] : [c, 0, s, 0, 1, 0, -s, 0, c];
  }
  function matrices() {
    const w = canvas.width, h = canvas.height, s = zoom / radius;
    const sx = s * Math.min(1, h / w), sy = s * Math.min(1, w / h), sz = -0.5 / radius;
    const t = [0, 1, 2].map(i => -(R[3 * i] * centre[0] + R[3 * i + 1] * centre[1] + R[3 * i + 2] * centre[2]));
    const sc = [sx, sy, sz];
    const m = new Float32Array(16);  // column-major
    for (let i = 0; i < 3; i++) { for (let j = 0; j < 3; j++) m[4 * j + i] = sc[i] * R[3 * i + j]; m[12 + i] = sc[i] * t[i]; }
    m[15] = 1;
    const rot = new Float32Array([R[0], R[3], R[6], R[1], R[4], R[7], R[2], R[5], R[8]]);
    return { m, rot };
  }

  const state = { frame: 0, playing: false, color: "deviation", mesh: true, skeleton: true, draws: 0 };
  function attrib(prog, name, buffer) {
    const loc = gl.getAttribLocation(prog, name);
    gl.bindBuffer(gl.ARRAY_BUFFER, buffer); gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    return loc;
  }
  function draw() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(0.957, 0.957, 0.957, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    const { m, rot } = matrices();
    const used = [];
    if (state.mesh) {
      gl.enable(gl.DEPTH_TEST); gl.useProgram(meshProg);
      gl.uniformMatrix4fv(gl.getUniformLocation(meshProg, "mvp"), false, m);
      gl.uniformMatrix3fv(gl.getUniformLocation(meshProg, "rot"), false, rot);
      used.push(attrib(meshProg, "pos", buf.pos), attrib(meshProg, "nrm", buf.nrm), attrib(meshProg, "col", buf[state.color]));
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buf.idx);
      gl.drawElements(gl.TRIANGLES, faces.length, bigIndex ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT, 0);
      used.forEach(l => gl.disableVertexAttribArray(l)); used.length = 0;
    }
    if (state.skeleton && N > 0) {
      gl.disable(gl.DEPTH_TEST); gl.useProgram(lineProg);  // the skeleton is inside: draw it on top
      gl.uniformMatrix4fv(gl.getUniformLocation(lineProg, "mvp"), false, m);
      gl.uniform1f(gl.getUniformLocation(lineProg, "size"), 11.0 * dpr);
      gl.uniform1f(gl.getUniformLocation(lineProg, "round"), 0.0);
      used.push(attrib(lineProg, "pos", buf.lines), attrib(lineProg, "col", buf.lineCol));
      // WebGL draws 1-pixel lines only: thicken them by drawing them shifted by up to a pixel.
      const offLoc = gl.getUniformLocation(lineProg, "offset");
      for (const [ox, oy] of [[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1], [1, -1], [-1, 1]]) {
        gl.uniform2f(offLoc, ox * dpr * 2 / w, oy * dpr * 2 / h);
        gl.drawArrays(gl.LINES, 0, edges.length * 2);
      }
      gl.uniform2f(offLoc, 0, 0);
      used.forEach(l => gl.disableVertexAttribArray(l)); used.length = 0;
      if (ties.length) {
        used.push(attrib(lineProg, "pos", buf.ties), attrib(lineProg, "col", buf.tieCol));
        gl.drawArrays(gl.LINES, 0, ties.length * 2);
        used.forEach(l => gl.disableVertexAttribArray(l)); used.length = 0;
      }
      const roundLoc = gl.getUniformLocation(lineProg, "round");
      if (motion.length) {
        gl.uniform1f(roundLoc, 2.0);
        gl.uniform1f(gl.getUniformLocation(lineProg, "size"), 10.0 * dpr);
        used.push(attrib(lineProg, "pos", buf.rings), attrib(lineProg, "col", buf.ringCol));
        gl.drawArrays(gl.POINTS, 0, motion.length);
        used.forEach(l => gl.disableVertexAttribArray(l)); used.length = 0;
      }
      gl.uniform1f(roundLoc, 1.0);
      gl.uniform1f(gl.getUniformLocation(lineProg, "size"), 11.0 * dpr);
      used.push(attrib(lineProg, "pos", buf.nodes), attrib(lineProg, "col", buf.nodeCol));
      gl.drawArrays(gl.POINTS, 0, dots.length);
      used.forEach(l => gl.disableVertexAttribArray(l));
    }
    state.draws++;
  }
  let pending = false;
  function redraw() { if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; draw(); }); } }

  const slider = document.getElementById("frame"), label = document.getElementById("frame-label");
  slider.max = String(T - 1);
  function setFrame(k) {
    k = ((Math.round(k) % T) + T) % T;
    state.frame = k; slider.value = String(k);
    label.textContent = "frame " + D.frames[k] + " / " + D.n_frames_total;
    loadFrame(k); draw();
  }
  slider.addEventListener("input", () => setFrame(Number(slider.value)));
  const play = document.getElementById("play");
  let last = 0;
  function tick(time) {
    if (!state.playing) return;
    if (time - last >= 1000 / D.fps) { last = time; setFrame(state.frame + 1); }
    requestAnimationFrame(tick);
  }
  play.addEventListener("click", () => {
    state.playing = !state.playing;
    play.innerHTML = state.playing ? "&#10074;&#10074; pause" : "&#9654; play";
    if (state.playing) requestAnimationFrame(tick);
  });
  document.getElementById("color").addEventListener("change", e => { state.color = e.target.value; redraw(); });
  document.getElementById("show-mesh").addEventListener("change", e => { state.mesh = e.target.checked; redraw(); });
  document.getElementById("show-skeleton").addEventListener("change", e => {
    state.skeleton = e.target.checked; document.getElementById("legend").style.display = state.skeleton ? "" : "none"; redraw(); });

  let drag = null;
  canvas.addEventListener("pointerdown", e => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); canvas.style.cursor = "grabbing"; });
  canvas.addEventListener("pointerup", e => { drag = null; canvas.style.cursor = "grab"; });
  canvas.addEventListener("pointermove", e => {
    if (!drag) return;
    const dx = e.clientX - drag[0], dy = e.clientY - drag[1]; drag = [e.clientX, e.clientY];
    R = mul3(axisRot(0, dy * 0.01), mul3(axisRot(1, dx * 0.01), R)); redraw();
  });
  canvas.addEventListener("wheel", e => { e.preventDefault(); zoom *= Math.exp(-e.deltaY * 0.001); redraw(); }, { passive: false });
  canvas.addEventListener("dblclick", () => { R = R0.slice(); zoom = ZOOM0; redraw(); });
  window.addEventListener("resize", redraw);

  window.kinskelViewer = { state, setFrame, draw, frames: T };
  setFrame(0);
  window.kinskelViewer.ready = true;
})();
</script>
</body>
</html>
"""
