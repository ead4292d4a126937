// End-to-end test of the patient display in headless Chromium.
// rehab-display + display_fake_device (DDS, inside the test's private
// network namespace) + Chromium driven by playwright-core. No network: every
// request that is not to 127.0.0.1/localhost is blocked and recorded, and the
// test fails if there was any. Screenshots and latency figures are kept in
// $REHAB_DISPLAY_ARTIFACTS (build/artifacts/display/). The patient's
// language: every screen (idle, in session, paused, fault, rest, well done)
// in English, German and Arabic is checked with axe-core (no serious or
// critical violation) and kept as a screenshot in $REHAB_DISPLAY_SCREENSHOTS
// (build/tests/screenshots/display/, with axe.json: the counts per screen),
// and so are the stale-data, reconnecting and SPINDLE screens (in English);
// the pictograms beside Pause, Stop, rest and "well done" are shown.
//
// Run through ctest (it sets the environment); by hand, as root:
//   deploy/netns-exec ctest --test-dir build -R test_display_e2e --output-on-failure
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import readline from 'node:readline';
import { CHROMIUM, launchChromium } from './browser.mjs';

const DEVICE_ID = 'e2e-device';

function need(name) {
  const v = process.env[name];
  if (!v) throw new Error(`${name} is not set: run this test through ctest (tests/services/display)`);
  return v;
}
const displayBin = need('REHAB_DISPLAY_BIN');
const fakeBin = need('REHAB_FAKE_DEVICE_BIN');
const nodeModules = need('REHAB_DISPLAY_NODE_MODULES');
const artifacts = need('REHAB_DISPLAY_ARTIFACTS');
const screenshots = need('REHAB_DISPLAY_SCREENSHOTS');
const webDir = path.join(need('REHAB_SOURCE_DIR'), 'device', 'display', 'web');
const localesDir = path.join(webDir, 'locales');
// The languages the page ships, one catalogue each.
const LANGUAGES = ['en', 'es', 'de', 'it', 'zh-Hans', 'ar'];
const cat = Object.fromEntries(LANGUAGES.map((l) => {
  const f = path.join(localesDir, `${l}.json`);
  return [l, fs.existsSync(f) ? JSON.parse(fs.readFileSync(f, 'utf8')) : null];
}));
const tr = (lang, key, params = {}) => cat[lang][key].replace(/\{(\w+)\}/g, (m, k) => params[k] ?? m);

if (!fs.existsSync(CHROMIUM)) {
  throw new Error(`${CHROMIUM} not found: install the Debian package chromium (deploy/install-deps)`);
}
let chromium;
try {
  ({ chromium } = createRequire(path.join(nodeModules, 'noop.js'))('playwright-core'));
} catch (err) {
  throw new Error(`playwright-core not found in ${nodeModules} (the build runs npm ci there): ${err.message}`);
}
for (const bin of [displayBin, fakeBin]) {
  if (!fs.existsSync(bin)) throw new Error(`${bin} not built`);
}
fs.mkdirSync(artifacts, { recursive: true });
fs.mkdirSync(screenshots, { recursive: true });
let axeSource;
try {
  axeSource = fs.readFileSync(createRequire(path.join(nodeModules, 'noop.js')).resolve('axe-core/axe.min.js'), 'utf8');
} catch (err) {
  throw new Error(`axe-core not found in ${nodeModules} (the build runs npm ci there): ${err.message}`);
}

