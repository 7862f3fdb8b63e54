// recoil view: draws the live stage streamed from the server (server-sent events, one frame per
// tick: every actor's 14 body frames and the balls) and sends the controls back as JSON.
// Y up; the stream's positions are mm and its quaternions (x, y, z, w) × 32767, as int16.
import * as THREE from '/three.bundle.min.js';

const STAGE_COLOURS = {
  mocap: '#8a8f99', simulation: '#d0683c', blend: '#d6a23a', clip: '#4f8fd0',
  recovery: '#57a773', 'get-up': '#8f6bc4',
};

// ?shadows=0 and ?aa=0 trade looks for speed on software rendering.
const options = new URLSearchParams(location.search);
const host = document.getElementById('scene');
const renderer = new THREE.WebGLRenderer({ antialias: options.get('aa') !== '0', preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
renderer.shadowMap.enabled = options.get('shadows') !== '0';
renderer.shadowMap.type = THREE.PCFShadowMap;
host.appendChild(renderer.domElement);

const scene = new THREE.Scene();
scene.background = new THREE.Color('#e9e8e3');
scene.fog = new THREE.Fog('#e9e8e3', 25, 60);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
camera.position.set(6, 4.5, 9);
const controls = new THREE.OrbitControls(camera, renderer.domElement);
controls.target.set(0, 0.9, 0);
controls.maxPolarAngle = Math.PI * 0.49;
controls.update();

scene.add(new THREE.HemisphereLight('#ffffff', '#8d8a80', 1.4));
const sun = new THREE.DirectionalLight('#ffffff', 2.2);
sun.position.set(-6, 12, 5);
sun.castShadow = true;
sun.shadow.mapSize.set(2048, 2048);
Object.assign(sun.shadow.camera, { left: -14, right: 14, top: 14, bottom: -14, near: 1, far: 40 });
scene.add(sun);
const floor = new THREE.Mesh(new THREE.PlaneGeometry(80, 80), new THREE.MeshStandardMaterial({ color: '#d9d7cf', roughness: 0.95 }));
floor.rotation.x = -Math.PI / 2;
floor.receiveShadow = true;
scene.add(floor);
const grid = new THREE.GridHelper(40, 40, '#aaa79c', '#c4c1b7');
grid.position.y = 0.001;
scene.add(grid);

function resize() {
  const w = host.clientWidth, h = host.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

const errorBox = document.getElementById('error');
function showError(text) { errorBox.textContent = text; }

async function api(path, body) {
  const response = await fetch(path, body === undefined ? {} : {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
  });
  const value = await response.json();
  if (!response.ok) throw new Error(value.error || response.statusText);
  return value;
}

// The character's shapes, one geometry per body in its own frame.
const character = await api('/api/character');
function shapeGeometry(shape) {
  if (shape.kind === 'capsule') {
    const a = new THREE.Vector3(...shape.a), b = new THREE.Vector3(...shape.b);
    const length = a.distanceTo(b);
    const g = new THREE.CapsuleGeometry(shape.radius, length, 4, 12);
    const axis = length > 1e-6 ? b.clone().sub(a).normalize() : new THREE.Vector3(0, 1, 0);
    g.applyQuaternion(new THREE.Quaternion().setFromUnitVectors(new THREE.Vector3(0, 1, 0), axis));
    g.translate(...a.clone().add(b).multiplyScalar(0.5).toArray());
    return g;
  }
  if (shape.kind === 'cuboid') {
    const [x, y, z] = shape.half_extents;
    const g = new THREE.BoxGeometry(2 * x, 2 * y, 2 * z);
    g.translate(...shape.center);
    return g;
  }
  const g = new THREE.SphereGeometry(shape.radius, 16, 12);
  g.translate(...shape.center);
  return g;
}
const geometries = character.bodies.map((b) => shapeGeometry(b.shape));
const materials = character.bodies.map((b) => new THREE.MeshStandardMaterial({ color: new THREE.Color(...b.colour), roughness: 0.7 }));
const opponentMaterials = character.bodies.map(() => new THREE.MeshStandardMaterial({ color: '#55524c', roughness: 0.7 }));
const ballMaterial = new THREE.MeshStandardMaterial({ color: '#3b3936', roughness: 0.4, metalness: 0.2 });
const ballGeometry = new THREE.SphereGeometry(1, 20, 14);

const actors = new Map(); // id → {group, meshes, heading, stage}
function actorView(id, opponent) {
  let view = actors.get(id);
  if (view) return view;
  const group = new THREE.Group();
  const meshes = geometries.map((g, k) => {
    const mesh = new THREE.Mesh(g, opponent ? opponentMaterials[k] : materials[k]);
    mesh.castShadow = true;
    mesh.userData = { actor: id, body: character.bodies[k].name };
    group.add(mesh);
    return mesh;
  });
  scene.add(group);
  view = { group, meshes, heading: 0, stage: 'mocap', opponent };
  actors.set(id, view);
  return view;
}
const balls = [];

// The stream: apply each frame as it comes; the page draws at its own rate.
let lastFrame = null;
let decisionTime = -1;
const events = new EventSource('/api/stream');
events.onmessage = (message) => { lastFrame = JSON.parse(message.data); };
events.onerror = () => showError('stream interrupted; reconnecting…');
events.onopen = () => showError('');

// An actor's 14 body frames: base64 of little-endian int16 (x y z mm, quaternion × 32767).
function decodeBodies(text) {
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return new Int16Array(bytes.buffer);
}

function applyFrame(frame) {
  const seen = new Set();
  for (const a of frame.a) {
    const view = actorView(a.id, a.o === 1);
    seen.add(a.id);
    view.heading = a.h;
    view.stage = a.s;
    const b = decodeBodies(a.b);
    view.root = new THREE.Vector3(b[0] * 1e-3, b[1] * 1e-3, b[2] * 1e-3);
    for (let k = 0; k < view.meshes.length; k++) {
      const o = 7 * k, mesh = view.meshes[k];
      mesh.position.set(b[o] * 1e-3, b[o + 1] * 1e-3, b[o + 2] * 1e-3);
      mesh.quaternion.set(b[o + 3], b[o + 4], b[o + 5], b[o + 6]).normalize();
    }
  }
  for (const [id, view] of actors) {
    if (!seen.has(id)) { scene.remove(view.group); actors.delete(id); }
  }
  while (balls.length < frame.balls.length) {
    const mesh = new THREE.Mesh(ballGeometry, ballMaterial);
    mesh.castShadow = true;
    scene.add(mesh);
    balls.push(mesh);
  }
  balls.forEach((mesh, k) => {
    const b = frame.balls[k];
    mesh.visible = !!b;
    if (b) { mesh.position.set(b[0], b[1], b[2]); mesh.scale.setScalar(b[3]); }
  });
  if (frame.decision_t !== decisionTime) { decisionTime = frame.decision_t; refreshPanel(); }
  stats.step_ms = frame.step_ms;
  stats.stream_ms = frame.stream_ms;
}

// Frames drawn per second, measured over each second (window.recoilStats for tests).
const stats = { fps: 0, frames: 0, actors: 0, step_ms: 0, stream_ms: 0 };
window.recoilStats = stats;
let counted = 0, since = performance.now();
function draw(now) {
  requestAnimationFrame(draw);
  if (lastFrame) { applyFrame(lastFrame); lastFrame = null; }
  controls.update();
  renderer.render(scene, camera);
  stats.frames++;
  counted++;
  if (now - since >= 1000) {
    stats.fps = counted * 1000 / (now - since);
    counted = 0;
    since = now;
    stats.actors = actors.size;
    document.getElementById('status').textContent =
      `${stats.fps.toFixed(0)} fps · ${stats.actors} actors · step ${stats.step_ms.toFixed(2)} ms · stream ${stats.stream_ms.toFixed(3)} ms`;
  }
}
requestAnimationFrame(draw);

// Controls.
const speed = document.getElementById('speed'), mass = document.getElementById('mass');
speed.oninput = () => { document.getElementById('speedv').textContent = speed.value; };
mass.oninput = () => { document.getElementById('massv').textContent = mass.value; };
let lastClicked = null;

function azimuthFrom(view) {
  // Degrees around the actor's heading that the camera looks from (0 = ahead, + = its left).
  const d = camera.position.clone().sub(view.root);
  const world = Math.atan2(d.x, d.z) * 180 / Math.PI;
  return ((world - view.heading + 540) % 360) - 180;
}

const raycaster = new THREE.Raycaster();
let downAt = null;
renderer.domElement.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
renderer.domElement.addEventListener('pointerup', async (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 5) return; // a drag
  const rect = renderer.domElement.getBoundingClientRect();
  const pointer = new THREE.Vector2(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
  raycaster.setFromCamera(pointer, camera);
  const targets = [...actors.values()].filter((v) => !v.opponent).flatMap((v) => v.meshes);
  const hit = raycaster.intersectObjects(targets, false)[0];
  if (!hit) return;
  const { actor, body } = hit.object.userData;
  lastClicked = actor;
  const view = actors.get(actor);
  try {
    await api('/api/throw', {
      actor, target: body, azimuth_deg: azimuthFrom(view),
      height_m: Math.min(Math.max(hit.point.y, 0.2), 2.4),
      speed: Number(speed.value), mass: Number(mass.value),
    });
    showError('');
  } catch (err) { showError(err.message); }
});

function button(id, action) {
  document.getElementById(id).onclick = async () => {
    try { await action(); showError(''); } catch (err) { showError(err.message); }
  };
}
const firstActor = () => lastClicked ?? [...actors.entries()].find(([, v]) => !v.opponent)?.[0];
button('punch', () => api('/api/punch', { actor: firstActor() }));
button('replay', () => api('/api/replay', {}));
button('addwalk', () => api('/api/actors', { base: 'walk', count: 1 }));
button('addidle', () => api('/api/actors', { base: 'idle', count: 1 }));
button('crowd', () => api('/api/crowd', { count: Number(document.getElementById('crowdn').value) }));
let paused = false, slow = false;
button('pause', async () => {
  paused = !paused;
  await api('/api/pause', { paused });
  document.getElementById('pause').classList.toggle('on', paused);
});
button('slow', async () => {
  slow = !slow;
  await api('/api/speed', { speed: slow ? 0.25 : 1 });
  document.getElementById('slow').classList.toggle('on', slow);
});

// The side panel: the latest decision and the timeline of the last response.
async function refreshPanel() {
  let state;
  try { state = await api('/api/state'); } catch (err) { showError(err.message); return; }
  const last = state.last_decision;
  if (last) {
    const r = last.reaction;
    document.getElementById('decision').innerHTML =
      `actor ${last.actor}: <b>${r.entry}</b><br>` +
      `fs ${r.fs.toFixed(1)}, fm ${r.fm.toFixed(1)}, D ${r.error.toFixed(3)}` +
      (r.regret === null ? '' : `, regret ${(100 * r.regret).toFixed(1)} %`) +
      `<br>decision cost ${r.spike_ms.toFixed(2)} ms`;
    const most = Math.max(1, ...r.votes.map((v) => v[1]));
    document.getElementById('votes').innerHTML = r.votes.map(([name, votes]) =>
      `<div class="vote"><span>${name}</span><div class="bar" style="width: ${(100 * votes / most).toFixed(0)}%"></div><span>${votes}</span></div>`).join('');
  }
  const t = state.timeline;
  if (t) {
    const end = (s) => s.end ?? state.time;
    const total = Math.max(1e-3, end(t.segments[t.segments.length - 1]) - t.segments[0].start);
    document.getElementById('timeline').innerHTML = t.segments.filter((s) => end(s) > s.start).map((s) =>
      `<div style="flex: ${(end(s) - s.start) / total}; background: ${STAGE_COLOURS[s.stage] || '#999'}" title="${s.stage}">${s.stage}</div>`).join('');
    const cost = t.decision_ms;
    document.getElementById('stages').innerHTML = t.segments.map((s) =>
      `<tr><td><span style="color: ${STAGE_COLOURS[s.stage]}">■</span> ${s.stage}</td><td class="n">${((end(s) - s.start)).toFixed(2)} s</td><td class="n">${s.stage === 'simulation' && cost ? cost.total.toFixed(2) + ' ms CPU' : ''}</td></tr>`).join('') +
      (cost ? `<tr><td colspan="3" class="hint">decision: features ${cost.features.toFixed(2)}, classify ${cost.classify.toFixed(2)}, look-ahead ${cost.physics.toFixed(2)}, align ${cost.align.toFixed(2)} ms; every stage also costs the stage step (${state.costs_ms.step.toFixed(2)} ms for all actors per tick)</td></tr>` : '');
  }
}
setInterval(refreshPanel, 1000);

// For tests: load the character's glTF export through three.js's GLTFLoader.
window.recoilLoadModel = async () => {
  const gltf = await new THREE.GLTFLoader().loadAsync('/api/model.glb');
  let skinned = 0;
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh) skinned++; });
  return { animations: gltf.animations.length, skinned, tracks: gltf.animations[0]?.tracks.length ?? 0 };
};
window.recoilReady = true;

