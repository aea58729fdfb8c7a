// monocap view: draws BVH motions sent by the server as float32 blobs (metres, Y up; see monocap/viewer/data.py).
// The page never does BVH maths: positions come precomputed; it only places instanced spheres and cylinders.
import * as THREE from 'three';
import { OrbitControls } from '/static/three/OrbitControls.js';

const COLOURS = ['#e8833a', '#3a8ee8', '#5cc46b', '#d94fa8', '#e8d23a', '#8f6be8'];
const SIDE_SPACING = 1.0; // metres between files in the side-by-side layout
const PICK_RADIUS = 20; // pixels
const MAX_PATH = 12; // metres: the grid covers at most this much of a long walk
const Y = new THREE.Vector3(0, 1, 0);
const el = (id) => document.getElementById(id);

const state = { time: 0, playing: true, speed: 1, loop: true, fat: 0.04, follow: true, duration: 0, selected: null };
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
el('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color('#1e2227');
scene.add(new THREE.HemisphereLight(0xffffff, 0x303030, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(3, 6, 4);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 2000);
const controls = new OrbitControls(camera, renderer.domElement);
const figures = [];
let grid = null, followed = null; // the floor; the figure and root position the camera last followed

// One file: its blobs and two instanced meshes (a sphere per point, a cylinder per bone).
class Figure {
  constructor(header, positions, values, colour) {
    Object.assign(this, { h: header, pos: positions, values, colour, n: header.names.length });
    this.bones = header.parents.flatMap((p, i) => (p >= 0 ? [[p, i]] : []));
    this.children = header.names.map((_, i) => header.parents.indexOf(i));
    const material = new THREE.MeshStandardMaterial({ color: colour, roughness: 0.55 });
    this.joints = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 16, 12), material, this.n);
    this.limbs = new THREE.InstancedMesh(new THREE.CylinderGeometry(1, 1, 1, 14), material, this.bones.length);
    this.group = new THREE.Group();
    for (const mesh of [this.joints, this.limbs]) {
      mesh.frustumCulled = false; // instances move every frame; the bounds are never recomputed
      if (!header.frames) mesh.count = 0; // a file without frames has no pose to draw
      this.group.add(mesh);
    }
    scene.add(this.group);
  }
  frameAt(t) {
    return Math.max(0, Math.min(this.h.frames - 1, Math.floor(t / this.h.frame_time + 1e-6)));
  }
  point(f, i, out = new THREE.Vector3()) {
    const k = (f * this.n + i) * 3;
    return out.set(this.pos[k], this.pos[k + 1], this.pos[k + 2]);
  }
  update(f, fat) {
    if (!this.h.frames) return;
    const m = new THREE.Matrix4(), q = new THREE.Quaternion(), a = new THREE.Vector3(), b = new THREE.Vector3();
    const unit = new THREE.Quaternion(), s = new THREE.Vector3();
    for (let i = 0; i < this.n; i++) this.joints.setMatrixAt(i, m.compose(this.point(f, i, a), unit, s.setScalar(fat)));
    this.bones.forEach(([p, c], k) => {
      this.point(f, p, a);
      const d = this.point(f, c, b).sub(a), len = d.length();
      q.setFromUnitVectors(Y, len > 1e-9 ? d.clone().divideScalar(len) : Y);
      s.set(fat * 0.75, len, fat * 0.75);
      this.limbs.setMatrixAt(k, m.compose(a.addScaledVector(d, 0.5), q, len > 1e-9 ? s : s.setScalar(0)));
    });
    this.joints.instanceMatrix.needsUpdate = this.limbs.instanceMatrix.needsUpdate = true;
  }
  // Degrees between the parent segment (parent -> joint) and the child segment (joint -> first child).
  flexion(f, i) {
    const p = this.h.parents[i], c = this.children[i];
    if (p < 0 || c < 0) return null;
    const j = this.point(f, i), u = j.clone().sub(this.point(f, p)), v = this.point(f, c).sub(j);
    if (u.length() < 1e-9 || v.length() < 1e-9) return null;
    return THREE.MathUtils.radToDeg(u.angleTo(v));
  }
}

async function load() {
  const get = async (url) => {
    const response = await fetch(url);
    if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
    return response;
  };
  const headers = await (await get('/api/files.json')).json();
  const blob = async (url) => new Float32Array(await (await get(url)).arrayBuffer());
  for (const h of headers) {
    const [pos, values] = await Promise.all([blob(`/api/${h.id}/positions.bin`), blob(`/api/${h.id}/values.bin`)]);
    figures.push(new Figure(h, pos, values, COLOURS[h.id % COLOURS.length]));
  }
  state.duration = Math.max(0, ...figures.map((f) => (f.h.frames - 1) * f.h.frame_time));
  el('scrub').max = state.duration;
  el('scrub').step = Math.min(...figures.map((f) => f.h.frame_time));
  buildFileList();
  frameCamera();
  resize();
}