// A child process whose stdout lines (JSON where possible) can be awaited.
class Proc {
  constructor(name, cmd, args) {
    this.name = name;
    this.lines = [];
    this.waiters = [];
    this.log = fs.createWriteStream(path.join(artifacts, `${name}.log`), { flags: 'a' });
    this.p = spawn(cmd, args, { stdio: ['pipe', 'pipe', 'pipe'] });
    this.exited = new Promise((resolve) => this.p.on('exit', resolve));
    readline.createInterface({ input: this.p.stdout }).on('line', (line) => {
      this.log.write(`${line}\n`);
      let v = line;
      try { v = JSON.parse(line); } catch { /* plain text */ }
      this.lines.push(v);
      this.waiters = this.waiters.filter((w) => !(w.pred(v) && (w.resolve(v), true)));
    });
    this.p.stderr.on('data', (d) => this.log.write(d));
  }
  send(line) { this.p.stdin.write(`${line}\n`); }
  waitFor(pred, what, timeoutMs = 10000) {
    const found = this.lines.find(pred);
    if (found !== undefined) return Promise.resolve(found);
    return new Promise((resolve, reject) => {
      const w = { pred, resolve };
      this.waiters.push(w);
      setTimeout(() => reject(new Error(`${this.name}: no ${what} within ${timeoutMs} ms`)), timeoutMs);
    });
  }
  // The next matching line after now.
  next(pred, what, timeoutMs = 10000) {
    const start = this.lines.length;
    return this.waitFor((v) => this.lines.indexOf(v) >= start && pred(v), what, timeoutMs);
  }
  async stop() {
    if (this.p.exitCode !== null) return;
    this.p.kill('SIGTERM');
    const t = setTimeout(() => this.p.kill('SIGKILL'), 3000);
    await this.exited;
    clearTimeout(t);
  }
}

let fake;
let display;
let ports;
let browser;
let context;
let page;
const offHost = [];      // requests to anything but loopback
const allRequests = [];
const pageErrors = [];
const results = { screenshots: [], latency: {} };
const axeCounts = {};  // screen -> language -> {critical, serious, moderate, minor, rules}

async function startDisplay(httpPort = 0, wsPort = 0) {
  const d = new Proc('rehab-display', displayBin,
    ['--device-id', DEVICE_ID, '--port', String(httpPort), '--ws-port', String(wsPort)]);
  const ready = await d.waitFor((v) => v && v.ready === true, 'ready line', 15000);
  return { proc: d, http: ready.http_port, ws: ready.ws_port };
}

const text = (sel) => page.locator(sel).innerText();
async function waitText(sel, re, timeout = 15000) {
  await page.waitForFunction(([s, src]) => new RegExp(src).test(document.querySelector(s)?.textContent ?? ''),
    [sel, re.source], { timeout });
}
async function waitVisible(sel, visible = true, timeout = 10000) {
  await page.locator(sel).waitFor({ state: visible ? 'visible' : 'hidden', timeout });
}
async function shot(name) {
  const file = path.join(artifacts, `${name}.png`);
  await page.screenshot({ path: file });
  results.screenshots.push(file);
}
const frame = () => page.evaluate(() => window.__rehabDisplay.frame);

// axe-core on the page as it is now (evaluated through the DevTools
// protocol: the page's CSP allows no inline script); no serious or critical
// violation, every count kept in axe.json.
async function axeCheck(screen) {
  const lang = await page.evaluate(() => document.documentElement.lang);
  if (!(await page.evaluate(() => typeof window.axe === 'object'))) await page.evaluate(axeSource);
  const r = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  const c = { critical: 0, serious: 0, moderate: 0, minor: 0, rules: [] };
  for (const v of r.violations) {
    c[v.impact] += 1;
    c.rules.push(`${v.impact} ${v.id}: ${v.nodes.map((n) => n.target.join(' ')).join(', ')}`);
  }
  (axeCounts[screen] ??= {})[lang] = c;
  fs.writeFileSync(path.join(screenshots, 'axe.json'), JSON.stringify(axeCounts, null, 2));
  assert.equal(c.critical + c.serious, 0, `${screen} (${lang}): axe-core found ${c.rules.join('; ')}`);
  return c;
}
// One screen of the patient page: axe-core and a screenshot <screen>-<lang>.png.
async function screen(name) {
  await sleep(150);  // the page's next frames are drawn
  const lang = await page.evaluate(() => document.documentElement.lang);
  await axeCheck(name);
  const file = path.join(screenshots, `${name}-${lang}.png`);
  await page.screenshot({ path: file });
  results.screenshots.push(file);
}
// The clinic's patient record says `tag` (the fake device sends it with
// the plan); the page speaks `expect` ("-": no language in the plan).
async function speak(tag, expect) {
  fake.send(`language ${tag}`);
  await page.waitForFunction((l) => document.documentElement.lang === l, expect, { timeout: 10000 });
}
const box = (sel) => page.locator(sel).evaluate((el) => {
  const b = el.getBoundingClientRect();
  return { left: b.left, right: b.right, top: b.top };
});
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function api(p, method = 'GET') {
  const r = await fetch(`http://127.0.0.1:${ports.http}${p}`, { method });
  return r.json();
}
async function measureLatency(label, ms) {
  await api('/api/latency/reset', 'POST');
  await sleep(ms);
  const l = await api('/api/latency');
  l.load = os.loadavg()[0];
  results.latency[label] = l;
  return l;
}

