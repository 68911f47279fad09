// The babylon engine's page: renders one shadecheck export with Babylon.js's StandardMaterial.
//
// Everything comes from the export (scene.json, meshes/*.ply) and its `pipelines.babylon` section: the
// page sets the parameters written there and nothing else, so it does exactly what a user following
// that section does. It draws into a float RenderTargetTexture (linear, HDR, image processing off) and
// hands back the RGBA floats, rows top first. babylon.js (the UMD build, global BABYLON) is loaded once.
'use strict';

const TYPES = { float: [4, 'getFloat32'], float32: [4, 'getFloat32'], double: [8, 'getFloat64'],
                uchar: [1, 'getUint8'], uint8: [1, 'getUint8'], char: [1, 'getInt8'], int8: [1, 'getInt8'],
                ushort: [2, 'getUint16'], uint16: [2, 'getUint16'], short: [2, 'getInt16'], int16: [2, 'getInt16'],
                int: [4, 'getInt32'], int32: [4, 'getInt32'], uint: [4, 'getUint32'], uint32: [4, 'getUint32'] };

// A binary little-endian PLY (the export's meshes): positions, normals, triangle indices.
function parsePly(buffer) {
  const bytes = new Uint8Array(buffer);
  const marker = 'end_header\n';
  let end = -1;
  for (let i = 0; i < Math.min(bytes.length, 65536); i++) {
    if (bytes[i] === 0x65 && new TextDecoder().decode(bytes.subarray(i, i + marker.length)) === marker) { end = i + marker.length; break; }
  }
  if (end < 0) throw new Error('PLY: no end_header');
  const header = new TextDecoder().decode(bytes.subarray(0, end)).split('\n');
  if (!header.includes('format binary_little_endian 1.0')) throw new Error('PLY: not binary_little_endian');
  const elements = [];
  for (const line of header) {
    const w = line.trim().split(/\s+/);
    if (w[0] === 'element') elements.push({ name: w[1], count: parseInt(w[2], 10), props: [] });
    else if (w[0] === 'property') elements[elements.length - 1].props.push(w[1] === 'list' ? { list: true, count: w[2], item: w[3], name: w[4] } : { type: w[1], name: w[2] });
  }
  const view = new DataView(buffer);
  let at = end;
  const out = {};
  for (const el of elements) {
    if (el.name === 'vertex') {
      const names = el.props.map((p) => p.name);
      const positions = new Float32Array(3 * el.count), normals = new Float32Array(3 * el.count);
      for (let v = 0; v < el.count; v++) {
        for (let k = 0; k < el.props.length; k++) {
          const [size, get] = TYPES[el.props[k].type];
          const value = view[get](at, true);
          at += size;
          const j = ['x', 'y', 'z'].indexOf(names[k]), n = ['nx', 'ny', 'nz'].indexOf(names[k]);
          if (j >= 0) positions[3 * v + j] = value;
          if (n >= 0) normals[3 * v + n] = value;
        }
      }
      if (!names.includes('nx')) throw new Error('PLY: the export\'s mesh has no vertex normals');
      out.positions = positions; out.normals = normals;
    } else if (el.name === 'face') {
      const p = el.props[0];
      const [csize, cget] = TYPES[p.count], [isize, iget] = TYPES[p.item];
      const indices = new Uint32Array(3 * el.count);
      for (let f = 0; f < el.count; f++) {
        const n = view[cget](at, true); at += csize;
        if (n !== 3) throw new Error('PLY: a face that is not a triangle');
        for (let k = 0; k < 3; k++) { indices[3 * f + k] = view[iget](at, true); at += isize; }
      }
      out.indices = indices;
    } else {
      throw new Error(`PLY: unexpected element ${el.name}`);
    }
  }
  return out;
}