function buildFileList() {
  el('files').innerHTML = '';
  figures.forEach((fig, i) => {
    const row = document.createElement('div');
    row.innerHTML = `<label class="file"><input type="checkbox" checked data-file="${i}">
      <span class="swatch" style="background:${fig.colour}"></span><span></span></label>
      <p class="note">${fig.h.frames} frames, ${fig.h.rate_note}; ${fig.h.unit_note};
      up ${fig.h.up_axis}${fig.h.up_axis === '+Y' ? '' : ' -> +Y'}</p>`;
    row.querySelector('span:last-child').textContent = fig.h.name;
    row.querySelector('input').onchange = (e) => setVisible(i, e.target.checked);
    el('files').appendChild(row);
  });
}

// Aim at every file's first frame, backing off to fit it; lay a 1 m grid under its feet over the region the roots
// walk through (up to MAX_PATH metres across; the camera follows the first file beyond that).
function frameCamera() {
  const box = new THREE.Box3(), path = new THREE.Box3(), p = new THREE.Vector3();
  for (const fig of figures) {
    for (let i = 0; i < fig.n && fig.h.frames; i++) box.expandByPoint(fig.point(0, i, p).add(fig.group.position));
    for (let f = 0; f < fig.h.frames; f++) path.expandByPoint(fig.point(f, 0, p).add(fig.group.position));
  }
  if (box.isEmpty()) box.set(new THREE.Vector3(-1, 0, -1), new THREE.Vector3(1, 2, 1));
  path.union(box);
  const start = box.getCenter(new THREE.Vector3()), half = new THREE.Vector3(MAX_PATH / 2, 1e9, MAX_PATH / 2);
  path.intersect(new THREE.Box3(start.clone().sub(half), start.clone().add(half)));
  const centre = start, size = box.getSize(p), extent = Math.max(size.y, size.x, size.z, 0.5);
  controls.target.copy(centre);
  camera.position.set(centre.x + extent * 0.6, centre.y + extent * 0.35, centre.z + extent * 2.0);
  camera.near = extent / 100;
  camera.far = extent * 200;
  const span = 2 * Math.ceil(Math.max(path.max.x - path.min.x, path.max.z - path.min.z) / 2 + extent);
  grid = floorGrid(span);
  grid.position.set(Math.round(centre.x), box.min.y, Math.round(centre.z));
  scene.add(grid);
  controls.update();
}

// A span x span metre grid of 1 m squares, each line cut into 1 m pieces (a line crossing the camera plane is then
// clipped piece by piece; software GL drops long ones).
function floorGrid(span) {
  const xyz = [], h = span / 2;
  for (let a = -h; a <= h; a++) {
    for (let b = -h; b < h; b++) xyz.push(a, 0, b, a, 0, b + 1, b, 0, a, b + 1, 0, a);
  }
  const geometry = new THREE.BufferGeometry().setAttribute('position', new THREE.Float32BufferAttribute(xyz, 3));
  return new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: 0x4a5058 }));
}

function setVisible(i, visible) {
  figures[i].group.visible = visible;
  const box = document.querySelector(`input[data-file="${i}"]`);
  if (box) box.checked = visible;
  draw();
}

function setLayout(layout) {
  figures.forEach((fig, i) => fig.group.position.set(layout === 'side' ? i * SIDE_SPACING : 0, 0, 0));
  el('layout').value = layout;
  draw();
}

function resize() {
  const { clientWidth: w, clientHeight: h } = el('view');
  renderer.setPixelRatio(window.devicePixelRatio);
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  draw();
}

// Screen position (CSS pixels, page coordinates) of point i of figure k at the current frame.
function projectPoint(k, i) {
  const fig = figures[k], rect = renderer.domElement.getBoundingClientRect();
  const v = fig.point(fig.frameAt(state.time), i).add(fig.group.position).project(camera);
  return [rect.left + ((v.x + 1) / 2) * rect.width, rect.top + ((1 - v.y) / 2) * rect.height];
}

function pick(x, y) {
  let best = null, bestDist = PICK_RADIUS;
  figures.forEach((fig, k) => {
    if (!fig.group.visible || !fig.h.frames) return;
    for (let i = 0; i < fig.n; i++) {
      const [px, py] = projectPoint(k, i), d = Math.hypot(px - x, py - y);
      if (d < bestDist) [best, bestDist] = [{ file: k, point: i }, d];
    }
  });
  state.selected = best;
  draw();
}

