// The 3D view of the map page (three.js, served by the hub): the site's terrain and buildings
// from its DSM (/api/v1/scene terrain tiles, coloured by height and lit), the live objects as
// figures sized and turned by their records and dead-reckoned between updates, each street
// camera's frustum and ground coverage, the road segments (inferred ones dashed), synthesized
// traffic on the inferred segments (synth.js), and procedural clouds whose cover follows the
// hub's cloud field and drifts with its measured motion. Everything is drawn in the site frame
// (x east, y north, z up, metres); WGS84 positions are mapped by the scene's affine
// (lonlat_to_site). Without a DSM the ground is the plane z = 0. The page's data come from
// app.js (window.livemapData); this module only draws them. State for tests and operators:
// window.livemap3d.state().
import * as THREE from 'three';
import { MapControls } from '/static/three/MapControls.js';
import Delatin from 'delatin';

THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
// Colours are used as given (sRGB) and lighting is baked in: no colour-space conversion, so
// the still layer's pixels can be copied to the screen as they are.
THREE.ColorManagement.enabled = false;
const data = window.livemapData;
const container = document.getElementById('view3d');
const hashParams = new URLSearchParams(location.hash.slice(1));

const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: hashParams.get('preserve') === '1', powerPreference: 'high-performance' });
renderer.setPixelRatio(1);
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
const scene3 = new THREE.Scene();
scene3.background = new THREE.Color(0xcfd8e3);
const camera = new THREE.PerspectiveCamera(50, 1, 1, 20000);
const controls = new MapControls(camera, renderer.domElement);
controls.maxPolarAngle = Math.PI * 0.47;
controls.enableDamping = false;
// Every material is unlit; the terrain's light (from the south-west, high) is baked in.
const sunDir = new THREE.Vector3(-300, -200, 500).normalize();

let active = false, started = false;
let toSite = null;               // [lon, lat] -> [x, y]
let ground = null;               // { heightAt(x, y), zMin, zMax, extent }
const groups = {};
for (const name of ['terrain', 'segments', 'cameras', 'coverage', 'objects', 'synth', 'clouds']) {
  groups[name] = new THREE.Group();
  groups[name].name = name;
  scene3.add(groups[name]);
}
const counts = { terrainTiles: 0, terrainVertices: 0, segments: 0, frusta: 0, coverage: 0 };
// Raised whenever a still layer (below) changes what it holds.
let stillVersion = 0;
// The terrain's two meshes: the whole budget, and half of it drawn while the camera moves.
let terrainLod = null;

// ------------------------------------------------------------------ ground

function affine(meta) {
  const [[a, b, c], [d, e, f]] = meta.lonlat_to_site.matrix;
  return ([lon, lat]) => [a * lon + b * lat + c, d * lon + e * lat + f];
}

// Heights ground→roofs: the 2D relief's tint (light ground, grey-blue roofs).
function tint(t, out) {
  const k = Math.sqrt(Math.min(1, Math.max(0, t)));
  out.setRGB((239 + (125 - 239) * k) / 255, (234 + (127 - 234) * k) / 255, (223 + (149 - 223) * k) / 255);
  return out;
}

