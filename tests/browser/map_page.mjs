// Loads the hub's map page in headless Chromium (Debian's, driven by playwright-core) and checks
// that it renders live data: every road segment drawn, the observed ones coloured, the inferred
// one dashed, the camera
// marker, live objects that move between stream updates. Usage: node map_page.mjs URL SCREENSHOT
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
  const colours = await page.evaluate(() => window.livemapDebug.segmentColours());
  // No camera sees 'quiet': traffic inference gives it an estimate, drawn dashed and coloured
  // by the inferred speed; the four observed ones are solid.
  const dashes = await page.evaluate(() => window.livemapDebug.segmentDashes());
  if (Number(data.inferred) !== 1) await fail(`expected 1 inferred segment, got ${data.inferred}`);
  if (colours['quiet'] === '#bbbbbb' || dashes['quiet'] !== '8 6') await fail(`the inferred segment should be dashed and coloured, is ${colours['quiet']} ${dashes['quiet']}`);
  if (Object.entries(colours).filter(([k, c]) => k !== 'quiet' && c !== '#bbbbbb' && !dashes[k]).length !== 4) await fail('observed segments are not solid and coloured by speed');
  if (errors.length) await fail('page errors: ' + errors.join('; '));
  if (screenshot) await page.screenshot({ path: screenshot });
  console.log('PASS');
} catch (e) {
  await fail(String(e));
}
await browser.close();
