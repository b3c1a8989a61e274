// Light vectors, as relume.lighting.lights makes them (the same arithmetic, in float64, then float32).
//
// A lighting is a Map from a flat light index j to its per-channel weight [w_0, ..., w_{C-1}].
// Point lights are bilinear between the four nearest grid lights (bilinear_light_weights); patterns
// are resampled onto the (Ly, Lx) grid by area averaging or bilinear interpolation
// (resample_matrix); keyframe sequences move each light linearly (interpolate_keyframes).

export function axisWeights(t, size) {
  // relume.lighting.lights._axis_weights
  const u = Math.min(Math.max(t * size - 0.5, 0.0), size - 1.0);
  const i0 = Math.min(Math.floor(u), Math.max(size - 2, 0));
  const f = u - i0;
  if (size === 1) return [[0, 0], [1.0, 0.0]];
  return [[i0, i0 + 1], [1.0 - f, f]];
}

export function bilinearWeights(x, y, lightShape) {
  // relume.lighting.lights.bilinear_light_weights: 4 (index, weight) pairs, rows ly outer.
  const [Ly, Lx] = lightShape;
  const [ix, wx] = axisWeights(x, Lx);
  const [iy, wy] = axisWeights(y, Ly);
  const out = [];
  for (let a = 0; a < 2; a++) for (let b = 0; b < 2; b++) out.push([iy[a] * Lx + ix[b], wy[a] * wx[b]]);
  return out;
}

function channelColor(color, C) {
  if (color.length === 1) return new Array(C).fill(color[0]);
  return color.slice(0, C);
}

// Accumulate float64 weights into acc (Map j -> Float64Array(C)), as np.add.at does.
function addWeight(acc, j, w, C) {
  let v = acc.get(j);
  if (!v) { v = new Float64Array(C); acc.set(j, v); }
  for (let c = 0; c < C; c++) v[c] += w[c];
}

export function toFloat32(acc) {
  // The float64 -> float32 cast of point_lights_vector / pattern_vector; zero weights dropped.
  const out = new Map();
  for (const [j, v] of acc) {
    const w = Array.from(v, (x) => Math.fround(x));
    if (w.some((x) => x !== 0)) out.set(j, w);
  }
  return new Map([...out.entries()].sort((a, b) => a[0] - b[0]));
}

export function pointLightsAcc(lights, lightShape, C, acc = new Map()) {
  // point_lights_vector: colour (R,G,B or one value) times the bilinear weights.
  for (const l of lights) {
    const col = channelColor(l.color, C);
    for (const [j, w] of bilinearWeights(l.x, l.y, lightShape)) addWeight(acc, j, col.map((c) => c * w), C);
  }
  return acc;
}

export function hemisphereLightsAcc(lights, grid, first, C, acc = new Map()) {
  // relume.viewer.hemisphere: a light at widget point (x, y) is bilinear between the four nearest of
  // the grid x grid directions packed after the model's own lights (lights first.. first + grid²).
  for (const l of lights) {
    const col = channelColor(l.color, C);
    for (const [j, w] of bilinearWeights(l.x, l.y, [grid, grid])) addWeight(acc, first + j, col.map((c) => c * w), C);
  }
  return acc;
}

export function diskDirection(x, y) {
  // relume.viewer.hemisphere.disk_direction: widget point -> unit direction (z toward the camera)
  let dx = 2 * x - 1, dy = 1 - 2 * y;
  const r = Math.hypot(dx, dy);
  if (r > 1) { dx /= r; dy /= r; }
  return [dx, dy, Math.sqrt(Math.max(0, 1 - dx * dx - dy * dy))];
}

export function indexLightsAcc(lights, C, acc = new Map()) {
  // index_lights_vector: a light of the model's list at its colour.
  for (const l of lights) addWeight(acc, l.index, channelColor(l.color, C), C);
  return acc;
}

export function resampleMatrix(source, target) {
  // relume.lighting.lights.resample_matrix: (target x source), rows sum to 1.
  const M = Array.from({ length: target }, () => new Float64Array(source));
  if (target <= source) {
    for (let i = 0; i < target; i++) {
      const a = i * (source / target), b = (i + 1) * (source / target);
      const k0 = Math.floor(a), k1 = Math.min(Math.ceil(b), source);
      for (let k = k0; k < k1; k++) M[i][k] = Math.min(b, k + 1) - Math.max(a, k);
      let s = 0; for (let k = 0; k < source; k++) s += M[i][k];
      for (let k = 0; k < source; k++) M[i][k] /= s;
    }
    return M;
  }
  for (let i = 0; i < target; i++) {
    const [idx, w] = axisWeights((i + 0.5) / target, source);
    M[i][idx[0]] += w[0]; M[i][idx[1]] += w[1];
  }
  return M;
}

