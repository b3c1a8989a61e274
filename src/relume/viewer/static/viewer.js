// relume viewer: a kernel Nyström model relit on the GPU (WebGL2), exactly as `relume render`.
// Nothing is fetched from the internet; the model's factors come from ./model/ (manifest.json, *.bin).
import { VERTEX, ACCUMULATE, RESOLVE, DISPLAY, GROUP } from "./shaders.js";
import { pointLightsAcc, indexLightsAcc, hemisphereLightsAcc, diskDirection, patternAcc, toFloat32, parseSequence, srgbDecode } from "./lights.js";

const MODEL_URL = "model/";
// Lights per accumulation pass: the right-factor texture's width. A full 32x32-light plane is 16 passes.
const BATCH = 64;
// Milliseconds of GPU work queued per animation frame when an area light is evaluated progressively.
const FRAME_BUDGET_MS = 30;
// Lights in the first pass of a progressive evaluation, before the GPU's time per light is known.
const FIRST_PASS = 16;
// GPU bytes for the measured columns (C, one texture layer per sampled light). They are paged:
// a layer is uploaded when a lit light needs it, least recently used first out, so a model with
// more columns than fit keeps at most this much on the GPU (a pass then lights at most that many
// sampled lights). The page's ?column_layers=N caps the layers (to try paging on a small model).
const COLUMN_CACHE_BYTES = 256 << 20;
const $ = (id) => document.getElementById(id);

const state = {
  man: null, gl: null, lights: [], selected: 0, pattern: null, mode: 0, tonemap: 1, exposure: 0,
  zoom: 1, pan: [0, 0], keyframes: [], playing: null, queue: [], queuePos: 0, passCount: 0, msPerLight: 0,
  lighting: new Map(), generation: 0, error: null, ready: false, brush: false, brushRadius: 0.08,
};

// ---- loading -----------------------------------------------------------------------------------
async function fetchBinary(name, info, onProgress) {
  const res = await fetch(MODEL_URL + name);
  if (!res.ok) throw new Error(`could not load ${name}: HTTP ${res.status}`);
  const total = info.bytes;
  const buf = new Uint8Array(total);
  const reader = res.body.getReader();
  let got = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    if (got + value.length > total) throw new Error(`${name} is longer than its manifest says (${total} bytes)`);
    buf.set(value, got);
    got += value.length;
    onProgress(value.length);
  }
  if (got !== total) throw new Error(`${name} holds ${got} bytes, its manifest says ${total}`);
  return info.dtype === "float16" ? new Uint16Array(buf.buffer) : new Float32Array(buf.buffer);
}

async function loadModel() {
  const res = await fetch(MODEL_URL + "manifest.json");
  if (!res.ok) throw new Error(`could not load the model's manifest: HTTP ${res.status}`);
  const man = await res.json();
  if (man.format !== "relume-viewer" || man.version !== 1) throw new Error(`not a relume viewer model (format ${man.format} ${man.version})`);
  const names = Object.keys(man.files);
  const total = names.reduce((s, n) => s + man.files[n].bytes, 0);
  let got = 0;
  const bar = $("load-progress");
  const data = {};
  await Promise.all(names.map(async (n) => {
    data[n] = await fetchBinary(n, man.files[n], (b) => {
      got += b;
      bar.value = got / Math.max(total, 1);
      $("load-text").textContent = `loading model: ${(got / 1e6).toFixed(1)} / ${(total / 1e6).toFixed(1)} MB`;
    });
  }));
  return { man, data };
}

// ---- WebGL -------------------------------------------------------------------------------------
function compile(gl, fsSource) {
  const prog = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, VERTEX], [gl.FRAGMENT_SHADER, fsSource]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
    gl.attachShader(prog, s);
  }
  gl.bindAttribLocation(prog, 0, "aPos");
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("shader link: " + gl.getProgramInfoLog(prog));
  const uni = {};
  const n = gl.getProgramParameter(prog, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) { const u = gl.getActiveUniform(prog, i); uni[u.name] = gl.getUniformLocation(prog, u.name); }
  return { prog, uni };
}

function formats(gl, C, half) {
  if (half) return [[gl.R16F, gl.RED], [gl.RG16F, gl.RG], [gl.RGB16F, gl.RGB]][C - 1].concat([gl.HALF_FLOAT]);
  return [[gl.R32F, gl.RED], [gl.RG32F, gl.RG], [gl.RGB32F, gl.RGB]][C - 1].concat([gl.FLOAT]);
}

function texture(gl, target) {
  const t = gl.createTexture();
  gl.bindTexture(target, t);
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(target, p, gl.NEAREST);
  for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(target, p, gl.CLAMP_TO_EDGE);
  return t;
}

function checkGL(gl, what) {
  const e = gl.getError();
  if (e === gl.OUT_OF_MEMORY) throw new Error(`the GPU cannot hold the model's ${what} (out of GPU memory): export a smaller model`);
  if (e !== gl.NO_ERROR) throw new Error(`WebGL error ${e} while creating ${what}`);
}

function renderTarget(gl, W, H) {
  const tex = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, W, H, 0, gl.RGBA, gl.FLOAT, null);
  const fb = gl.createFramebuffer();
  gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
  if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error("float framebuffers are not supported here");
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  return { tex, fb };
}

