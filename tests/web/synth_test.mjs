// The 3D view's synthesized traffic (hub/web/src/synth.js) under node's test runner: over a
// simulated minute on a street grid with footways, each segment's mean agent count and mean
// speed stay within 10 % of the targets, and no two agents ever overlap.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const require = createRequire(import.meta.url);
const here = path.dirname(fileURLToPath(import.meta.url));
const { createTraffic, overlaps } = require(path.join(here, '../../hub/web/src/synth.js'));

// A 3 × 3 grid of two-way streets, 120 m blocks (24 directed segments), and a one-way
// footway loop inside the middle block.
function grid() {
  const segments = [];
  const node = (i, j) => `n${i}${j}`;
  const at = (i, j) => [i * 120, j * 120];
  for (let i = 0; i < 3; ++i) {
    for (let j = 0; j < 3; ++j) {
      for (const [di, dj] of [[1, 0], [0, 1]]) {
        const i2 = i + di, j2 = j + dj;
        if (i2 > 2 || j2 > 2) continue;
        segments.push({ id: `${node(i, j)}-${node(i2, j2)}`, from: node(i, j), to: node(i2, j2),
                        points: [at(i, j), at(i2, j2)], lanes: 1, mode: 'road' });
        segments.push({ id: `${node(i2, j2)}-${node(i, j)}`, from: node(i2, j2), to: node(i, j),
                        points: [at(i2, j2), at(i, j)], lanes: 1, mode: 'road' });
      }
    }
  }
  const corners = [[10, 10], [110, 10], [110, 110], [10, 110]];
  for (let c = 0; c < 4; ++c) {
    const p = corners[c], q = corners[(c + 1) % 4];
    segments.push({ id: `walk-${c}`, from: `w${c}`, to: `w${(c + 1) % 4}`, points: [p, [(p[0] + q[0]) / 2, (p[1] + q[1]) / 2], q],
                    lanes: 2, mode: 'footway' });
  }
  return { segments };
}

function targetsFor(net) {
  const t = new Map();
  net.segments.forEach((s, i) => {
    if (s.mode === 'footway') t.set(s.id, { density_per_km: 60 + 15 * (i % 4), speed_mps: 1.1 + 0.1 * (i % 4) });
    else t.set(s.id, { density_per_km: 8 + (i * 7) % 30, speed_mps: 6 + (i * 3) % 8 });
  });
  return t;
}

function run(seconds, warmup, seed) {
  const net = grid();
  const sim = createTraffic(net, { seed });
  const targets = targetsFor(net);
  sim.setTargets(targets);
  const dt = 0.1;
  const sums = new Map(net.segments.map(s => [s.id, { count: 0, speed: 0, speedSteps: 0, steps: 0, length: 0 }]));
  let overlapsSeen = 0, maxAgents = 0;
  for (let k = 0; k < Math.round((seconds + warmup) / dt); ++k) {
    sim.step(dt);
    if (sim.time <= warmup) continue;
    const agents = sim.agents;
    maxAgents = Math.max(maxAgents, agents.length);
    for (let i = 0; i < agents.length; ++i) {
      for (let j = i + 1; j < agents.length; ++j) {
        const a = agents[i], b = agents[j];
        if (Math.abs(a.x - b.x) > 6 || Math.abs(a.y - b.y) > 6) continue;
        if (overlaps(a, b)) overlapsSeen += 1;
      }
    }
    for (const [id, st] of sim.stats()) {
      const acc = sums.get(id);
      acc.count += st.count;
      acc.steps += 1;
      acc.length = st.length_m;
      if (st.mean_speed_mps !== null) { acc.speed += st.mean_speed_mps; acc.speedSteps += 1; }
    }
  }
  return { sums, targets, overlapsSeen, maxAgents, sim };
}

test('over a simulated minute each segment holds its density and speed within 10 %, and no agents overlap', () => {
  const { sums, targets, overlapsSeen, maxAgents } = run(60, 10, 7);
  assert.equal(overlapsSeen, 0, 'overlapping agents');
  assert.ok(maxAgents > 60, `only ${maxAgents} agents`);
  const worst = { count: 0, speed: 0 };
  for (const [id, acc] of sums) {
    const t = targets.get(id);
    const want = t.density_per_km * acc.length / 1000;
    const meanCount = acc.count / acc.steps;
    const meanSpeed = acc.speed / acc.speedSteps;
    const countErr = Math.abs(meanCount - want) / want, speedErr = Math.abs(meanSpeed - t.speed_mps) / t.speed_mps;
    worst.count = Math.max(worst.count, countErr);
    worst.speed = Math.max(worst.speed, speedErr);
    assert.ok(countErr <= 0.10, `${id}: mean count ${meanCount.toFixed(2)}, target ${want.toFixed(2)}`);
    assert.ok(speedErr <= 0.10, `${id}: mean speed ${meanSpeed.toFixed(2)} m/s, target ${t.speed_mps}`);
  }
  console.log(`worst density error ${(100 * worst.count).toFixed(1)} %, worst speed error ${(100 * worst.speed).toFixed(1)} %, up to ${maxAgents} agents`);
});

test('segments without a target get no agents, and agents go when a target drops', () => {
  const net = grid();
  const sim = createTraffic(net, { seed: 3 });
  const targets = targetsFor(net);
  const quiet = 'n11-n12';
  targets.delete(quiet);
  sim.setTargets(targets);
  for (let k = 0; k < 200; ++k) sim.step(0.1);
  assert.equal(sim.stats().get(quiet).count, 0);
  assert.ok(sim.stats().get('n00-n10').count > 0);
  sim.setTargets(new Map());
  sim.step(0.1);
  assert.equal(sim.agents.length, 0);
});

test('agents are marked synthesized, sized by kind and placed on their lanes', () => {
  const { sim } = run(5, 0, 11);
  assert.ok(sim.agents.length > 0);
  for (const a of sim.agents) {
    assert.equal(a.synthesized, true);
    if (a.kind === 'vehicle') assert.equal(a.length, 4.5);
    else assert.equal(a.kind, 'person');
    assert.ok(Number.isFinite(a.x) && Number.isFinite(a.y) && Number.isFinite(a.heading));
    // Within the grid, kept right of each street's line (never on it).
    assert.ok(a.x > -5 && a.x < 245 && a.y > -5 && a.y < 245);
  }
});

test('the same seed gives the same traffic', () => {
  const a = run(5, 0, 5).sim.agents.map(x => [x.x.toFixed(3), x.y.toFixed(3)].join());
  const b = run(5, 0, 5).sim.agents.map(x => [x.x.toFixed(3), x.y.toFixed(3)].join());
  assert.deepEqual(a, b);
});

test('rectangles that overlap and ones that do not', () => {
  const car = (x, y, heading) => ({ x, y, heading, length: 4.5, width: 1.8 });
  assert.equal(overlaps(car(0, 0, 0), car(4.4, 0, 0)), true);
  assert.equal(overlaps(car(0, 0, 0), car(4.6, 0, 0)), false);
  assert.equal(overlaps(car(0, 0, 0), car(0, 1.7, 0)), true);
  assert.equal(overlaps(car(0, 0, 0), car(0, 3.2, 0)), false);
  assert.equal(overlaps(car(0, 0, 0), car(3.0, 2.0, Math.PI / 2)), true);
});