// For tests: a point on screen over a chest of an actor standing on its base motion, nearest
// the middle of the picture; and how varied the drawn picture is.
window.recoilPickTarget = () => {
  const rect = renderer.domElement.getBoundingClientRect();
  const chest = character.bodies.findIndex((b) => b.name === 'chest');
  let best = null;
  for (const [id, view] of actors) {
    if (view.opponent || view.stage !== 'mocap') continue;
    const p = new THREE.Vector3();
    view.meshes[chest].geometry.computeBoundingBox();
    view.meshes[chest].geometry.boundingBox.getCenter(p);
    view.meshes[chest].localToWorld(p);
    const ndc = p.clone().project(camera);
    if (Math.abs(ndc.x) > 0.9 || Math.abs(ndc.y) > 0.9 || ndc.z > 1) continue;
    const score = ndc.x * ndc.x + ndc.y * ndc.y;
    if (!best || score < best.score) {
      best = { actor: id, score, x: rect.left + (ndc.x + 1) / 2 * rect.width, y: rect.top + (1 - ndc.y) / 2 * rect.height };
    }
  }
  return best;
};
window.recoilCanvasStats = () => {
  const c = document.createElement('canvas');
  c.width = 160; c.height = 100;
  const g = c.getContext('2d');
  g.drawImage(renderer.domElement, 0, 0, c.width, c.height);
  const data = g.getImageData(0, 0, c.width, c.height).data;
  const colours = new Set();
  let lo = 255, hi = 0;
  for (let i = 0; i < data.length; i += 4) {
    colours.add((data[i] >> 3) << 10 | (data[i + 1] >> 3) << 5 | (data[i + 2] >> 3));
    const l = (data[i] + data[i + 1] + data[i + 2]) / 3;
    lo = Math.min(lo, l); hi = Math.max(hi, l);
  }
  return { colours: colours.size, spread: hi - lo };
};
