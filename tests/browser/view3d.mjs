// The 3D view in headless Chromium (WebGL through SwiftShader): terrain from the DSM, live
// objects at their projected screen positions, camera frusta and coverage, synthesized agents
// and clouds, checked from the page's state and from a screenshot's pixels; then the frame
// times at 1400 × 900 with 1000 synthesized agents, and the clouds' shadows (opt-in) in a
// second page. Prints one JSON line with the figures.
import { chromium } from 'playwright-core';
import assert from 'node:assert/strict';

const [url, work] = process.argv.slice(2);
// Chromium as it runs on a machine without a GPU (`chromium --headless --no-sandbox`): WebGL
// through SwiftShader, and the page composited in software. Forcing GPU compositing as well
// (--ignore-gpu-blocklist) would put the compositor on SwiftShader too, which costs every
// frame about 28 ms more at 1400 × 900 on two cores, so it is not done.
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking'],
});
const out = {};
try {
  // How this Chromium draws: the feature list of chrome://gpu (WebGL and Compositing lines).
  const gpuPage = await browser.newPage();
  await gpuPage.goto('chrome://gpu');
  await gpuPage.waitForTimeout(1000);
  const features = await gpuPage.evaluate(() => {
    const view = document.querySelector('info-view');
    const text = (view && view.shadowRoot ? view.shadowRoot : document.body).textContent;
    return text.slice(text.indexOf('Graphics Feature Status'));
  });
  await gpuPage.close();
  out.chromium = {};
  for (const k of ['WebGL', 'Compositing']) {
    const m = features.match(new RegExp(`\\b${k}:\\s*([^*\\n]+)`));
    out.chromium[k.toLowerCase()] = m ? m[1].trim() : null;
  }
  // The panel is 320 px: the 3D canvas is 1400 × 900.
  const page = await browser.newPage({ viewport: { width: 1720, height: 900 } });
  const errors = [];
  page.on('pageerror', e => { errors.push(String(e)); console.error('page error:', String(e)); });
  page.on('console', m => {
    if (process.env.LIVEMAP_DEBUG) console.error('page:', m.text());
    if (m.type() === 'error' && !m.text().startsWith('Failed to load resource')) errors.push(m.text());
  });
  // Failed requests, but for the cloud field before a sky camera's first window (404 by design).
  page.on('response', r => { if (r.status() >= 400 && !r.url().endsWith('/api/v1/clouds')) errors.push(`${r.status()} ${r.url()}`); });
  await page.goto(url + '#view=3d');
  await page.waitForFunction(() => window.livemap3d && window.livemap3d.state().ready, null, { timeout: 60000 });
  try {
    await page.waitForFunction(() => {
      const s = window.livemap3d.state();
      return s.objects >= 1 && Object.keys(s.objectScreen).length >= 1 && s.agents >= 5 && s.clouds.visible && s.frusta >= 1;
    }, null, { timeout: 60000 });
  } catch (e) {
    console.error('3D view state:', JSON.stringify(await page.evaluate(() => window.livemap3d.state())));
    throw e;
  }
  await page.waitForTimeout(1500);
  const s = await page.evaluate(() => window.livemap3d.state());
  out.renderer = s.renderer;
  out.canvas = s.canvas;
  out.terrain = s.terrain;
  out.frusta = s.frusta;
  out.coverage = s.coverage;
  out.objects = s.objects;
  out.agents = s.agents;
  out.clouds = s.clouds;
  assert.match(s.renderer, /SwiftShader/i, 'software WebGL');
  assert.deepEqual(s.canvas, [1400, 900]);
  assert.equal(s.terrain.plane, false, 'terrain from the DSM');
  assert.equal(s.terrain.tiles, 16);
  assert.ok(s.coverage >= 1, 'camera coverage drawn');

  // Pixels of a frame the page draws and reads back at once (gl.readPixels).
  await page.screenshot({ path: `${work}/view3d.png`, clip: { x: 0, y: 0, width: 1400, height: 900 } });
  const pix = await page.evaluate(() => {
    // The objects are checked on a frame without the clouds (which whiten what they cover);
    // the clouds by how many pixels the same view changes with them.
    const cap = window.livemap3d.debug.capture({ clouds: false });
    const withClouds = window.livemap3d.debug.capture({ clouds: true }).rgba;
    const c = { width: cap.width, height: cap.height }, img = cap.rgba;
    let clouded = 0, all = 0;
    for (let i = 0; i < img.length; i += 4 * 97) { all += 1; if (Math.abs(img[i] - withClouds[i]) + Math.abs(img[i + 2] - withClouds[i + 2]) > 12) clouded += 1; }
    const px = (x, y) => { const i = 4 * (y * c.width + x); return [img[i], img[i + 1], img[i + 2]]; };
    const near = (a, b, tol) => a.every((v, i) => Math.abs(v - b[i]) <= tol);
    const bg = [0xcf, 0xd8, 0xe3];
    let terrain = 0, total = 0;
    // The middle of the lower half (the view looks down on the DSM's centre).
    for (let y = Math.round(c.height * 0.5); y < c.height * 0.9; y += 10) {
      for (let x = Math.round(c.width * 0.25); x < c.width * 0.75; x += 10) { total += 1; if (!near(px(x, y), bg, 6)) terrain += 1; }
    }
    // A live object: its class colour (drawn unlit) within 3 px of where the page projects it.
    const colours = { person: [0x6a, 0x3d, 0x9a], car: [0xe3, 0x1a, 0x1c], bicycle: [0x1f, 0x78, 0xb4], unknown: [0x66, 0x66, 0x66] };
    // Only figures in the open can be seen from above (the simulated edge's objects drive a
    // circle that passes under roofs); a building in front may still hide some of those.
    let onScreen = 0, open = 0, found = 0;
    const samples = [];
    for (const [id, [cx, cy, inOpen]] of Object.entries(cap.objectScreen)) {
      if (cx < 3 || cy < 3 || cx > c.width - 4 || cy > c.height - 4) continue;
      onScreen += 1;
      if (!inOpen) continue;
      open += 1;
      const cls = window.livemapData.objects.get(id)?.feature.properties.class;
      const want = colours[cls] || colours.unknown;
      let hit = false;
      for (let dy = -3; dy <= 3 && !hit; ++dy) for (let dx = -3; dx <= 3 && !hit; ++dx) if (near(px(cx + dx, cy + dy), want, 40)) hit = true;
      if (hit) found += 1;
      else samples.push([cls, cx, cy, px(cx, cy)]);
    }
    return { terrainShare: terrain / total, onScreen, open, found, samples: samples.slice(0, 6), clouded: clouded / all };
  });
  out.terrain_share_centre = Math.round(pix.terrainShare * 1000) / 1000;
  out.objects_on_screen = pix.onScreen;
  out.objects_in_open = pix.open;
  out.clouded_share = Math.round(pix.clouded * 1000) / 1000;
  assert.ok(pix.clouded > 0.05, `clouds change only ${pix.clouded} of the pixels`);
  out.objects_found_in_pixels = pix.found;
  assert.ok(pix.terrainShare > 0.95, `terrain covers ${pix.terrainShare} of the middle of the lower half`);
  assert.ok(pix.found >= 1, `no live object found at its projected position (${pix.onScreen} on screen, ${pix.open} in the open; missed: ${JSON.stringify(pix.samples)})`);

  // 1000 synthesized agents: every 2 s the inferred densities are scaled up, by at most 1.6,
  // until 1000 agents run. Agents are spawned towards their targets over tens of seconds, and
  // streets hold fewer than their targets ask once those pass what they can hold, so the targets
  // run ahead of the count; as soon as 1000 run (checked every 0.25 s) the load is held where
  // it is (debug.holdLoad: each segment keeps the agents it has), and the count is sampled
  // while the frames are timed.
  await page.evaluate(() => {
    const d = window.livemap3d.debug;
    window.holdAgents = { samples: [], held: false, log: [], ticks: 0 };
    window.holdAgents.timer = setInterval(() => {
      const h = window.holdAgents, n = window.livemap3d.state().agents;
      if (h.held) { if (++h.ticks % 8 === 0) h.samples.push(n); return; }
      if (n >= 1000) { h.held = true; h.heldAt = d.holdLoad(); return; }
      if (++h.ticks % 8) return;
      h.log = [...h.log.slice(-30), [n, d.synthTargetCount(), Math.round(d.densityScale * 100) / 100]];
      d.densityScale *= Math.min(1.6, Math.max(1.05, 1000 / Math.max(1, n)));
    }, 250);
  });
  try {
    await page.waitForFunction(() => window.holdAgents.held, null, { timeout: 150000, polling: 500 });
  } catch (e) {
    throw new Error(`the synthesized agents did not reach 1000 ([agents, asked by the targets, scale] every 2 s: ${JSON.stringify(await page.evaluate(() => window.holdAgents.log))})`);
  }
  await page.evaluate(() => { window.holdAgents.samples = []; window.livemap3d.show(); });  // restarts the frame-time record
  await page.waitForTimeout(6000);
  const t = await page.evaluate(() => window.livemap3d.state());
  const held = await page.evaluate(() => { clearInterval(window.holdAgents.timer); const h = window.holdAgents; return { samples: h.samples, held_at: h.heldAt, scale: window.livemap3d.debug.densityScale }; });
  await page.screenshot({ path: `${work}/view3d-1000-agents.png`, clip: { x: 0, y: 0, width: 1400, height: 900 } });
  const meanAgents = held.samples.reduce((a, b) => a + b, 0) / Math.max(1, held.samples.length);
  out.load = { density_scale: Math.round(held.scale * 100) / 100, held_at: held.held_at, samples: held.samples, agents: t.agents, agents_mean: Math.round(meanAgents),
               agents_min: Math.min(...held.samples), agents_max: Math.max(...held.samples), frames: t.frames, frame_ms: t.frameMs,
               fps_mean: t.frameMs.mean ? Math.round(10000 / t.frameMs.mean) / 10 : null };
  assert.ok(meanAgents >= 950 && meanAgents <= 1200, `${Math.round(meanAgents)} agents on average while timed, not about 1000`);
  out.load.still = t.still;
  assert.ok(t.still.copied >= t.frames / 2, `the still layers were copied on ${t.still.copied} of ${t.frames} frames of a still camera`);

  // The still layers copied from their render target give the same picture as drawing them:
  // one frame each way, live objects and synthesized agents off (they move between the two).
  const copyCheck = await page.evaluate(() => {
    const d = window.livemap3d.debug, fixed = { objects: false, synth: false };
    d.cacheStill = false;
    const drawn = d.capture(fixed).rgba;
    d.cacheStill = true;
    const copied = d.capture(fixed).rgba;
    let differ = 0;
    for (let i = 0; i < drawn.length; i += 4) if (drawn[i] !== copied[i] || drawn[i + 1] !== copied[i + 1] || drawn[i + 2] !== copied[i + 2]) ++differ;
    return { differ, cached: window.livemap3d.state().still.cached };
  });
  out.still_copy = copyCheck;
  assert.equal(copyCheck.cached, true, 'the second frame copied the still layers');
  assert.equal(copyCheck.differ, 0, `${copyCheck.differ} pixels differ between the still layers drawn and copied`);

  // Cloud shadows (#cloud_shadows=1): the same view of the terrain alone, drawn by a second
  // page with shadows on, is darker where the clouds' shadows fall and nowhere lighter.
  const terrainOnly = { segments: false, cameras: false, coverage: false, objects: false, synth: false, clouds: false };
  const luminance = (layers) => {
    const cap = window.livemap3d.debug.capture(layers);
    const out = [];
    for (let y = 0; y < cap.height; y += 4) for (let x = 0; x < cap.width; x += 4) {
      const k = 4 * (y * cap.width + x);
      out.push(0.299 * cap.rgba[k] + 0.587 * cap.rgba[k + 1] + 0.114 * cap.rgba[k + 2]);
    }
    return out;
  };
  const plain = await page.evaluate(luminance, terrainOnly);
  const shadowPage = await browser.newPage({ viewport: { width: 1720, height: 900 } });
  shadowPage.on('pageerror', e => errors.push(String(e)));
  await shadowPage.goto(url + '#view=3d&cloud_shadows=1');
  await shadowPage.waitForFunction(() => window.livemap3d && window.livemap3d.state().ready && window.livemap3d.state().clouds.visible, null, { timeout: 60000 });
  const shaded = await shadowPage.evaluate(luminance, terrainOnly);
  const shadowState = await shadowPage.evaluate(() => window.livemap3d.state().clouds);
  await shadowPage.screenshot({ path: `${work}/view3d-cloud-shadows.png`, clip: { x: 0, y: 0, width: 1400, height: 900 } });
  await shadowPage.close();  // its frames would share the renderer with the timing below
  let darker = 0, lighter = 0;
  plain.forEach((v, k) => { if (shaded[k] < 0.93 * v) ++darker; else if (shaded[k] > 1.02 * v + 1) ++lighter; });
  out.cloud_shadows = { shadows: shadowState.shadows, cover: shadowState.cover, darker_share: Math.round(1000 * darker / plain.length) / 1000,
                        lighter_share: Math.round(1000 * lighter / plain.length) / 1000 };
  assert.equal(shadowState.shadows, true);
  assert.ok(darker / plain.length > 0.01, `cloud shadows darken ${darker} of ${plain.length} sampled pixels under ${shadowState.cover} cover`);
  assert.ok(lighter / plain.length < 0.001, `cloud shadows lighten ${lighter} sampled pixels`);

  // Frame times while the camera moves (every layer drawn each frame, the terrain from its mesh
  // of half the budget): it turns about the view's centre at 6° a second for 5 s, with the same
  // held load.
  const copiedBefore = await page.evaluate(() => { window.livemap3d.debug.orbitDegPerS = 6; window.livemap3d.show(); return window.livemap3d.state().still.copied; });  // restarts the frame-time record
  await page.waitForTimeout(5000);
  const m = await page.evaluate(() => { window.livemap3d.debug.orbitDegPerS = 0; return window.livemap3d.state(); });
  out.load_moving = { agents: m.agents, frames: m.frames, frame_ms: m.frameMs, fps_mean: m.frameMs.mean ? Math.round(10000 / m.frameMs.mean) / 10 : null,
                      still_copied: m.still.copied - copiedBefore, terrain: m.terrain.moving };
  assert.ok(m.terrain.moving && m.terrain.moving.drawn, 'the moving camera drew the terrain of half the budget');
  assert.ok(out.load_moving.still_copied <= 2, `the still layers were copied on ${out.load_moving.still_copied} frames of a moving camera`);
  assert.deepEqual(errors, [], 'page errors');
  console.log(JSON.stringify(out));
} finally {
  await browser.close();
}
