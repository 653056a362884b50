// The livemap page: road segments coloured by speed, footways and shared (mixed) segments by
// the people on them (observed solid, inferred dashed, no data grey), live anonymous objects,
// labelled street and sky camera markers with their state, and the ground each street camera
// covers (its CameraInfo: occlusion by the DSM included). Data: GET /api/v1/segments,
// /api/v1/cameras, /api/v1/objects, then the live stream (/api/v1/stream, Server-Sent Events);
// the cloud layer (GET /api/v1/clouds as a PNG overlay, cover per district) refreshes every 30 s.
// No tile server is needed: the map works offline on the hub's own data. The page reports what
// it draws in <body data-*> so tests and operators can read it.
'use strict';

const map = L.map('map', { preferCanvas: true, zoomControl: true });
map.setView([0, 0], 2);
L.control.scale({ metric: true, imperial: false }).addTo(map);
// Clouds and districts lie under the roads and objects and take no pointer events, so every
// road, object and camera keeps its tooltip with all layers on. Roads, then objects, share one
// canvas (what is drawn last is hit first); cameras are DOM markers above it.
map.createPane('clouds').style.zIndex = 350;
map.getPane('clouds').style.pointerEvents = 'none';
map.createPane('coverage').style.zIndex = 360;
map.getPane('coverage').style.pointerEvents = 'none';

// Local time with its UTC offset: "18/12/2026, 04:05:12 (UTC+01:00)".
function localTime(iso) {
  if (!iso) return '';
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  const off = -d.getTimezoneOffset();
  const hh = String(Math.floor(Math.abs(off) / 60)).padStart(2, '0'), mm = String(Math.abs(off) % 60).padStart(2, '0');
  return `${d.toLocaleString()} (UTC${off < 0 ? '−' : '+'}${hh}:${mm})`;
}

// What the page knows, shared with the 3D view (view3d.js): it listens for 'change' events.
const livemapData = window.livemapData = {
  segments: new Map(),   // id -> { geometry (GeoJSON LineString, WGS84), props }
  objects: new Map(),    // fused object id -> { feature, received (performance.now() ms) }
  cameras: new Map(),    // id -> /api/v1/cameras entry
  clouds: null,          // the latest /api/v1/clouds field
  scene: null,           // /api/v1/scene
  events: new EventTarget(),
};
const changed = what => livemapData.events.dispatchEvent(new CustomEvent('change', { detail: what }));

const segmentLayers = new Map();   // segment id -> polyline
const segmentProps = new Map();    // segment id -> properties
const objectMarkers = new Map();   // fused object id -> circle marker
const cameraMarkers = new Map();
const coveragePolygons = new Map();  // camera id -> polygon of the ground it covers
let mapShown = true;                 // false while the 3D view hides the 2D map
const staleSegments = new Set();     // segments whose style changed while the map was hidden
let objectsStale = false;            // objects changed while the map was hidden
let fitted = false;

// Cloud layer: the interpolated field as an image overlay, its uncertainty as a second one,
// and the districts with their cover. Toggled in the layer control.
const cloudLayer = L.layerGroup().addTo(map);
const cloudSdLayer = L.layerGroup();
const districtLayer = L.layerGroup().addTo(map);
const coverageLayer = L.layerGroup().addTo(map);
const layers = L.control.layers(null, { 'Camera coverage': coverageLayer, 'Clouds': cloudLayer, 'Cloud uncertainty': cloudSdLayer,
                         'Districts (cloud cover)': districtLayer },
                 { collapsed: false }).addTo(map);
let cloudOverlay = null, cloudSdOverlay = null;

// Footways and mixed segments carry people: coloured by how many pass, not by a speed that
// would read walking as a jam.
const peopleMode = p => p && (p.mode === 'footway' || p.mode === 'mixed');
function flowColour(perHour) {
  if (perHour === undefined || perHour === null) return '#bbbbbb';
  if (perHour >= 600) return '#3f007d';
  if (perHour >= 200) return '#6a51a3';
  if (perHour >= 50) return '#9e9ac8';
  return '#cbc9e2';
}
function unitOf(p) { return (p && p.flow_unit) || 'veh/h'; }

function speedColour(kmh) {
  if (kmh === undefined || kmh === null) return '#bbbbbb';
  if (kmh >= 50) return '#1a9850';
  if (kmh >= 30) return '#fee08b';
  if (kmh >= 15) return '#fc8d59';
  return '#d73027';
}