async function buildGround(meta) {
  const [x0, y0, x1, y1] = meta.extent_site;
  if (!meta.available) {
    const g = new THREE.PlaneGeometry(x1 - x0, y1 - y0);
    const m = new THREE.Mesh(g, withCloudShadows(new THREE.MeshBasicMaterial({ color: 0xe9e6dc })));
    m.position.set((x0 + x1) / 2, (y0 + y1) / 2, meta.ground_z || 0);
    groups.terrain.add(m);
    counts.terrainTiles = 1;
    ++stillVersion;
    counts.terrainVertices = 4;
    ground = { heightAt: () => meta.ground_z || 0, zMin: 0, zMax: 0, extent: meta.extent_site, plane: true };
    return;
  }
  const t = meta.terrain;
  // The finest level whose whole grid is at most 257 samples a side (#terrain_level=N asks
  // for another): its tiles are put together into one height grid, and one mesh is made of
  // it by greedy insertion (Garland and Heckbert's, in Delatin): the point of largest error
  // is added until the mesh holds its triangle budget (#terrain_triangles=N), so flat roofs
  // and streets take few triangles and walls many. The default budget, 16 000, holds the
  // largest height error near 5 m (at walls) over central Athens; a software renderer
  // (SwiftShader, 2 cores) spends about half its frame on it.
  let level = 0;
  while (level + 1 < t.levels && (1 << (level + 1)) * (t.samples - 1) + 1 <= 257) ++level;
  if (hashParams.has('terrain_level')) level = Math.min(t.levels - 1, Math.max(0, Number(hashParams.get('terrain_level'))));
  const budget = Number(hashParams.get('terrain_triangles') || 16000);
  const n = t.samples, per = 1 << level, d = t.spacing_m[level];
  const side = per * (n - 1) + 1;
  const grid = new Float32Array(side * side).fill(NaN);
  const [ex0, , , ey1] = t.extent_site;
  const zMin = meta.dsm.z_min, zMax = meta.dsm.z_max;
  const fetches = [];
  for (let row = 0; row < per; ++row) {
    for (let col = 0; col < per; ++col) {
      fetches.push(fetch(t.url.replace('{level}', level).replace('{col}', col).replace('{row}', row)).then(async r => {
        if (!r.ok) return;
        const z = new Float32Array(await r.arrayBuffer());
        for (let j = 0; j < n; ++j) for (let i = 0; i < n; ++i) grid[(row * (n - 1) + j) * side + col * (n - 1) + i] = z[j * n + i];
        counts.terrainTiles += 1;
      }));
    }
  }
  await Promise.all(fetches);
  const filled = Float32Array.from(grid, v => (Number.isNaN(v) ? zMin : v));
  const tin = new Delatin(filled, side, side);
  // While the camera moves the view draws a mesh of half the budget, as 3D map viewers
  // lower their detail in motion (it is a prefix of the same refinement: the first points the
  // greedy insertion chose), and the full mesh once the camera is still.
  const movingBudget = Math.round(budget / 2);
  let moving = null;
  while (tin.triangles.length / 3 < budget && tin.getMaxError() > 0.1) {
    tin.refine();
    if (!moving && tin.triangles.length / 3 >= movingBudget) moving = { coords: Array.from(tin.coords), triangles: Array.from(tin.triangles), error: tin.getMaxError() };
  }
  const maxError = tin.getMaxError();
  const mesh = (coords, triangles) => {
    const nv = coords.length / 2;
    const pos = new Float32Array(nv * 3), col3 = new Float32Array(nv * 3);
    for (let k = 0; k < nv; ++k) {
      const i = coords[2 * k], j = coords[2 * k + 1];
      pos[3 * k] = ex0 + i * d;
      pos[3 * k + 1] = ey1 - j * d;
      pos[3 * k + 2] = filled[j * side + i];
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    // Triangles in Morton (Z) order of their centroids, so that those drawn one after another lie
    // side by side: a software renderer rasterises a draw in batches of triangles, and batches
    // that touch few rows and tiles of the frame cost it about a fifth less over the terrain.
    const morton = (x, y) => { let k = 0; for (let b = 0; b < 12; ++b) k += (((x >> b) & 1) + 2 * ((y >> b) & 1)) * 4 ** b; return k; };
    const nt = triangles.length / 3, key = new Float64Array(nt);
    for (let t = 0; t < nt; ++t) {
      let x = 0, y = 0;
      for (let q = 0; q < 3; ++q) { const a = triangles[3 * t + q]; x += coords[2 * a]; y += coords[2 * a + 1]; }
      key[t] = morton(Math.floor(x / 3), Math.floor(y / 3));
    }
    const order = Array.from({ length: nt }, (_, t) => t).sort((a, b) => key[a] - key[b]);
    const tris = new Uint32Array(3 * nt);
    order.forEach((t, k) => { tris[3 * k] = triangles[3 * t]; tris[3 * k + 1] = triangles[3 * t + 1]; tris[3 * k + 2] = triangles[3 * t + 2]; });
    g.setIndex(new THREE.BufferAttribute(tris, 1));
    g.computeVertexNormals();
    // Colour by height, with the lighting baked in (sky light plus the sun, Lambert): an unlit
    // material costs a software renderer least per pixel.
    const nrm = g.getAttribute('normal');
    const colour = new THREE.Color();
    for (let k = 0; k < nv; ++k) {
      tint((pos[3 * k + 2] - zMin) / Math.max(1, zMax - zMin), colour);
      const lambert = Math.max(0, nrm.getX(k) * sunDir.x + nrm.getY(k) * sunDir.y + nrm.getZ(k) * sunDir.z);
      const shade = 0.55 + 0.25 * nrm.getZ(k) + 0.45 * lambert;
      col3[3 * k] = Math.min(1, colour.r * shade); col3[3 * k + 1] = Math.min(1, colour.g * shade); col3[3 * k + 2] = Math.min(1, colour.b * shade);
    }
    g.setAttribute('color', new THREE.BufferAttribute(col3, 3));
    return new THREE.Mesh(g, withCloudShadows(new THREE.MeshBasicMaterial({ vertexColors: true })));
  };
  const terrainMesh = mesh(tin.coords, tin.triangles);
  terrainMesh.name = `terrain-${level}`;
  groups.terrain.add(terrainMesh);
  const nv = tin.coords.length / 2, tris = tin.triangles;
  if (moving) {
    const coarse = mesh(moving.coords, moving.triangles);
    coarse.name = `terrain-${level}-moving`;
    coarse.visible = false;
    groups.terrain.add(coarse);
    terrainLod = { still: terrainMesh, moving: coarse, triangles: moving.triangles.length / 3, error: moving.error };
  }
  ++stillVersion;
  counts.terrainVertices = nv;
  counts.terrainTriangles = tris.length / 3;
  counts.terrainError = maxError;
  counts.terrainLevel = level;
  // Bilinear height from the loaded level; the lowest height off it.
  const heightAt = (x, y) => {
    const gx = (x - ex0) / d, gy = (ey1 - y) / d;
    const i = Math.floor(gx), j = Math.floor(gy);
    if (i < 0 || j < 0 || i + 1 >= side || j + 1 >= side) return zMin;
    const fx = gx - i, fy = gy - j;
    const v = [grid[j * side + i], grid[j * side + i + 1], grid[(j + 1) * side + i], grid[(j + 1) * side + i + 1]];
    if (v.some(Number.isNaN)) return zMin;
    return (v[0] * (1 - fx) + v[1] * fx) * (1 - fy) + (v[2] * (1 - fx) + v[3] * fx) * fy;
  };
  ground = { heightAt, zMin, zMax, extent: meta.dsm.extent_site, plane: false };
}

// Streets lie lower than the roofs around them: the lowest height within 3 m of a point, so
// a street's line and its figures are not lifted onto an overhanging roof.
function streetHeight(x, y) {
  let z = Infinity;
  for (const [dx, dy] of [[0, 0], [3, 0], [-3, 0], [0, 3], [0, -3]]) z = Math.min(z, ground.heightAt(x + dx, y + dy));
  return z;
}

function placeCamera() {
  const [x0, y0, x1, y1] = ground.extent;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2, size = Math.max(x1 - x0, y1 - y0);
  const zc = ground.plane ? 0 : ground.zMin;
  controls.target.set(cx, cy, zc);
  camera.position.set(cx - 0.15 * size, cy - 0.85 * size, zc + 0.75 * size);
  camera.near = Math.max(0.5, size / 2000);
  camera.far = size * 20;
  camera.updateProjectionMatrix();
  controls.update();
}

// ------------------------------------------------------------------ segments and cameras

// Empties a group and frees what its children held on the GPU (their buffers and materials):
// segments and cameras are redrawn as their data change, for as long as the page is open.
function clearGroup(group) {
  for (const child of group.children) {
    child.geometry?.dispose();
    child.material?.dispose();
  }
  group.clear();
  ++stillVersion;
}

const speedColour = kmh => (kmh === undefined || kmh === null ? 0x999999 : kmh >= 50 ? 0x1a9850 : kmh >= 30 ? 0xe0c045 : kmh >= 15 ? 0xfc8d59 : 0xd73027);

// All segments in two draws: observed and unobserved ones solid, inferred ones dashed (each
// line's own dashes, from its own start), coloured per vertex by speed.
function drawSegments() {
  clearGroup(groups.segments);
  counts.segments = 0;
  const solid = { pos: [], col: [] }, dashed = { pos: [], col: [], dist: [] };
  const colour = new THREE.Color();
  for (const [, s] of data.segments) {
    if (!s.geometry || s.geometry.type !== 'LineString') continue;
    const p = s.props || {};
    const pts = s.geometry.coordinates.map(c => { const [x, y] = toSite(c); return [x, y, streetHeight(x, y) + 0.6]; });
    const inferred = p.status === 'inferred';
    colour.set(inferred ? speedColour(p.traffic ? p.traffic.speed_mps * 3.6 : undefined) : p.status === 'observed' ? speedColour(p.speed_kmh) : 0x9a9a9a);
    const into = inferred ? dashed : solid;
    let along = 0;
    for (let k = 0; k + 1 < pts.length; ++k) {
      const a = pts[k], b = pts[k + 1];
      into.pos.push(...a, ...b);
      into.col.push(colour.r, colour.g, colour.b, colour.r, colour.g, colour.b);
      if (inferred) { into.dist.push(along); along += Math.hypot(b[0] - a[0], b[1] - a[1]); into.dist.push(along); }
    }
    counts.segments += 1;
  }
  for (const [set, material] of [[solid, new THREE.LineBasicMaterial({ vertexColors: true })],
                                 [dashed, new THREE.LineDashedMaterial({ vertexColors: true, dashSize: 4, gapSize: 3 })]]) {
    if (!set.pos.length) continue;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(set.pos, 3));
    g.setAttribute('color', new THREE.Float32BufferAttribute(set.col, 3));
    if (set.dist) g.setAttribute('lineDistance', new THREE.Float32BufferAttribute(set.dist, 1));
    groups.segments.add(new THREE.LineSegments(g, material));
  }
}

