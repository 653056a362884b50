// Synthesized traffic for the 3D view: agents on the segments no camera sees, as many as the
// hub infers (density × length) and as fast (its speed), moving by steering behaviours after
// Reynolds (1999), each kept on its lane:
//   - path following: an agent moves along its lane, the segment's line offset to the right of
//     its direction (both directions of a two-way street side by side);
//   - separation: it keeps a gap to the agent ahead (the intelligent driver model's
//     acceleration, with a hard floor on the gap so two agents never overlap);
//   - arrival: it slows to stop before a junction it may not enter yet: one agent of a kind
//     holds a junction at a time, and the next segment's entry must have room.
// Counts follow the targets: an agent goes on to a next segment that lacks agents, else leaves
// the map at the junction; a segment that lacks agents spawns one at its entry (or in its
// largest gap), one over its target loses the agent nearest its end; a fractional
// target (2.4 vehicles) is met on average by holding ⌈N⌉ for its fraction of each 20 s cycle.
// Each segment's desired speed is scaled by a slow integral controller so that its agents'
// mean speed meets the target despite junction waits. Pure: no DOM, no clock (time is stepped),
// a seeded random generator; node's test runner tests it (tests/web/synth_test.mjs).
(function (root, factory) {
  if (typeof module === 'object' && module.exports) module.exports = factory();
  else root.LivemapSynth = factory();
}(typeof self !== 'undefined' ? self : this, function () {
  'use strict';

  // Small, fast, seeded: mulberry32.
  function random(seed) {
    let a = seed >>> 0;
    return function () {
      a = (a + 0x6D2B79F5) >>> 0;
      let t = a;
      t = Math.imul(t ^ (t >>> 15), t | 1);
      t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
      return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    };
  }

  // Body and driving parameters by kind. Intelligent driver model: accel a, comfortable
  // braking b, jam gap s0 (m), time headway T (s).
  const KINDS = {
    vehicle: { length: 4.5, width: 1.8, height: 1.5, s0: 2.0, T: 1.2, a: 1.5, b: 2.5, laneWidth: 3.2 },
    person: { length: 0.5, width: 0.5, height: 1.7, s0: 0.6, T: 0.8, a: 0.8, b: 1.5, laneWidth: 0.9 },
  };
  const kindOfMode = mode => (mode === 'footway' ? 'person' : 'vehicle');
  const CYCLE_S = 20;

  // A polyline offset to the right by `offset` metres (mitred joins, limited at sharp turns),
  // with its cumulative lengths.
  function lanePath(points, offset) {
    const n = points.length;
    const out = [];
    for (let i = 0; i < n; ++i) {
      const a = points[Math.max(0, i - 1)], b = points[i], c = points[Math.min(n - 1, i + 1)];
      const n1 = normalRight(i > 0 ? a : b, i > 0 ? b : c);
      const n2 = normalRight(i < n - 1 ? b : a, i < n - 1 ? c : b);
      let mx = n1[0] + n2[0], my = n1[1] + n2[1];
      const ml = Math.hypot(mx, my) || 1;
      mx /= ml; my /= ml;
      const cos = Math.max(0.5, mx * n1[0] + my * n1[1]);
      out.push([b[0] + mx * offset / cos, b[1] + my * offset / cos]);
    }
    const cum = [0];
    for (let i = 1; i < n; ++i) cum.push(cum[i - 1] + Math.hypot(out[i][0] - out[i - 1][0], out[i][1] - out[i - 1][1]));
    return { pts: out, cum, length: cum[n - 1] };
  }
  function normalRight(p, q) {
    const dx = q[0] - p[0], dy = q[1] - p[1];
    const l = Math.hypot(dx, dy) || 1;
    return [dy / l, -dx / l];
  }
  // The point at arc length s, clamped to the path.
  function pointAt(path, s) {
    const { pts, cum } = path;
    if (s <= 0) return pts[0].slice();
    if (s >= path.length) return pts[pts.length - 1].slice();
    let lo = 0, hi = cum.length - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (cum[mid] <= s) lo = mid; else hi = mid;
    }
    const f = (s - cum[lo]) / ((cum[hi] - cum[lo]) || 1);
    return [pts[lo][0] + f * (pts[hi][0] - pts[lo][0]), pts[lo][1] + f * (pts[hi][1] - pts[lo][1])];
  }

  // network: { segments: [{ id, from, to, points: [[x, y], ...] (site metres), lanes, mode }] }
  // options: { seed }
  function createTraffic(network, options) {
    const opts = options || {};
    const rand = random(opts.seed === undefined ? 1 : opts.seed);
    const segs = [];
    const byId = new Map();
    for (const s of network.segments) {
      if (!s.points || s.points.length < 2) continue;
      const seg = { id: s.id, from: String(s.from), to: String(s.to), points: s.points, kind: kindOfMode(s.mode),
                    lanes: Math.max(1, s.lanes | 0 || 1), next: [], laneList: [], target: null,
                    gain: 1, phase: rand(), count: 0 };
      segs.push(seg);
      byId.set(seg.id, seg);
    }
    function laneOffset(seg, i) {
      const w = KINDS[seg.kind].laneWidth;
      return seg.twoWay ? (i + 0.5) * w : (i - (seg.lanes - 1) / 2) * w;
    }
    const byFrom = new Map();
    for (const seg of segs) {
      if (!byFrom.has(seg.from)) byFrom.set(seg.from, []);
      byFrom.get(seg.from).push(seg);
    }
    for (const seg of segs) {
      const k = KINDS[seg.kind];
      // Both directions of a street share its line: each keeps to its right.
      const twoWay = segs.some(o => o !== seg && o.from === seg.to && o.to === seg.from && o.kind === seg.kind);
      seg.twoWay = twoWay;
      for (let i = 0; i < seg.lanes; ++i) seg.laneList.push({ seg, index: i, path: lanePath(seg.points, laneOffset(seg, i)), agents: [] });
      seg.length = seg.laneList[0].path.length;
      // No U-turns back along the same street.
      seg.next = (byFrom.get(seg.to) || []).filter(o => o.kind === seg.kind && !(o.to === seg.from && o.from === seg.to));
    }

    // Each junction's radius: past the outer edge of every lane that meets there. Only the
    // agent holding a junction is inside it; the others wait at its edge.
    const radius = new Map();
    for (const seg of segs) {
      const k = KINDS[seg.kind];
      let r = 0;
      for (const lane of seg.laneList) r = Math.max(r, Math.abs(laneOffset(seg, lane.index)) + k.laneWidth / 2);
      for (const node of [seg.from, seg.to]) {
        const key = node + '|' + seg.kind;
        radius.set(key, Math.max(radius.get(key) || 0, r + k.width / 2 + 0.3));
      }
    }
    const radiusOf = key => radius.get(key) || 0;

    const agents = [];
    const holders = new Map();  // "node|kind" -> agent holding the junction
    let nextId = 1, time = 0;

    // Target count now: ⌈N⌉ for frac(N) of each cycle, ⌊N⌋ for the rest.
    function targetCount(seg) {
      if (!seg.target) return 0;
      const n = seg.target.density_per_km * seg.length / 1000;
      const fl = Math.floor(n), frac = n - fl;
      const phase = ((time / CYCLE_S + seg.phase) % 1 + 1) % 1;
      return fl + (phase < frac ? 1 : 0);
    }

    function sortLane(lane) { lane.agents.sort((p, q) => p.s - q.s); }

    // Room for a new agent centred at s on a lane: gaps to both neighbours.
    function freeAt(lane, s, k, speed) {
      const need = k.length + k.s0 + speed * k.T * 0.5;
      for (const o of lane.agents) if (Math.abs(o.s - s) < need) return false;
      return true;
    }

    function spawn(seg) {
      const k = KINDS[seg.kind];
      const speed = seg.target.speed_mps;
      // At the entry of the emptiest lane when there is room, else in the largest gap.
      const lanes = seg.laneList.slice().sort((p, q) => p.agents.length - q.agents.length);
      const entry = radiusOf(seg.from + '|' + seg.kind) + k.length / 2 + 0.1;
      for (const lane of lanes) {
        const s = entry;
        if (freeAt(lane, s, k, speed) && !holders.get(seg.from + '|' + seg.kind)) return place(lane, s, speed);
      }
      let best = null;
      for (const lane of seg.laneList) {
        const marks = [0, ...lane.agents.map(a => a.s), lane.path.length];
        for (let i = 1; i < marks.length; ++i) {
          const gap = marks[i] - marks[i - 1];
          if (!best || gap > best.gap) best = { lane, gap, s: (marks[i] + marks[i - 1]) / 2 };
        }
      }
      const exit = best ? best.lane.path.length - radiusOf(seg.to + '|' + seg.kind) - k.length : 0;
      if (best && best.s > entry && best.s < exit && freeAt(best.lane, best.s, k, speed)) {
        return place(best.lane, best.s, speed);
      }
      return null;
    }

    function place(lane, s, speed) {
      const k = KINDS[lane.seg.kind];
      const a = { id: nextId++, kind: lane.seg.kind, length: k.length, width: k.width, height: k.height,
                  lane, s, v: speed, factor: 0.92 + 0.16 * rand(), nextLane: null, decided: false, holds: new Set(), x: 0, y: 0, heading: 0,
                  synthesized: true };
      lane.agents.push(a);
      sortLane(lane);
      lane.seg.count++;
      agents.push(a);
      return a;
    }

    function remove(a) {
      const lane = a.lane;
      lane.agents.splice(lane.agents.indexOf(a), 1);
      lane.seg.count--;
      release(a);
      a.removed = true;
    }

    function release(a, key) {
      for (const k of key ? [key] : [...a.holds]) {
        if (holders.get(k) === a) holders.delete(k);
        a.holds.delete(k);
      }
    }

    // Where an agent goes at the end of its segment: a next segment wanting agents most (by
    // its deficit), at random among equals; null: it leaves the map at the junction.
    function chooseNext(a) {
      const seg = a.lane.seg;
      const options = seg.next.filter(o => o.target && o.target.density_per_km > 0);
      if (options.length === 0) return null;
      let best = null, bestScore = -Infinity;
      for (const o of options) {
        const score = targetCount(o) - o.count + 0.5 * rand();
        if (score > bestScore) { best = o; bestScore = score; }
      }
      if (bestScore < 1) return null;
      // The lane with the most room at its entry.
      const room = l => (l.agents.length ? l.agents[0].s : Infinity);
      return best.laneList.reduce((p, q) => (room(q) > room(p) ? q : p));
    }

    // The gap ahead and the speed of what is there: the next agent on the lane, the first one
    // on the next lane, or the stop line of a junction it may not enter (a standing obstacle).
    function ahead(a, idx) {
      const lane = a.lane, k = KINDS[a.kind];
      const front = a.s + a.length / 2;
      if (idx + 1 < lane.agents.length) {
        const o = lane.agents[idx + 1];
        return { gap: o.s - o.length / 2 - front, v: o.v };
      }
      const toEnd = lane.path.length - front;
      const reach = Math.max(12, a.v * a.v / (2 * k.b) + a.v * k.T + 2 * k.s0);
      if (toEnd > reach) return { gap: Infinity, v: 0 };
      if (!a.decided) {
        a.nextLane = chooseNext(a);
        a.decided = true;
      }
      if (!a.nextLane) return { gap: Infinity, v: 0 };  // it leaves the map at the junction's edge
      const key = lane.seg.to + '|' + a.kind;
      const stop = Math.max(0, toEnd - radiusOf(key));
      const holder = holders.get(key);
      const nl = a.nextLane;
      const first = nl.agents.length ? nl.agents[0] : null;
      const room = first ? first.s - first.length / 2 : Infinity;
      if (holder && holder !== a) return { gap: stop, v: 0 };  // arrival: wait at the edge
      if (room < a.length + k.s0) {
        if (holder === a) release(a, key);  // no room yet: let crossing traffic through
        return { gap: stop, v: 0 };
      }
      holders.set(key, a);
      a.holds.add(key);
      return { gap: first ? toEnd + room : Infinity, v: first ? first.v : 0 };
    }

    function step(dt) {
      const sub = Math.max(1, Math.ceil(dt / 0.1));
      for (let i = 0; i < sub; ++i) substep(dt / sub);
    }

    function substep(dt) {
      time += dt;
      // Counts: spawn where a segment lacks agents, and let surplus ones go from the front.
      for (const seg of segs) {
        if (!seg.target || seg.target.density_per_km <= 0 || seg.target.speed_mps <= 0) {
          for (const lane of seg.laneList) while (lane.agents.length) remove(lane.agents[0]);
          continue;
        }
        const want = targetCount(seg);
        if (seg.count < want) spawn(seg);
        if (seg.count > want) {
          // Over (the target dropped, or the cycle's fractional agent is due to go): the agent
          // nearest the end goes.
          let last = null;
          for (const lane of seg.laneList) if (lane.agents.length && (!last || lane.agents[lane.agents.length - 1].s > last.s)) last = lane.agents[lane.agents.length - 1];
          if (last) remove(last);
        }
      }
      // Accelerations from the state at the start of the substep.
      const moves = [];
      for (const seg of segs) {
        if (!seg.target) continue;
        let sum = 0, n = 0;
        for (const lane of seg.laneList) {
          for (let i = 0; i < lane.agents.length; ++i) {
            const a = lane.agents[i], k = KINDS[a.kind];
            const u = Math.max(0.2, seg.target.speed_mps * seg.gain * a.factor);
            const { gap, v: lv } = ahead(a, i);
            const dv = a.v - lv;
            const sStar = k.s0 + Math.max(0, a.v * k.T + a.v * dv / (2 * Math.sqrt(k.a * k.b)));
            let acc = k.a * (1 - Math.pow(a.v / u, 4) - (Number.isFinite(gap) ? Math.pow(sStar / Math.max(gap, 0.05), 2) : 0));
            acc = Math.max(acc, -3 * k.b);
            moves.push({ a, acc, gap });
            sum += a.v; n += 1;
          }
        }
        // Mean-speed controller: slow, bounded.
        if (n > 0) {
          const target = seg.target.speed_mps;
          seg.gain = Math.min(2.0, Math.max(0.6, seg.gain + dt * 0.25 * (target - sum / n) / Math.max(target, 0.5)));
        }
      }
      for (const { a, acc, gap } of moves) {
        let v = Math.max(0, a.v + acc * dt);
        let ds = (a.v + v) / 2 * dt;
        // The hard floor: never closer than half the jam gap.
        const k = KINDS[a.kind];
        if (Number.isFinite(gap) && ds > gap - k.s0 / 2) {
          ds = Math.max(0, gap - k.s0 / 2);
          v = Math.min(v, ds / dt);
        }
        a.v = v;
        a.s += ds;
      }
      // Segment ends: on to the next lane, or off the map.
      for (const { a } of moves) {
        if (a.removed) continue;
        const lane = a.lane;
        const nl = a.nextLane;
        if (!nl && a.decided && a.s + a.length / 2 >= lane.path.length - radiusOf(lane.seg.to + '|' + a.kind)) { remove(a); continue; }
        if (a.s < lane.path.length || !nl) continue;
        lane.agents.splice(lane.agents.indexOf(a), 1);
        lane.seg.count--;
        a.s -= lane.path.length;
        a.prevLane = lane;
        a.lane = nl;
        a.nextLane = null;
        a.decided = false;
        nl.agents.unshift(a);
        sortLane(nl);
        nl.seg.count++;
      }
      // A junction is free once the holder's rear is clear of it (or it went on past the
      // segment after it).
      for (const a of agents) {
        if (a.removed) continue;
        const approaching = a.lane.seg.to + '|' + a.kind, entered = a.lane.seg.from + '|' + a.kind;
        for (const key of [...a.holds]) {
          if (key === approaching) continue;
          if (key !== entered || a.s - a.length / 2 > radiusOf(key)) release(a, key);
        }
      }
      for (let i = agents.length - 1; i >= 0; --i) if (agents[i].removed) agents.splice(i, 1);
      for (const a of agents) pose(a);
    }

    // Position: the lane point at s; heading: along the body (rear to front), which rounds
    // corners; a body still across a junction takes its rear from the lane it came from.
    function pose(a) {
      const half = a.length / 2;
      const c = pointAt(a.lane.path, a.s);
      const f = pointAt(a.lane.path, a.s + half);
      let r;
      if (a.s - half < 0 && a.prevLane) r = pointAt(a.prevLane.path, a.prevLane.path.length + a.s - half);
      else r = pointAt(a.lane.path, a.s - half);
      a.x = c[0]; a.y = c[1];
      if (Math.hypot(f[0] - r[0], f[1] - r[1]) > 1e-6) a.heading = Math.atan2(f[1] - r[1], f[0] - r[0]);
    }

    return {
      // targets: Map or object, segment id -> { density_per_km, speed_mps }; a segment left out
      // (an observed one, or one without an estimate) gets no agents.
      setTargets(targets) {
        const get = targets instanceof Map ? id => targets.get(id) : id => targets[id];
        for (const seg of segs) {
          const t = get(seg.id);
          seg.target = t && t.density_per_km > 0 && t.speed_mps > 0 ? { density_per_km: t.density_per_km, speed_mps: t.speed_mps } : null;
        }
      },
      step,
      get time() { return time; },
      get agents() { return agents; },
      segments: segs.map(s => s.id),
      // Per segment now: agents, their mean speed, and the target count.
      stats() {
        const out = new Map();
        for (const seg of segs) {
          let sum = 0, n = 0;
          for (const lane of seg.laneList) for (const a of lane.agents) { sum += a.v; n += 1; }
          out.set(seg.id, { count: n, mean_speed_mps: n ? sum / n : null, target_count: targetCount(seg),
                            length_m: seg.length, target: seg.target });
        }
        return out;
      },
    };
  }

  // Oriented rectangles overlap (separating axes); a, b: { x, y, heading, length, width }.
  function overlaps(a, b) {
    const axes = [a.heading, a.heading + Math.PI / 2, b.heading, b.heading + Math.PI / 2];
    for (const th of axes) {
      const ux = Math.cos(th), uy = Math.sin(th);
      const ra = extent(a, ux, uy), rb = extent(b, ux, uy);
      const d = Math.abs((b.x - a.x) * ux + (b.y - a.y) * uy);
      if (d >= ra + rb) return false;
    }
    return true;
  }
  function extent(r, ux, uy) {
    const c = Math.cos(r.heading), s = Math.sin(r.heading);
    return r.length / 2 * Math.abs(c * ux + s * uy) + r.width / 2 * Math.abs(-s * ux + c * uy);
  }

  return { createTraffic, overlaps, KINDS, lanePath, pointAt };
}));
