// What the engine's page set (tests only): every property of every material, light, camera, fog, renderer
// and render target it built that differs from a freshly constructed default object of the same class.
//
// tests/test_threejs_literal.py fails on a property that the export's `pipelines.threejs` section does
// not name, so that the page cannot set anything a user reading the section is not told.

import * as THREE from 'three';

// Identity, bookkeeping and what three.js derives itself (matrices from position/rotation, the parent from
// scene.add): never a setting.
const IGNORE = new Set(['uuid', 'id', 'parent', 'children', 'matrix', 'matrixWorld', 'modelViewMatrix', 'normalMatrix',
  'projectionMatrix', 'projectionMatrixInverse', 'matrixWorldInverse', '_listeners', 'userData', 'version', 'image',
  'source', 'mipmaps', 'onBuild', 'onBeforeRender', 'onBeforeCompile']);
const VALUES = ['isColor', 'isVector2', 'isVector3', 'isVector4', 'isEuler', 'isQuaternion'];

function walk(a, b, path, out, depth) {
  const keys = new Set([...Object.getOwnPropertyNames(a), ...(b ? Object.getOwnPropertyNames(b) : [])]);
  for (const key of keys) {
    if (IGNORE.has(key)) continue;
    let x, y;
    try { x = a[key]; y = b ? b[key] : undefined; } catch (e) { continue; }
    if (typeof x === 'function' || typeof y === 'function') continue;
    const name = path ? `${path}.${key}` : key;
    if (x && typeof x === 'object' && VALUES.some((v) => x[v])) {
      if (!y || JSON.stringify(x.toArray()) !== JSON.stringify(y.toArray())) out.push(name);
    } else if (x && typeof x === 'object' && y && typeof y === 'object') {
      if (depth < 4) walk(x, y, name, out, depth + 1);
    } else if (x !== y && !(Number.isNaN(x) && Number.isNaN(y))) {
      out.push(name);
    }
  }
  return out;
}

// The renderer's settings through its accessors (its own fields are mostly GL state and caches).
function rendererSettings(renderer) {
  return {
    toneMapping: renderer.toneMapping, toneMappingExposure: renderer.toneMappingExposure,
    outputColorSpace: renderer.outputColorSpace, autoClear: renderer.autoClear,
    autoClearColor: renderer.autoClearColor, autoClearDepth: renderer.autoClearDepth,
    autoClearStencil: renderer.autoClearStencil, sortObjects: renderer.sortObjects,
    localClippingEnabled: renderer.localClippingEnabled, clippingPlanes: renderer.clippingPlanes.length,
    shadowMap: { enabled: renderer.shadowMap.enabled, type: renderer.shadowMap.type,
                 autoUpdate: renderer.shadowMap.autoUpdate },
    pixelRatio: renderer.getPixelRatio(), size: renderer.getSize(new THREE.Vector2()),
    clearColor: renderer.getClearColor(new THREE.Color()), clearAlpha: renderer.getClearAlpha(),
    contextAttributes: { ...renderer.getContext().getContextAttributes() },
  };
}

// [{object, property}] for `built` (render.js's build: renderer, scene, camera, target, materials, ambient, lights).
export function differences(built, mode, classes) {
  const out = [];
  const add = (object, list) => { for (const property of list) out.push({ object, property }); };
  for (const [name, material] of Object.entries(built.materials)) {
    add(`materials.${name}`, walk(material, new classes[mode.material](), '', [], 0));
  }
  add('ambient', walk(built.ambient, new THREE.AmbientLight(), '', [], 0));
  built.lights.forEach((light, i) => add(`lights.${i}`, walk(light, new light.constructor(), '', [], 0)));
  if (built.scene.fog) add('fog', walk(built.scene.fog, new built.scene.fog.constructor(), '', [], 0));
  add('camera', walk(built.camera, new THREE.PerspectiveCamera(), '', [], 0));
  add('renderTarget', walk(built.target, new THREE.WebGLRenderTarget(), '', [], 0));
  const fresh = new THREE.WebGLRenderer({ canvas: document.createElement('canvas') });
  add('renderer', walk(rendererSettings(built.renderer), rendererSettings(fresh), '', [], 0));
  fresh.dispose();
  fresh.forceContextLoss();
  return out;
}