// A camera's optical axis from its pose: yaw clockwise from north, pitch up from level.
function cameraAxes(pose) {
  const yaw = THREE.MathUtils.degToRad(pose.yaw_deg), pitch = THREE.MathUtils.degToRad(pose.pitch_deg);
  const roll = THREE.MathUtils.degToRad(pose.roll_deg || 0);
  const f = new THREE.Vector3(Math.sin(yaw) * Math.cos(pitch), Math.cos(yaw) * Math.cos(pitch), Math.sin(pitch));
  const r0 = new THREE.Vector3(Math.cos(yaw), -Math.sin(yaw), 0);
  const u0 = new THREE.Vector3().crossVectors(r0, f);
  const r = r0.clone().multiplyScalar(Math.cos(roll)).addScaledVector(u0, -Math.sin(roll));
  const u = new THREE.Vector3().crossVectors(r, f);
  return { f, r, u };
}

let camerasDrawn = '';
function drawCameras() {
  // The cameras are polled every 5 s and rarely change: redrawn only when they did.
  const key = JSON.stringify([...data.cameras].map(([id, c]) => [id, c.online, c.geometry && c.geometry.geometry_hash,
                                                                  c.geometry && c.geometry.coverage_site_m]));
  if (key === camerasDrawn) return;
  camerasDrawn = key;
  clearGroup(groups.cameras);
  clearGroup(groups.coverage);
  counts.frusta = 0;
  counts.coverage = 0;
  for (const [id, c] of data.cameras) {
    const geo = c.geometry;
    if (!geo) continue;
    const colour = c.online ? 0x08519c : 0x777777;
    if (geo.pose && geo.hfov_deg > 0) {
      const [px, py, pz] = geo.pose.position_site_m;
      const o = new THREE.Vector3(px, py, pz);
      const { f, r, u } = cameraAxes(geo.pose);
      const len = 18, th = Math.tan(THREE.MathUtils.degToRad(geo.hfov_deg / 2)), tv = Math.tan(THREE.MathUtils.degToRad((geo.vfov_deg || geo.hfov_deg * 0.6) / 2));
      const corners = [[1, 1], [-1, 1], [-1, -1], [1, -1]].map(([a, b]) => o.clone().addScaledVector(f, len).addScaledVector(r, a * th * len).addScaledVector(u, b * tv * len));
      const pts = [];
      for (const k of corners) pts.push(o, k);
      for (let i = 0; i < 4; ++i) pts.push(corners[i], corners[(i + 1) % 4]);
      const frustum = new THREE.LineSegments(new THREE.BufferGeometry().setFromPoints(pts), new THREE.LineBasicMaterial({ color: colour }));
      frustum.name = `frustum-${id}`;
      groups.cameras.add(frustum);
      const body = new THREE.Mesh(new THREE.BoxGeometry(1.2, 1.2, 1.2), new THREE.MeshBasicMaterial({ color: colour }));
      body.position.copy(o);
      groups.cameras.add(body);
      counts.frusta += 1;
    }
    const ring = geo.coverage_site_m;
    if (ring && ring.length >= 3) {
      const contour = ring.map(([x, y]) => new THREE.Vector2(x, y));
      const tris = THREE.ShapeUtils.triangulateShape(contour, []);
      const pos = new Float32Array(contour.length * 3);
      contour.forEach((v, k) => { pos[3 * k] = v.x; pos[3 * k + 1] = v.y; pos[3 * k + 2] = streetHeight(v.x, v.y) + 0.3; });
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      g.setIndex(tris.flat());
      const mesh = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ color: 0x2171b5, transparent: true, opacity: c.online ? 0.22 : 0.1,
                                                                   side: THREE.DoubleSide, depthWrite: false }));
      mesh.name = `coverage-${id}`;
      groups.coverage.add(mesh);
      counts.coverage += 1;
    }
  }
}

// ------------------------------------------------------------------ live objects

const classColour = { person: 0x6a3d9a, bicycle: 0x1f78b4, car: 0xe31a1c, motorcycle: 0xff7f00, bus: 0x33a02c, truck: 0xb15928, unknown: 0x666666 };
const MAX_FIGURES = 4096;

