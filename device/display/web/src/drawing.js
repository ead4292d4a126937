// The exercise view's drawing, one step per animation frame: picks the view
// for the device model and the block, draws the latest frame (never a
// backlog) and measures the latency of what it drew. Kept apart from the
// page's DOM (ui.js): the status bar and overlays never touch the view's
// canvases, and the view never touches the DOM.
import { store, currentBlock, deviceModel, linkStateOf } from './store.js';
import { UlrrView } from './ulrr_view.js';
import { SpindleView } from './spindle_view.js';

export class Drawing {
  // canvases: {ulrr, spindle} (canvas elements); size: {w, h, dpr}
  // of the view's box in CSS pixels; onRender(info) is told the 3D view's
  // renderer and resolution, onNoWebGL() that the 3D view cannot be shown;
  // options: {softwarePixels} (spindle_view.js).
  constructor({ canvases, size, link, latency, onRender, onNoWebGL, options }) {
    this.options = options ?? {};
    this.canvases = canvases;
    this.size = size;
    this.link = link;
    this.latency = latency;
    this.onRender = onRender ?? (() => {});
    this.onNoWebGL = onNoWebGL ?? (() => {});
    this.views = { ulrr: null, spindle: null };
    this.noWebGL = false;
    this.view = null;
    this.viewModel = null;
    this.viewBlockKey = null;
    this.lastDrawnSerial = 0;
    this.lastStale = null;
    this.framesDrawn = 0;
  }

  resize(size) {
    this.size = size;
    for (const v of Object.values(this.views)) v?.resize(size);
    this.reportRender();
  }

  reportRender() {
    const v = this.views.spindle;
    if (v) this.onRender(v.info());
  }

  ensureView() {
    const model = deviceModel();
    if (model !== this.viewModel) {
      this.viewModel = model;
      this.viewBlockKey = null;
      if (model === 'ulrr') {
        this.view = this.views.ulrr ??= new UlrrView(this.canvases.ulrr, this.size);
      } else if (model === 'spindle' && !this.noWebGL) {
        try {
          this.view = this.views.spindle ??= new SpindleView(this.canvases.spindle, this.size, this.options);
          this.reportRender();
        } catch {
          this.noWebGL = true;
          this.view = null;
          this.onNoWebGL();
        }
      } else {
        this.view = null;
      }
    }
    const block = currentBlock();
    const key = `${store.hello?.rev}:${store.frame?.s?.block}:${block?.mode}:${block?.trajectory}:${block?.adl}`;
    if (this.view && key !== this.viewBlockKey) {
      this.viewBlockKey = key;
      this.view.setBlock(block, store.hello?.config?.tolerance_m);
    }
  }

  // Call once per animation frame.
  step(nowPerf) {
    this.latency.presented();
    const stale = linkStateOf(this.link, nowPerf) !== 'up';
    if (store.dirty || stale !== this.lastStale || this.view?.needsDraw) {
      const t0 = performance.now();
      const drawStartMs = Date.now();
      this.ensureView();
      if (this.view) {
        this.view.draw(store.frame, { stale });
        this.view.needsDraw = false;
      }
      // Latency counts each frame once, when it is first drawn.
      const drewState = store.framesReceived !== this.lastDrawnSerial && store.frame?.state;
      this.lastDrawnSerial = store.framesReceived;
      store.dirty = false;
      this.lastStale = stale;
      if (drewState && this.view) {
        this.framesDrawn += 1;
        this.latency.drew(store.frame.ts, performance.now() - t0, store.frameReceivedMs, drawStartMs);
      }
    }
    this.latency.maybeReport(nowPerf);
  }
}