// Inferred segments (no camera this window) show hub/infer's estimate, dashed, fading as
// their speed's standard deviation grows.
function inferredSpeedKmh(p) { return p && p.traffic ? p.traffic.speed_mps * 3.6 : undefined; }

function segmentStyle(p) {
  if (!p || !p.status || p.status === 'unobserved') return { color: '#bbbbbb', weight: 3, opacity: 0.8, dashArray: null };
  if (p.status === 'inferred') {
    const t = p.traffic || {};
    const rel = t.speed_mps > 0 ? Math.min(1, (t.speed_sd_mps || 0) / t.speed_mps) : 1;
    const colour = peopleMode(p) ? flowColour(t.flow_vph) : speedColour(inferredSpeedKmh(p));
    return { color: colour, weight: 5, opacity: Math.max(0.25, 0.9 - 0.65 * rel), dashArray: '8 6' };
  }
  return { color: peopleMode(p) ? flowColour(p.flow_vph) : speedColour(p.speed_kmh), weight: 6, opacity: 0.95, dashArray: null };
}

// Rebinding a tooltip closes it: live updates change its text in place, so a tooltip stays
// open under the pointer while its object moves and its numbers change.
function tip(layer, html, options) {
  if (layer.getTooltip()) layer.setTooltipContent(html);
  else layer.bindTooltip(html, options);
}

const fixed = (v, digits) => (v === null || v === undefined ? '–' : Number(v).toFixed(digits));
const modeName = { road: 'road', footway: 'footway', cycleway: 'cycleway', mixed: 'shared by people and vehicles' };

function segmentTooltip(id, p) {
  const title = `<b>${(p && p.name) || id}</b>${p && p.mode ? ' · ' + (modeName[p.mode] || p.mode) : ''}`;
  if (!p || !p.status || p.status === 'unobserved') return `${title}<br>no data`;
  const unit = unitOf(p);
  if (p.status === 'inferred' && p.traffic) {
    const t = p.traffic;
    const flow = t.flow_vph === null ? `fewer than ${t.flow_below_vph} ${unit}` : `${fixed(t.flow_vph, 0)} ± ${fixed(t.flow_sd_vph, 0)} ${unit}`;
    return `${title}<br>inferred (no camera): ${flow}, ${fixed(t.speed_mps * 3.6, 1)} ± ${fixed(t.speed_sd_mps * 3.6, 1)} km/h` +
           `<br>at ${localTime(t.t)}`;
  }
  const flow = p.count_below ? `fewer than ${p.count_below} counted` : `${fixed(p.flow_vph, 0)} ${unit}`;
  const classes = p.flow_by_class ? Object.entries(p.flow_by_class).map(([c, f]) => `${c} ${fixed(f, 0)}/h`).join(', ') : '';
  const density = peopleMode(p) ? '' : `, ${fixed(p.density_vpkm, 1)} veh/km`;
  return `${title}<br>observed: ${flow}, ${fixed(p.speed_kmh, 1)} km/h${density}` + (classes ? `<br>${classes}` : '') +
         `<br>updated ${localTime(p.updated)}`;
}

const classColour = { person: '#6a3d9a', bicycle: '#1f78b4', car: '#e31a1c', motorcycle: '#ff7f00',
                      bus: '#33a02c', truck: '#b15928', unknown: '#666666' };

function report() {
  document.body.dataset.segments = String(segmentLayers.size);
  document.body.dataset.observed = String([...segmentProps.values()].filter(p => p && p.status === 'observed').length);
  document.body.dataset.inferred = String([...segmentProps.values()].filter(p => p && p.status === 'inferred').length);
  document.body.dataset.objects = String(livemapData.objects.size);
  document.body.dataset.cameras = String(cameraMarkers.size);
  document.body.dataset.coverage = String(coveragePolygons.size);
}

function fitOnce() {
  if (fitted) return;
  const layers = [...segmentLayers.values(), ...cameraMarkers.values(), ...objectMarkers.values()];
  if (layers.length === 0) return;
  const bounds = L.featureGroup(layers).getBounds();
  if (bounds.isValid()) {
    map.fitBounds(bounds.pad(0.2), { maxZoom: 19 });
    fitted = true;
  }
}

function upsertSegment(id, geometry, props) {
  segmentProps.set(id, props);
  const known = livemapData.segments.get(id);
  livemapData.segments.set(id, { geometry: geometry || (known && known.geometry), props });
  let layer = segmentLayers.get(id);
  if (!layer && geometry && geometry.type === 'LineString') {
    layer = L.polyline(geometry.coordinates.map(c => [c[1], c[0]]), segmentStyle(props)).addTo(map);
    segmentLayers.set(id, layer);
  }
  if (!layer) return;
  if (!mapShown) { staleSegments.add(id); return; }
  layer.setStyle(segmentStyle(props));
  tip(layer, segmentTooltip(id, props), { sticky: true });
}

