// The bt_manip viewer page: the tree with each node's status per tick, the 3D scene, a timeline.
// Data: GET /api/records?since=N (the tick log's records; polled while a run is live);
// step commands: POST /api/command. three.js is served by the viewer itself.
import * as THREE from 'three';
import { OrbitControls } from '/static/OrbitControls.js';

const ROW = 22, INDENT = 18;
const st = {
  info: null, header: null, scene: null, ticks: [], next: 0, status: null,
  snaps: [], boards: [], current: 0, follow: true, selected: null, playing: null,
};
const $ = (id) => document.getElementById(id);
const SVG = 'http://www.w3.org/2000/svg';

// ------------------------------------------------------------------ data
async function poll() {
  try {
    const r = await fetch(`/api/records?since=${st.next}`);
    const data = await r.json();
    ingest(data.records);
    st.next = data.next;
    st.status = data.status;
    showStatus();
    if (data.records.length) setTick(st.follow ? st.ticks.length : st.current);
    else if (st.status) drawTree();
    if (!(st.info.mode === 'replay' && st.status.finished)) setTimeout(poll, 400);
  } catch (e) {
    $('runstatus').textContent = `viewer unreachable (${e})`;
    setTimeout(poll, 2000);
  }
}

function ingest(records) {
  for (const r of records) {
    if (r.type === 'header') {
      st.header = r;
      st.snaps = [r.nodes.map(() => ['INVALID', ''])];
      st.boards = [Object.assign({}, r.blackboard)];
      $('title').textContent = `bt_manip viewer: ${r.tree}`;
      buildTree();
    } else if (r.type === 'scene') {
      st.scene = r;
      buildScene();
    } else if (r.type === 'tick' && st.header) {
      const snap = st.snaps[st.snaps.length - 1].slice();
      for (const ch of r.changes) snap[ch.id] = [ch.status, ch.feedback];
      const board = Object.assign({}, st.boards[st.boards.length - 1]);
      for (const w of r.writes) board[w.key] = w.value;
      st.snaps.push(snap);
      st.boards.push(board);
      st.ticks.push(r);
    }
  }
  const tl = $('timeline');
  tl.max = String(st.ticks.length);
}

// ------------------------------------------------------------------ tree
const rows = [];

function buildTree() {
  const svg = $('tree');
  svg.replaceChildren();
  rows.length = 0;
  const nodes = st.header.nodes;
  svg.setAttribute('height', String(nodes.length * ROW + 20));
  svg.setAttribute('width', '1400');
  for (const n of nodes) {
    const y = n.id * ROW + 14, x = n.depth * INDENT + 16;
    if (n.parent >= 0) {
      const p = nodes[n.parent];
      const px = p.depth * INDENT + 16, py = p.id * ROW + 14;
      const e = document.createElementNS(SVG, 'path');
      e.setAttribute('d', `M${px},${py + 6} V${y} H${x - 7}`);
      e.setAttribute('class', 'edge');
      svg.appendChild(e);
    }
    const g = document.createElementNS(SVG, 'g');
    g.setAttribute('class', 'node');
    g.dataset.id = n.id;
    g.dataset.path = n.path;
    const bg = document.createElementNS(SVG, 'rect');
    bg.setAttribute('class', 'row');
    Object.entries({ x: 0, y: y - ROW / 2, width: 1400, height: ROW }).forEach(([k, v]) => bg.setAttribute(k, v));
    const dot = document.createElementNS(SVG, 'circle');
    Object.entries({ cx: x, cy: y, r: 6 }).forEach(([k, v]) => dot.setAttribute(k, v));
    const bp = document.createElementNS(SVG, 'circle');
    Object.entries({ cx: 6, cy: y, r: 4, class: 'bp', visibility: 'hidden' }).forEach(([k, v]) => bp.setAttribute(k, v));
    const text = document.createElementNS(SVG, 'text');
    text.setAttribute('x', x + 12);
    text.setAttribute('y', y);
    const name = document.createElementNS(SVG, 'tspan');
    name.textContent = n.name;
    name.setAttribute('class', 'name');
    const type = document.createElementNS(SVG, 'tspan');
    type.textContent = ` (${n.type}) `;
    type.setAttribute('class', 'type');
    const status = document.createElementNS(SVG, 'tspan');
    status.setAttribute('class', 'status');
    const fb = document.createElementNS(SVG, 'tspan');
    fb.setAttribute('class', 'feedback');
    text.append(name, type, status, fb);
    const title = document.createElementNS(SVG, 'title');
    title.textContent = n.path;
    g.append(bg, title, dot, bp, text);
    g.addEventListener('click', () => clickNode(n));
    svg.appendChild(g);
    rows.push({ dot, bp, status, fb, g });
  }
}