// Figures in one batch: every figure's vertices are placed on the CPU into one buffer drawn in
// one call, rather than as instances of a mesh. A software renderer (SwiftShader) runs each
// instance of an instanced draw as a draw of its own, about 25 µs apiece, so a thousand
// instanced boxes cost it more than the whole terrain; a thousand boxes in one buffer cost it
// a few ms. Shapes are unit-sized, standing on z = 0, facing +x: a box (top and four sides,
// no bottom) and a hexagonal prism for people; each face has a fixed shade (top lightest), so
// figures read as solids under an unlit material.
function shapeBox() {
  const v = [], shade = [], idx = [];
  const quad = (a, b, c, d, k) => { const o = v.length / 3; v.push(...a, ...b, ...c, ...d); shade.push(k, k, k, k); idx.push(o, o + 1, o + 2, o, o + 2, o + 3); };
  const x0 = -0.5, x1 = 0.5, y0 = -0.5, y1 = 0.5;
  quad([x0, y0, 1], [x1, y0, 1], [x1, y1, 1], [x0, y1, 1], 1.0);   // top
  quad([x1, y0, 0], [x1, y1, 0], [x1, y1, 1], [x1, y0, 1], 0.82);  // front
  quad([x0, y1, 0], [x0, y0, 0], [x0, y0, 1], [x0, y1, 1], 0.7);   // back
  quad([x0, y0, 0], [x1, y0, 0], [x1, y0, 1], [x0, y0, 1], 0.76);  // right
  quad([x1, y1, 0], [x0, y1, 0], [x0, y1, 1], [x1, y1, 1], 0.64);  // left
  return { v, shade, idx };
}
function shapePrism(sides = 6) {
  const v = [], shade = [], idx = [];
  const at = k => [0.5 * Math.cos(2 * Math.PI * k / sides), 0.5 * Math.sin(2 * Math.PI * k / sides)];
  for (let k = 0; k < sides; ++k) {
    const [ax, ay] = at(k), [bx, by] = at(k + 1), o = v.length / 3, s = 0.66 + 0.18 * Math.abs(Math.cos(Math.PI * (k + 0.5) / sides));
    v.push(ax, ay, 0, bx, by, 0, bx, by, 1, ax, ay, 1);
    shade.push(s, s, s, s);
    idx.push(o, o + 1, o + 2, o, o + 2, o + 3);
  }
  const top = v.length / 3;
  for (let k = 0; k < sides; ++k) { v.push(...at(k), 1); shade.push(1); }
  for (let k = 1; k + 1 < sides; ++k) idx.push(top, top + k, top + k + 1);
  return { v, shade, idx };
}
class FigureBatch {
  constructor(shape, opacity) {
    this.shape = shape;
    const nv = shape.v.length / 3, ni = shape.idx.length;
    this.nv = nv;
    this.ni = ni;
    this.pos = new Float32Array(MAX_FIGURES * nv * 3);
    this.col = new Float32Array(MAX_FIGURES * nv * 3);
    const index = new Uint32Array(MAX_FIGURES * ni);
    for (let f = 0; f < MAX_FIGURES; ++f) for (let k = 0; k < ni; ++k) index[f * ni + k] = f * nv + shape.idx[k];
    const g = new THREE.BufferGeometry();
    this.posAttr = new THREE.BufferAttribute(this.pos, 3).setUsage(THREE.DynamicDrawUsage);
    this.colAttr = new THREE.BufferAttribute(this.col, 3).setUsage(THREE.DynamicDrawUsage);
    g.setAttribute('position', this.posAttr);
    g.setAttribute('color', this.colAttr);
    g.setIndex(new THREE.BufferAttribute(index, 1));
    g.setDrawRange(0, 0);
    this.mesh = new THREE.Mesh(g, new THREE.MeshBasicMaterial({ vertexColors: true, transparent: opacity < 1, opacity }));
    this.mesh.frustumCulled = false;
    this.count = 0;
  }
  // Figure `count`: at (x, y, z), turned by heading (radians from +x), l × w × h metres.
  add(x, y, z, heading, l, w, h, colour) {
    if (this.count >= MAX_FIGURES) return;
    const c = Math.cos(heading), s = Math.sin(heading), { v, shade } = this.shape;
    const r = ((colour >> 16) & 255) / 255, g = ((colour >> 8) & 255) / 255, b = (colour & 255) / 255;
    let o = this.count * this.nv * 3;
    for (let k = 0; k < this.nv; ++k, o += 3) {
      const lx = v[3 * k] * l, ly = v[3 * k + 1] * w;
      this.pos[o] = x + c * lx - s * ly;
      this.pos[o + 1] = y + s * lx + c * ly;
      this.pos[o + 2] = z + v[3 * k + 2] * h;
      this.col[o] = r * shade[k]; this.col[o + 1] = g * shade[k]; this.col[o + 2] = b * shade[k];
    }
    ++this.count;
  }
  // A frame's figures: begin(), add() each, then finish() sends them to the GPU (only their
  // part of the buffers).
  begin() { this.count = 0; }
  finish() {
    this.mesh.geometry.setDrawRange(0, this.count * this.ni);
    for (const a of [this.posAttr, this.colAttr]) {
      a.clearUpdateRanges();
      a.addUpdateRange(0, Math.max(1, this.count) * this.nv * 3);
      a.needsUpdate = true;
    }
  }
}
const liveVehicles = new FigureBatch(shapeBox(), 1), livePeople = new FigureBatch(shapePrism(), 1);
// Synthesized agents: the same figures, light and translucent, apart from the real objects.
const synthVehicles = new FigureBatch(shapeBox(), 0.8), synthPeople = new FigureBatch(shapePrism(), 0.8);
groups.objects.add(liveVehicles.mesh, livePeople.mesh);
groups.synth.add(synthVehicles.mesh, synthPeople.mesh);
const tracks = new Map();   // object id -> dead-reckoning state
const DR_HORIZON_MS = 2000, CORRECT_TAU_MS = 300;
const screen = {};           // object id -> [x, y] canvas pixels, last frame