// Faces wound counter-clockwise about their vertex normals (the front faces, with sideOrientation
// CounterClockWise in a right-handed scene; gl_FrontFacing turns the normal of the others).
function windWithNormals(p, n, f) {
  for (let t = 0; t < f.length; t += 3) {
    const a = 3 * f[t], b = 3 * f[t + 1], c = 3 * f[t + 2];
    const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    const cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
    const s = cx * (n[a] + n[b] + n[c]) + cy * (n[a + 1] + n[b + 1] + n[c + 1]) + cz * (n[a + 2] + n[b + 2] + n[c + 2]);
    if (s < 0) { const keep = f[t]; f[t] = f[t + 1]; f[t + 1] = keep; }
  }
}

// Planted set-up mistakes (tests only): Babylon's two defaults a user forgets to change.
function plant(mistake, mapping) {
  if (!mistake) return;
  if (mistake === 'left-handed') mapping.scene.parameters.useRightHandedSystem = false;
  if (mistake === 'clockwise') mapping.meshes.parameters.sideOrientation = 'Material.ClockWiseSideOrientation';
  // twoSidedLighting left at its default (false): no TWOSIDEDLIGHTING, back faces lit with the normal facing away
  if (mistake === 'one-sided') for (const m of Object.values(mapping.materials)) m.parameters.twoSidedLighting = false;
}

function color3(c) { return new BABYLON.Color3(c[0], c[1], c[2]); }
function vector3(v) { return new BABYLON.Vector3(v[0], v[1], v[2]); }
function constant(path) {  // "Material.CounterClockWiseSideOrientation" → BABYLON.Material.CounterClockWiseSideOrientation
  return path.split('.').reduce((o, k) => o[k], BABYLON);
}

function toBase64(bytes) {
  let out = '';
  for (let i = 0; i < bytes.length; i += 0x8000) out += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(out);
}