function drawTree() {
  if (!st.header) return;
  const snap = st.snaps[st.current] || st.snaps[0];
  const bps = new Set((st.status && st.status.breakpoints) || []);
  st.header.nodes.forEach((n, i) => {
    const [s, f] = snap[i];
    const r = rows[i];
    r.dot.setAttribute('class', `status-${s}`);
    r.status.textContent = s;
    r.status.setAttribute('class', `status status-${s}`);
    r.fb.textContent = f ? `  ${f}` : '';
    r.bp.setAttribute('visibility', bps.has(n.path) ? 'visible' : 'hidden');
    r.g.classList.toggle('selected', st.selected === i);
  });
  showNode();
}

function clickNode(n) {
  st.selected = n.id;
  if (st.info.mode === 'step') {
    const bps = new Set((st.status && st.status.breakpoints) || []);
    command(`${bps.has(n.path) ? 'clear' : 'break'} ${n.path}`);
  }
  drawTree();
}

function showNode() {
  const box = $('node-info');
  if (st.selected === null || !st.header) return;
  const n = st.header.nodes[st.selected];
  const [s, f] = (st.snaps[st.current] || st.snaps[0])[n.id];
  box.textContent = `${n.path}  (${n.type}, ${n.kind}): ${s}${f ? ' -- ' + f : ''}`;
}

// ------------------------------------------------------------------ blackboard and candidates
function showBoard() {
  const body = $('blackboard').tBodies[0];
  body.replaceChildren();
  const board = st.boards[st.current] || {};
  const rec = st.ticks[st.current - 1];
  const changed = new Set(rec ? rec.writes.map((w) => w.key) : []);
  for (const k of Object.keys(board).sort()) {
    const tr = body.insertRow();
    const a = tr.insertCell(), b = tr.insertCell();
    a.className = 'key';
    a.textContent = k;
    b.textContent = typeof board[k] === 'string' ? board[k] : JSON.stringify(board[k]);
    if (changed.has(k)) b.className = 'changed';
  }
}

function codeColour(code) {
  if (code === 'SUCCESS') return 0x2e9e3e;
  if (code.endsWith('IN_COLLISION')) return 0xd62728;
  if (code.endsWith('OUT_OF_REACH')) return 0xff9f1c;
  if (code.endsWith('UNFEASIBLE')) return 0x9467bd;
  return 0x8b0000; // execution failures
}

function candidatesAt(i) {
  const lists = new Map();
  for (const t of st.ticks.slice(0, i)) {
    for (const c of (t.world && t.world.candidates) || []) lists.set(c.key, c);
  }
  return [...lists.values()];
}

function showCandidates(lists) {
  const body = $('candidates').tBodies[0];
  body.replaceChildren();
  for (const list of lists) {
    for (const c of list.items) {
      const tr = body.insertRow();
      const enumName = c.kind === 'place' ? 'PlaceLocationResultCode' : 'GraspResultCode';
      const reason = c.reason || (st.info.codes[`${enumName}.${c.code}`] || '');
      const cells = [`${list.key} #${c.i + 1}`, c.code, reason];
      cells.forEach((text, k) => {
        const td = tr.insertCell();
        td.textContent = text;
        if (k === 1) td.style.color = '#' + codeColour(c.code).toString(16).padStart(6, '0');
      });
    }
  }
  if (!body.rows.length) body.insertRow().insertCell().textContent = 'none yet';
}