// A record's position and velocity; on each update the figure moves from where it was drawn
// to the new track over CORRECT_TAU_MS instead of jumping.
function syncTracks(now) {
  for (const [id, o] of data.objects) {
    const f = o.feature, p = f.properties;
    let tr = tracks.get(id);
    if (tr && tr.received === o.received) continue;
    const [x, y] = toSite(f.geometry.coordinates);
    const h = THREE.MathUtils.degToRad(p.heading_deg || 0);
    const v = p.speed_mps || 0;
    const next = { received: o.received, x, y, vx: v * Math.sin(h), vy: v * Math.cos(h), heading: Math.PI / 2 - h, t: now,
                   ex: 0, ey: 0, cls: p.class, l: Math.max(0.3, p.length_m || 0.5), w: Math.max(0.3, p.width_m || 0.5),
                   ht: Math.max(0.5, p.height_m || 1.7) };
    if (tr) { const [dx, dy] = drawn(tr, now); next.ex = dx - x; next.ey = dy - y; }
    tracks.set(id, next);
  }
  for (const id of [...tracks.keys()]) if (!data.objects.has(id)) tracks.delete(id);
}
function drawn(tr, now) {
  const dt = Math.min(now - tr.t, DR_HORIZON_MS);
  const decay = Math.exp(-(now - tr.t) / CORRECT_TAU_MS);
  return [tr.x + tr.vx * dt / 1000 + tr.ex * decay, tr.y + tr.vy * dt / 1000 + tr.ey * decay];
}

function drawObjects(now) {
  syncTracks(now);
  liveVehicles.begin();
  livePeople.begin();
  const rect = renderer.domElement;
  const v3 = new THREE.Vector3();
  for (const k of Object.keys(screen)) delete screen[k];
  for (const [id, tr] of tracks) {
    const [x, y] = drawn(tr, now);
    const z = streetHeight(x, y);
    const colour = classColour[tr.cls] || classColour.unknown;
    if (tr.cls === 'person') livePeople.add(x, y, z, tr.heading, tr.w, tr.w, tr.ht, colour);
    else liveVehicles.add(x, y, z, tr.heading, tr.l, tr.w, tr.ht, colour);
    v3.set(x, y, z + tr.ht / 2).project(camera);
    // Canvas pixel, and whether the figure stands in the open (no roof or canopy over it).
    if (v3.z < 1) screen[id] = [Math.round((v3.x + 1) / 2 * rect.width), Math.round((1 - v3.y) / 2 * rect.height), ground.heightAt(x, y) - z < 1];
  }
  liveVehicles.finish();
  livePeople.finish();
}

// ------------------------------------------------------------------ synthesized traffic

let synth = null, synthTargetsAt = 0;
const debug = {
  densityScale: 1,
  // true: the synthesized traffic keeps its targets (for timing frames at a steady load).
  holdTargets: false,
  // false: the still layers are drawn every frame, not copied from their render target while
  // the camera is still (the picture is the same; tests compare the two).
  cacheStill: true,
  // Degrees a second the camera turns about the view's centre, each frame (0: it stays): a
  // moving camera for timing frames.
  orbitDegPerS: 0,
  // false: the terrain keeps its whole mesh while the camera moves.
  lodMoving: true,
  // Holds the synthesized load where it is: each segment's target becomes the agents it holds
  // now (at its target speed), and the targets are kept, so the count stays put while frames
  // are timed instead of going on towards targets it has not reached yet. Returns the count.
  holdLoad() {
    if (!synth) return 0;
    const targets = new Map();
    for (const [id, st] of synth.stats()) {
      // Half an agent over the count: agents that leave the map at a junction are spawned
      // again only when there is room at an entry, so a target of exactly the count is met
      // a little short of it.
      if (st.count > 0 && st.target) targets.set(id, { density_per_km: (st.count + 0.5) / (st.length_m / 1000), speed_mps: st.target.speed_mps });
    }
    synth.setTargets(targets);
    debug.holdTargets = true;
    return synth.agents.length;
  },
  // Shows or hides a layer: terrain, segments, cameras, coverage, objects, synth, clouds.
  layer(name, visible) { groups[name].userData.on = visible; },
  // Mean time of n renders, each waited for (a one-pixel read), in ms.
  timeRender(n = 10) {
    const gl = renderer.getContext();
    const px = new Uint8Array(4);
    const sync = () => gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);  // waits for the frame
    render(); sync();
    const t0 = performance.now();
    for (let k = 0; k < n; ++k) { render(); sync(); }
    return (performance.now() - t0) / n;
  },
  // Draws a frame and returns its pixels (RGBA, top row first) with the objects' screen
  // positions of that same frame.
  capture(layers = {}) {
    const saved = {};
    for (const [name, on] of Object.entries(layers)) { saved[name] = groups[name].userData.on; groups[name].userData.on = on; }
    const now = performance.now();
    drawObjects(now);
    render();
    for (const [name, on] of Object.entries(saved)) groups[name].userData.on = on;
    const gl = renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const raw = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const rgba = new Uint8Array(w * h * 4);
    for (let y = 0; y < h; ++y) rgba.set(raw.subarray((h - 1 - y) * w * 4, (h - y) * w * 4), y * w * 4);
    return { width: w, height: h, rgba, objectScreen: { ...screen } };
  },
  pixelRatio(r) { renderer.setPixelRatio(r); resize(); },
  // How many synthesized agents the current targets ask for (densityScale included).
  synthTargetCount() {
    if (!synth) return 0;
    let n = 0;
    for (const [, st] of synth.stats()) n += st.target_count;
    return n;
  },
};

function buildSynth() {
  const segments = [];
  for (const [id, s] of data.segments) {
    if (!s.geometry || s.geometry.type !== 'LineString' || !s.props) continue;
    segments.push({ id, from: s.props.from, to: s.props.to, lanes: s.props.lanes || 1, mode: s.props.mode,
                    points: s.geometry.coordinates.map(toSite) });
  }
  synth = window.LivemapSynth.createTraffic({ segments }, { seed: 1 });
  setSynthTargets();
}

// Inferred segments only: density (veh/km) = flow / speed.
function setSynthTargets() {
  const targets = new Map();
  for (const [id, s] of data.segments) {
    const p = s.props;
    if (!p || p.status !== 'inferred' || !p.traffic) continue;
    const { flow_vph: q, speed_mps: v } = p.traffic;
    if (!(q > 0) || !(v > 0.3)) continue;
    targets.set(id, { density_per_km: debug.densityScale * q / (v * 3.6), speed_mps: v });
  }
  synth.setTargets(targets);
}

