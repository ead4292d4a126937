// The link to rehab-display: a WebSocket that reconnects by itself, and
// commands that fall back to HTTP when the socket is down.

const BACKOFF_MS = [250, 500, 1000, 2000];
const ACK_TIMEOUT_MS = 1500;

export class Link {
  constructor({ onMessage, onStatus, onConfig }) {
    this.onMessage = onMessage;
    this.onStatus = onStatus;
    this.onConfig = onConfig ?? (() => {});
    this.ws = null;
    this.attempt = 0;
    this.nextId = 1;
    this.pending = new Map();  // command id -> {resolve, timer}
    this.config = null;
    this.lastMessageAt = 0;
    this.open = false;
  }

  async start() {
    await this.loadConfig();
    this.connect();
  }

  async loadConfig() {
    try {
      const r = await fetch('/api/config', { cache: 'no-store' });
      if (r.ok) {
        this.config = await r.json();
        this.onConfig(this.config);
      }
    } catch {
      // The bridge may be restarting: connect() retries.
    }
  }

  url() {
    const port = this.config?.ws_port ?? (Number(location.port || 80) + 1);
    const path = this.config?.ws_path ?? '/ws';
    return `ws://${location.hostname}:${port}${path}`;
  }

  connect() {
    let ws;
    try {
      ws = new WebSocket(this.url());
    } catch {
      this.retry();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.attempt = 0;
      this.open = true;
      this.lastMessageAt = performance.now();
      this.onStatus('open');
    };
    ws.onmessage = (ev) => {
      this.lastMessageAt = performance.now();
      let m;
      try {
        m = JSON.parse(ev.data);
      } catch {
        return;
      }
      if (m.t === 'ack' && this.pending.has(m.id)) {
        const p = this.pending.get(m.id);
        clearTimeout(p.timer);
        this.pending.delete(m.id);
        p.resolve(m);
        return;
      }
      this.onMessage(m);
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.open = false;
      this.onStatus('closed');
      this.retry();
    };
    ws.onerror = () => {
      // onclose follows and retries.
    };
  }

  retry() {
    const delay = BACKOFF_MS[Math.min(this.attempt, BACKOFF_MS.length - 1)];
    this.attempt += 1;
    setTimeout(async () => {
      // The bridge may have restarted on other ports.
      if (this.attempt % 4 === 0) await this.loadConfig();
      this.connect();
    }, delay + Math.random() * 100);
  }

  // If the socket delivers nothing for this long it is treated as dead
  // (the bridge sends at least 4 frames a second).
  watchdog(nowMs, silentMs = 2000) {
    if (this.ws && this.open && nowMs - this.lastMessageAt > silentMs) {
      this.ws.close();
    }
  }

  send(obj) {
    if (this.ws && this.open) {
      this.ws.send(JSON.stringify(obj));
      return true;
    }
    return false;
  }

  // Resolves with the bridge's acknowledgement ({ok, readers, error}).
  async command(action) {
    const id = this.nextId++;
    if (this.send({ t: 'command', action, id })) {
      const viaWs = await new Promise((resolve) => {
        const timer = setTimeout(() => {
          this.pending.delete(id);
          resolve(null);
        }, ACK_TIMEOUT_MS);
        this.pending.set(id, { resolve, timer });
      });
      if (viaWs) return viaWs;
    }
    // Fallback: the HTTP endpoint (same action, same ExerciseCommand).
    try {
      const r = await fetch('/api/command', {
        method: 'POST',
        headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ action, id }),
        cache: 'no-store',
      });
      return await r.json();
    } catch {
      return { ok: false, error: 'no connection to the device service' };
    }
  }
}