// ------------------------------------------------------------------ 3D scene
const canvas = $('scene-canvas');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
const scene3 = new THREE.Scene();
scene3.background = new THREE.Color(0xdde3ea);
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
camera.up.set(0, 0, 1);
camera.position.set(1.05, -0.8, 0.75);
const controls = new OrbitControls(camera, canvas);
controls.target.set(0.45, 0, 0.12);
controls.update();
scene3.add(new THREE.AmbientLight(0xffffff, 0.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(1, -2, 3);
scene3.add(sun);
scene3.add(new THREE.AxesHelper(0.2));
const dyn = { objects: new Map(), links: [], joints: [], hand: null, candidates: new THREE.Group(),
              planned: new THREE.Group(), trail: null };
scene3.add(dyn.candidates, dyn.planned);

function shapeGeometry(o) {
  const d = o.dimensions || [];
  if (o.shape === 'box' && d.length === 3) return new THREE.BoxGeometry(d[0], d[1], d[2]);
  if (o.shape === 'cylinder' && d.length >= 2) {
    const g = new THREE.CylinderGeometry(d[0], d[0], d[1], 24);
    g.rotateX(Math.PI / 2); // three's cylinders stand on y, ours on z
    return g;
  }
  if (o.shape === 'sphere' && d.length >= 1) return new THREE.SphereGeometry(d[0], 20, 14);
  return new THREE.BoxGeometry(0.05, 0.05, 0.05);
}

function setPose(obj, p) {
  obj.position.set(p[0], p[1], p[2]);
  obj.quaternion.set(p[3], p[4], p[5], p[6]);
}

const PALETTE = [0xc0392b, 0x2471a3, 0x229954, 0xd4ac0d, 0x7d3c98, 0x138d75];

function buildScene() {
  const sc = st.scene;
  sc.objects.forEach((o, k) => {
    const colour = o.support ? 0x8b6a4a : PALETTE[k % PALETTE.length];
    // objects see-through, so that their perceived points show
    const mat = new THREE.MeshStandardMaterial({ color: colour, roughness: 0.8, transparent: !o.support,
                                                 opacity: o.support ? 1 : 0.6 });
    const mesh = new THREE.Mesh(shapeGeometry(o), mat);
    setPose(mesh, o.pose);
    mesh.name = o.name;
    scene3.add(mesh);
    dyn.objects.set(o.name, mesh);
  });
  for (const c of sc.clusters) {
    const geom = new THREE.BufferGeometry();
    geom.setAttribute('position', new THREE.Float32BufferAttribute(c.points.flat(), 3));
    scene3.add(new THREE.Points(geom, new THREE.PointsMaterial({ color: 0x1f5fff, size: 0.008 })));
  }
  const armMat = new THREE.MeshStandardMaterial({ color: 0xf2f2f2, roughness: 0.5, metalness: 0.1 });
  const jointMat = new THREE.MeshStandardMaterial({ color: 0x555555 });
  for (let i = 0; i + 1 < sc.links.length; i++) {
    const m = new THREE.Mesh(new THREE.CylinderGeometry(0.045, 0.045, 1, 16), armMat);
    scene3.add(m);
    dyn.links.push(m);
  }
  for (let i = 0; i < sc.links.length; i++) {
    const j = new THREE.Mesh(new THREE.SphereGeometry(0.05, 16, 12), jointMat);
    scene3.add(j);
    dyn.joints.push(j);
  }
  dyn.hand = new THREE.Mesh(new THREE.BoxGeometry(0.06, 0.2, 0.05), jointMat);
  scene3.add(dyn.hand);
  const legend = $('legend');
  legend.replaceChildren();
  for (const [label, colour] of [['feasible / success', 0x2e9e3e], ['in collision', 0xd62728],
    ['out of reach', 0xff9f1c], ['unfeasible', 0x9467bd], ['failed when executed', 0x8b0000]]) {
    const dotEl = document.createElement('span');
    dotEl.style.background = '#' + colour.toString(16).padStart(6, '0');
    legend.append(dotEl, label);
  }
}

const UP = new THREE.Vector3(0, 1, 0);

function clearGroup(group) {
  for (const child of group.children) {
    child.geometry.dispose();
    child.material.dispose();
  }
  group.clear();
}

function drawWorld() {
  const i = st.current;
  const rec = st.ticks[i - 1] || st.ticks[0];
  const w = rec && rec.world;
  if (!w || !st.scene) return;
  for (const [name, p] of Object.entries(w.objects || {})) {
    let mesh = dyn.objects.get(name);
    if (!mesh) {
      mesh = new THREE.Mesh(shapeGeometry({}), new THREE.MeshStandardMaterial({ color: 0x888888 }));
      scene3.add(mesh);
      dyn.objects.set(name, mesh);
    }
    setPose(mesh, p);
  }
  const pts = (w.links || []).map((p) => new THREE.Vector3(p[0], p[1], p[2]));
  dyn.links.forEach((m, k) => {
    const a = pts[k], b = pts[k + 1];
    const len = a && b ? a.distanceTo(b) : 0;
    m.visible = len > 1e-4;
    if (!m.visible) return;
    m.position.copy(a).add(b).multiplyScalar(0.5);
    m.quaternion.setFromUnitVectors(UP, b.clone().sub(a).normalize());
    m.scale.set(1, len, 1);
  });
  dyn.joints.forEach((j, k) => { if (pts[k]) j.position.copy(pts[k]); });
  if (w.hand) setPose(dyn.hand, w.hand);
  // candidates: the latest list of each kind up to this tick
  clearGroup(dyn.candidates);
  const lists = candidatesAt(i);
  for (const list of lists) {
    for (const c of list.items) {
      const attempt = list.stage === 'attempt';
      const m = new THREE.Mesh(new THREE.SphereGeometry(attempt ? 0.02 : 0.013, 14, 10),
        new THREE.MeshStandardMaterial({ color: codeColour(c.code), emissive: codeColour(c.code), emissiveIntensity: 0.3 }));
      // a grasp is drawn where its approach starts (the grasp point is inside the object), with a line
      // to the grasp point; a place location at the object's position
      const at = new THREE.Vector3(c.pose[0], c.pose[1], c.pose[2]);
      let from = at;
      if (c.kind === 'grasp') {
        const a = st.scene.approach || [0, 0, 1];
        const q = new THREE.Quaternion(c.pose[3], c.pose[4], c.pose[5], c.pose[6]);
        from = at.clone().add(new THREE.Vector3(a[0], a[1], a[2]).applyQuaternion(q).multiplyScalar(-0.09));
        dyn.candidates.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints([from, at]),
          new THREE.LineBasicMaterial({ color: codeColour(c.code) })));
      }
      m.position.copy(from);
      dyn.candidates.add(m);
    }
  }
  showCandidates(lists);
  // planned paths (each executed trajectory's hand path) and the executed hand trail
  clearGroup(dyn.planned);
  for (const t of st.ticks.slice(0, i)) {
    for (const p of (t.world && t.world.paths) || []) {
      const g = new THREE.BufferGeometry().setFromPoints(p.points.map((q) => new THREE.Vector3(q[0], q[1], q[2])));
      dyn.planned.add(new THREE.Line(g, new THREE.LineDashedMaterial({ color: 0x00a0c0, dashSize: 0.02, gapSize: 0.01 }))
        .computeLineDistances());
    }
  }
  const trail = st.ticks.slice(0, Math.max(i, 1)).filter((t) => t.world && t.world.hand)
    .map((t) => new THREE.Vector3(t.world.hand[0], t.world.hand[1], t.world.hand[2]));
  if (dyn.trail) { scene3.remove(dyn.trail); dyn.trail.geometry.dispose(); dyn.trail.material.dispose(); }
  dyn.trail = new THREE.Line(new THREE.BufferGeometry().setFromPoints(trail), new THREE.LineBasicMaterial({ color: 0xe0b000 }));
  scene3.add(dyn.trail);
}