const synthMs = [];
function drawSynth(dt, now) {
  if (!synth) return;
  const t0 = performance.now();
  if (now - synthTargetsAt > 1000 && !debug.holdTargets) { setSynthTargets(); synthTargetsAt = now; }
  synth.step(Math.min(0.1, dt));
  synthVehicles.begin();
  synthPeople.begin();
  for (const a of synth.agents) {
    const z = streetHeight(a.x, a.y);
    if (a.kind === 'person') synthPeople.add(a.x, a.y, z, a.heading, a.width, a.width, a.height, 0xe6f5ff);
    else synthVehicles.add(a.x, a.y, z, a.heading, a.length, a.width, a.height, 0xd9f0ff);
  }
  synthVehicles.finish();
  synthPeople.finish();
  synthMs.push(performance.now() - t0);
  if (synthMs.length > 600) synthMs.shift();
}

// ------------------------------------------------------------------ clouds

// Fractal value noise at the cloud layer; a pixel is cloud where the noise passes the
// threshold the local density sets (density 0.3: 30 % of the sky covered), drifting with the
// measured motion. The noise is made once, periodic, into a texture (evaluating it per pixel
// costs a software renderer most of a frame); the layer repeats it every NOISE_M metres.
// The layer is drawn 150 m above the highest roof, not at the true cloud base (1-2 km): true
// to scale it would be above any useful view of a district.
const NOISE_PX = 256, NOISE_M = 1200;
function noiseTexture() {
  const out = new Uint8Array(NOISE_PX * NOISE_PX * 4);
  const rand = (() => { let a = 12345; return () => { a = (a + 0x6D2B79F5) >>> 0; let t = Math.imul(a ^ (a >>> 15), a | 1); t ^= t + Math.imul(t ^ (t >>> 7), t | 61); return ((t ^ (t >>> 14)) >>> 0) / 4294967296; }; })();
  const octaves = [4, 8, 16, 32, 64].map(n => ({ n, v: Float32Array.from({ length: n * n }, rand) }));
  const smooth = t => t * t * (3 - 2 * t);
  const values = new Float32Array(NOISE_PX * NOISE_PX);
  let lo = Infinity, hi = -Infinity;
  for (let y = 0; y < NOISE_PX; ++y) {
    for (let x = 0; x < NOISE_PX; ++x) {
      let sum = 0, amp = 0.5;
      for (const { n, v } of octaves) {
        const fx = x / NOISE_PX * n, fy = y / NOISE_PX * n;
        const i = Math.floor(fx), j = Math.floor(fy), u = smooth(fx - i), w = smooth(fy - j);
        const at = (a, b) => v[((b % n) * n) + (a % n)];
        sum += amp * ((at(i, j) * (1 - u) + at(i + 1, j) * u) * (1 - w) + (at(i, j + 1) * (1 - u) + at(i + 1, j + 1) * u) * w);
        amp *= 0.5;
      }
      values[y * NOISE_PX + x] = sum;
      lo = Math.min(lo, sum); hi = Math.max(hi, sum);
    }
  }
  // Ranks, so that the share of texels above a threshold t is 1 - t: cover d needs t = 1 - d.
  const order = Array.from(values.keys()).sort((a, b) => values[a] - values[b]);
  order.forEach((k, r) => { const b = Math.round(255 * r / (order.length - 1)); out.set([b, b, b, 255], 4 * k); });
  const t = new THREE.DataTexture(out, NOISE_PX, NOISE_PX, THREE.RGBAFormat);
  t.wrapS = t.wrapT = THREE.RepeatWrapping;
  t.magFilter = THREE.LinearFilter;
  t.needsUpdate = true;
  return t;
}
const cloudUniforms = {
  uTime: { value: 0 }, uDrift: { value: new THREE.Vector2(0, 0) }, uDensity: { value: null }, uNoise: { value: noiseTexture() },
  uBox: { value: new THREE.Vector4(0, 0, 1, 1) }, uScale: { value: NOISE_M },
};
// GLSL shared by the cloud layer and the shadows it casts: the field's density at a site
// point (vertex stage), and a cloud's opacity (0–1) from the noise and the local density.
const CLOUD_DENSITY_GLSL = `uniform sampler2D uDensity; uniform vec4 uBox;
  float cloudDensity(vec2 site) {
    vec2 uv = clamp((site - uBox.xy) / (uBox.zw - uBox.xy), 0.0, 1.0);
    return texture2D(uDensity, vec2(uv.x, 1.0 - uv.y)).r;
  }`;
const CLOUD_COVER_GLSL = `uniform float uTime; uniform vec2 uDrift; uniform sampler2D uNoise; uniform float uScale;
  float cloudNoise(vec2 site) { return texture2D(uNoise, (site - uDrift * uTime) / uScale).r; }
  float cloudCover(float n, float density) { float thr = 1.0 - density; return smoothstep(thr - 0.03, thr + 0.08, n); }`;