function setupGL(man, data) {
  const canvas = $("image");
  const gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false, premultipliedAlpha: false });
  if (!gl) throw new Error("this browser has no WebGL2: the viewer needs it");
  if (!gl.getExtension("EXT_color_buffer_float")) throw new Error("this GPU cannot render to float textures (EXT_color_buffer_float): the viewer needs it");
  canvas.addEventListener("webglcontextlost", (e) => { e.preventDefault(); showError("the GPU context was lost (out of GPU memory?): reload the page"); });
  const [H, W, C] = man.image_shape;
  const maxSize = gl.getParameter(gl.MAX_TEXTURE_SIZE), maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS);
  const c = man.lights.length;
  if (W > maxSize || H > maxSize) throw new Error(`the image (${W}x${H}) is larger than this GPU's textures (${maxSize}): export a smaller model`);
  if (man.k > maxLayers) throw new Error(`the model's rank-k factor (k=${man.k}) exceeds this GPU's ${maxLayers} texture layers: fit with a smaller rank`);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  const g = { gl, W, H, C };
  const [ifL, fmtL, tyL] = formats(gl, C, false);
  g.left = texture(gl, gl.TEXTURE_2D_ARRAY);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, ifL, W, H, man.k, 0, fmtL, tyL, data["left.bin"]);
  checkGL(gl, "left factor");
  const half = man.columns_dtype === "float16";
  const [ifC, fmtC, tyC] = formats(gl, C, half);
  const layerBytes = W * H * C * (half ? 2 : 4);
  const cap = parseInt(new URLSearchParams(location.search).get("column_layers") || "0", 10);
  g.colLayers = Math.max(1, Math.min(c, maxLayers, cap > 0 ? cap : Math.floor(COLUMN_CACHE_BYTES / layerBytes)));
  g.colFormat = [fmtC, tyC];
  g.cols = texture(gl, gl.TEXTURE_2D_ARRAY);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, ifC, W, H, g.colLayers, 0, fmtC, tyC, null);
  checkGL(gl, "measured columns");
  g.slotOf = new Map();      // sampled column q -> layer
  g.slotCol = new Array(g.colLayers).fill(-1);
  g.slotUsed = new Float64Array(g.colLayers);
  g.useClock = 0;
  g.uploads = 0;
  g.pix = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.R32F, W, H, 0, gl.RED, gl.FLOAT, data["pixel_index.bin"]);
  g.right = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, BATCH, man.k, 0, gl.RGBA, gl.FLOAT, null);
  g.params = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, BATCH, 1, 0, gl.RGBA, gl.FLOAT, null);
  const r = man.pixels_sampled;
  g.MW = Math.max(1, Math.min(r, 2048));
  g.MH = Math.max(1, Math.ceil(r / g.MW));
  g.measured = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, g.MW, g.MH, 0, gl.RGBA, gl.FLOAT, null);
  g.truth = texture(gl, gl.TEXTURE_2D);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, W, H, 0, gl.RGBA, gl.FLOAT, null);
  checkGL(gl, "textures");
  g.acc = [renderTarget(gl, W, H), renderTarget(gl, W, H)];
  g.resolved = renderTarget(gl, W, H);
  g.shot = { tex: texture(gl, gl.TEXTURE_2D), fb: gl.createFramebuffer() };
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, W, H, 0, gl.RGBA, gl.UNSIGNED_BYTE, null);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.shot.fb);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, g.shot.tex, 0);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  checkGL(gl, "framebuffers");
  g.pAcc = compile(gl, ACCUMULATE);
  g.pRes = compile(gl, RESOLVE);
  g.pDis = compile(gl, DISPLAY);
  const vbo = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, vbo);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
  g.vao = gl.createVertexArray();
  gl.bindVertexArray(g.vao);
  gl.enableVertexAttribArray(0);
  gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
  g.src = 0; g.hasSum = false;
  g.renderer = gl.getParameter(gl.RENDERER);
  const dbg = gl.getExtension("WEBGL_debug_renderer_info");
  if (dbg) g.renderer = gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL);
  return g;
}

function bindTex(gl, unit, target, tex, loc) {
  gl.activeTexture(gl.TEXTURE0 + unit);
  gl.bindTexture(target, tex);
  gl.uniform1i(loc, unit);
}

// ---- the lighting: CPU side (weights, measured pixels, truth) --------------------------------------
function currentLighting() {
  const man = state.man, C = man.image_shape[2];
  let acc = new Map();
  if (man.light_shape.length === 2) {
    pointLightsAcc(state.lights.filter((l) => l.on), man.light_shape, C, acc);
  } else if (man.hemisphere) {
    hemisphereLightsAcc(state.lights.filter((l) => l.on), man.hemisphere.grid, man.hemisphere.first, C, acc);
  } else {
    indexLightsAcc(state.lights.filter((l) => l.on).map((l) => ({ index: l.index, color: l.color })), C, acc);
  }
  if (state.pattern) {
    // the painted / loaded pattern and the point lights together are one light vector (summed in float32)
    const pat = toFloat32(patternAcc(state.pattern, man.light_shape, C));
    const pts = toFloat32(acc);
    for (const [j, w] of pat) {
      const v = pts.get(j);
      pts.set(j, v ? v.map((x, c) => Math.fround(x + w[c])) : w);
    }
    return new Map([...pts.entries()].filter(([, w]) => w.some((x) => x !== 0)).sort((a, b) => a[0] - b[0]));
  }
  return toFloat32(acc);
}

function measuredPixels(lighting) {
  // Sum_j R'[s, ch, j] w_ch[j] for the sampled pixels (Model.block puts R there, C at sampled lights).
  const man = state.man, [, , C] = man.image_shape, n = man.n, r = man.pixels_sampled;
  const R = state.data["rows.bin"];
  const out = new Float32Array(state.g.MW * state.g.MH * 4);
  for (let s = 0; s < r; s++) for (let ch = 0; ch < C; ch++) {
    let v = 0;
    const base = (s * C + ch) * n;
    for (const [j, w] of lighting) v = Math.fround(v + Math.fround(R[base + j] * w[ch]));
    out[s * 4 + ch] = v;
  }
  return out;
}

