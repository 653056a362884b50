// Loads the hub's map page in headless Chromium (Debian's, driven by playwright-core) and checks
// that it renders live data: every road segment drawn, the observed ones coloured, the inferred
// one dashed, the camera markers labelled and told apart, live objects that move between stream
// updates, the street camera's ground coverage, legends, local times, no cloud motion from stills, and a tooltip on hovering a road,
// a camera and an object with every default layer on. Usage: node map_page.mjs URL SCREENSHOT
import { chromium } from 'playwright-core';

const [url, screenshot] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
         '--disable-component-update', '--disable-sync'],
});
const fail = async (msg) => { console.error('FAIL: ' + msg); await browser.close(); process.exit(1); };
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
  const errors = [];
  page.on('pageerror', e => errors.push(String(e)));
  await page.goto(url);
  await page.waitForFunction(() => document.body.dataset.loaded === 'true', null, { timeout: 15000 });
  await page.waitForFunction(() => Number(document.body.dataset.updates || 0) >= 3, null, { timeout: 15000 });
  const data = await page.evaluate(() => ({ ...document.body.dataset }));
  console.log('page reports', JSON.stringify(data));
  if (Number(data.segments) !== 5) await fail(`expected 5 segments drawn, got ${data.segments}`);
  if (Number(data.observed) !== 4) await fail(`expected 4 observed segments, got ${data.observed}`);
  if (Number(data.cameras) !== 2) await fail(`expected 2 camera markers (street and sky), got ${data.cameras}`);
  if (!(Number(data.clouds) >= 0 && Number(data.clouds) <= 1)) await fail(`expected the cloud cover, got ${data.clouds}`);
  if (Number(data.districts) !== 4) await fail(`expected 4 districts, got ${data.districts}`);
  // The simulated street camera's coverage (its CameraInfo, a 16-gon 40 m around the site
  // origin) is drawn; the sky camera sends no ground coverage.
  if (Number(data.coverage) !== 1) await fail(`expected 1 camera coverage polygon, got ${data.coverage}`);
  const rings = await page.evaluate(() => window.livemapDebug.coverageRings());
  if (!rings['sim-0'] || rings['sim-0'].length !== 16) await fail(`coverage of sim-0: ${JSON.stringify(rings)}`);
  const overlay = await page.evaluate(() => [...document.querySelectorAll('img.leaflet-image-layer')].map(i => [i.complete, i.naturalWidth]));
  if (!overlay.some(([done, w]) => done && w > 0)) await fail(`the cloud overlay image did not load: ${JSON.stringify(overlay)}`);
  if (Number(data.objects) < 10) await fail(`expected the 12 live objects, got ${data.objects}`);
  // Live objects move: the same marker is somewhere else a second later.
  const where = () => page.evaluate(() => {
    const paths = [...document.querySelectorAll('.leaflet-overlay-pane canvas')];
    return paths.length;  // canvas renderer: positions are read through Leaflet below
  });
  await where();
  const before = await page.evaluate(() => window.livemapDebug && window.livemapDebug.objectPositions());
  await page.waitForTimeout(1200);
  const after = await page.evaluate(() => window.livemapDebug && window.livemapDebug.objectPositions());
  const moved = Object.keys(before).filter(k => after[k] && (after[k][0] !== before[k][0] || after[k][1] !== before[k][1]));
  if (moved.length === 0) await fail('no live object moved between stream updates');
  console.log(`${moved.length} objects moved`);
  // While the 3D view is shown the hidden 2D map is not drawn (its markers stay put), and when
  // it is shown again it catches up: a marker for every object the page knows, where it is.
  await page.click('#view-switch');
  const hiddenBefore = await page.evaluate(() => window.livemapDebug.objectPositions());
  await page.waitForTimeout(1500);
  const hiddenAfter = await page.evaluate(() => window.livemapDebug.objectPositions());
  if (JSON.stringify(hiddenBefore) !== JSON.stringify(hiddenAfter)) await fail('the hidden 2D map was redrawn while the 3D view was shown');
  const known = await page.evaluate(() => window.livemapDebug.objectData());
  if (JSON.stringify(known) === JSON.stringify(hiddenAfter)) await fail('no object update reached the page while the 3D view was shown');
  await page.click('#view-switch');
  const shown = await page.evaluate(() => ({ markers: window.livemapDebug.objectPositions(), data: window.livemapDebug.objectData() }));
  const keys = o => Object.keys(o).sort().join(',');
  if (keys(shown.markers) !== keys(shown.data) || Object.keys(shown.data).some(k => shown.markers[k][0] !== shown.data[k][0] || shown.markers[k][1] !== shown.data[k][1])) {
    await fail(`the 2D map did not catch up on being shown: ${JSON.stringify(shown)}`);
  }
  const colours = await page.evaluate(() => window.livemapDebug.segmentColours());
  // No camera sees 'quiet': traffic inference gives it an estimate, drawn dashed and coloured
  // by the inferred speed; the four observed ones are solid.
  const dashes = await page.evaluate(() => window.livemapDebug.segmentDashes());
  if (Number(data.inferred) !== 1) await fail(`expected 1 inferred segment, got ${data.inferred}`);
  if (colours['quiet'] === '#bbbbbb' || dashes['quiet'] !== '8 6') await fail(`the inferred segment should be dashed and coloured, is ${colours['quiet']} ${dashes['quiet']}`);
  if (Object.entries(colours).filter(([k, c]) => k !== 'quiet' && c !== '#bbbbbb' && !dashes[k]).length !== 4) await fail('observed segments are not solid and coloured by speed');
  // Footways are coloured by flow, not by a speed that would paint walkers as a jam.
  const modes = await page.evaluate(() => window.livemapDebug.segmentModes());
  if (modes['quiet'] !== 'footway' || modes['seg-0'] !== 'road') await fail(`segment modes from the graph: ${JSON.stringify(modes)}`);
  // A sky camera replaying unrelated stills measures no cloud motion, and the panel says none.
  if (data.cloudMotion !== 'none') await fail(`cloud motion shown from stills: ${data.cloudMotion}`);
  if ((await page.textContent('#clouds')).includes('moving')) await fail('the cloud panel shows a motion no camera measured');
  if (!/UTC[+−]\d\d:\d\d/.test(await page.textContent('#clouds'))) await fail('cloud time is not local time with its UTC offset');
  // Legends for every symbol.
  for (const id of ['#legend', '#legend-people', '#legend-objects', '#legend-cameras']) {
    if (!(await page.$(id))) await fail(`no legend ${id}`);
  }
  const labels = await page.$$eval('.cam-label', els => els.map(e => e.textContent));
  if (!labels.includes('sim-0') || !labels.includes('sky-0')) await fail(`camera labels: ${JSON.stringify(labels)}`);
  if ((await page.$$('.cam-street')).length < 1 || (await page.$$('.cam-sky')).length < 1) await fail('street and sky cameras look the same');

  // With the default layers on (clouds and districts included), hovering a road, a camera and
  // an object each shows its own tooltip.
  const mapBox = await (await page.$('#map')).boundingBox();
  const hover = async (what, x, y, expect) => {
    await page.mouse.move(mapBox.x + 2, mapBox.y + 2);  // away first: a fresh mouseover
    await page.waitForTimeout(150);
    // As a hand would: onto the point, then small moves around it (Leaflet hit-tests the canvas
    // on mouse moves, throttled).
    let shownAt = null;
    for (const [dx, dy] of [[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]]) {
      await page.mouse.move(mapBox.x + x + dx, mapBox.y + y + dy, { steps: 4 });
      try {
        await page.waitForFunction((re) => [...document.querySelectorAll('.leaflet-tooltip')].some(t => new RegExp(re).test(t.textContent)),
                                   expect.source, { timeout: 1000 });
        shownAt = [dx, dy];
        break;
      } catch (e) { /* move a pixel and look again */ }
    }
    if (!shownAt) {
      const shown = await page.$$eval('.leaflet-tooltip', els => els.map(t => t.textContent));
      const under = await page.evaluate(([px, py]) => { const e = document.elementFromPoint(px, py); return e ? `${e.tagName}.${e.className}` : 'nothing'; },
                                        [mapBox.x + x, mapBox.y + y]);
      await page.screenshot({ path: screenshot || 'hover-failure.png' });
      await fail(`hovering ${what} at (${x.toFixed(0)}, ${y.toFixed(0)}) shows no tooltip matching ${expect}: ${JSON.stringify(shown)}; under the pointer: ${under}`);
    }
    console.log(`hover ${what}: tooltip shown (pointer moved ${JSON.stringify(shownAt)} px off the point)`);
  };
  const cams = await page.evaluate(() => window.livemapDebug.cameraPoints());
  await hover('camera sim-0', cams['sim-0'][0], cams['sim-0'][1], /Simulated camera.*street camera/);
  const objs = await page.evaluate(() => window.livemapDebug.objectPoints());
  const [objId, objPt] = Object.entries(objs)[0];
  await hover(`object ${objId}`, objPt[0], objPt[1], /km\/h.*seen/);
  // A point on a road far from every object and camera, so the road is what lies under it.
  const segPts = await page.evaluate(() => window.livemapDebug.segmentPoints());
  const others = [...Object.values(await page.evaluate(() => window.livemapDebug.objectPoints())), ...Object.values(cams)];
  let best = null;
  for (const [id, pts] of Object.entries(segPts)) {
    for (const p of pts) {
      const clear = Math.min(...others.map(o => Math.hypot(o[0] - p[0], o[1] - p[1])));
      if (!best || clear > best.clear) best = { id, p, clear };
    }
  }
  await hover(`segment ${best.id} (${best.clear.toFixed(0)} px from any marker)`, best.p[0], best.p[1],
              new RegExp(best.id === 'quiet' ? 'footway' : 'Road \\d'));
  if (errors.length) await fail('page errors: ' + errors.join('; '));
  if (screenshot) await page.screenshot({ path: screenshot });
  console.log('PASS');
} catch (e) {
  await fail(String(e));
}
await browser.close();
