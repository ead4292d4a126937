// RehabLink patient display: entry point. One animation-frame loop draws
// the latest frame from the bridge (never a backlog, drawing.js), updates
// the page around it (ui.js) and measures the latency of what it drew.
//
// The view is drawn on the main thread. Drawing it in a worker into an
// OffscreenCanvas was tried and measured (22 Dec 2026): the worker received
// frames sooner, but its animation frames were missed more often, and
// its p99 came out no better (56.4 against 50.3 ms on this machine).
import './style.css';
import { Link } from './connection.js';
import { LatencyMeter } from './latency.js';
import { store, applyMessage, deviceModel } from './store.js';
import { Ui } from './ui.js';
import { Drawing } from './drawing.js';
import { softwarePixelBudget } from './spindle_view.js';
import { setLanguage, language, t } from './i18n.js';
import { faultReason } from './text.js';

// English until the bridge says otherwise: the display's --language in
// /api/config, then the patient's (with the prescription) in every hello.
setLanguage('en');

const params = new URLSearchParams(location.search);
const viewBox = document.getElementById('view');
const ulrrCanvas = document.getElementById('ulrr-canvas');
const spindleHost = document.getElementById('spindle-host');
const spindleCanvas = document.createElement('canvas');
spindleCanvas.className = 'view-canvas';
spindleCanvas.setAttribute('aria-hidden', 'true');
spindleHost.appendChild(spindleCanvas);
let noWebGL = false;

const viewSize = () => {
  const r = viewBox.getBoundingClientRect();
  return { w: r.width, h: r.height, dpr: window.devicePixelRatio || 1 };
};

const link = new Link({
  onMessage(m) {
    if (m.t === 'hello' && m.language?.tag) setLanguage(m.language.tag);
    if (applyMessage(m)) return;
    if (m.t === 'fault' && m.active && m.severity !== 'info') {
      ui.announce(t('say.fault', { reason: faultReason(m.code) ?? m.code.replaceAll('_', ' ') }));
    }
  },
  onConfig(c) {
    // The hello's language (the prescription's) wins over the display's own.
    if (!store.hello && c.language) setLanguage(c.language);
  },
  onStatus(s) {
    if (s === 'open') link.everOpen = true;
    store.dirty = true;
  },
});
const ui = new Ui(link);
const latency = new LatencyMeter(link);
let render = null;  // the 3D view's renderer and resolution
const drawing = new Drawing({
  canvases: { ulrr: ulrrCanvas, spindle: spindleCanvas }, size: viewSize(), link, latency,
  options: { softwarePixels: softwarePixelBudget(params.get('pixels')) },
  onRender: (info) => { render = info; },
  onNoWebGL: () => {
    // No WebGL: say so rather than show an empty box.
    noWebGL = true;
    spindleHost.textContent = t('view.no_webgl');
  },
});
new ResizeObserver(() => drawing.resize(viewSize())).observe(viewBox);

function loop(nowPerf) {
  link.watchdog(nowPerf);
  const model = deviceModel();
  if (ulrrCanvas.hidden !== (model !== 'ulrr')) ulrrCanvas.hidden = model !== 'ulrr';
  if (spindleHost.hidden !== (model !== 'spindle')) spindleHost.hidden = model !== 'spindle';
  drawing.step(nowPerf);
  ui.update(nowPerf, model === 'ulrr' || (model === 'spindle' && !noWebGL));
  requestAnimationFrame(loop);
}

// Read-only hooks for the browser tests and for support.
window.__rehabDisplay = {
  get frame() { return store.frame; },
  get hello() { return store.hello; },
  get linkOpen() { return link.open; },
  get framesReceived() { return store.framesReceived; },
  get framesDrawn() { return drawing.framesDrawn; },
  get latencyMs() { return latency.recent.slice(); },
  // [state sample, received, drawn, presented] (epoch ms) of the last frames drawn.
  get latencyTrace() { return latency.trace.slice(); },
  // The 3D view's last frame: {task, calls (WebGL draw calls), triangles}.
  get drawStats() { return drawing.view?.stats ?? null; },
  // The 3D view's WebGL renderer, the share of the CSS size it renders at, its pixels (w, h).
  get spindleRender() { return render; },
  // The catalogue the page speaks now ("en", "ar", "zh-Hans", ...).
  get language() { return language(); },
};

link.start();
requestAnimationFrame(loop);