function truthImage(lighting) {
  const man = state.man, [H, W, C] = man.image_shape, m = H * W * C;
  const T = state.data["truth.bin"];
  const img = new Float32Array(m);
  for (const [j, w] of lighting) {
    const base = j * m;
    for (let i = 0; i < m; i++) img[i] += T[base + i] * w[i % C];
  }
  const out = new Float32Array(H * W * 4);
  for (let p = 0; p < H * W; p++) for (let ch = 0; ch < C; ch++) out[p * 4 + ch] = img[p * C + ch];
  return { img, rgba: out };
}

// ---- GPU passes ----------------------------------------------------------------------------------
function startRelight() {
  const man = state.man, g = state.g, gl = g.gl;
  const lighting = currentLighting();
  state.lighting = lighting;
  state.generation++;
  const sampledCol = new Map(man.lights.map((j, q) => [j, q]));
  const entries = [...lighting.entries()];
  // the lit lights, taken in passes by nextBatch (sized to the GPU's speed: passSize)
  state.queue = entries;
  state.queuePos = 0;
  state.passCount = 0;
  state.sampledCol = sampledCol;
  g.hasSum = false;
  gl.bindTexture(gl.TEXTURE_2D, g.measured);
  gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, g.MW, g.MH, gl.RGBA, gl.FLOAT, measuredPixels(lighting));
  if (man.truth) {
    const t = truthImage(lighting);
    state.truthFlat = t.img;
    gl.bindTexture(gl.TEXTURE_2D, g.truth);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, g.W, g.H, gl.RGBA, gl.FLOAT, t.rgba);
  }
  state.errorDirty = true;
  schedule();
}

function columnLayer(q, keep) {
  // The texture layer holding measured column q, uploaded into the least recently used free layer if absent.
  const g = state.g, gl = g.gl;
  let slot = g.slotOf.get(q);
  if (slot === undefined) {
    slot = -1;
    let oldest = Infinity;
    for (let i = 0; i < g.colLayers; i++) if (!keep.has(i) && g.slotUsed[i] < oldest) { oldest = g.slotUsed[i]; slot = i; }
    if (g.slotCol[slot] >= 0) g.slotOf.delete(g.slotCol[slot]);
    const n = g.W * g.H * g.C, cols = state.data["columns.bin"];
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, g.cols);
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, slot, g.W, g.H, 1, g.colFormat[0], g.colFormat[1], cols.subarray(q * n, (q + 1) * n));
    g.slotOf.set(q, slot); g.slotCol[slot] = q; g.uploads++;
  }
  g.slotUsed[slot] = ++g.useClock;
  keep.add(slot);
  return slot;
}

function pending() { return state.queue.length - state.queuePos; }

function nextBatch(size) {
  // up to size lit lights, of which at most colLayers sampled (their columns resident together)
  const g = state.g, out = [];
  let sampledIn = 0;
  while (state.queuePos < state.queue.length && out.length < size) {
    const e = state.queue[state.queuePos], isSampled = state.sampledCol.has(e[0]);
    if (isSampled && sampledIn === g.colLayers) break;
    out.push(e);
    if (isSampled) sampledIn++;
    state.queuePos++;
  }
  return out;
}

function passSize() {
  // lights per pass so that one pass takes about FRAME_BUDGET_MS (whole groups, at most BATCH)
  if (!state.msPerLight) return FIRST_PASS;
  return Math.max(GROUP, Math.min(BATCH, Math.floor(FRAME_BUDGET_MS / state.msPerLight / GROUP) * GROUP));
}

function syncGPU() {
  // wait for the queued passes (WebGL's finish() may return early; a read cannot)
  const g = state.g, gl = g.gl, px = new Float32Array(4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.acc[g.src].fb);
  gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.FLOAT, px);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
}

function runPass(batch) {
  state.passCount++;
  const man = state.man, g = state.g, gl = g.gl, k = man.k, G = man.groups;
  const keep = new Set();
  const right = state.data["right.bin"];
  const z = new Float32Array(BATCH * k * 4), prm = new Float32Array(BATCH * 4);
  for (let b = batch.length; b < BATCH; b++) prm[b * 4 + 3] = -2;  // padding up to a whole group
  batch.forEach(([j, w], b) => {
    for (let t = 0; t < k; t++) for (let ch = 0; ch < 3; ch++) z[(t * BATCH + b) * 4 + ch] = right[(j * k + t) * G + (G > 1 ? ch : 0)];
    const q = state.sampledCol.has(j) ? state.sampledCol.get(j) : -1;
    const colScale = q >= 0 ? man.column_scales[q] : 1;  // a sampled light's column is stored divided by it
    for (let ch = 0; ch < 3; ch++) prm[b * 4 + ch] = ch < w.length ? Math.fround(w[ch] * colScale) : 0;
    prm[b * 4 + 3] = q >= 0 ? columnLayer(q, keep) : -1;
  });
  gl.bindTexture(gl.TEXTURE_2D, g.right);
  gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, BATCH, k, gl.RGBA, gl.FLOAT, z);
  gl.bindTexture(gl.TEXTURE_2D, g.params);
  gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, BATCH, 1, gl.RGBA, gl.FLOAT, prm);
  const dst = 1 - g.src;
  const p = g.pAcc;
  gl.useProgram(p.prog);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.acc[dst].fb);
  gl.viewport(0, 0, g.W, g.H);
  bindTex(gl, 0, gl.TEXTURE_2D_ARRAY, g.left, p.uni.uLeft);
  bindTex(gl, 1, gl.TEXTURE_2D_ARRAY, g.cols, p.uni.uCols);
  bindTex(gl, 2, gl.TEXTURE_2D, g.right, p.uni.uRight);
  bindTex(gl, 3, gl.TEXTURE_2D, g.params, p.uni.uParams);
  bindTex(gl, 4, gl.TEXTURE_2D, g.acc[g.src].tex, p.uni.uPrev);
  gl.uniform1i(p.uni.uCount, Math.ceil(batch.length / GROUP) * GROUP);
  gl.uniform1i(p.uni.uK, k);
  gl.uniform1i(p.uni.uFirst, g.hasSum ? 0 : 1);
  gl.uniform1f(p.uni.uInvGamma, man.inv_gamma);
  gl.uniform1f(p.uni.uPost, man.post_scale);
  gl.uniform1f(p.uni.uBound, man.kernel_bound === null ? 0 : man.kernel_bound);
  gl.uniform1i(p.uni.uBounded, man.kernel_bound === null ? 0 : 1);
  gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  g.src = dst;
  g.hasSum = true;
}

