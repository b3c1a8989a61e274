// GLSL ES 3.00 shaders of the viewer. Texture layouts: relume/viewer/pack.py.

export const VERTEX = `#version 300 es
in vec2 aPos;
void main() { gl_Position = vec4(aPos, 0.0, 1.0); }
`;

// One pass over a batch of lit lights, added to the previous passes' sum (ping-pong, no float blending):
//   T_ij = post * min(max(l_i . z_j, 0), kb)^(1/gamma)   (eq 8, Model.block), or C itself at a sampled light.
// Lights go in groups of GROUP: each layer of the left factor is read once per group, not once per light.
// 4 (a point light's lights) measured 1.8x faster than 1 and 8 on SwiftShader (benchmarks/bench_viewer.py);
// the page's ?group=1|2|4|8 sets it, for such comparisons.
const GROUP_ASKED = Number(new URLSearchParams(location.search).get("group"));
export const GROUP = [1, 2, 4, 8].includes(GROUP_ASKED) ? GROUP_ASKED : 4;
export const ACCUMULATE = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp sampler2DArray;
#define GROUP ${GROUP}
uniform sampler2DArray uLeft;     // (k layers) H x W, channels in texels: l = scale^g f(C) V  (or f(C))
uniform sampler2DArray uCols;     // H x W layers: measured columns / their largest values (paged: the layer is in q)
uniform sampler2D uRight;         // B x k: z_j of the batch's lights, per group in r, g, b
uniform sampler2D uParams;        // B x 1: (w_0, w_1, w_2, q): q the column's layer, -1 computed, -2 padding
uniform sampler2D uPrev;          // the sum so far
uniform int uCount;               // lights in this batch (a multiple of GROUP, padded)
uniform int uK;                   // inner dimension k
uniform int uFirst;               // 1: start from zero
uniform float uInvGamma, uPost, uBound;
uniform int uBounded;
out vec4 outColor;
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  vec3 sum = uFirst == 1 ? vec3(0.0) : texelFetch(uPrev, p, 0).rgb;
  for (int b0 = 0; b0 < uCount; b0 += GROUP) {
    vec4 prm[GROUP];
    vec3 acc[GROUP];
    bool needDot = false;
    for (int i = 0; i < GROUP; i++) {
      prm[i] = texelFetch(uParams, ivec2(b0 + i, 0), 0);
      acc[i] = vec3(0.0);
      needDot = needDot || prm[i].w == -1.0;
    }
    if (needDot) {
      for (int t = 0; t < uK; t++) {
        vec3 l = texelFetch(uLeft, ivec3(p, t), 0).rgb;
        for (int i = 0; i < GROUP; i++) acc[i] += l * texelFetch(uRight, ivec2(b0 + i, t), 0).rgb;
      }
    }
    for (int i = 0; i < GROUP; i++) {
      vec3 v;
      if (prm[i].w >= 0.0) {
        v = texelFetch(uCols, ivec3(p, int(prm[i].w + 0.5)), 0).rgb;  // the column's scale is in the weights
      } else if (prm[i].w == -1.0) {
        vec3 a = max(acc[i], vec3(0.0));
        if (uBounded == 1) a = min(a, vec3(uBound));
        v = (uInvGamma == 1.0 ? a : pow(a, vec3(uInvGamma))) * uPost;
      } else {
        v = vec3(0.0);
      }
      sum += v * prm[i].xyz;
    }
  }
  outColor = vec4(sum, 1.0);
}
`;

// The relit image with sampled pixels as measured (R, summed on the CPU), and the truth / difference.
export const RESOLVE = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2D;
uniform sampler2D uAccum;
uniform sampler2D uPixIdx;    // H x W: row of the measured pixel values, or -1
uniform sampler2D uMeasured;  // MW x MH: the sampled pixels' values under this lighting
uniform int uMW;
uniform int uEmpty;           // no light: black
out vec4 outColor;
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  vec3 v = uEmpty == 1 ? vec3(0.0) : texelFetch(uAccum, p, 0).rgb;
  float s = texelFetch(uPixIdx, p, 0).r;
  if (s >= 0.0) { int si = int(s + 0.5); v = texelFetch(uMeasured, ivec2(si % uMW, si / uMW), 0).rgb; }
  outColor = vec4(v, 1.0);
}
`;

// Display: zoom and pan, mode (relit / truth / |difference| x 10), exposure, tone map
// (relume.io.images.tone_map_linear: 0 linear, 1 sRGB, 2 ACES filmic).
export const DISPLAY = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2D;
uniform sampler2D uImage;
uniform sampler2D uTruth;
uniform int uMode;
uniform int uChannels;
uniform float uGain;
uniform int uTonemap;
uniform vec2 uCanvas;   // canvas size in pixels
uniform vec2 uPan;      // image pixel at the canvas's top-left corner
uniform float uZoom;    // canvas pixels per image pixel
uniform vec2 uSize;     // W, H
out vec4 outColor;
float srgb(float x) { x = clamp(x, 0.0, 1.0); return x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1.0 / 2.4) - 0.055; }
float aces(float x) { x = max(x, 0.0); return clamp((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0); }
void main() {
  vec2 c = vec2(gl_FragCoord.x, uCanvas.y - gl_FragCoord.y);
  vec2 q = uPan + c / uZoom;
  if (q.x < 0.0 || q.y < 0.0 || q.x >= uSize.x || q.y >= uSize.y) { outColor = vec4(0.16, 0.16, 0.18, 1.0); return; }
  ivec2 p = ivec2(floor(q));
  vec3 v = texelFetch(uImage, p, 0).rgb;
  if (uMode == 1) v = texelFetch(uTruth, p, 0).rgb;
  if (uMode == 2) v = abs(v - texelFetch(uTruth, p, 0).rgb) * 10.0;
  if (uChannels == 1) v = vec3(v.r);
  v *= uGain;
  vec3 o;
  if (uTonemap == 0) o = clamp(v, 0.0, 1.0);
  else if (uTonemap == 1) o = vec3(srgb(v.r), srgb(v.g), srgb(v.b));
  else o = vec3(srgb(aces(v.r)), srgb(aces(v.g)), srgb(aces(v.b)));
  outColor = vec4(o, 1.0);
}
`;
