// The page's state: the last hello and frame from the bridge.
export const STALE_AGE_MS = 1000;   // a shown state older than this is not live
export const SILENT_MS = 1000;      // no message from the bridge for this long: not live

export const store = {
  hello: null,          // device, plan, config (re-sent on change)
  frame: null,          // latest frame
  frameReceivedMs: 0,   // Date.now() when it arrived (latency trace)
  dirty: false,         // a frame arrived since the last draw
  framesReceived: 0,
};

export function currentBlock() {
  const f = store.frame;
  const blocks = store.hello?.plan?.blocks ?? [];
  if (!f) return null;
  return blocks[f.s.block] ?? null;
}

export function deviceModel() {
  return store.hello?.device?.model ?? store.frame?.model ?? 'unknown';
}

// Keeps the latest hello and frame; true when the message was one of them.
export function applyMessage(m) {
  if (m.t === 'hello') {
    store.hello = m;
  } else if (m.t === 'frame') {
    store.frame = m;
    store.frameReceivedMs = Date.now();
    store.framesReceived += 1;
  } else {
    return false;
  }
  store.dirty = true;
  return true;
}

// Live ('up'), stale (the device sends nothing new) or down (no bridge).
export function linkStateOf(link, nowPerf) {
  const f = store.frame;
  if (!link.open) return 'down';
  if (nowPerf - link.lastMessageAt > SILENT_MS) return 'down';
  if (!f || !f.state) return 'stale';
  if (f.stale || !f.alive || Date.now() - f.ts > STALE_AGE_MS) return 'stale';
  return 'up';
}