function resolve() {
  const g = state.g, gl = g.gl, p = g.pRes;
  gl.useProgram(p.prog);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.resolved.fb);
  gl.viewport(0, 0, g.W, g.H);
  bindTex(gl, 0, gl.TEXTURE_2D, g.acc[g.src].tex, p.uni.uAccum);
  bindTex(gl, 1, gl.TEXTURE_2D, g.pix, p.uni.uPixIdx);
  bindTex(gl, 2, gl.TEXTURE_2D, g.measured, p.uni.uMeasured);
  gl.uniform1i(p.uni.uMW, g.MW);
  gl.uniform1i(p.uni.uEmpty, g.hasSum ? 0 : 1);
  gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
}

function display(shot = false) {
  // shot: into an 8-bit W x H framebuffer at one canvas pixel per image pixel (save PNG, tests)
  const g = state.g, gl = g.gl, p = g.pDis, canvas = $("image");
  const [w, h, zoom, pan] = shot ? [g.W, g.H, 1, [0, 0]] : [canvas.width, canvas.height, state.zoom, state.pan];
  gl.useProgram(p.prog);
  gl.bindFramebuffer(gl.FRAMEBUFFER, shot ? g.shot.fb : null);
  gl.viewport(0, 0, w, h);
  bindTex(gl, 0, gl.TEXTURE_2D, g.resolved.tex, p.uni.uImage);
  bindTex(gl, 1, gl.TEXTURE_2D, g.truth, p.uni.uTruth);
  gl.uniform1i(p.uni.uMode, state.mode);
  gl.uniform1i(p.uni.uChannels, g.C);
  gl.uniform1f(p.uni.uGain, Math.pow(2, state.exposure));
  gl.uniform1i(p.uni.uTonemap, state.tonemap);
  gl.uniform2f(p.uni.uCanvas, w, h);
  gl.uniform2f(p.uni.uPan, pan[0], pan[1]);
  gl.uniform1f(p.uni.uZoom, zoom);
  gl.uniform2f(p.uni.uSize, g.W, g.H);
  gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
}

function shotPixels() {
  // The tone-mapped image at model resolution, RGBA8 rows from the top (as a PNG stores them).
  const g = state.g, gl = g.gl;
  display(true);
  const px = new Uint8Array(g.W * g.H * 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.shot.fb);
  gl.readPixels(0, 0, g.W, g.H, gl.RGBA, gl.UNSIGNED_BYTE, px);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  // framebuffer row 0 is the bottom of the shot: flip to top-first
  const out = new Uint8ClampedArray(px.length), row = g.W * 4;
  for (let y = 0; y < g.H; y++) out.set(px.subarray((g.H - 1 - y) * row, (g.H - y) * row), y * row);
  return out;
}

let frameRequested = false;
function schedule() {
  if (!frameRequested) { frameRequested = true; requestAnimationFrame(frame); }
}

function frame() {
  frameRequested = false;
  const t0 = performance.now();
  const gl = state.g.gl;
  // progressive: queue passes until the frame's budget is spent (gl.finish makes the time real)
  while (pending()) {
    const tp = performance.now(), batch = nextBatch(passSize());
    runPass(batch);
    if (!pending()) break;
    syncGPU();  // a progressive evaluation: time the pass, size the next one, keep the frame in budget
    state.msPerLight = (performance.now() - tp) / batch.length;
    if (performance.now() - t0 > FRAME_BUDGET_MS) break;
  }
  resolve();
  display();
  state.lastFrameMs = performance.now() - t0;
  const prog = $("relight-progress");
  if (state.passCount > 1) {
    prog.hidden = false;
    prog.value = state.queuePos / Math.max(1, state.queue.length);
    $("relight-text").textContent = pending() ? `area light: ${state.queuePos} / ${state.queue.length} lights` : `${state.lighting.size} lights`;
  } else { prog.hidden = true; $("relight-text").textContent = `${state.lighting.size} lit light${state.lighting.size === 1 ? "" : "s"}`; }
  if (!pending() && state.errorDirty) { state.errorDirty = false; updateError(); }
  drawWidget();
  if (pending()) schedule();
}

// ---- readback ---------------------------------------------------------------------------------------
function readLinear() {
  // The resolved linear image as (H, W, C) row 0 first (the float framebuffer, not the canvas).
  const g = state.g, gl = g.gl;
  const rgba = new Float32Array(g.W * g.H * 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.resolved.fb);
  gl.readPixels(0, 0, g.W, g.H, gl.RGBA, gl.FLOAT, rgba);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  const out = new Float32Array(g.W * g.H * g.C);
  for (let p = 0; p < g.W * g.H; p++) for (let c = 0; c < g.C; c++) out[p * g.C + c] = rgba[p * 4 + c];
  return out;
}