const cloudMaterial = new THREE.ShaderMaterial({
  uniforms: cloudUniforms, transparent: true, depthWrite: false, side: THREE.DoubleSide,
  // The density field is smooth (cells of 100 m or more): it is read at the plane's vertices
  // (two a cell, see updateClouds) and interpolated, so each pixel reads only the noise.
  vertexShader: `${CLOUD_DENSITY_GLSL} varying vec2 vSite; varying float vDensity;
    void main() { vec4 w = modelMatrix * vec4(position, 1.0); vSite = w.xy;
      vDensity = cloudDensity(w.xy);
      gl_Position = projectionMatrix * viewMatrix * w; }`,
  fragmentShader: `${CLOUD_COVER_GLSL} varying vec2 vSite; varying float vDensity;
    void main() {
      float n = cloudNoise(vSite);
      float a = cloudCover(n, vDensity) * 0.8;
      if (a < 0.01) discard;
      float thr = 1.0 - vDensity;
      gl_FragColor = vec4(vec3(0.97 - 0.22 * smoothstep(thr, thr + 0.4, n)), a);
    }`,
});
// Cloud shadows on the ground (#cloud_shadows=1; off by default: they cost the terrain one
// more texture read per pixel): each ground point looks towards the sun (the direction its
// light is baked from) to where that ray meets the cloud layer, and is darkened by the cloud
// there, with the same density, noise, threshold and drift as the layer itself.
const cloudShadows = hashParams.get('cloud_shadows') === '1';
cloudUniforms.uCloudZ = { value: 0 };
cloudUniforms.uSun = { value: sunDir };
cloudUniforms.uShadow = { value: 0 };  // 0 until the cloud field has come
function withCloudShadows(material) {
  if (!cloudShadows) return material;
  material.onBeforeCompile = shader => {
    for (const k of ['uTime', 'uDrift', 'uDensity', 'uNoise', 'uBox', 'uScale', 'uCloudZ', 'uSun', 'uShadow']) shader.uniforms[k] = cloudUniforms[k];
    shader.vertexShader = shader.vertexShader
      .replace('#include <common>', `#include <common>
        ${CLOUD_DENSITY_GLSL} uniform float uCloudZ; uniform vec3 uSun;
        varying vec2 vShadowAt; varying float vShadowDensity;`)
      .replace('#include <project_vertex>', `#include <project_vertex>
        { vec4 wp = modelMatrix * vec4(transformed, 1.0);
          vShadowAt = wp.xy + uSun.xy * (uCloudZ - wp.z) / uSun.z;
          vShadowDensity = cloudDensity(vShadowAt); }`);
    shader.fragmentShader = shader.fragmentShader
      .replace('#include <common>', `#include <common>
        ${CLOUD_COVER_GLSL} uniform float uShadow;
        varying vec2 vShadowAt; varying float vShadowDensity;`)
      .replace('#include <color_fragment>', `#include <color_fragment>
        diffuseColor.rgb *= 1.0 - uShadow * 0.35 * cloudCover(cloudNoise(vShadowAt), vShadowDensity);`);
  };
  return material;
}
const cloudPlane = new THREE.Mesh(new THREE.PlaneGeometry(1, 1), cloudMaterial);
cloudPlane.visible = false;
cloudPlane.renderOrder = 10;
groups.clouds.add(cloudPlane);
const cloudState = { cover: null, drift: [0, 0] };

function updateClouds() {
  const f = data.clouds;
  if (!f || !ground) return;
  const g = f.grid;
  const w = g.width, h = g.height;
  const tex = new Uint8Array(w * h * 4);
  f.density.forEach((v, k) => { const b = Math.round(255 * Math.min(1, Math.max(0, v))); tex.set([b, b, b, 255], 4 * k); });
  if (cloudUniforms.uDensity.value) cloudUniforms.uDensity.value.dispose();
  const t = new THREE.DataTexture(tex, w, h, THREE.RGBAFormat);
  t.magFilter = THREE.LinearFilter;
  t.needsUpdate = true;
  cloudUniforms.uDensity.value = t;
  cloudUniforms.uBox.value.set(g.x0_m, g.y0_m, g.x0_m + w * g.cell_m, g.y0_m + h * g.cell_m);
  const v = f.velocity_mps || [0, 0];
  cloudUniforms.uDrift.value.set(v[0], v[1]);
  const [x0, y0, x1, y1] = ground.extent;
  const size = 4 * Math.max(x1 - x0, y1 - y0);
  const cells = Math.min(64, Math.max(2, Math.ceil(2 * size / g.cell_m)));
  if (cloudPlane.geometry.parameters.widthSegments !== cells) {
    cloudPlane.geometry.dispose();
    cloudPlane.geometry = new THREE.PlaneGeometry(1, 1, cells, cells);
  }
  cloudPlane.scale.set(size, size, 1);
  cloudPlane.position.set((x0 + x1) / 2, (y0 + y1) / 2, (ground.plane ? 0 : ground.zMax) + 150);
  cloudUniforms.uCloudZ.value = cloudPlane.position.z;
  cloudUniforms.uShadow.value = 1;
  cloudPlane.visible = true;
  cloudState.cover = f.cloud_cover;
  cloudState.drift = v;
}

// ------------------------------------------------------------------ still layers

// While the camera is still, the layers that do not move from frame to frame (terrain, road
// segments, camera frusta and coverage) are drawn once into a render target, colour and depth,
// and each frame begins by copying both back with one full-screen pass; what moves (live
// objects, synthesized agents, clouds) is then drawn over them, depth-tested as before. A
// software renderer (SwiftShader, two cores) copies 1400 × 900 in about 10 ms where it draws
// those layers in about 20. While the camera moves, and for STILL_MS after, every layer is
// drawn each frame as usual; a still layer that changes (a traffic update recolours the
// segments) is drawn into the target again on the next frame. With cloud shadows on, the
// terrain moves with the clouds and is drawn every frame.
const STILL_LAYERS = ['terrain', 'segments', 'cameras', 'coverage'];
const STILL_MS = 300;
const still = { target: null, drawnKey: '', cameraKey: '', movedAt: -Infinity, frames: 0, copies: 0 };
const stillCopy = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), new THREE.ShaderMaterial({
  uniforms: { tColour: { value: null }, tDepth: { value: null }, uSize: { value: new THREE.Vector2(1, 1) } },
  vertexShader: 'void main() { gl_Position = vec4(position.xy, 0.0, 1.0); }',
  fragmentShader: `uniform sampler2D tColour; uniform sampler2D tDepth; uniform vec2 uSize;
    void main() { vec2 uv = gl_FragCoord.xy / uSize;
      gl_FragColor = texture2D(tColour, uv); gl_FragDepthEXT = texture2D(tDepth, uv).r; }`,
  depthTest: true, depthFunc: THREE.AlwaysDepth, depthWrite: true,
}));
stillCopy.frustumCulled = false;
stillCopy.renderOrder = -1000;   // first of the opaque draws
stillCopy.visible = false;
scene3.add(stillCopy);

function stillTarget(w, h) {
  if (still.target && still.target.width === w && still.target.height === h) return still.target;
  still.target?.dispose();
  still.target = new THREE.WebGLRenderTarget(w, h, { minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, generateMipmaps: false,
                                                     depthBuffer: true, depthTexture: new THREE.DepthTexture(w, h) });
  still.drawnKey = '';
  return still.target;
}