function upsertObject(f) {
  livemapData.objects.set(f.id, { feature: f, received: performance.now() });
  if (!mapShown) { objectsStale = true; return; }
  drawObject(f);
}

function drawObject(f) {
  const [lon, lat] = f.geometry.coordinates;
  let m = objectMarkers.get(f.id);
  const colour = classColour[f.properties.class] || '#666';
  if (!m) {
    m = L.circleMarker([lat, lon], { radius: 4, color: colour, fillColor: colour, fillOpacity: 0.9, weight: 1 }).addTo(map);
    objectMarkers.set(f.id, m);
  } else {
    m.setLatLng([lat, lon]);
  }
  const p = f.properties;
  const cams = p.cameras || [];
  tip(m, `${p.class}, ${(p.speed_mps * 3.6).toFixed(1)} km/h` + (p.segment ? ` on ${p.segment}` : '') +
         `<br>seen by ${cams.length === 1 ? cams[0] : cams.length + ' cameras: ' + cams.join(', ')}` +
         (p.position_sd_m ? ` ±${fixed(p.position_sd_m.major, 1)} m` : '') + `<br>at ${localTime(p.t)}`);
}

function removeObject(id) {
  livemapData.objects.delete(id);
  if (!mapShown) { objectsStale = true; return; }
  const m = objectMarkers.get(id);
  if (m) { map.removeLayer(m); objectMarkers.delete(id); }
}

// While the 3D view is shown the 2D map is hidden, and it is not drawn: every update would
// repaint its whole canvas (all segments and objects), which costs a software renderer more
// than the 3D frame itself. The page's data stay current; the map catches up when it is shown.
function syncMap() {
  for (const id of staleSegments) {
    const layer = segmentLayers.get(id), props = segmentProps.get(id);
    if (!layer) continue;
    layer.setStyle(segmentStyle(props));
    tip(layer, segmentTooltip(id, props), { sticky: true });
  }
  staleSegments.clear();
  if (!objectsStale) return;
  objectsStale = false;
  for (const [id, m] of [...objectMarkers]) if (!livemapData.objects.has(id)) { map.removeLayer(m); objectMarkers.delete(id); }
  for (const [, o] of livemapData.objects) drawObject(o.feature);
}

// A token given as #token=… (the fragment never reaches the server) reads what its scope
// allows; without one the page shows what the hub serves anonymously (by default aggregates:
// the segments and clouds, no live positions).
const token = new URLSearchParams(location.hash.slice(1)).get('token') || sessionStorage.getItem('livemap-token');
if (token) sessionStorage.setItem('livemap-token', token);
const authorised = token ? { headers: { Authorization: `Bearer ${token}` } } : {};
let objectsAllowed = true;

async function loadSegments() {
  const r = await fetch('/api/v1/segments', authorised);
  const fc = await r.json();
  for (const f of fc.features) upsertSegment(f.id, f.geometry, f.properties);
  changed('segments');
}

async function loadObjects() {
  const r = await fetch('/api/v1/objects', authorised);
  if (r.status === 401 || r.status === 403) {
    objectsAllowed = false;
    document.body.dataset.objects = 'hidden';
    return;
  }
  const fc = await r.json();
  for (const f of fc.features) upsertObject(f);
  changed('objects');
}

// The ground a camera covers, as its edge computed it from the georeferencing table: a light
// polygon under the roads, stronger while the camera is online.
function upsertCoverage(c) {
  const cov = c.geometry && c.geometry.coverage;
  let poly = coveragePolygons.get(c.id);
  if (!cov || cov.type !== 'Polygon') {
    if (poly) { coverageLayer.removeLayer(poly); coveragePolygons.delete(c.id); }
    return;
  }
  const ring = cov.coordinates[0].map(([lon, lat]) => [lat, lon]);
  const style = { pane: 'coverage', color: c.online ? '#2171b5' : '#969696', weight: 1, fillOpacity: c.online ? 0.12 : 0.06,
                  interactive: false };
  // Cameras are polled every 5 s and rarely change: an unchanged polygon is not redrawn.
  const key = JSON.stringify([ring, style]);
  if (!poly) {
    poly = L.polygon(ring, style).addTo(coverageLayer);
    coveragePolygons.set(c.id, poly);
  } else if (poly.livemapKey !== key) {
    poly.setLatLngs(ring);
    poly.setStyle(style);
  }
  poly.livemapKey = key;
}