export function patternAcc(pattern, lightShape, C, acc = new Map()) {
  // pattern_vector: pattern = {h, w, k, data: Float32Array(h*w*k)} linear, 1.0 = unit power.
  const [Ly, Lx] = lightShape;
  const { h, w, k, data } = pattern;
  const My = resampleMatrix(h, Ly), Mx = resampleMatrix(w, Lx);
  // grid[ly, lx, c] = sum_{y, x} My[ly, y] P[y, x, c] Mx[lx, x] (np.einsum in float64), then float32
  const tmp = new Float64Array(Ly * w * k);
  for (let ly = 0; ly < Ly; ly++) for (let y = 0; y < h; y++) {
    const m = My[ly][y]; if (m === 0) continue;
    for (let x = 0; x < w; x++) for (let c = 0; c < k; c++) tmp[(ly * w + x) * k + c] += m * data[(y * w + x) * k + c];
  }
  for (let ly = 0; ly < Ly; ly++) for (let lx = 0; lx < Lx; lx++) {
    const v = new Float64Array(C);
    for (let x = 0; x < w; x++) {
      const m = Mx[lx][x]; if (m === 0) continue;
      for (let c = 0; c < C; c++) v[c] += m * tmp[(ly * w + x) * k + (k === 1 ? 0 : c)];
    }
    // the grid is float32 before it is a light vector (resample_pattern's astype)
    addWeight(acc, ly * Lx + lx, Array.from(v, (x) => Math.fround(x)), C);
  }
  return acc;
}

export function interpolateKeyframes(keyframes, nFrames) {
  // relume.lighting.lights.interpolate_keyframes: keyframes = [[t, [{x, y, color}]]].
  const keys = [...keyframes].sort((a, b) => a[0] - b[0]);
  const times = keys.map((k) => k[0]);
  const n = Math.max(1, nFrames | 0);
  const frames = [];
  for (let f = 0; f < n; f++) {
    const t = n > 1 ? times[0] + (times[times.length - 1] - times[0]) * f / (n - 1) : times[0];
    let i = 0;
    while (i + 1 < times.length && times[i + 1] <= t) i++;
    const j = Math.min(i + 1, times.length - 1);
    const s = (j === i || times[j] === times[i]) ? 0 : (t - times[i]) / (times[j] - times[i]);
    frames.push(keys[i][1].map((a, q) => {
      const b = keys[j][1][q];
      const len = Math.max(a.color.length, b.color.length);
      const ca = a.color.length === 1 ? new Array(len).fill(a.color[0]) : a.color;
      const cb = b.color.length === 1 ? new Array(len).fill(b.color[0]) : b.color;
      return { x: (1 - s) * a.x + s * b.x, y: (1 - s) * a.y + s * b.y, color: ca.map((v, c) => (1 - s) * v + s * cb[c]) };
    }));
  }
  return frames;
}

export function parseSequence(spec) {
  // The keyframe form of relume.lighting.lights.load_sequence: {"fps", "frames", "keyframes"}.
  if (typeof spec !== "object" || spec === null || !Array.isArray(spec.keyframes) || !spec.keyframes.length)
    throw new Error("a sequence must be a JSON object with a non-empty 'keyframes' list (the pattern form needs its image files: use relume render --sequence)");
  const fps = spec.fps ?? 24;
  if (!(fps > 0 && fps <= 1000)) throw new Error(`sequence fps must be in (0, 1000], got ${fps}`);
  const keys = spec.keyframes.map((k, i) => {
    if (typeof k !== "object" || !Number.isFinite(k.t) || !Array.isArray(k.lights)) throw new Error(`keyframe ${i} must be {"t": number, "lights": [...]}`);
    return [k.t, k.lights.map((e) => {
      if (!Array.isArray(e)) e = [e.x, e.y].concat(Array.isArray(e.color) ? e.color : (e.color === undefined ? [] : [e.color]));
      if (!(e.length === 2 || e.length === 5) || !e.every(Number.isFinite)) throw new Error(`keyframe ${i}: a light must be [x, y] or [x, y, r, g, b]`);
      return { x: e[0], y: e[1], color: e.length === 5 ? e.slice(2) : [1.0] };
    })];
  });
  const counts = new Set(keys.map((k) => k[1].length));
  if (counts.size !== 1) throw new Error("sequence keyframes must all have the same number of lights");
  const frames = spec.frames ?? keys.length;
  if (!(Number.isInteger(frames) && frames >= 1 && frames <= 100000)) throw new Error(`sequence frames must be an integer in [1, 100000], got ${frames}`);
  return { fps, frames: interpolateKeyframes(keys, frames) };
}

export function srgbDecode(v) {
  // relume.io.images.srgb_decode (8-bit PNG patterns)
  return v <= 0.04045 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
}