function readPixel(x, y) {
  const g = state.g, gl = g.gl, v = new Float32Array(4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, g.resolved.fb);
  gl.readPixels(x, y, 1, 1, gl.RGBA, gl.FLOAT, v);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  return Array.from(v.slice(0, g.C));
}

function updateError() {
  const man = state.man;
  if (!man.truth) {
    $("error").textContent = man.estimated_error == null ? "no truth (view --truth DATASET)" : `estimated error (held out) ${man.estimated_error.toFixed(4)}`;
    return;
  }
  // eq 15 over the unsampled pixels, as relume compare
  const relit = readLinear(), truth = state.truthFlat, C = state.g.C;
  const idx = state.data["pixel_index.bin"];
  let num = 0, den = 0;
  for (let i = 0; i < relit.length; i++) {
    if (idx[(i / C) | 0] >= 0) continue;
    const d = relit[i] - truth[i]; num += d * d; den += truth[i] * truth[i];
  }
  state.currentError = den > 0 ? Math.sqrt(num / den) : 0;
  $("error").textContent = `relative error (eq 15) ${state.currentError.toFixed(4)}`;
}

function autoExposure() {
  // relume.lighting.jobs.auto_exposure: the 99th percentile (numpy's linear interpolation) at 1.0
  const v = Float64Array.from(state.mode === 1 && state.truthFlat ? state.truthFlat : readLinear()).sort();
  if (!v.length) return 0;
  const pos = 0.99 * (v.length - 1), lo = Math.floor(pos), hi = Math.min(lo + 1, v.length - 1);
  const level = v[lo] + (v[hi] - v[lo]) * (pos - lo);
  return level > 0 ? -Math.log2(level) : 0;
}

// ---- the light widget --------------------------------------------------------------------------------
function widgetGeometry() {
  const cv = $("plane");
  return { cv, w: cv.width, h: cv.height };
}

// Lights that move freely in the widget: on a light plane, or over the hemisphere of a model of
// light directions (relume.viewer.hemisphere); a plain light list snaps to its lights.
function movable() {
  return state.man.light_shape.length === 2 || !!state.man.hemisphere;
}

function lightPositions() {
  const man = state.man;
  if (man.hemisphere) return man.light_positions.slice(0, man.hemisphere.first);  // the captured directions
  if (man.light_shape.length === 2) {
    const [Ly, Lx] = man.light_shape, out = [];
    for (let ly = 0; ly < Ly; ly++) for (let lx = 0; lx < Lx; lx++) out.push([(lx + 0.5) / Lx, (ly + 0.5) / Ly]);
    return out;
  }
  return man.light_positions;
}

function drawWidget() {
  const { cv, w, h } = widgetGeometry(), ctx = cv.getContext("2d"), man = state.man;
  ctx.fillStyle = "#1d1d22"; ctx.fillRect(0, 0, w, h);
  if (state.pattern && man.light_shape.length === 2) {
    const [Ly, Lx] = man.light_shape, P = state.pattern;
    let top = 0; for (const v of P.data) top = Math.max(top, v);
    for (let ly = 0; ly < Ly; ly++) for (let lx = 0; lx < Lx; lx++) {
      const o = (ly * Lx + lx) * P.k, f = (c) => Math.round(255 * Math.min(1, P.data[o + (P.k === 1 ? 0 : c)] / (top || 1)));
      ctx.fillStyle = `rgb(${f(0)},${f(1)},${f(2)})`;
      ctx.fillRect(lx * w / Lx, ly * h / Ly, Math.ceil(w / Lx), Math.ceil(h / Ly));
    }
  }
  if (man.hemisphere) {
    ctx.strokeStyle = "#444450"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(w / 2, h / 2, w / 2 - 0.5, 0, 2 * Math.PI); ctx.stroke();  // the horizon
  }
  const sampled = new Set(man.lights);
  lightPositions().forEach(([x, y], j) => {
    ctx.fillStyle = sampled.has(j) ? "#f0a030" : "#5a5a66";
    ctx.fillRect(x * w - 1.5, y * h - 1.5, 3, 3);
  });
  state.lights.forEach((l, i) => {
    const [x, y] = movable() ? [l.x, l.y] : lightPositions()[l.index];
    const c = l.color.map((v) => Math.round(255 * Math.min(1, v / Math.max(...l.color, 1e-9))));
    ctx.beginPath(); ctx.arc(x * w, y * h, i === state.selected ? 8 : 6, 0, 2 * Math.PI);
    ctx.fillStyle = l.on ? `rgb(${c.join(",")})` : "transparent"; ctx.fill();
    ctx.lineWidth = 2; ctx.strokeStyle = i === state.selected ? "#fff" : "#999"; ctx.stroke();
  });
  if (state.brush) { ctx.strokeStyle = "#8cf"; ctx.lineWidth = 1; ctx.strokeRect(0.5, 0.5, w - 1, h - 1); }
}

function planeCoords(ev) {
  const { cv, w, h } = widgetGeometry(), r = cv.getBoundingClientRect();
  const x = (ev.clientX - r.left) * (w / r.width) / w, y = (ev.clientY - r.top) * (h / r.height) / h;
  return [Math.min(1, Math.max(0, x)), Math.min(1, Math.max(0, y))];
}

function nearestLight(x, y) {
  let best = 0, bd = Infinity;
  lightPositions().forEach(([a, b], j) => { const d = (a - x) ** 2 + (b - y) ** 2; if (d < bd) { bd = d; best = j; } });
  return best;
}

