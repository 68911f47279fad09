// A user's three.js page, written from an export's `pipelines.threejs` section and docs/threejs.md alone
// (no shadecheck code): tests/test_threejs_literal.py renders the built-in scenes with it and judges the
// images. Each step cites the section entry it follows.

import * as THREE from 'three';
import { PLYLoader } from 'three/addons/loaders/PLYLoader.js';

// Every colour: linear sRGB, set with setRGB(r, g, b, THREE.LinearSRGBColorSpace).
const color = (rgb) => new THREE.Color().setRGB(rgb[0], rgb[1], rgb[2], THREE.LinearSRGBColorSpace);

async function render({ export: folder, mode: modeName }) {
  const exported = await (await fetch(folder + 'scene.json')).json();
  const section = exported.pipelines.threejs;
  const mode = section.modes[modeName];
  if (mode.unsupported) throw new Error(mode.unsupported);

  // modes: the class (and where it is), flatShading.
  const Material = mode.import ? (await import(mode.import))[mode.material] : THREE[mode.material];
  const materials = {};
  for (const [name, { parameters: p }] of Object.entries(section.materials)) {
    const m = new Material();
    m.color.setRGB(...p.color, THREE.LinearSRGBColorSpace);
    m.emissive.setRGB(...p.emissive, THREE.LinearSRGBColorSpace);
    if (mode.material === 'MeshPhongMaterial') {  // specular, shininess: MeshPhongMaterial only
      m.specular.setRGB(...p.specular, THREE.LinearSRGBColorSpace);
      m.shininess = p.shininess;
    }
    m.side = THREE[p.side];
    m.fog = p.fog;
    m.flatShading = mode.flatShading;
    materials[name] = m;
  }

  // meshes: PLYLoader, faces wound counter-clockwise about their vertex normals.
  const scene = new THREE.Scene();
  const loader = new PLYLoader();
  for (const object of exported.objects) {
    const geometry = loader.parse(await (await fetch(folder + object.mesh)).arrayBuffer());
    const pos = geometry.attributes.position, nor = geometry.attributes.normal, index = geometry.index.array;
    const a = new THREE.Vector3(), b = new THREE.Vector3(), c = new THREE.Vector3(), n = new THREE.Vector3();
    for (let t = 0; t < index.length; t += 3) {
      a.fromBufferAttribute(pos, index[t]); b.fromBufferAttribute(pos, index[t + 1]); c.fromBufferAttribute(pos, index[t + 2]);
      n.fromBufferAttribute(nor, index[t]).add(new THREE.Vector3().fromBufferAttribute(nor, index[t + 1]))
        .add(new THREE.Vector3().fromBufferAttribute(nor, index[t + 2]));
      if (b.sub(a).cross(c.sub(a)).dot(n) < 0) [index[t], index[t + 1]] = [index[t + 1], index[t]];
    }
    scene.add(new THREE.Mesh(geometry, materials[object.material]));
  }

  // ambient, lights.
  scene.add(new THREE.AmbientLight(color(section.ambient.parameters.color), section.ambient.parameters.intensity));
  for (const { class: kind, parameters: p, unsupported } of section.lights) {
    if (!kind) throw new Error(unsupported);
    if (kind === 'PointLight') {
      const light = new THREE.PointLight(color(p.color), p.intensity, p.distance, p.decay);
      light.position.set(...p.position);
      scene.add(light);
    } else {
      const light = new THREE.DirectionalLight(color(p.color), p.intensity);
      light.position.set(...p.position);
      light.target.position.set(...p.target);
      scene.add(light, light.target);
    }
  }

  // fog.
  const fog = section.fog;
  if (fog) {
    if (!fog.class) throw new Error(fog.unsupported);
    scene.fog = fog.class === 'Fog' ? new THREE.Fog(color(fog.parameters.color), fog.parameters.near, fog.parameters.far)
                                    : new THREE.FogExp2(color(fog.parameters.color), fog.parameters.density);
  }

  // camera.
  const cam = section.camera.parameters;
  const camera = new THREE.PerspectiveCamera(cam.fov, cam.aspect, cam.near, cam.far);
  camera.position.set(...cam.position);
  camera.up.set(...cam.up);
  camera.lookAt(...cam.lookAt);

  // renderer and its render target.
  const r = section.renderer.parameters;
  const renderer = new THREE.WebGLRenderer({ canvas: document.createElement('canvas'), ...r.constructor });
  renderer.toneMapping = THREE[r.toneMapping];
  renderer.outputColorSpace = THREE[r.outputColorSpace];
  renderer.setPixelRatio(r.pixelRatio);
  renderer.setSize(r.size[0], r.size[1], false);
  renderer.setClearColor(color(r.clearColor), r.clearAlpha);
  renderer.shadowMap.enabled = r.shadowMap.enabled;
  const t = r.renderTarget;
  const target = new THREE.WebGLRenderTarget(t.width, t.height, {
    type: THREE[t.type], format: THREE[t.format], colorSpace: THREE[t.colorSpace], minFilter: THREE[t.minFilter],
    magFilter: THREE[t.magFilter], depthBuffer: t.depthBuffer, samples: t.samples });
  target.depthTexture = new THREE.DepthTexture(t.width, t.height, THREE[t.depthTexture.type]);
  renderer.setRenderTarget(target);
  renderer.render(scene, camera);
  const pixels = new Float32Array(t.width * t.height * 4);
  renderer.readRenderTargetPixels(target, 0, 0, t.width, t.height, pixels);

  // Rows bottom first: flip them to the reference's top-first rows.
  const rows = new Float32Array(pixels.length), stride = t.width * 4;
  for (let y = 0; y < t.height; y++) rows.set(pixels.subarray((t.height - 1 - y) * stride, (t.height - y) * stride), y * stride);
  const gl = renderer.getContext();
  const bits = gl.getParameter(gl.SUBPIXEL_BITS);  // the context's grid, for the judge (--subpixel-bits)
  target.dispose();
  renderer.dispose();
  renderer.forceContextLoss();
  return { rows, bits };
}

// The test's harness (validation/interop/threejs/browser.py): one call per render, base64 float32 RGBA back.
window.shadecheckRender = async (request) => {
  try {
    const { rows, bits } = await render(request);
    const bytes = new Uint8Array(rows.buffer);
    let text = '';
    for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
    return { ok: true, pixels: btoa(text), subpixel_bits: bits };
  } catch (error) {
    return { ok: false, error: String(error && error.message || error) };
  }
};
window.shadecheckReady = true;
