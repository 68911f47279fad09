// The threejs engine's page: renders one shadecheck export with three.js's own materials.
//
// Everything comes from the export (scene.json, meshes/*.ply) and its `pipelines.threejs` section:
// the page sets the parameters written there and nothing else, so it does exactly what a user
// following that section does (tests/test_threejs_literal.py lists, through inspect.js, every property
// it set that differs from three.js's defaults and fails on one the section does not name). It draws into a FloatType render target (linear, HDR, no tone
// mapping: those apply only to the canvas) and hands back the RGBA floats, rows top first.

import * as THREE from 'three';
import { PLYLoader } from 'three/addons/loaders/PLYLoader.js';
import { MeshGouraudMaterial } from 'three/addons/materials/MeshGouraudMaterial.js';
import { differences } from './inspect.js';

const MATERIALS = { MeshPhongMaterial: THREE.MeshPhongMaterial, MeshLambertMaterial: THREE.MeshLambertMaterial,
                    MeshGouraudMaterial };

function linear(rgb) {
  return new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.LinearSRGBColorSpace);
}

// Planted set-up mistakes (tests only): each is one wrong parameter a user could set by hand.
function plant(mistake, mapping) {
  if (!mistake) return;
  for (const light of mapping.lights) {
    if (!light.parameters) continue;
    if (mistake === 'intensity-pi') light.parameters.intensity *= Math.PI;
    if (mistake === 'decay' && light.class === 'PointLight') light.parameters.decay = light.parameters.decay === 2 ? 1 : 2;
  }
  for (const m of Object.values(mapping.materials)) {
    if (mistake === 'shininess') m.parameters.shininess *= 2;
  }
  for (const mode of Object.values(mapping.modes)) {
    if (mistake === 'flat-shading-off' && mode.flatShading) mode.flatShading = false;
  }
  // Not a mistake: the canvas's colour space, which must leave a render target's linear values alone.
  if (mistake === 'output-srgb') mapping.renderer.parameters.outputColorSpace = 'SRGBColorSpace';
}

// Faces wound counter-clockwise about their vertex normals: three.js takes a triangle's side from its
// winding (gl_FrontFacing) and flips the normal of back faces (DoubleSide).
function windWithNormals(geometry) {
  const index = geometry.index;
  if (!index) return;
  const p = geometry.attributes.position.array, n = geometry.attributes.normal.array, f = index.array;
  for (let t = 0; t < f.length; t += 3) {
    const a = 3 * f[t], b = 3 * f[t + 1], c = 3 * f[t + 2];
    const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    const cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
    const s = cx * (n[a] + n[b] + n[c]) + cy * (n[a + 1] + n[b + 1] + n[c + 1]) + cz * (n[a + 2] + n[b + 2] + n[c + 2]);
    if (s < 0) { const keep = f[t]; f[t] = f[t + 1]; f[t + 1] = keep; }
  }
  index.needsUpdate = true;
}

function toBase64(bytes) {
  let out = '';
  for (let i = 0; i < bytes.length; i += 0x8000) out += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(out);
}

// Sets `parameters[key]` on `object` where the object has that property: a Color from its linear sRGB
// components, a Vector3 from its array, a constant by its name (THREE.DoubleSide …), anything else as it is.
function set(object, parameters, key) {
  const value = parameters[key], current = object[key];
  if (current && current.isColor) current.setRGB(value[0], value[1], value[2], THREE.LinearSRGBColorSpace);
  else if (current && current.isVector3) current.fromArray(value);
  else if (typeof value === 'string' && value in THREE) object[key] = THREE[value];
  else object[key] = value;
}

function setAll(object, parameters, skip = []) {
  for (const key of Object.keys(parameters)) if (key in object && !skip.includes(key)) set(object, parameters, key);
}