function moveSelected(x, y) {
  const l = state.lights[state.selected];
  if (!l) return;
  if (movable()) { l.x = x; l.y = y; } else l.index = nearestLight(x, y);
  syncLightControls();
  startRelight();
}

function paint(x, y) {
  // Area-light brush: add the current colour x intensity to the grid lights inside the brush.
  const man = state.man, [Ly, Lx] = man.light_shape, C = man.image_shape[2];
  if (!state.pattern) state.pattern = { h: Ly, w: Lx, k: C, data: new Float32Array(Ly * Lx * C) };
  const col = brushColor();
  for (let ly = 0; ly < Ly; ly++) for (let lx = 0; lx < Lx; lx++) {
    const dx = (lx + 0.5) / Lx - x, dy = (ly + 0.5) / Ly - y;
    if (dx * dx + dy * dy <= state.brushRadius ** 2) for (let c = 0; c < C; c++) state.pattern.data[(ly * Lx + lx) * C + c] = col[c];
  }
  startRelight();
}

function brushColor() {
  const rgb = hexColor($("color").value), p = parseFloat($("power").value);
  return rgb.slice(0, state.man.image_shape[2]).map((v) => Math.fround(v * p));
}

function hexColor(hex) {
  return [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);
}

function setupWidget() {
  const cv = $("plane"), man = state.man;
  const aspect = man.light_shape.length === 2 ? man.light_shape[0] / man.light_shape[1] : 1;
  cv.width = 256; cv.height = Math.max(64, Math.round(256 * aspect));
  let dragging = false;
  cv.addEventListener("mousedown", (ev) => {
    const [x, y] = planeCoords(ev);
    dragging = true;
    if (state.brush && man.light_shape.length === 2) { paint(x, y); return; }
    // pick the nearest light marker if close, else move the selected one here
    let pick = -1, bd = (12 / cv.width) ** 2;
    state.lights.forEach((l, i) => {
      const [a, b] = movable() ? [l.x, l.y] : lightPositions()[l.index];
      const d = (a - x) ** 2 + (b - y) ** 2; if (d < bd) { bd = d; pick = i; }
    });
    if (pick >= 0) { state.selected = pick; syncLightControls(); drawWidget(); } else moveSelected(x, y);
  });
  window.addEventListener("mousemove", (ev) => {
    if (!dragging) return;
    const [x, y] = planeCoords(ev);
    if (state.brush && man.light_shape.length === 2) paint(x, y); else moveSelected(x, y);
  });
  window.addEventListener("mouseup", () => { dragging = false; });
}

// ---- controls --------------------------------------------------------------------------------------
function syncLightControls() {
  const l = state.lights[state.selected];
  const sel = $("light-select");
  sel.innerHTML = "";
  state.lights.forEach((m, i) => {
    const o = document.createElement("option");
    o.value = i;
    o.textContent = movable() ? `light ${i + 1} (${m.x.toFixed(3)}, ${m.y.toFixed(3)})` : `light ${i + 1} (#${m.index})`;
    sel.appendChild(o);
  });
  sel.value = state.selected;
  if (l) {
    $("light-on").checked = l.on;
    $("light-pos").textContent = state.man.hemisphere ? directionText(l)
      : state.man.light_shape.length === 2 ? `X,Y = ${l.x.toFixed(4)},${l.y.toFixed(4)}` : `light index ${l.index}`;
  }
}

function directionText(l) {
  // the --direction X,Y,Z of relume render, and its azimuth and elevation in degrees
  const [x, y, z] = diskDirection(l.x, l.y);
  const az = Math.atan2(y, x) * 180 / Math.PI, el = Math.asin(Math.min(1, z)) * 180 / Math.PI;
  return `direction ${x.toFixed(4)},${y.toFixed(4)},${z.toFixed(4)} (az ${az.toFixed(1)}°, el ${el.toFixed(1)}°)`;
}

function lightColorFromControls() {
  const rgb = hexColor($("color").value), p = parseFloat($("power").value);
  return rgb.map((v) => v * p);
}

function setupControls() {
  const man = state.man;
  $("add-light").onclick = () => {
    const l = movable() ? { x: 0.5, y: 0.5, color: lightColorFromControls(), on: true }
      : { index: 0, color: lightColorFromControls(), on: true };
    state.lights.push(l); state.selected = state.lights.length - 1; syncLightControls(); startRelight();
  };
  $("remove-light").onclick = () => {
    if (!state.lights.length) return;
    state.lights.splice(state.selected, 1); state.selected = Math.max(0, state.selected - 1); syncLightControls(); startRelight();
  };
  $("light-select").onchange = (e) => { state.selected = +e.target.value; syncLightControls(); drawWidget(); };
  $("light-on").onchange = (e) => { const l = state.lights[state.selected]; if (l) { l.on = e.target.checked; startRelight(); } };
  const recolour = () => { const l = state.lights[state.selected]; if (l && !state.brush) { l.color = lightColorFromControls(); startRelight(); } };
  $("color").oninput = recolour;
  $("power").oninput = () => { $("power-value").textContent = (+$("power").value).toFixed(2); recolour(); };
  $("exposure").oninput = () => { state.exposure = +$("exposure").value; $("exposure-value").textContent = state.exposure.toFixed(2); schedule(); };
  $("auto-exposure").onclick = () => { setExposure(autoExposure()); };
  $("tonemap").onchange = (e) => { state.tonemap = +e.target.value; schedule(); };
  const grid = man.light_shape.length === 2;
  $("brush").disabled = !grid; $("pattern-file").disabled = !grid; $("clear-pattern").disabled = !grid;
  $("brush").onchange = (e) => { state.brush = e.target.checked; drawWidget(); };
  $("brush-size").oninput = (e) => { state.brushRadius = +e.target.value; };
  $("clear-pattern").onclick = () => { state.pattern = null; startRelight(); };
  $("pattern-file").onchange = (e) => loadPatternFile(e.target.files[0]);
  $("sequence-file").onchange = (e) => loadSequenceFile(e.target.files[0]);
  $("stop-sequence").onclick = stopSequence;
  $("save-png").onclick = savePNG;
  $("add-keyframe").onclick = addKeyframe;
  $("save-keyframes").onclick = saveKeyframes;
  for (const [id, mode] of [["mode-relit", 0], ["mode-truth", 1], ["mode-diff", 2]]) {
    $(id).disabled = !man.truth && mode > 0;
    $(id).onchange = () => { state.mode = mode; schedule(); };
  }
  $("sequence-file").disabled = !grid;
}

