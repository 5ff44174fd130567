// otolith's live page: a head that follows the stream on /ws, plots of the heading and
// inclination corrections, the diagnostics and a recentre button. Everything is served
// by otolith itself (three.js vendored); nothing is fetched from elsewhere.
import * as THREE from 'three';

// Each output frame's orientation as a three.js (y up, -z forward, right-handed) quaternion
// [x, y, z, w]. ENU/head axes (x, y, z) map to three's (x, z, -y): q' = C q C⁻¹.
function toThree(frame, [w, x, y, z]) {
  if (frame === 'openxr') return [x, y, z, w];
  if (frame === 'unity') return [-x, -y, z, w]; // undo the y/z reflection, then as openxr
  const s = Math.SQRT1_2;
  const c = new THREE.Quaternion(-s, 0, 0, s);
  const q = c.clone().multiply(new THREE.Quaternion(x, y, z, w)).multiply(c.clone().invert());
  return [q.x, q.y, q.z, q.w];
}

const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x161a20);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 50);
camera.position.set(1.1, 0.7, -2.2);
camera.lookAt(0, 0, 0);
scene.add(new THREE.HemisphereLight(0xffffff, 0x303040, 1.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, 4, -3);
scene.add(sun);
scene.add(new THREE.GridHelper(4, 16, 0x446, 0x2a2a33).translateY(-0.6));
// The world's north (forward at heading 0): a faint arrow on the floor.
scene.add(new THREE.ArrowHelper(new THREE.Vector3(0, 0, -1), new THREE.Vector3(0, -0.59, 0), 1.6, 0x557755));

// The head: a skull, a nose pointing forward (-z), eyes, and the head's axes.
const head = new THREE.Group();
const skin = new THREE.MeshStandardMaterial({ color: 0xd9b38c, roughness: 0.7 });
const skull = new THREE.Mesh(new THREE.SphereGeometry(0.3, 48, 32), skin);
skull.scale.set(0.85, 1.05, 1.0);
head.add(skull);
const nose = new THREE.Mesh(new THREE.ConeGeometry(0.06, 0.16, 24), skin);
nose.rotation.x = -Math.PI / 2;
nose.position.set(0, -0.02, -0.33);
head.add(nose);
for (const side of [-1, 1]) {
  const eye = new THREE.Mesh(new THREE.SphereGeometry(0.04, 16, 12), new THREE.MeshStandardMaterial({ color: 0x222233 }));
  eye.position.set(0.1 * side, 0.07, -0.27);
  head.add(eye);
}
head.add(new THREE.AxesHelper(0.55));
scene.add(head);

function resize() {
  const { clientWidth: w, clientHeight: h } = view;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// Plots: the last 10 s of one diagnostic, degrees.
class Plot {
  constructor(id, colour) { this.canvas = document.getElementById(id); this.colour = colour; this.points = []; }
  add(t, v) {
    this.points.push([t, v]);
    while (this.points.length && this.points[0][0] < t - 10) this.points.shift();
  }
  draw() {
    const g = this.canvas.getContext('2d'), { width: w, height: h } = this.canvas;
    g.clearRect(0, 0, w, h);
    if (!this.points.length) return;
    const t1 = this.points[this.points.length - 1][0];
    const span = Math.max(1, ...this.points.map(p => Math.abs(p[1])));
    g.strokeStyle = '#333'; g.beginPath(); g.moveTo(0, h / 2); g.lineTo(w, h / 2); g.stroke();
    g.strokeStyle = this.colour; g.beginPath();
    this.points.forEach(([t, v], i) => {
      const x = w - (t1 - t) / 10 * w, y = h / 2 - v / span * (h / 2 - 4);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    });
    g.stroke();
    g.fillStyle = '#999'; g.fillText(`±${span.toFixed(2)}°`, 4, 12);
  }
}
const plots = { yaw: new Plot('plot-yaw', '#6af'), tilt: new Plot('plot-tilt', '#fa6') };

const status = document.getElementById('status');
const table = document.getElementById('diagnostics');
const state = { connected: false, messages: 0, last: null, shown: null };
window.otolithView = state; // read by the browser test
let socket = null;

function show(message) {
  const [x, y, z, w] = toThree(message.frame || 'enu', message.quaternion);
  head.quaternion.set(x, y, z, w).normalize();
  state.shown = [head.quaternion.w, head.quaternion.x, head.quaternion.y, head.quaternion.z];
  const d = message.diagnostics || {};
  const deg = 180 / Math.PI;
  plots.yaw.add(message.t_s, (d.yaw_error_rad || 0) * deg);
  plots.tilt.add(message.t_s, (d.tilt_error_rad || 0) * deg);
  const rows = [['t', `${message.t_s.toFixed(3)} s`],
    ...Object.entries(d).map(([k, v]) => [k, typeof v === 'number' && !Number.isInteger(v) ? v.toFixed(4) : String(v)])];
  table.innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join('');
}

function connect() {
  socket = new WebSocket(`ws://${location.host}/ws`);
  socket.onopen = () => { state.connected = true; status.textContent = 'connected'; status.className = 'on'; };
  socket.onclose = () => {
    state.connected = false; status.textContent = 'disconnected, retrying'; status.className = 'off';
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    state.messages += 1;
    state.last = message;
    show(message);
  };
}
connect();

document.getElementById('recentre').addEventListener('click', () => {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send('recentre');
});

let frames = 0, since = performance.now();
function animate() {
  renderer.render(scene, camera);
  plots.yaw.draw(); plots.tilt.draw();
  frames += 1;
  const now = performance.now();
  if (now - since > 1000) { document.getElementById('rate').textContent = `${state.messages} messages`; frames = 0; since = now; }
  state.rendered = (state.rendered || 0) + 1;
  requestAnimationFrame(animate);
}
animate();