// The scene, camera, renderer and render target exactly as the section states them.
async function build(request, description, mapping, mode) {
  const base = request.export;
  const r = mapping.renderer.parameters;
  const canvas = document.createElement('canvas');  // a fresh WebGL context per render
  const renderer = new THREE.WebGLRenderer({ canvas, ...r.constructor });
  renderer.toneMapping = THREE[r.toneMapping];
  renderer.outputColorSpace = THREE[r.outputColorSpace];
  renderer.setPixelRatio(r.pixelRatio);
  renderer.setSize(r.size[0], r.size[1], false);
  renderer.setClearColor(linear(r.clearColor), r.clearAlpha);
  renderer.shadowMap.enabled = r.shadowMap.enabled;

  const scene = new THREE.Scene();
  const loader = new PLYLoader();
  const materials = {};
  for (const [name, m] of Object.entries(mapping.materials)) {
    const material = new MATERIALS[mode.material]();
    setAll(material, m.parameters);  // specular and shininess exist on MeshPhongMaterial only
    material.flatShading = mode.flatShading;
    materials[name] = material;
  }
  for (const object of description.objects) {
    const geometry = loader.parse(await (await fetch(base + object.mesh)).arrayBuffer());
    windWithNormals(geometry);
    scene.add(new THREE.Mesh(geometry, materials[object.material]));
  }
  const ambient = new THREE.AmbientLight();
  setAll(ambient, mapping.ambient.parameters);
  scene.add(ambient);
  const lights = [];
  for (const light of mapping.lights) {
    if (!light.class) throw new Error(`light ${light.index}: three.js cannot draw it (${light.unsupported})`);
    const l = new THREE[light.class]();
    setAll(l, light.parameters, ['target']);
    if (light.parameters.target) {
      l.target.position.fromArray(light.parameters.target);
      scene.add(l.target);
    }
    scene.add(l);
    lights.push(l);
  }
  if (mapping.fog !== null) {
    const p = mapping.fog.parameters;
    scene.fog = new THREE[mapping.fog.class]();
    setAll(scene.fog, p);
  }
  const c = mapping.camera.parameters;
  const camera = new THREE.PerspectiveCamera(c.fov, c.aspect, c.near, c.far);
  camera.position.fromArray(c.position);
  camera.up.fromArray(c.up);
  camera.lookAt(new THREE.Vector3().fromArray(c.lookAt));
  camera.updateMatrixWorld();

  const t = r.renderTarget;
  const target = new THREE.WebGLRenderTarget(t.width, t.height, {
    type: THREE[t.type], format: THREE[t.format], colorSpace: THREE[t.colorSpace], minFilter: THREE[t.minFilter],
    magFilter: THREE[t.magFilter], depthBuffer: t.depthBuffer, samples: t.samples,
  });
  target.depthTexture = new THREE.DepthTexture(t.width, t.height, THREE[t.depthTexture.type]);
  return { renderer, scene, camera, target, materials, ambient, lights };
}

async function render(request) {
  const t0 = performance.now();
  const description = await (await fetch(request.export + 'scene.json')).json();
  const mapping = description.pipelines.threejs;
  plant(request.mistake, mapping);
  const mode = mapping.modes[request.mode];
  if (!mode || mode.unsupported) throw new Error(`no ${request.mode} mode: ${mode ? mode.unsupported : 'unknown mode'}`);
  const { width, height } = description.camera;
  const built = await build(request, description, mapping, mode);
  const { renderer, scene, camera, target } = built;
  // Tests only: every property of what was built that differs from a freshly constructed default object,
  // taken before rendering (three.js then writes its own uniforms and caches into the objects).
  const inspected = request.inspect ? differences(built, mode, MATERIALS) : null;
  const shaderErrors = [];
  renderer.debug.onShaderError = (gl, program, vs, fs) => {
    shaderErrors.push((gl.getProgramInfoLog(program) || '') + ' ' + (gl.getShaderInfoLog(fs) || '') + ' ' +
                      (gl.getShaderInfoLog(vs) || ''));
  };
  const gl = renderer.getContext();
  const t1 = performance.now();
  renderer.setRenderTarget(target);
  renderer.render(scene, camera);
  const pixels = new Float32Array(width * height * 4);
  renderer.readRenderTargetPixels(target, 0, 0, width, height, pixels);
  renderer.setRenderTarget(null);
  const t2 = performance.now();
  if (shaderErrors.length) throw new Error('three.js could not compile its shaders: ' + shaderErrors.join(' | ').slice(0, 600));
  const debugInfo = gl.getExtension('WEBGL_debug_renderer_info');
  const rows = new Float32Array(pixels.length);  // GL's row 0 is the bottom one: flip
  const stride = width * 4;
  for (let y = 0; y < height; y++) rows.set(pixels.subarray((height - 1 - y) * stride, (height - y) * stride), y * stride);
  const info = {
    pixels: toBase64(new Uint8Array(rows.buffer)),
    subpixel_bits: gl.getParameter(gl.SUBPIXEL_BITS),
    renderer: String(debugInfo ? gl.getParameter(debugInfo.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER)),
    version: String(gl.getParameter(gl.VERSION)),
    three: THREE.REVISION, float_color: renderer.extensions.has('EXT_color_buffer_float'),
    reverse_depth: renderer.capabilities.reverseDepthBuffer,
    programs: renderer.info.programs.length, triangles: renderer.info.render.triangles,
    seconds: { setup: (t1 - t0) / 1000, draw_and_read: (t2 - t1) / 1000 },
  };
  if (inspected) info.differences = inspected;
  target.dispose();
  renderer.dispose();
  renderer.forceContextLoss();
  return info;
}

window.shadecheckRender = async (request) => {
  try {
    return { ok: true, ...(await render(request)) };
  } catch (error) {
    return { ok: false, error: String(error && error.message || error) };
  }
};
window.shadecheckReady = true;