async function loadCameras() {
  const r = await fetch('/api/v1/cameras', authorised);
  const body = await r.json();
  const list = document.getElementById('cameras');
  list.textContent = '';
  for (const c of body.cameras) {
    livemapData.cameras.set(c.id, c);
    upsertCoverage(c);
    const li = document.createElement('li');
    li.className = c.online ? 'cam-online' : 'cam-offline';
    li.textContent = `${c.online ? '●' : '○'} ${c.name || c.id} — ${c.state || 'never seen'}` +
                     (c.fps ? `, ${c.fps.toFixed(1)} fps` : '') + (c.outbox_depth ? `, outbox ${c.outbox_depth}` : '');
    list.appendChild(li);
    if (c.position) {
      // Street cameras a square, sky cameras a circle; green online, grey offline; labelled.
      const icon = L.divIcon({
        className: `cam-marker cam-${c.role} ${c.online ? 'on' : 'off'}`,
        html: `<span class="cam-symbol"></span><span class="cam-label">${c.id}</span>`,
        iconSize: [16, 16], iconAnchor: [8, 8],
      });
      let m = cameraMarkers.get(c.id);
      if (!m) { m = L.marker([c.position[1], c.position[0]], { icon, keyboard: false }).addTo(map); cameraMarkers.set(c.id, m); }
      // A new icon is a new element (the pointer would leave it): only when the state changed.
      if (m.livemapIconClass !== icon.options.className) { m.setIcon(icon); m.livemapIconClass = icon.options.className; }
      tip(m, `<b>${c.name || c.id}</b><br>${c.role} camera, ${c.online ? 'online' : 'offline'}` +
                    (c.state ? ` (${c.state})` : '') + (c.fps ? `, ${c.fps.toFixed(1)} fps` : '') +
                    (c.last_heartbeat ? `<br>last heard ${localTime(c.last_heartbeat)}` : ''), { direction: 'top', offset: [0, -8] });
    }
  }
  changed('cameras');
}

async function loadClouds() {
  const r = await fetch('/api/v1/clouds', authorised);
  if (r.status === 404) { document.getElementById('clouds').textContent = 'no sky camera has reported'; return; }
  const f = await r.json();
  livemapData.clouds = f;
  changed('clouds');
  const [w, s, e, n] = f.grid.bbox_wgs84;
  const bounds = [[s, w], [n, e]];
  const stamp = encodeURIComponent(f.t);
  if (!cloudOverlay) {
    cloudOverlay = L.imageOverlay(`/api/v1/clouds?format=png&at=${stamp}`, bounds, { opacity: 0.9, interactive: false, pane: 'clouds' }).addTo(cloudLayer);
    cloudSdOverlay = L.imageOverlay(`/api/v1/clouds?format=png&layer=sd&at=${stamp}`, bounds, { opacity: 0.7, interactive: false, pane: 'clouds' }).addTo(cloudSdLayer);
  } else {
    cloudOverlay.setUrl(`/api/v1/clouds?format=png&at=${stamp}`).setBounds(L.latLngBounds(bounds));
    cloudSdOverlay.setUrl(`/api/v1/clouds?format=png&layer=sd&at=${stamp}`).setBounds(L.latLngBounds(bounds));
  }
  // Motion only when a sky camera measured one (velocity_mps is null otherwise).
  const speed = f.velocity_mps ? Math.hypot(f.velocity_mps[0], f.velocity_mps[1]) : null;
  document.getElementById('clouds').textContent =
    `cloud cover ${Math.round(f.cloud_cover * 100)}% from ${f.cameras} sky camera${f.cameras === 1 ? '' : 's'}` +
    (speed !== null ? `, moving ${speed.toFixed(1)} m/s` : '') + ` · ${localTime(f.t)}`;
  document.body.dataset.cloudMotion = speed === null ? 'none' : String(speed);
  document.body.dataset.clouds = String(f.cloud_cover);
  const d = await fetch('/api/v1/clouds/districts', authorised);
  if (d.ok) {
    districtLayer.clearLayers();
    const fc = await d.json();
    // Outlines only, under everything and not interactive; their cover is listed in the panel.
    L.geoJSON(fc, {
      pane: 'clouds', interactive: false,
      style: () => ({ color: '#4a5a78', weight: 1, fill: false, dashArray: '4 4', interactive: false }),
    }).addTo(districtLayer);
    const list = document.getElementById('districts');
    list.textContent = '';
    for (const feat of fc.features) {
      const li = document.createElement('li');
      li.textContent = `${feat.properties.name}: ${Math.round(feat.properties.cloud_cover * 100)}% ` +
                       `(${feat.properties.okta} okta, ± ${Math.round(feat.properties.sd * 100)}%)`;
      list.appendChild(li);
    }
    document.body.dataset.districts = String(fc.features.length);
  }
}

