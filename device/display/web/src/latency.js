// Latency from the device's state sample to the screen, measured per frame:
// DeviceState.timestamp (wall clock of the device host, carried as frame.ts)
// to the start of the next animation frame after the one that drew it, when
// the drawn frame has been handed to the compositor. Date.now() and the
// device read the same system clock (the page runs on the device host).
// Reported to the bridge about once a second ({t:"latency"}).

export class LatencyMeter {
  constructor(link) {
    this.link = link;
    this.drawn = [];       // ts of frames drawn in the current animation frame
    this.frameMs = [];
    this.renderMs = [];
    this.lastReport = 0;
    this.recent = [];      // last samples, for the page's own debug view and tests
    // Where a frame's time went, for the latency benchmark: [ts, received,
    // drawn, presented] in epoch ms (Date.now()), the last 2000 frames.
    this.trace = [];
  }

  // A frame with this state timestamp was drawn, taking renderMs.
  drew(tsMs, renderMs, receivedMs, drawStartMs) {
    if (typeof tsMs === 'number') this.drawn.push([tsMs, receivedMs, drawStartMs]);
    this.renderMs.push(Math.round(renderMs * 1000) / 1000);
  }

  // Call first thing in every animation frame.
  presented() {
    if (!this.drawn.length) return;
    const now = Date.now();
    for (const [ts, received, drawStart] of this.drawn) {
      const ms = Math.round((now - ts) * 1000) / 1000;
      this.frameMs.push(ms);
      this.recent.push(ms);
      this.trace.push([ts, received, drawStart, now]);
    }
    if (this.recent.length > 4000) this.recent.splice(0, this.recent.length - 4000);
    if (this.trace.length > 2000) this.trace.splice(0, this.trace.length - 2000);
    this.drawn = [];
  }

  maybeReport(nowPerf) {
    if (nowPerf - this.lastReport < 1000) return;
    this.lastReport = nowPerf;
    if (!this.frameMs.length && !this.renderMs.length) return;
    if (this.link.send({ t: 'latency', frame_ms: this.frameMs.slice(0, 1024), render_ms: this.renderMs.slice(0, 1024) })) {
      this.frameMs = [];
      this.renderMs = [];
    } else if (this.frameMs.length > 1024) {
      this.frameMs = this.frameMs.slice(-1024);
      this.renderMs = this.renderMs.slice(-1024);
    }
  }
}