before(async () => {
  for (const f of fs.readdirSync(artifacts)) fs.rmSync(path.join(artifacts, f), { force: true });
  fake = new Proc('fake-device', fakeBin, ['--device-id', DEVICE_ID, '--model', 'ulrr', '--rate', '500', '--time-scale', '3']);
  await fake.waitFor((v) => v?.event === 'ready', 'ready', 15000);
  const d = await startDisplay();
  display = d.proc;
  ports = { http: d.http, ws: d.ws };

  browser = await launchChromium(chromium);
  context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  await context.route('**/*', (route) => {
    const u = new URL(route.request().url());
    if (u.hostname === '127.0.0.1' || u.hostname === 'localhost') return route.continue();
    offHost.push(u.href);
    return route.abort();
  });
  context.on('request', (r) => allRequests.push(r.url()));
  page = await context.newPage();
  page.on('pageerror', (e) => pageErrors.push(String(e)));
});

after(async () => {
  fs.writeFileSync(path.join(artifacts, 'results.json'), JSON.stringify({ ...results, offHost, pageErrors }, null, 2));
  await context?.close().catch(() => {});
  await browser?.close().catch(() => {});
  await display?.stop();
  fake?.send('quit');
  await fake?.stop();
});

test('every message catalogue has every key, and the page has no words of its own', () => {
  assert.deepEqual(fs.readdirSync(localesDir).sort(), LANGUAGES.map((l) => `${l}.json`).sort());
  const keys = Object.keys(cat.en).sort();
  const holes = (s) => [...s.matchAll(/\{(\w+)\}/g)].map((m) => m[1]).sort();
  for (const l of LANGUAGES) {
    assert.deepEqual(Object.keys(cat[l]).sort(), keys, `${l}.json has the keys of en.json, no more`);
    for (const k of keys) {
      assert.ok(typeof cat[l][k] === 'string' && cat[l][k].length > 0, `${l}.json: ${k} is empty`);
      assert.deepEqual(holes(cat[l][k]), holes(cat.en[k]), `${l}.json: ${k} has the placeholders of en.json`);
    }
  }
  // Every key the page asks for is in the catalogues.
  const html = fs.readFileSync(path.join(webDir, 'index.html'), 'utf8');
  const src = fs.readdirSync(path.join(webDir, 'src')).filter((f) => f.endsWith('.js'))
    .map((f) => [f, fs.readFileSync(path.join(webDir, 'src', f), 'utf8')]);
  const used = [...html.matchAll(/data-i18n(?:-label)?="([^"]+)"/g)].map((m) => m[1]);
  for (const [, js] of src) used.push(...[...js.matchAll(/\btr?\('([\w.]+)'/g)].map((m) => m[1]));
  assert.ok(used.length > 40, `${used.length} keys used`);
  for (const k of used) assert.ok(k in cat.en, `the page uses ${k}, which no catalogue has`);
  // No words in the markup but the noscript note, and no sentences in the code.
  const markup = html.replace(/<noscript>[\s\S]*?<\/noscript>|<title>[\s\S]*?<\/title>|<!--[\s\S]*?-->/g, '');
  const words = [...markup.matchAll(/>([^<]*\p{L}{2}[^<]*)</gu)].map((m) => m[1].trim());
  assert.deepEqual(words, [], 'words in index.html outside the catalogues');
  for (const [f, js] of src) {
    for (const line of js.split('\n')) {
      if (/^\s*(\/\/|\*)|new Error\(/.test(line)) continue;
      assert.doesNotMatch(line, /(['`])[A-Z][a-z]+ [a-z]+[^'`]*\1/, `${f}: an English sentence in the code: ${line.trim()}`);
    }
  }
});

test('the page loads from the device host with no network', async () => {
  await page.goto(`http://127.0.0.1:${ports.http}/`);
  await waitText('#link-text', /^Live$/, 20000);
  await waitText('#block-title', /Ready/);
  assert.equal(await page.locator('#btn-stop').isEnabled(), true);
  assert.equal(await page.locator('#btn-pause').isDisabled(), true, 'no session: nothing to pause');
});

test('the patient\'s language comes with the plan: German, Arabic right to left, and the rest', async () => {
  // English by default (the display's --language), left to right.
  assert.equal(await page.evaluate(() => document.documentElement.dir), 'ltr');
  await screen('idle');
  const en = { controls: await box('.controls'), stage: await box('#stage') };
  assert.ok(en.controls.left >= en.stage.right, 'English: the buttons at the end of the line, on the right');

  await speak('de', 'de');
  await waitText('#wait-title', /^Bereit$/);
  assert.equal(await text('#pause-label'), 'Pause');
  assert.equal(await text('#btn-stop .label'), 'Stopp');
  assert.equal(await page.title(), 'RehabLink Übung');
  assert.equal(await page.evaluate(() => document.documentElement.dir), 'ltr');
  await screen('idle');

  await speak('ar', 'ar');
  assert.equal(await page.evaluate(() => document.documentElement.dir), 'rtl');
  await waitText('#wait-title', new RegExp(`^${cat.ar['wait.ready']}$`));
  assert.equal(await text('#btn-stop .label'), 'إيقاف');
  // Right to left: the buttons at the end of the line (left), the status
  // bar's title first (right), text aligned to the right.
  const ar = { controls: await box('.controls'), stage: await box('#stage'), title: await box('.block-info'),
    link: await box('#link') };
  assert.ok(ar.controls.right <= ar.stage.left, `Arabic: the buttons on the left (${JSON.stringify(ar)})`);
  assert.ok(ar.title.left > ar.link.right, 'Arabic: the block title on the right of the status bar');
  assert.equal(await page.locator('#block-title').evaluate((el) => getComputedStyle(el).direction), 'rtl');
  await screen('idle');

  // The other catalogues, and tags that only come close to one.
  for (const [tag, lang] of [['es', 'es'], ['it', 'it'], ['zh-CN', 'zh-Hans'], ['zh-Hans', 'zh-Hans'], ['de-CH', 'de']]) {
    await speak(tag, lang);
    await waitText('#wait-title', new RegExp(`^${cat[lang]['wait.ready']}$`));
    assert.equal(await text('#pause-label'), cat[lang]['btn.pause']);
  }
  const hello = await page.evaluate(() => window.__rehabDisplay.hello);
  assert.deepEqual(hello.language, { tag: 'de-CH', from: 'prescription' });
  // No language in the plan, or one that is not a tag: the display's own.
  await speak('-', 'en');
  await waitText('#wait-title', /^Ready$/);
  await speak('de', 'de');
  await speak('not_a_tag!', 'en');
  assert.deepEqual((await page.evaluate(() => window.__rehabDisplay.hello)).language, { tag: 'en', from: 'display' });
});

test('ULRR trajectory: the cursor moves along the path and the repetitions advance', async () => {
  fake.send('start 0');
  await waitText('#block-title', /Circle: guided/);
  await waitText('#reps-value', /^0 \/ 3$/);
  const a = (await frame()).p;
  await sleep(500);
  const b = (await frame()).p;
  const moved = Math.hypot(b[0] - a[0], b[1] - a[1]);
  assert.ok(moved > 0.01, `the cursor moved ${(moved * 1000).toFixed(1)} mm in 0.5 s`);
  const hello = await page.evaluate(() => window.__rehabDisplay.hello);
  assert.ok(hello.plan.blocks[0].path.length > 100, 'the target path came with the plan');
  results.latency.ulrr = await measureLatency('ulrr', 3000);
  await shot('ulrr-trajectory');
  await waitText('#reps-value', /^[12] \/ 3$/, 15000);
  assert.match(await text('#reps-left'), /[12] to go/);
  assert.match(await text('#score-value'), /^\d+%$/);
});

test('Pause (button) and Resume (keyboard P) reach the device', async () => {
  await page.click('#btn-pause');
  const p = await fake.waitFor((v) => v?.event === 'command' && v.kind === 'pause', 'pause command');
  assert.equal(p.issuer, 'display');
  assert.match(p.session_id, /^fake-session-/);
  await waitVisible('#overlay-pause');
  await waitText('#pause-label', /Resume/);
  await shot('ulrr-paused');
  await page.keyboard.press('p');
  const r = await fake.waitFor((v) => v?.event === 'command' && v.kind === 'resume', 'resume command');
  assert.equal(r.issuer, 'display');
  await waitVisible('#overlay-pause', false);
});

test('ULRR cooperative: the patient leads along the cooperative circle', async () => {
  fake.send('start 1');
  await waitText('#block-title', /Circle: you lead/);
  await sleep(1500);
  const f = await frame();
  assert.equal(f.mode, 'cooperative_spring');
  assert.equal(f.score.active, true);
  await shot('ulrr-cooperative');
});

test('Stop (button) is a protective stop and the page says why the device stopped', async () => {
  await page.click('#btn-stop');
  const s = await fake.waitFor((v) => v?.event === 'command' && v.kind === 'protective_stop', 'protective stop');
  assert.equal(s.issuer, 'display');
  await waitVisible('#overlay-stop');
  await waitText('#stop-reason', /Stop was pressed/);
  assert.equal(await page.locator('#btn-pause').isDisabled(), true, 'no resume past a safety stop');
  await shot('safety-stop-pressed');
  fake.send('rearm');
  await waitVisible('#overlay-stop', false);

  fake.send('fault range_of_motion');
  await waitVisible('#overlay-stop');
  await waitText('#stop-reason', /beyond the range your therapist set/);
  await waitText('#stop-tech', /range_of_motion/);
  assert.equal(await page.locator('#overlay-stop').getAttribute('role'), 'alert');
  await shot('safety-stop');
  // Stop by keyboard works too (S).
  const mark = fake.lines.length;
  await page.keyboard.press('s');
  await fake.waitFor((v) => fake.lines.indexOf(v) >= mark && v?.event === 'command' && v.kind === 'protective_stop',
    'keyboard stop');
  fake.send('rearm');
  await waitVisible('#overlay-stop', false);
});

test('stale data is flagged when the state stops, and clears when it returns', async () => {
  fake.send('silence');
  await waitVisible('#banner-stale', true, 5000);
  await waitText('#link-text', /No live data/);
  await shot('stale');
  await screen('stale');
  fake.send('unsilence');
  await waitVisible('#banner-stale', false, 5000);
  await waitText('#link-text', /^Live$/);
});

test('the page reconnects by itself when the bridge restarts', async () => {
  await display.stop();
  await waitText('#link-text', /Reconnecting/, 10000);
  await screen('reconnecting');
  const d = await startDisplay(ports.http, ports.ws);
  display = d.proc;
  await waitText('#link-text', /^Live$/, 20000);
});

test('every screen of a session in English, German and Arabic passes axe-core', async () => {
  for (const lang of ['en', 'de', 'ar']) {
    await speak(lang, lang);
    fake.send('start 0');
    const title = tr(lang, 'block.guided', { shape: tr(lang, 'path.circle') });
    await waitText('#block-title', new RegExp(`^${title}$`));
    await page.waitForFunction(() => (window.__rehabDisplay.frame?.score?.time_s ?? 0) > 1, null, { timeout: 10000 });
    if (lang === 'de') {
      assert.equal(title, 'Kreis: geführt');
      // Numbers for the locale: a space before the per cent sign in German.
      assert.match(await text('#score-value'), /^\d+\u00a0%$/);
    }
    // Arabic: the locale's per cent (CLDR's digits with direction marks), not "50%".
    if (lang === 'ar') assert.doesNotMatch(await text('#score-value'), /^\d+%$/);
    // Pictograms beside the words of Pause and Stop (for aphasia).
    assert.equal(await page.locator('#pause-icon').isVisible(), true, 'the Pause pictogram beside the word');
    assert.equal(await page.locator('#btn-stop .icon .picto').isVisible(), true, 'the Stop pictogram beside the word');
    await screen('session');

    await page.click('#btn-pause');
    await waitVisible('#overlay-pause');
    await waitText('#pause-label', new RegExp(`^${tr(lang, 'btn.resume')}$`));
    assert.equal(await page.locator('#resume-icon').isVisible(), true, 'the Resume pictogram beside the word');
    assert.equal(await page.locator('#overlay-pause .picto-pause').isVisible(), true, 'the paused pictogram');
    await screen('paused');
    await page.keyboard.press('p');
    await waitVisible('#overlay-pause', false);

    fake.send('fault range_of_motion');
    await waitVisible('#overlay-stop');
    await waitText('#stop-reason', new RegExp(`^${tr(lang, 'fault.range_of_motion')}$`));
    assert.equal(await page.locator('#overlay-stop .picto-stop').isVisible(), true, 'the stopped pictogram');
    await screen('fault');
    fake.send('rearm');
    await waitVisible('#overlay-stop', false);

    fake.send('rest 30');
    await waitVisible('#overlay-rest');
    await waitText('#rest-title', new RegExp(`^${tr(lang, 'rest.title')}$`));
    assert.equal(await page.locator('#overlay-rest .picto-rest').isVisible(), true, 'the rest pictogram');
    await screen('rest');

    fake.send('finish');
    await waitVisible('#overlay-done');
    await waitText('#done-title', new RegExp(`^${tr(lang, 'done.title').replace(/[.!?]/g, '\\$&')}$`));
    assert.equal(await page.locator('#done-icon').isVisible(), true, 'the "well done" pictogram');
    await screen('done');
  }
  await speak('-', 'en');
  // The check can fail: a Stop button without a name is a critical violation.
  const label = await page.locator('#btn-stop .label').evaluate((el) => {
    const was = el.textContent;
    el.textContent = '';
    return was;
  });
  const bad = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  await page.locator('#btn-stop .label').evaluate((el, was) => { el.textContent = was; }, label);
  assert.ok(bad.violations.some((v) => v.id === 'button-name' && v.impact === 'critical'), 'axe-core sees a nameless button');
  assert.equal(await text('#btn-stop .label'), 'Stop');
  const s = Object.entries(axeCounts).map(([k, v]) => `${k}: ${Object.entries(v)
    .map(([l, c]) => `${l} ${c.critical}/${c.serious}/${c.moderate}/${c.minor}`).join(', ')}`);
  console.log(`axe-core violations (critical/serious/moderate/minor): ${s.join('; ')}`);
});

test('SPINDLE: the handle in 3D with each ADL object', async () => {
  fake.send('model spindle');
  fake.send('start 0');
  await waitText('#block-title', /Open and close the jar/, 20000);
  await page.locator('#spindle-host canvas').waitFor({ state: 'visible', timeout: 10000 });
  await sleep(800);
  const f = await frame();
  assert.equal(f.model, 'spindle');
  assert.ok(Math.abs(Math.hypot(...f.q) - 1) < 1e-3, 'a unit quaternion');
  await shot('spindle-jar');
  await screen('spindle');
  results.latency.spindle = await measureLatency('spindle', 3000);
  const titles = [/Stir the pot/, /Pour from the pitcher/, /Turn the page/, /Pour from the cup/, /Use the screwdriver/];
  const names = ['ladle', 'pitcher', 'book', 'cup', 'screwdriver'];
  for (let i = 0; i < names.length; i++) {
    fake.send(`start ${i + 1}`);
    await waitText('#block-title', titles[i]);
    await sleep(900);
    await shot(`spindle-${names[i]}`);
    // Each object's parts are merged by material (software WebGL pays per draw call).
    const ds = await page.evaluate(() => window.__rehabDisplay.drawStats);
    assert.equal(ds?.task, names[i]);
    assert.ok(ds.calls >= 3 && ds.calls <= 14, `${names[i]}: ${ds.calls} draw calls for table, ring, object and ghost`);
  }
  assert.equal(await page.evaluate(() => !!document.querySelector('#spindle-host canvas').getContext), true);
  // On software WebGL the view renders fewer pixels than it shows (fill
  // rate), still filling its box on the page.
  const r = await page.evaluate(() => window.__rehabDisplay.spindleRender);
  results.latency.spindle_render = r;
  assert.ok(r && r.renderer, 'the 3D view names its WebGL renderer');
  const c = await page.evaluate(() => {
    const el = document.querySelector('#spindle-host canvas');
    const b = el.getBoundingClientRect();
    return { w: el.width, h: el.height, cssW: b.width, cssH: b.height };
  });
  if (r.software) {
    assert.ok(r.scale < 1 && c.w * c.h <= 400 * 250 + 2000 && r.w === c.w && r.h === c.h, `software renderer ${r.renderer}: ${c.w}x${c.h} pixels`);
  } else {
    assert.equal(r.scale, 1);
  }
  assert.ok(c.cssW > 600 && Math.abs(c.w - Math.round(c.cssW * r.scale)) <= 1,
    `the canvas fills its box (${c.cssW} CSS px) at ${c.w} pixels, scale ${r.scale}`);
});

// The latency is measured here for the record (latency.json, printed), not
// asserted: timings belong to the benchmark (tests/bench/run_bench_display_latency.sh,
// against the real device service, with its baseline). What is asserted is
// that the page measured and reported what it drew.
test('the page reports the latency from the device sample to the screen', () => {
  fs.writeFileSync(path.join(artifacts, 'latency.json'), JSON.stringify(results.latency, null, 2));
  for (const k of ['ulrr', 'spindle']) {
    const l = results.latency[k]?.page_frame;
    assert.ok(l && l.count > 10, `${k}: the page reported latencies (${l?.count})`);
    assert.ok(l.p50_ms > 0 && l.p50_ms <= l.p99_ms && l.p99_ms <= l.max_ms, `${k}: consistent percentiles`);
    const load = results.latency[k].load;
    console.log(`latency ${k}: p50 ${l.p50_ms.toFixed(1)} ms, p99 ${l.p99_ms.toFixed(1)} ms, max ${l.max_ms.toFixed(1)} ms ` +
      `over ${l.window} frames (${(l.window / 3).toFixed(0)} per second); bridge p50 ${results.latency[k].bridge.p50_ms.toFixed(2)} ms, ` +
      `p99 ${results.latency[k].bridge.p99_ms.toFixed(2)} ms; load average ${load.toFixed(1)} on ${os.cpus().length} cores (fake device; not asserted)`);
  }
});

test('no request left the machine and the page raised no error', () => {
  assert.deepEqual(offHost, [], 'requests to other hosts were attempted');
  for (const u of allRequests) assert.match(u, /^(http|ws):\/\/(127\.0\.0\.1|localhost):\d+\//, u);
  assert.deepEqual(pageErrors, []);
});