function connectStream() {
  // EventSource cannot send headers: the token goes as access_token (RFC 6750 §2.3).
  const es = new EventSource(token ? `/api/v1/stream?access_token=${encodeURIComponent(token)}` : '/api/v1/stream');
  es.addEventListener('update', ev => {
    const u = JSON.parse(ev.data);
    for (const s of u.segments) upsertSegment(s.id, null, Object.assign({}, segmentProps.get(s.id) || {}, s));
    for (const f of u.objects) upsertObject(f);
    for (const id of u.objects_gone) removeObject(id);
    changed('update');
    document.getElementById('status').textContent = `live · ${localTime(u.t)}`;
    document.body.dataset.updates = String(Number(document.body.dataset.updates || 0) + 1);
    report();
    fitOnce();
  });
  // The browser reconnects with Last-Event-ID and the hub sends what it missed; when that is
  // no longer held the hub says reset: the objects are loaded again from scratch.
  es.addEventListener('reset', () => {
    for (const id of [...livemapData.objects.keys()]) removeObject(id);
    loadObjects().then(report).catch(() => {});
    document.body.dataset.resets = String(Number(document.body.dataset.resets || 0) + 1);
  });
  es.onerror = () => { document.getElementById('status').textContent = 'stream interrupted; reconnecting…'; };
}

// The site's shaded relief (from its DSM) under everything, when the hub has one.
async function loadScene() {
  const r = await fetch('/api/v1/scene', authorised);
  if (!r.ok) return;
  const scene = livemapData.scene = await r.json();
  changed('scene');
  if (!scene.available) return;
  const [w, s, e, n] = scene.relief.bounds_lonlat;
  const relief = L.tileLayer(scene.relief.url, {
    bounds: [[s, w], [n, e]], maxNativeZoom: scene.relief.max_native_zoom, maxZoom: 22, minZoom: 12, zIndex: 1,
    attribution: 'relief from the site DSM',
  }).addTo(map);
  layers.addOverlay(relief, 'Shaded relief (DSM)');
  document.body.dataset.relief = 'true';
}

// A simulated city's truth (GET /api/v1/scene/truth; 404 on a real site): an optional layer
// of thin lines over the segments, coloured by the simulation's speed, whose tooltips set the
// truth beside what the hub says, so a user sees how far to trust the inferred segments.
const truthLayer = L.layerGroup();
const truthLines = new Map();
let truthShown = false;
function truthTooltip(id, t) {
  const p = segmentProps.get(id);
  const hub = !p || !p.status || p.status === 'unobserved' ? 'no data'
    : p.status === 'inferred' && p.traffic ? `inferred ${fixed(p.traffic.flow_vph, 0)} veh/h, ${fixed(p.traffic.speed_mps * 3.6, 1)} km/h`
    : `observed ${fixed(p.flow_vph, 0)} veh/h, ${fixed(p.speed_kmh, 1)} km/h`;
  return `<b>${(p && p.name) || id}</b><br>simulation (last ${fixed(t.window_s, 0)} s): ${fixed(t.flow_vph, 0)} veh/h, ` +
         `${t.speed_mps === null ? '–' : fixed(t.speed_mps * 3.6, 1)} km/h<br>hub: ${hub}`;
}
async function loadTruth() {
  const r = await fetch('/api/v1/scene/truth', authorised);
  if (!r.ok) return false;
  const truth = await r.json();
  for (const t of truth.segments || []) {
    const seg = livemapData.segments.get(t.id);
    if (!seg || !seg.geometry) continue;
    let line = truthLines.get(t.id);
    const latlngs = seg.geometry.coordinates.map(([lon, lat]) => [lat, lon]);
    const style = { color: t.speed_mps === null ? '#ffffff' : speedColour(t.speed_mps * 3.6), weight: 2, opacity: 1, dashArray: '2 3' };
    if (!line) {
      line = L.polyline(latlngs, style).addTo(truthLayer);
      truthLines.set(t.id, line);
    } else {
      line.setStyle(style);
    }
    tip(line, truthTooltip(t.id, t), { sticky: true });
  }
  document.body.dataset.truth = String(truthLines.size);
  return true;
}
map.on('overlayadd', e => { if (e.layer === truthLayer) loadTruth().catch(() => {}); });

