// Display latency against the real device service: rehab-display
// bridges a real rehab-device (simulated robot, driven by the main job's plan
// through the clinic) to headless Chromium. Prints, per window and overall,
// the latency from DeviceState.timestamp to the browser frame after the one
// that drew it (page), and to the WebSocket publish (bridge), with the load.
// Started by tests/bench/run_bench_display_latency.sh (inside a network
// namespace); arguments: DISPLAY_BIN DEVICE_ID NODE_MODULES OUT_JSON SECONDS_MAX
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import readline from 'node:readline';
import { launchChromium } from '../services/display/browser.mjs';

const [displayBin, deviceId, nodeModules, outJson, secondsMax] = process.argv.slice(2);
const { chromium } = createRequire(path.join(nodeModules, 'noop.js'))('playwright-core');
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const display = spawn(displayBin, ['--device-id', deviceId, '--port', '0', '--ws-port', '0', ...(process.env.BENCH_DISPLAY_ARGS ?? '').split(' ').filter(Boolean)],
  { stdio: ['ignore', 'pipe', 'inherit'] });
// The bridge never outlives the meter, whatever ends it.
process.on('exit', () => display.kill('SIGTERM'));
process.on('uncaughtException', (e) => { console.error(e); process.exit(1); });
process.on('unhandledRejection', (e) => { console.error(e); process.exit(1); });
const ready = await new Promise((resolve, reject) => {
  readline.createInterface({ input: display.stdout }).on('line', (l) => {
    try { const v = JSON.parse(l); if (v.ready) resolve(v); } catch { /* log line */ }
  });
  setTimeout(() => reject(new Error('rehab-display gave no ready line in 15 s')), 15000);
});
const api = async (p, method = 'GET') => (await fetch(`http://127.0.0.1:${ready.http_port}${p}`, { method })).json();

// A second WebSocket client outside the browser: the latency to a client
// that does nothing else, to tell the bridge's share from the browser's.
let wsMs = [];
if (typeof WebSocket === 'function') {
  const mon = new WebSocket(`ws://127.0.0.1:${ready.ws_port}/ws`);
  mon.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.t === 'frame' && m.state) wsMs.push(Date.now() - m.ts);
  };
}
const pct = (a, q) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN; };

const browser = await launchChromium(chromium);
const page = await (await browser.newContext({ viewport: { width: 1280, height: 800 } })).newPage();
await page.goto(`http://127.0.0.1:${ready.http_port}/${process.env.BENCH_PAGE_QUERY ?? ''}`);
await page.waitForFunction(() => document.querySelector('#link-text')?.textContent === 'Live', null, { timeout: 60000 });

// Which WebGL renderer drew the 3D view, at what share of the CSS size (null: the ULRR view).
const render = await page.evaluate(() => window.__rehabDisplay.spindleRender);
if (render) console.log(`  3D view: ${render.renderer} (software ${render.software}), rendered at ${(render.scale * 100).toFixed(0)} % of the CSS size`);
const windows = [];
const all = { page: [], bridge: [] };
const end = Date.now() + Number(secondsMax) * 1000;
const stopFile = outJson + '.stop';
while (Date.now() < end && !fs.existsSync(stopFile)) {
  await api('/api/latency/reset', 'POST');
  wsMs = [];
  await sleep(5000);
  const l = await api('/api/latency');
  const block = await page.locator('#block-title').innerText().catch(() => '');
  // A window in which the main job ended holds the shutdown (the device
  // stops publishing): kept in the file, left out of the summary.
  const partial = fs.existsSync(stopFile);
  // Frames over the budget, split into where their time went: sample to
  // received by the page (device, DDS, bridge, WebSocket, page's main
  // thread), received to drawn (waiting for an animation frame), drawn to
  // presented (the frame itself).
  const windowStart = Date.now() - 5000;
  const trace = (await page.evaluate(() => window.__rehabDisplay.latencyTrace)).filter((t) => t[3] >= windowStart);
  const slow = trace.filter((t) => t[3] - t[0] > 50).map(([ts, rx, dr, pr]) => ({
    at_ms: pr, total_ms: pr - ts, to_page_ms: rx - ts, to_draw_ms: dr - rx, frame_ms: pr - dr }));
  const drawStats = await page.evaluate(() => window.__rehabDisplay.drawStats);
  const w = { block, partial, drawStats, load: os.loadavg()[0], page: l.page_frame, bridge: l.bridge, render: l.page_render, slow, trace,
    ws_client: { count: wsMs.length, p50_ms: pct(wsMs, 0.5), p99_ms: pct(wsMs, 0.99), max_ms: Math.max(...wsMs) } };
  windows.push(w);
  console.log(`  ${block.padEnd(28).slice(0, 28)} page p50 ${w.page.p50_ms.toFixed(1)} p99 ${w.page.p99_ms.toFixed(1)} ` +
    `max ${w.page.max_ms.toFixed(1)} ms (${(w.page.count / 5).toFixed(0)} frames/s) | bridge p99 ${w.bridge.p99_ms.toFixed(1)} ms | ws client p50 ${w.ws_client.p50_ms.toFixed(1)} p99 ${w.ws_client.p99_ms.toFixed(1)} ms${drawStats ? ` | ${drawStats.calls} draw calls, ${drawStats.triangles} triangles` : ''} | load ${w.load.toFixed(1)}${partial ? ' (main job ended: not in the summary)' : ''}`);
  for (const x of slow.slice(0, 8)) {
    console.log(`      over 50 ms: ${x.total_ms.toFixed(0)} ms = to page ${x.to_page_ms.toFixed(0)} + to draw ${x.to_draw_ms.toFixed(0)} + frame ${x.frame_ms.toFixed(0)}`);
  }
}
fs.writeFileSync(outJson, JSON.stringify({ device: deviceId, cores: os.cpus().length, render, windows }, null, 2));
await browser.close();
display.kill('SIGTERM');