function setExposure(e) {
  state.exposure = Math.max(-64, Math.min(64, e));
  $("exposure").value = state.exposure; $("exposure-value").textContent = state.exposure.toFixed(2); schedule();
}

async function loadPatternFile(file) {
  if (!file) return;
  // --pattern semantics for PNG: sRGB-decoded, 1.0 = unit power, row 0 = ly 0 (EXR: use relume render)
  try {
    const bmp = await createImageBitmap(file, { colorSpaceConversion: "none", premultiplyAlpha: "none" });
    const c = new OffscreenCanvas(bmp.width, bmp.height), ctx = c.getContext("2d");
    ctx.drawImage(bmp, 0, 0);
    const px = ctx.getImageData(0, 0, bmp.width, bmp.height).data, C = state.man.image_shape[2];
    let grey = true;
    for (let i = 0; i < px.length; i += 4) if (px[i] !== px[i + 1] || px[i] !== px[i + 2]) { grey = false; break; }
    const k = grey ? 1 : C, data = new Float32Array(bmp.width * bmp.height * k);
    for (let p = 0; p < bmp.width * bmp.height; p++) for (let ch = 0; ch < k; ch++) data[p * k + ch] = Math.fround(srgbDecode(px[p * 4 + ch] / 255));
    state.pattern = { h: bmp.height, w: bmp.width, k, data };
    startRelight();
  } catch (err) { showError(`pattern ${file.name}: ${err.message}`); }
}

async function loadSequenceFile(file) {
  if (!file) return;
  try { playSequence(parseSequence(JSON.parse(await file.text()))); } catch (err) { showError(`sequence ${file.name}: ${err.message}`); }
}

function playSequence(seq) {
  stopSequence();
  let f = 0;
  const step = () => {
    state.lights = seq.frames[f].map((l) => ({ ...l, on: true }));
    state.selected = 0; syncLightControls(); startRelight();
    $("sequence-text").textContent = `frame ${f + 1} / ${seq.frames.length}`;
    f = (f + 1) % seq.frames.length;
  };
  step();
  state.playing = setInterval(step, 1000 / seq.fps);
}

function stopSequence() { if (state.playing) clearInterval(state.playing); state.playing = null; }

function download(name, blob) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob); a.download = name; a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

function savePNG() {
  // the current view's tone map at the model's resolution (not the zoomed canvas)
  const g = state.g, c = document.createElement("canvas");
  c.width = g.W; c.height = g.H;
  c.getContext("2d").putImageData(new ImageData(shotPixels(), g.W, g.H), 0, 0);
  c.toBlob((b) => download("relume-view.png", b), "image/png");
}

function keyframeLights() {
  return state.lights.filter((l) => l.on && l.x !== undefined).map((l) => {
    const c = l.color.length === 1 ? [l.color[0], l.color[0], l.color[0]] : l.color;
    return [l.x, l.y, ...c];
  });
}

function addKeyframe() {
  state.keyframes.push({ t: state.keyframes.length, lights: keyframeLights() });
  $("sequence-text").textContent = `${state.keyframes.length} keyframe(s)`;
}

function saveKeyframes() {
  const keys = state.keyframes.length ? state.keyframes : [{ t: 0, lights: keyframeLights() }];
  const spec = { fps: 24, frames: keys.length > 1 ? 24 * (keys.length - 1) + 1 : 1, keyframes: keys };
  download("lighting.json", new Blob([JSON.stringify(spec, null, 1)], { type: "application/json" }));
}

// ---- zoom, pan, probe -----------------------------------------------------------------------------
function fitView() {
  const canvas = $("image"), g = state.g;
  const box = canvas.parentElement.getBoundingClientRect();
  canvas.width = Math.max(64, Math.floor(box.width));
  canvas.height = Math.max(64, Math.floor(Math.min(box.width * g.H / g.W, window.innerHeight * 0.8)));
  state.zoom = Math.min(canvas.width / g.W, canvas.height / g.H);
  state.pan = [-(canvas.width / state.zoom - g.W) / 2, -(canvas.height / state.zoom - g.H) / 2];
  schedule();
}

function imageCoords(ev) {
  const canvas = $("image"), r = canvas.getBoundingClientRect();
  const cx = (ev.clientX - r.left) * canvas.width / r.width, cy = (ev.clientY - r.top) * canvas.height / r.height;
  return [state.pan[0] + cx / state.zoom, state.pan[1] + cy / state.zoom, cx, cy];
}