// 2D / 3D: the 3D view (view3d.js, three.js) draws into #view3d; #view=3d opens it.
const viewButton = document.getElementById('view-switch');
function setView(v) {
  const three = v === '3d';
  document.body.classList.toggle('view-3d', three);
  viewButton.textContent = three ? 'Show 2D map' : 'Show 3D view';
  document.body.dataset.view = three ? '3d' : '2d';
  mapShown = !three;
  if (three && window.livemap3d) window.livemap3d.show(); else if (window.livemap3d) window.livemap3d.hide();
  if (!three) { map.invalidateSize(); syncMap(); }
}
viewButton.addEventListener('click', () => setView(document.body.dataset.view === '3d' ? '2d' : '3d'));
window.addEventListener('livemap3d-ready', () => setView(new URLSearchParams(location.hash.slice(1)).get('view') || document.body.dataset.view || '2d'));

(async () => {
  try {
    await Promise.all([loadSegments(), loadCameras(), loadObjects(), loadClouds(), loadScene()]);
    if (await loadTruth().catch(() => false)) {
      layers.addOverlay(truthLayer, 'Simulation truth (city demo)');
      document.getElementById('legend-truth').hidden = false;
      truthShown = true;
    }
    report();
    fitOnce();
    document.getElementById('status').textContent = 'loaded';
    document.body.dataset.loaded = 'true';
  } catch (e) {
    document.getElementById('status').textContent = 'cannot reach the hub: ' + e;
  }
  if (objectsAllowed) {
    connectStream();
  } else {
    document.getElementById('status').textContent = 'aggregates only: live positions need a token with scope objects (#token=…)';
  }
  setInterval(() => loadCameras().then(report).catch(() => {}), 5000);
  setInterval(() => loadClouds().catch(() => {}), 30000);
  setInterval(() => { if (truthShown && map.hasLayer(truthLayer)) loadTruth().catch(() => {}); }, 10000);
  // Inferred segments change every traffic window; without the stream, observed ones too.
  setInterval(() => loadSegments().then(report).catch(() => {}), objectsAllowed ? 15000 : 5000);
})();

// Read-only views for tests and for operators poking at the page from the console.
window.livemapDebug = {
  objectPositions: () => Object.fromEntries([...objectMarkers].map(([id, m]) => [id, [m.getLatLng().lat, m.getLatLng().lng]])),
  // What the page knows of the objects (drawn on the 2D map only while it is shown).
  objectData: () => Object.fromEntries([...livemapData.objects].map(([id, o]) => [id, [o.feature.geometry.coordinates[1], o.feature.geometry.coordinates[0]]])),
  segmentColours: () => Object.fromEntries([...segmentLayers].map(([id, l]) => [id, l.options.color])),
  segmentDashes: () => Object.fromEntries([...segmentLayers].map(([id, l]) => [id, l.options.dashArray])),
  segmentModes: () => Object.fromEntries([...segmentProps].map(([id, p]) => [id, p && p.mode])),
  // Container pixels: of points along each segment, of each camera, of each object.
  segmentPoints: () => Object.fromEntries([...segmentLayers].map(([id, l]) => {
    const pts = l.getLatLngs().map(ll => map.latLngToContainerPoint(ll));
    const out = [];
    for (let i = 0; i + 1 < pts.length; ++i) {
      for (const t of [0.2, 0.35, 0.5, 0.65, 0.8]) out.push([pts[i].x + t * (pts[i + 1].x - pts[i].x), pts[i].y + t * (pts[i + 1].y - pts[i].y)]);
    }
    return [id, out];
  })),
  coverageRings: () => Object.fromEntries([...coveragePolygons].map(([id, p]) => [id, p.getLatLngs()[0].map(ll => [ll.lat, ll.lng])])),
  cameraPoints: () => Object.fromEntries([...cameraMarkers].map(([id, m]) => { const p = map.latLngToContainerPoint(m.getLatLng()); return [id, [p.x, p.y]]; })),
  objectPoints: () => Object.fromEntries([...objectMarkers].map(([id, m]) => { const p = map.latLngToContainerPoint(m.getLatLng()); return [id, [p.x, p.y]]; })),
};