function showJoint() {
  const panel = el('joint-panel');
  panel.hidden = !state.selected;
  if (!state.selected) return;
  const fig = figures[state.selected.file], i = state.selected.point, f = fig.frameAt(state.time);
  const chans = i < fig.h.num_joints ? fig.h.channels[i] : [];
  const start = f * fig.h.num_channels + (i < fig.h.num_joints ? fig.h.channel_start[i] : 0);
  const flex = fig.flexion(f, i);
  const lines = chans.map((c, n) => `<span class="chan">${c} ${fig.values[start + n].toFixed(2)}</span>`);
  panel.innerHTML = `<b></b><div class="note"></div>${lines.join('') || '<span class="chan">no channels</span>'}
    <span class="flexion">flexion ${flex === null ? '-' : flex.toFixed(1) + ' deg'}</span>`;
  panel.querySelector('b').textContent = fig.h.names[i];
  panel.querySelector('.note').textContent = `${fig.h.name}, frame ${f}`;
}

// Keep the first visible file's root in view: move the camera and the grid by its horizontal travel.
function follow() {
  const fig = figures.find((f) => f.group.visible && f.h.frames);
  if (!state.follow || !fig) return void (followed = null);
  const root = fig.point(fig.frameAt(state.time), 0).setY(0);
  if (followed && followed.fig === fig) {
    const step = root.clone().sub(followed.root);
    camera.position.add(step);
    controls.target.add(step);
    grid.position.set(Math.round(controls.target.x), grid.position.y, Math.round(controls.target.z));
  }
  followed = { fig, root };
}

function draw() {
  for (const fig of figures) fig.update(fig.frameAt(state.time), state.fat);
  follow();
  const ref = figures[state.selected ? state.selected.file : 0];
  if (ref) {
    const f = ref.frameAt(state.time);
    el('clock').textContent = `frame ${f} / ${ref.h.frames - 1}   ${state.time.toFixed(3)} s`;
  }
  el('scrub').value = state.time;
  el('play').textContent = state.playing ? 'Pause' : 'Play';
  showJoint();
  renderer.render(scene, camera);
}

let last = performance.now(), dirty = true; // paused and untouched: nothing to redraw
const redraw = () => (dirty = true);
function tick(now) {
  const dt = (now - last) / 1000;
  last = now;
  if (state.playing && state.duration > 0) {
    state.time += dt * state.speed;
    if (state.time > state.duration) {
      if (state.loop) state.time %= state.duration;
      else [state.time, state.playing] = [state.duration, false];
    }
  }
  if (state.playing || dirty) draw();
  dirty = false;
  requestAnimationFrame(tick);
}

function wireControls() {
  el('play').onclick = () => {
    if (!state.playing && state.time >= state.duration) state.time = 0;
    state.playing = !state.playing;
    redraw();
  };
  el('scrub').oninput = (e) => {
    [state.time, state.playing] = [Number(e.target.value), false];
    redraw();
  };
  el('speed').onchange = (e) => (state.speed = Number(e.target.value));
  el('loop').onchange = (e) => (state.loop = e.target.checked);
  el('fat').oninput = (e) => {
    state.fat = Number(e.target.value);
    redraw();
  };
  el('layout').onchange = (e) => setLayout(e.target.value);
  el('follow').onchange = (e) => {
    state.follow = e.target.checked;
    redraw();
  };
  controls.addEventListener('change', redraw);
  window.addEventListener('resize', resize);
  let down = null; // a click is a press and release without a drag (a drag orbits)
  renderer.domElement.addEventListener('pointerdown', (e) => (down = [e.clientX, e.clientY]));
  renderer.domElement.addEventListener('pointerup', (e) => {
    if (down && Math.hypot(e.clientX - down[0], e.clientY - down[1]) < 4) pick(e.clientX, e.clientY);
    down = null;
  });
  window.addEventListener('keydown', (e) => {
    if (e.key === ' ') el('play').click();
    const step = { ArrowRight: 1, ArrowLeft: -1 }[e.key];
    if (step && figures.length) {
      state.playing = false;
      state.time = Math.max(0, Math.min(state.duration, state.time + step * figures[0].h.frame_time));
      redraw();
    }
  });
}

// A hook for tests and scripts: pause, set a frame, toggle files, and read the camera.
window.monocapViewer = {
  ready: false, error: null, state, figures, camera,
  pause: () => { state.playing = false; draw(); },
  play: () => { state.playing = true; },
  setFrame: (f) => { state.playing = false; state.time = f * figures[0].h.frame_time; draw(); },
  setVisible, setLayout, projectPoint, draw,
  setFat: (r) => { state.fat = r; el('fat').value = r; draw(); },
  cameraMatrices: () => {
    const rect = renderer.domElement.getBoundingClientRect();
    camera.updateMatrixWorld();
    return { projection: [...camera.projectionMatrix.elements], view: [...camera.matrixWorldInverse.elements],
             left: rect.left, top: rect.top, width: rect.width, height: rect.height };
  },
};

wireControls();
load().then(() => {
  el('status').textContent = '';
  window.monocapViewer.ready = true;
  requestAnimationFrame(tick);
}).catch((err) => {
  el('status').textContent = `could not load the motion: ${err}`;
  window.monocapViewer.error = String(err);
});
