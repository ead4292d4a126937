// RehabLink patient display: entry point. One animation-frame loop draws
// the latest frame from the bridge (never a backlog), updates the page and
// measures the latency of what it drew.
import './style.css';
import { Link } from './connection.js';
import { LatencyMeter } from './latency.js';
import { store, currentBlock, deviceModel } from './store.js';
import { Ui } from './ui.js';
import { UlrrView } from './ulrr_view.js';
import { SpindleView } from './spindle_view.js';

const canvas = document.getElementById('ulrr-canvas');
const spindleHost = document.getElementById('spindle-host');
let view = null;
let viewModel = null;
let viewBlockKey = null;

function ensureView() {
  const model = deviceModel();
  if (model !== viewModel) {
    viewModel = model;
    viewBlockKey = null;
    canvas.hidden = model !== 'ulrr';
    spindleHost.hidden = model !== 'spindle';
    if (model === 'ulrr') view = store.ulrrView ??= new UlrrView(canvas);
    else if (model === 'spindle') {
      try {
        view = store.spindleView ??= new SpindleView(spindleHost);
      } catch (err) {
        // No WebGL: say so rather than show an empty box.
        spindleHost.textContent = 'This screen cannot show the 3D view (WebGL is not available).';
        view = null;
      }
    } else view = null;
  }
  const block = currentBlock();
  const key = `${store.hello?.rev}:${store.frame?.s?.block}:${block?.mode}:${block?.trajectory}:${block?.adl}`;
  if (view && key !== viewBlockKey) {
    viewBlockKey = key;
    view.setBlock(block, store.hello?.config?.tolerance_m);
  }
}

const link = new Link({
  onMessage(m) {
    switch (m.t) {
      case 'hello':
        store.hello = m;
        store.dirty = true;
        break;
      case 'frame':
        store.frame = m;
        store.frameAt = performance.now();
        store.framesReceived += 1;
        store.dirty = true;
        break;
      case 'fault':
        if (m.active && m.severity !== 'info') ui.announce(`Device stopped: ${m.code.replaceAll('_', ' ')}.`);
        break;
      default:
        break;
    }
  },
  onStatus(s) {
    if (s === 'open') link.everOpen = true;
    store.dirty = true;
  },
});
const ui = new Ui(link);
const latency = new LatencyMeter(link);

let lastDrawnSerial = 0;

function loop(nowPerf) {
  latency.presented();
  link.watchdog(nowPerf);
  const linkState = ui.linkState(nowPerf);
  const stale = linkState !== 'up';
  if (store.dirty || stale !== store.lastStale || view?.needsDraw) {
    const t0 = performance.now();
    ensureView();
    if (view) {
      view.draw(store.frame, { stale });
      view.needsDraw = false;
    }
    // Latency counts each frame once, when it is first drawn.
    const drewState = store.framesReceived !== lastDrawnSerial && store.frame?.state;
    lastDrawnSerial = store.framesReceived;
    store.dirty = false;
    store.lastStale = stale;
    ui.update(nowPerf, view);
    if (drewState) {
      store.framesDrawn += 1;
      latency.drew(store.frame.ts, performance.now() - t0);
    }
  } else {
    ui.update(nowPerf, view);
  }
  latency.maybeReport(nowPerf);
  requestAnimationFrame(loop);
}

// Read-only hooks for the browser tests and for support.
window.__rehabDisplay = {
  get frame() { return store.frame; },
  get hello() { return store.hello; },
  get linkOpen() { return link.open; },
  get framesReceived() { return store.framesReceived; },
  get framesDrawn() { return store.framesDrawn; },
  get latencyMs() { return latency.recent.slice(); },
  // The 3D view's WebGL renderer and the share of the CSS size it renders at.
  get spindleRender() {
    const v = store.spindleView;
    return v ? { renderer: v.rendererName, software: v.software, scale: v.renderScale } : null;
  },
};

link.start();
requestAnimationFrame(loop);