function resize() {
  const r = canvas.parentElement.getBoundingClientRect();
  renderer.setSize(r.width, r.height, false);
  camera.aspect = r.width / Math.max(r.height, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);

function animate() {
  renderer.render(scene3, camera);
  requestAnimationFrame(animate);
}

// ------------------------------------------------------------------ timeline and commands
function setTick(i) {
  st.current = Math.max(0, Math.min(i, st.ticks.length));
  st.follow = st.current === st.ticks.length;
  $('timeline').value = String(st.current);
  const rec = st.ticks[st.current - 1];
  $('tick-label').textContent = rec
    ? `tick ${rec.tick} / ${st.ticks.length}` + (rec.time !== null ? `  t=${rec.time.toFixed(2)} s` : '') + `  root ${rec.status}`
    : `before the first tick (${st.ticks.length} ticks)`;
  drawTree();
  showBoard();
  drawWorld();
}

function showStatus() {
  const s = st.status;
  const last = st.ticks[st.ticks.length - 1];
  let text = st.info.mode === 'replay' ? `replay of ${st.ticks.length} ticks` : `${st.info.mode}: tick ${s.tick ?? st.ticks.length}`;
  if (s.paused) text += ` (${s.paused})`;
  else if (s.finished && last) text += `, finished ${last.status}`;
  $('runstatus').textContent = text;
}

async function command(text) {
  const r = await fetch('/api/command', { method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ command: text }) });
  const data = await r.json();
  if (!r.ok) $('runstatus').textContent = data.error;
}

$('timeline').addEventListener('input', (e) => setTick(Number(e.target.value)));
$('play').addEventListener('click', () => {
  if (st.playing) { clearInterval(st.playing); st.playing = null; $('play').textContent = 'play'; return; }
  if (st.current >= st.ticks.length) setTick(0);
  $('play').textContent = 'pause';
  st.playing = setInterval(() => {
    if (st.current >= st.ticks.length) { clearInterval(st.playing); st.playing = null; $('play').textContent = 'play'; return; }
    setTick(st.current + 1);
  }, 40);
});
$('btn-tick').addEventListener('click', () => command('tick'));
$('btn-tick10').addEventListener('click', () => command('tick 10'));
$('btn-continue').addEventListener('click', () => command('continue'));

async function main() {
  st.info = await (await fetch('/api/info')).json();
  $('mode').textContent = { replay: '(replay)', live: '(live run)', step: '(stepping)' }[st.info.mode];
  $('stepbar').hidden = st.info.mode !== 'step';
  resize();
  animate();
  poll();
}
main();