async function render(request) {
  const t0 = performance.now();
  const base = request.export;
  const description = await (await fetch(base + 'scene.json')).json();
  const mapping = description.pipelines.babylon;
  plant(request.mistake, mapping);
  const mode = mapping.modes[request.mode];
  if (!mode || mode.unsupported) throw new Error(`no ${request.mode} mode: ${mode ? mode.unsupported : 'unknown mode'}`);
  if (mapping.unsupported.length) throw new Error('Babylon.js cannot draw this scene: ' + mapping.unsupported.join('; '));
  const { width, height } = description.camera;

  const canvas = document.createElement('canvas');  // a fresh WebGL context per render
  canvas.width = width; canvas.height = height;
  const ep = mapping.engine.parameters;
  const engine = new BABYLON.Engine(canvas, ep.antialias, { preserveDrawingBuffer: ep.preserveDrawingBuffer, stencil: false });
  engine.setHardwareScalingLevel(ep.hardwareScalingLevel);
  engine.disableUniformBuffers = ep.disableUniformBuffers;
  engine.setSize(width, height);
  const scene = new BABYLON.Scene(engine);
  const sp = mapping.scene.parameters;
  scene.useRightHandedSystem = sp.useRightHandedSystem;
  scene.ambientColor = color3(sp.ambientColor);
  scene.imageProcessingConfiguration.isEnabled = sp['imageProcessingConfiguration.isEnabled'];
  scene.fogMode = BABYLON.Scene[sp.fogMode];
  scene.shadowsEnabled = sp.shadowsEnabled;
  scene.clearColor = new BABYLON.Color4(...sp.clearColor);

  const materials = {};
  const compileErrors = [];
  for (const [name, m] of Object.entries(mapping.materials)) {
    const p = m.parameters;
    const material = new BABYLON.StandardMaterial(name, scene);
    material.diffuseColor = color3(p.diffuseColor);
    material.specularColor = color3(p.specularColor);
    material.specularPower = p.specularPower;
    material.ambientColor = color3(p.ambientColor);
    material.emissiveColor = color3(p.emissiveColor);
    material.backFaceCulling = p.backFaceCulling;
    material.twoSidedLighting = p.twoSidedLighting;
    material.maxSimultaneousLights = p.maxSimultaneousLights;
    material.sideOrientation = p.sideOrientation;
    material.onError = (effect, errors) => { compileErrors.push(String(errors).slice(0, 400)); };
    materials[name] = material;
  }
  const meshes = [];
  for (const object of description.objects) {
    const ply = parsePly(await (await fetch(base + object.mesh)).arrayBuffer());
    windWithNormals(ply.positions, ply.normals, ply.indices);
    let mesh = new BABYLON.Mesh(object.name, scene);
    const data = new BABYLON.VertexData();
    data.positions = ply.positions; data.normals = ply.normals; data.indices = ply.indices;
    data.applyToMesh(mesh, false);
    mesh.sideOrientation = constant(mapping.meshes.parameters.sideOrientation);
    if (mode.flatShaded) mesh = mesh.convertToFlatShadedMesh();
    mesh.material = materials[object.material];
    meshes.push(mesh);
  }
  for (const light of mapping.lights) {
    const p = light.parameters;
    let l;
    if (light.class === 'PointLight') {
      l = new BABYLON.PointLight(`light${light.index}`, vector3(p.position), scene);
      if (p.range !== undefined) l.range = p.range;
    } else if (light.class === 'DirectionalLight') {
      l = new BABYLON.DirectionalLight(`light${light.index}`, vector3(p.direction), scene);
    } else {
      throw new Error(`light ${light.index}: Babylon.js cannot draw it (${light.unsupported})`);
    }
    l.diffuse = color3(p.diffuse); l.specular = color3(p.specular); l.intensity = p.intensity;
  }
  const c = mapping.camera.parameters;
  const camera = new BABYLON.TargetCamera('camera', vector3(c.position), scene);
  camera.upVector = vector3(c.upVector);
  camera.setTarget(vector3(c.target));
  camera.fovMode = BABYLON.Camera[c.fovMode];
  camera.fov = c.fov;
  camera.minZ = c.minZ; camera.maxZ = c.maxZ;
  scene.activeCamera = camera;

  const r = mapping.renderTarget.parameters;
  const target = new BABYLON.RenderTargetTexture('beauty', { width, height }, scene, {
    generateMipMaps: r.generateMipMaps, type: BABYLON.Constants[r.type],
    samplingMode: BABYLON.Constants[r.samplingMode], generateDepthBuffer: true });
  target.renderList = meshes;
  target.activeCamera = camera;
  target.clearColor = scene.clearColor;
  // whenReadyAsync never resolves when an effect fails to compile: poll for either.
  let ready = false;
  scene.whenReadyAsync().then(() => { ready = true; });
  while (!ready && !compileErrors.length) await new Promise((resolve) => setTimeout(resolve, 20));
  if (compileErrors.length) throw new Error('Babylon.js could not compile its shaders: ' + compileErrors[0]);
  const t1 = performance.now();
  target.render();
  const pixels = await target.readPixels();
  const t2 = performance.now();
  if (!(pixels instanceof Float32Array)) throw new Error('the render target did not read back as Float32Array');
  const gl = engine._gl;
  const debugInfo = gl.getExtension('WEBGL_debug_renderer_info');
  const rows = new Float32Array(pixels.length);  // GL's row 0 is the bottom one: flip
  const stride = width * 4;
  for (let y = 0; y < height; y++) rows.set(pixels.subarray((height - 1 - y) * stride, (height - y) * stride), y * stride);
  const info = {
    pixels: toBase64(new Uint8Array(rows.buffer)),
    subpixel_bits: gl.getParameter(gl.SUBPIXEL_BITS),
    renderer: String(debugInfo ? gl.getParameter(debugInfo.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER)),
    version: String(gl.getParameter(gl.VERSION)), babylon: BABYLON.Engine.Version,
    webgl_version: engine.webGLVersion, float_target: engine.getCaps().textureFloatRender,
    seconds: { setup: (t1 - t0) / 1000, draw_and_read: (t2 - t1) / 1000 },
  };
  target.dispose();
  scene.dispose();
  engine.dispose();
  const lose = gl.getExtension('WEBGL_lose_context');
  if (lose) lose.loseContext();
  return info;
}

window.shadecheckRender = async (request) => {
  try {
    return { ok: true, ...(await render(request)) };
  } catch (error) {
    return { ok: false, error: String(error && error.message || error) };
  }
};
window.shadecheckReady = typeof BABYLON !== 'undefined';