function setupImageEvents() {
  const canvas = $("image");
  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const [ix, iy, cx, cy] = imageCoords(ev);
    state.zoom = Math.min(256, Math.max(0.05, state.zoom * Math.pow(1.0015, -ev.deltaY)));
    state.pan = [ix - cx / state.zoom, iy - cy / state.zoom];
    schedule();
  }, { passive: false });
  let drag = null;
  canvas.addEventListener("mousedown", (ev) => { drag = [ev.clientX, ev.clientY, ...state.pan]; });
  window.addEventListener("mouseup", () => { drag = null; });
  canvas.addEventListener("mousemove", (ev) => {
    const r = canvas.getBoundingClientRect(), s = canvas.width / r.width;
    if (drag) { state.pan = [drag[2] - (ev.clientX - drag[0]) * s / state.zoom, drag[3] - (ev.clientY - drag[1]) * s / state.zoom]; schedule(); }
    const [ix, iy] = imageCoords(ev), x = Math.floor(ix), y = Math.floor(iy);
    if (x >= 0 && y >= 0 && x < state.g.W && y < state.g.H) {
      const v = readPixel(x, y);
      $("probe").textContent = `pixel (${x}, ${y}) linear ${v.map((a) => a.toPrecision(5)).join(" ")}`;
    }
  });
  canvas.addEventListener("dblclick", fitView);
  window.addEventListener("resize", fitView);
}

// ---- start ------------------------------------------------------------------------------------------
function showError(msg) {
  state.error = msg;
  $("message").textContent = msg;
  $("message").hidden = false;
}

function idle() {
  return new Promise((resolve) => {
    const check = () => (pending() || frameRequested ? requestAnimationFrame(check) : resolve());
    check();
  });
}

window.relume = {
  state,
  debug: {
    // For tests and scripts: set lights, read back linear values (float framebuffer), wait for the passes.
    ready: null,
    async setLights(lights) { state.pattern = null; state.lights = lights.map((l) => ({ on: true, color: [1.0], ...l })); state.selected = 0; syncLightControls(); startRelight(); await idle(); },
    async setPattern(pattern) { state.pattern = { h: pattern.h, w: pattern.w, k: pattern.k, data: Float32Array.from(pattern.data) }; startRelight(); await idle(); },
    idle,
    linear: () => Array.from(readLinear()),
    pixel: readPixel,
    lighting: () => [...state.lighting.entries()],
    pattern: () => (state.pattern ? { h: state.pattern.h, w: state.pattern.w, k: state.pattern.k, data: Array.from(state.pattern.data) } : null),
    lightsState: () => state.lights.map((l) => ({ ...l })),
    shot: () => Array.from(shotPixels()),
    parseSequence: (spec) => parseSequence(spec).frames,
    playSequence: (spec) => playSequence(parseSequence(spec)),
    stopSequence,
    renderer: () => state.g.renderer,
    setExposure, autoExposure,
    setTonemap: (t) => { state.tonemap = t; $("tonemap").value = t; schedule(); },
    setMode: (m) => { state.mode = m; schedule(); },
    error: () => state.currentError,
    frameMs: () => state.lastFrameMs,
    columnPages: () => ({ layers: state.g.colLayers, resident: state.g.slotOf.size, uploads: state.g.uploads }),
    // Time n relightings (each a full set of passes, resolve and display, finished on the GPU).
    async timeFrames(n, makeLights) {
      const gl = state.g.gl, times = [];
      for (let i = 0; i < n; i++) {
        const t0 = performance.now();
        state.lights = makeLights(i).map((l) => ({ on: true, color: [1.0], ...l }));
        startRelight();
        while (pending()) runPass(nextBatch(BATCH));  // full passes: the GPU's fastest
        resolve(); display(); gl.finish();
        const px = new Float32Array(4); gl.bindFramebuffer(gl.FRAMEBUFFER, state.g.resolved.fb);
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.FLOAT, px); gl.bindFramebuffer(gl.FRAMEBUFFER, null);
        times.push(performance.now() - t0);
      }
      return times;
    },
  },
};

async function main() {
  const t0 = performance.now();
  const { man, data } = await loadModel();
  const t1 = performance.now();
  state.man = man; state.data = data;
  document.title = `relume view: ${man.title || "model"}`;
  $("title").textContent = man.title || "model";
  const lightsText = man.hemisphere ? `${man.hemisphere.first} light directions (and a ${man.hemisphere.grid}x${man.hemisphere.grid} hemisphere grid)`
    : `${man.light_shape.join("x")} lights`;
  $("shape").textContent = `${man.image_shape[1]}x${man.image_shape[0]} px, ${lightsText}, ` +
    `γ=${man.gamma.toPrecision(3)}, ${man.lights.length} sampled lights, ${man.pixels_sampled} sampled pixels, k=${man.k} (${man.form})`;
  state.g = setupGL(man, data);
  state.g.gl.finish();
  const t2 = performance.now();
  $("loading").hidden = true;
  setupWidget(); setupControls(); setupImageEvents();
  state.lights = movable() ? [{ x: 0.5, y: 0.5, color: [1.0], on: true }] : [{ index: 0, color: [1.0], on: true }];
  if (man.hemisphere) $("plane").closest("fieldset").querySelector("legend").textContent = "Light direction (hemisphere, seen from the camera)";
  syncLightControls();
  fitView();
  startRelight();
  await idle();
  state.g.gl.finish();
  const t3 = performance.now();
  setExposure(autoExposure());
  await idle();
  state.firstImageMs = performance.now() - t0;
  state.timings = { download: t1 - t0, textures: t2 - t1, relight: t3 - t2, exposure: performance.now() - t3 };
  $("renderer").textContent = `GPU: ${state.g.renderer}; first image in ${(state.firstImageMs / 1000).toFixed(2)} s`;
  state.ready = true;
}

window.relume.debug.ready = main().catch((err) => { showError(err.message); throw err; });
