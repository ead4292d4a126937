// Display latency against the real device service (issue 9): rehab-display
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

const display = spawn(displayBin, ['--device-id', deviceId, '--port', '0', '--ws-port', '0'],
  { stdio: ['ignore', 'pipe', 'inherit'] });
const ready = await new Promise((resolve, reject) => {
  readline.createInterface({ input: display.stdout }).on('line', (l) => {
    try { const v = JSON.parse(l); if (v.ready) resolve(v); } catch { /* log line */ }
  });
  setTimeout(() => reject(new Error('rehab-display gave no ready line in 15 s')), 15000);
});
const api = async (p, method = 'GET') => (await fetch(`http://127.0.0.1:${ready.http_port}${p}`, { method })).json();

const browser = await launchChromium(chromium);
const page = await (await browser.newContext({ viewport: { width: 1280, height: 800 } })).newPage();
await page.goto(`http://127.0.0.1:${ready.http_port}/`);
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
  await sleep(5000);
  const l = await api('/api/latency');
  const block = await page.locator('#block-title').innerText().catch(() => '');
  // A window in which the main job ended holds the shutdown (the device
  // stops publishing): kept in the file, left out of the summary.
  const partial = fs.existsSync(stopFile);
  const w = { block, partial, load: os.loadavg()[0], page: l.page_frame, bridge: l.bridge, render: l.page_render };
  windows.push(w);
  console.log(`  ${block.padEnd(28).slice(0, 28)} page p50 ${w.page.p50_ms.toFixed(1)} p99 ${w.page.p99_ms.toFixed(1)} ` +
    `max ${w.page.max_ms.toFixed(1)} ms (${(w.page.count / 5).toFixed(0)} frames/s) | bridge p99 ${w.bridge.p99_ms.toFixed(1)} ms | load ${w.load.toFixed(1)}${partial ? ' (main job ended: not in the summary)' : ''}`);
}
fs.writeFileSync(outJson, JSON.stringify({ device: deviceId, cores: os.cpus().length, render, windows }, null, 2));
await browser.close();
display.kill('SIGTERM');