// Layers a caller switched off (debug.layer) stay off.
function render() {
  for (const g of Object.keys(groups)) groups[g].visible = groups[g].userData.on !== false;
  stillCopy.visible = false;
  camera.updateMatrixWorld();
  const cameraKey = camera.matrixWorld.elements.join(',') + camera.projectionMatrix.elements.join(',');
  const now = performance.now();
  if (cameraKey !== still.cameraKey) { still.cameraKey = cameraKey; still.movedAt = now; }
  const moving = now - still.movedAt < STILL_MS;
  if (terrainLod) { terrainLod.moving.visible = moving && debug.lodMoving; terrainLod.still.visible = !terrainLod.moving.visible; }
  if (!debug.cacheStill || cloudShadows || moving) { renderer.render(scene3, camera); return; }
  const size = renderer.getDrawingBufferSize(new THREE.Vector2());
  const target = stillTarget(size.x, size.y);
  const key = [cameraKey, stillVersion, size.x, size.y, ...STILL_LAYERS.map(n => groups[n].visible)].join('|');
  const movingLayers = Object.keys(groups).filter(n => !STILL_LAYERS.includes(n) && groups[n].visible);
  if (key !== still.drawnKey) {
    for (const n of movingLayers) groups[n].visible = false;
    renderer.setRenderTarget(target);
    renderer.render(scene3, camera);
    renderer.setRenderTarget(null);
    for (const n of movingLayers) groups[n].visible = true;
    still.drawnKey = key;
    ++still.frames;
  }
  for (const n of STILL_LAYERS) groups[n].visible = false;
  const u = stillCopy.material.uniforms;
  u.tColour.value = target.texture;
  u.tDepth.value = target.depthTexture;
  u.uSize.value.set(size.x, size.y);
  stillCopy.visible = true;
  renderer.render(scene3, camera);
  ++still.copies;
}

// ------------------------------------------------------------------ frame loop

const frameTimes = [];
let last = 0, rafId = 0;
function frame(now) {
  if (!active) return;
  rafId = requestAnimationFrame(frame);
  const dt = last ? (now - last) / 1000 : 0;
  if (last) { frameTimes.push(now - last); if (frameTimes.length > 600) frameTimes.shift(); }
  last = now;
  cloudUniforms.uTime.value = now / 1000;
  if (debug.orbitDegPerS && dt > 0) {
    const offset = camera.position.clone().sub(controls.target).applyAxisAngle(THREE.Object3D.DEFAULT_UP, THREE.MathUtils.degToRad(debug.orbitDegPerS * dt));
    camera.position.copy(controls.target).add(offset);
    controls.update();
  }
  drawObjects(now);
  drawSynth(dt, now);
  render();
}

function resize() {
  const w = container.clientWidth || 800, h = container.clientHeight || 600;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = w + 'px';
  renderer.domElement.style.height = h + 'px';
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', () => { if (active) resize(); });

async function start() {
  if (started) return;
  started = true;
  container.appendChild(renderer.domElement);
  while (!data.scene) await new Promise(r => data.events.addEventListener('change', r, { once: true }));
  toSite = affine(data.scene);
  await buildGround(data.scene);
  placeCamera();
  drawSegments();
  drawCameras();
  buildSynth();
  updateClouds();
  data.events.addEventListener('change', ev => {
    if (ev.detail === 'segments') drawSegments();
    else if (ev.detail === 'cameras') drawCameras();
    else if (ev.detail === 'clouds') updateClouds();
  });
  document.body.dataset.view3d = 'ready';
}

const percentile = (xs, q) => { if (!xs.length) return null; const s = [...xs].sort((a, b) => a - b); return s[Math.min(s.length - 1, Math.floor(q * s.length))]; };

window.livemap3d = {
  async show() {
    const running = active;
    active = true;
    resize();
    await start();
    last = 0;
    frameTimes.length = 0;  // a new record of frame times
    if (!running) rafId = requestAnimationFrame(frame);
  },
  // The pending frame is cancelled: a show() soon after must not start a second loop.
  hide() { active = false; cancelAnimationFrame(rafId); },
  debug,
  // What is drawn: for tests (a screenshot is compared against these) and the console.
  state() {
    const gl = renderer.getContext();
    const ext = gl.getExtension('WEBGL_debug_renderer_info');
    return {
      active, ready: document.body.dataset.view3d === 'ready', renderer: ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER),
      canvas: [container.clientWidth, container.clientHeight], drawing_buffer: [renderer.domElement.width, renderer.domElement.height],
      pixel_ratio: renderer.getPixelRatio(),
      terrain: { tiles: counts.terrainTiles, vertices: counts.terrainVertices, triangles: counts.terrainTriangles ?? 2, max_error_m: counts.terrainError ?? 0,
                 level: counts.terrainLevel ?? null, plane: ground ? ground.plane : null,
                 moving: terrainLod ? { triangles: terrainLod.triangles, max_error_m: terrainLod.error, drawn: terrainLod.moving.visible } : null },
      segments: counts.segments, frusta: counts.frusta, coverage: counts.coverage,
      objects: tracks.size, objectScreen: { ...screen },
      agents: synth ? synth.agents.length : 0,
      clouds: { visible: cloudPlane.visible, cover: cloudState.cover, drift_mps: cloudState.drift, shadows: cloudShadows },
      still: { cached: stillCopy.visible, drawn: still.frames, copied: still.copies },
      frames: frameTimes.length,
      synthMs: percentile(synthMs, 0.5),
      frameMs: { p50: percentile(frameTimes, 0.5), p90: percentile(frameTimes, 0.9), p99: percentile(frameTimes, 0.99),
                 mean: frameTimes.length ? frameTimes.reduce((a, b) => a + b, 0) / frameTimes.length : null },
    };
  },
  // Canvas pixel of a site point (x, y, z), or null behind the camera.
  project(x, y, z) {
    const v = new THREE.Vector3(x, y, z).project(camera);
    if (v.z >= 1) return null;
    return [Math.round((v.x + 1) / 2 * renderer.domElement.width), Math.round((1 - v.y) / 2 * renderer.domElement.height)];
  },
};
window.dispatchEvent(new Event('livemap3d-ready'));
