// SPINDLE 3D view (three.js, WebGL): the handle, oriented by the device's
// quaternion (DeviceState.orientation_wxyz, R = Q2 Q1 in the base frame),
// carrying the block's virtual ADL object, and a see-through copy at the
// controller's reference rotation (the target). Drawn only when a frame
// arrives or the view is resized.
import {
  Color, DirectionalLight, Group, HemisphereLight, Mesh, MeshLambertMaterial, PerspectiveCamera,
  CircleGeometry, Scene, WebGLRenderer, TorusGeometry,
} from 'three';
import { ADL_TASKS, buildAdlObject, ghostOf } from './adl_objects.js';

// A software WebGL renderer (SwiftShader, llvmpipe: no GPU) is bound by fill
// rate: a full-screen 1280x800 frame took 60-90 ms at the median here, over
// the display's 50 ms budget. On one, the view renders at most this many
// pixels and the browser scales the canvas up (a blurrier picture of a
// smooth, unlit-detail scene, on time); a GPU renders every CSS pixel.
// 400x250: p99 41.6 ms over every frame of two demo runs, against 50.7 ms
// at 480x300 and 37.6 ms at 320x200 (tests/bench/run_bench_display_latency.sh,
// 22 Dec 2026), where the picture still shows the objects' detail.
const kSoftwarePixels = 400 * 250;
// The page's `?pixels=N` sets another budget (a slower or faster CPU).
export function softwarePixelBudget(value) {
  const n = Number(value);
  return Number.isFinite(n) && n >= 160 * 100 && n <= 3840 * 2160 ? Math.round(n) : kSoftwarePixels;
}

function rendererName(gl) {
  const ext = gl.getExtension('WEBGL_debug_renderer_info');
  return String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER) ?? '');
}
export function isSoftwareRenderer(name) {
  return /swiftshader|llvmpipe|softpipe|software/i.test(name);
}

// Draws into a canvas; the owner reports the view's CSS size with resize(). Throws when WebGL is
// not available.
export class SpindleView {
  constructor(canvas, size, { softwarePixels = kSoftwarePixels } = {}) {
    this.softwarePixels = softwarePixels;
    this.renderer = new WebGLRenderer({ canvas, antialias: false, powerPreference: 'low-power' });
    // One device pixel per CSS pixel at most: fill rate is what a software renderer lacks.
    this.renderer.setPixelRatio(1);
    this.rendererName = rendererName(this.renderer.getContext());
    this.software = isSoftwareRenderer(this.rendererName);
    this.renderScale = 1;

    this.scene = new Scene();
    this.scene.background = new Color(0x151c24);
    this.camera = new PerspectiveCamera(38, 1, 0.01, 10);
    this.camera.position.set(0.2, 0.22, 0.55);
    this.camera.lookAt(0.03, -0.05, 0);
    this.scene.add(new HemisphereLight(0xffffff, 0x30343a, 2.2));
    const sun = new DirectionalLight(0xffffff, 2.4);
    sun.position.set(0.4, 0.8, 0.6);
    this.scene.add(sun);

    // Device base frame (Z up) inside three.js's Y-up world.
    this.device = new Group();
    this.device.rotation.x = -Math.PI / 2;
    this.scene.add(this.device);
    const table = new Mesh(new CircleGeometry(0.45, 64), new MeshLambertMaterial({ color: 0x2b323b }));
    table.position.z = -0.205;
    this.device.add(table);
    // The device's ring around the handle: a fixed reference for the eye.
    const ring = new Mesh(new TorusGeometry(0.16, 0.008, 12, 64), new MeshLambertMaterial({ color: 0x5c6773 }));
    ring.position.z = -0.2;
    this.device.add(ring);

    this.handle = new Group();
    this.target = new Group();
    this.device.add(this.handle);
    this.device.add(this.target);
    this.task = null;
    this.fixed = null;
    // Every block's objects, built once (task -> {fixed, moving, ghost}).
    this.objects = new Map();

    this.resize(size);
    this.warmUp();
  }

  // Draws each ADL object once at start-up, so its buffers and shader
  // programs exist before its block starts: built at the block change, they
  // cost that block's first frames 50-70 ms on software WebGL.
  warmUp() {
    for (const task of [...ADL_TASKS, 'none']) {
      this.setBlock({ adl: task });
      this.target.visible = true;
      this.renderer.render(this.scene, this.camera);
    }
    this.task = null;
    this.needsDraw = true;
  }

  objectsFor(task) {
    let o = this.objects.get(task);
    if (!o) {
      const { fixed, moving } = buildAdlObject(task);
      o = { fixed, moving, ghost: ghostOf(moving) };
      this.objects.set(task, o);
    }
    return o;
  }

  // size: {w, h} in CSS pixels. The canvas's CSS size stays its box's
  // (style.css: .view-canvas fills it); only its pixel count changes.
  resize({ w, h }) {
    const cw = Math.max(1, Math.floor(w));
    const ch = Math.max(1, Math.floor(h));
    this.renderScale = this.software ? Math.min(1, Math.sqrt(this.softwarePixels / (cw * ch))) : 1;
    this.renderer.setSize(Math.max(1, Math.round(cw * this.renderScale)), Math.max(1, Math.round(ch * this.renderScale)), false);
    this.camera.aspect = cw / ch;
    this.camera.updateProjectionMatrix();
    this.needsDraw = true;
  }

  // What the tests and support read (window.__rehabDisplay.spindleRender).
  info() {
    const c = this.renderer.domElement;
    return { renderer: this.rendererName, software: this.software, scale: this.renderScale, w: c.width, h: c.height };
  }

  setBlock(block) {
    const task = block?.adl && block.adl !== 'none' ? block.adl : 'none';
    if (task === this.task) return;
    this.task = task;
    if (this.fixed) this.device.remove(this.fixed);
    this.handle.clear();
    this.target.clear();
    const { fixed, moving, ghost } = this.objectsFor(task);
    this.fixed = fixed;
    this.device.add(fixed);
    this.handle.add(moving);
    this.target.add(ghost);
    this.needsDraw = true;
  }

  draw(frame, { stale }) {
    if (frame?.state) {
      const [w, x, y, z] = frame.q;
      this.handle.quaternion.set(x, y, z, w);
      const [rw, rx, ry, rz] = frame.rq;
      this.target.quaternion.set(rx, ry, rz, rw);
      this.target.visible = !!frame.score?.active;
    } else {
      this.target.visible = false;
    }
    this.scene.background.setHex(stale ? 0x23272d : 0x151c24);
    this.renderer.render(this.scene, this.camera);
    const r = this.renderer.info.render;
    this.stats = { task: this.task, calls: r.calls, triangles: r.triangles };
  }
}
