// Browser test of the web console (headless Debian chromium via playwright-core):
// log in, create a patient, prescribe from the editor (first with a value the
// patient's limits forbid: the message must appear at the field), and see the
// device acknowledge; then a session recorded from the simulated device
// (rehab-device --hardware sim, stored by rehab-recorder) appears in the
// patient's sessions and on the home screen (who needs attention), opens with
// its report, and the trend plots show; then a calibration of the simulated
// device started from its page (captured by rehab-calibrate serve, the motion
// capture simulated by mocap-sim) shows its progress and fitted offsets, is
// accepted, and the device applies it. At 1024x768 (a tablet in landscape);
// axe-core (axe.mjs) checks every screen (the device's calibration with a
// result shown among them) and fails the test on a serious or critical
// violation; the device table must keep its row and focus across refreshes.
// Home shows each state of a patient's device: online, in session, faulted,
// offline (the fake device ends) and in session but not recorded (the
// recorder ends).
// Starts rehab-clinic, rehab-recorder, rehab-device, rehab-calibrate and a
// fake device itself.
// A screenshot of every screen goes to REHAB_E2E_OUTPUT_DIR.
// Environment: REHAB_CLINIC, REHAB_FAKE_DEVICE, REHAB_DEVICE, REHAB_RECORDER,
// REHAB_CMD, REHAB_CALIBRATE, REHAB_CONSOLE, REHAB_DISPLAY (binaries), REHAB_NPM_DIR, REHAB_SOURCE_DIR, REHAB_E2E_OUTPUT_DIR.
// The patient is in Brisbane (UTC+10 all year) and speaks German, both set
// in the console: the session's times carry +10:00. rehab-console (the CLI)
// lists, shows and writes the report of the same session and runs a
// calibration with --wait, printing the progress the service publishes over
// DDS and the fit, which the device refuses during a session and applies
// after it. The patient's page at home (rehab-display of the
// simulated device, no language set there) speaks the patient record's
// language as the clinic delivers it with the prescription: German, then
// Arabic (right to left) once changed in the console. axe-core's counts per
// screen go to axe.json beside the screenshots.
// Fails (exit 1) on any problem, never skips.
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, readFileSync, rmSync, existsSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { loadAxe } from './axe.mjs';

const need = (k) => { const v = process.env[k]; if (!v) { console.error(`e2e: ${k} is not set`); process.exit(1); } return v; };
const clinicBin = need('REHAB_CLINIC');
const deviceBin = need('REHAB_FAKE_DEVICE');
const simBin = need('REHAB_DEVICE');
const recorderBin = need('REHAB_RECORDER');
const cmdBin = need('REHAB_CMD');
const calibrateBin = need('REHAB_CALIBRATE');
const consoleBin = need('REHAB_CONSOLE');
const displayBin = need('REHAB_DISPLAY');
const outDir = need('REHAB_E2E_OUTPUT_DIR');
mkdirSync(outDir, { recursive: true });
const npmDir = need('REHAB_NPM_DIR');
const srcDir = need('REHAB_SOURCE_DIR');
const chromium = process.env.REHAB_CHROMIUM || '/usr/bin/chromium';
if (!existsSync(chromium)) { console.error(`e2e: ${chromium} not found (apt-get install chromium; deploy/install-deps)`); process.exit(1); }
let playwright;
try {
  playwright = createRequire(path.join(npmDir, 'package.json'))('playwright-core');
} catch (e) {
  console.error(`e2e: playwright-core is not installed in ${npmDir}: ${e.message}`);
  process.exit(1);
}
let axe;
try {
  axe = loadAxe(npmDir, path.join(outDir, 'axe.json'));
} catch (e) {
  console.error(`e2e: axe-core is not installed in ${npmDir}: ${e.message}`);
  process.exit(1);
}

const work = mkdtempSync(path.join(tmpdir(), 'rehab-e2e-'));
const procs = [];
function start(cmd, args, env, readyRe) {
  return new Promise((resolve, reject) => {
    const p = spawn(cmd, args, { env: { ...process.env, ...env }, stdio: ['ignore', 'pipe', 'pipe'] });
    procs.push(p);
    let out = '';
    const timer = setTimeout(() => reject(new Error(`${path.basename(cmd)} did not start: ${out}`)), 20000);
    const onData = (d) => { out += d.toString(); const m = out.match(readyRe); if (m) { clearTimeout(timer); resolve(m); } };
    p.stdout.on('data', onData);
    p.stderr.on('data', (d) => { out += d.toString(); process.stderr.write(`[${path.basename(cmd)}] ${d}`); });
    p.on('exit', (code) => { clearTimeout(timer); if (code !== 0 && code !== null) reject(new Error(`${cmd} exited ${code}: ${out}`)); });
  });
}
// The patient's (Brisbane, UTC+10 all year) Monday of the current week, YYYY-MM-DD.
function brisbaneMonday() {
  const today = new Intl.DateTimeFormat('en-CA', { timeZone: 'Australia/Brisbane' }).format(new Date());
  const d = new Date(today + 'T00:00:00Z');
  d.setUTCDate(d.getUTCDate() - (d.getUTCDay() + 6) % 7);
  return d.toISOString().slice(0, 10);
}

// A process whose readiness is seen elsewhere (the clinic's device list).
function spawnLogged(cmd, args) {
  const p = spawn(cmd, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  procs.push(p);
  const tag = `[${path.basename(cmd)}] `;
  p.stdout.on('data', (d) => process.stderr.write(tag + d));
  p.stderr.on('data', (d) => process.stderr.write(tag + d));
  return p;
}
function run(cmd, args) {
  return new Promise((resolve, reject) => {
    const p = spawnLogged(cmd, args);
    p.on('exit', (code) => (code === 0 ? resolve() : reject(new Error(`${path.basename(cmd)} ${args.join(' ')} exited ${code}`))));
  });
}
// A command whose output the test reads: its exit code, stdout and stderr.
function runOut(cmd, args, env = {}) {
  return new Promise((resolve) => {
    const p = spawn(cmd, args, { env: { ...process.env, ...env }, stdio: ['ignore', 'pipe', 'pipe'] });
    procs.push(p);
    let out = '', err = '';
    p.stdout.on('data', (d) => { out += d; });
    p.stderr.on('data', (d) => { err += d; });
    p.on('exit', (code) => resolve({ code, out, err }));
  });
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function until(what, seconds, probe) {
  const end = Date.now() + seconds * 1000;
  for (;;) {
    const v = await probe();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out after ${seconds} s waiting for ${what}`);
    await sleep(250);
  }
}
// A screen fits the 1024 px tablet: nothing makes the page scroll sideways
// (wide tables scroll inside their own box). Names the widest element.
const overflows = [];
async function fitsWidth(page, screen) {
  const r = await page.evaluate(() => {
    const w = document.documentElement.clientWidth;
    if (document.documentElement.scrollWidth <= w) return null;
    let worst = null;
    for (const e of document.querySelectorAll('body *')) {
      const b = e.getBoundingClientRect();
      let clipped = false;
      for (let p = e.parentElement; p && p !== document.body && !clipped; p = p.parentElement) {
        clipped = ['auto', 'hidden', 'scroll', 'clip'].includes(getComputedStyle(p).overflowX);
      }
      if (!clipped && b.width > 0 && b.right > w + 1 && (!worst || b.right > worst.right))
        worst = { right: Math.round(b.right), what: e.tagName.toLowerCase() + (e.id ? '#' + e.id : '') + (e.className && typeof e.className === 'string' ? '.' + e.className.split(' ').join('.') : '') };
    }
    return { scroll: document.documentElement.scrollWidth, w, worst };
  });
  if (r) { console.log(`width ${screen}: ${JSON.stringify(r)}`); overflows.push(screen); }
}
function cleanup() {
  for (const p of procs) { try { p.kill('SIGTERM'); } catch (e) { /* gone */ } }
}

let browser;
let failed = false;
try {
  const password = 'e2e admin password';
  // The recorder creates the site database the clinic reads sessions from.
  const siteDb = path.join(work, 'site.db');
  const recorder = spawnLogged(recorderBin, ['--db', siteDb]);
  await until('the recorder to create ' + siteDb, 20, () => existsSync(siteDb));
  const m = await start(clinicBin, ['--db', path.join(work, 'clinic.db'), '--site-db', siteDb, '--port', '0',
    '--bootstrap-admin', 'admin', '--heartbeat-ms', '100', '--time-zone', 'America/Los_Angeles'], { REHAB_BOOTSTRAP_PASSWORD: password },
    /listening on (http:\/\/127\.0\.0\.1:\d+)/);
  const base = m[1];
  // It refuses a prescription whose notes hold 'e2e-refuse'.
  await start(deviceBin, ['ulrr-e2e', 'ulrr', 'e2e-refuse'], {}, /ready/);
  const fakeDevice = procs[procs.length - 1];
  mkdirSync(path.join(work, 'sim-state'));
  spawnLogged(simBin, ['--model', 'ulrr', '--hardware', 'sim', '--device-id', 'ulrr-sim', '--state-dir',
    path.join(work, 'sim-state'), '--rt', 'try', '--seed', '7']);
  // The calibration service and the simulated motion capture of ulrr-sim
  // (true home-posture offsets 1.2 deg, -0.8 deg, lift 3 mm), started now so
  // that discovery has settled when the calibration starts.
  spawnLogged(calibrateBin, ['mocap-sim', '--device-id', 'ulrr-sim', '--offsets', '1.2,-0.8,3', '--noise-mm', '0.5',
    '--seed', '4', '--quiet']);
  spawnLogged(calibrateBin, ['serve', '--device-id', 'ulrr-sim']);
  // The patient's page at home, with no --language of its own.
  const displayPort = (await start(displayBin, ['--device-id', 'ulrr-sim', '--port', '0', '--ws-port', '0'], {},
    /"http_port":(\d+)/))[1];
  const catalogue = (lang) => JSON.parse(readFileSync(path.join(srcDir, `device/display/web/locales/${lang}.json`), 'utf8'));

  // A new, empty profile directory (Playwright passes it as --user-data-dir).
  browser = await playwright.chromium.launchPersistentContext(path.join(work, 'profile'), {
    executablePath: chromium,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
      '--disable-sync', '--no-first-run'],
  });
  const page = browser.pages()[0] || await browser.newPage();
  // A tablet in landscape: every screen has to work at this size.
  await page.setViewportSize({ width: 1024, height: 768 });
  page.setDefaultTimeout(20000);
  page.on('pageerror', (e) => { console.error('page error:', e.message); failed = true; });
  await page.goto(base + '/');
  await page.waitForSelector('#login-view:not([hidden])');
  await axe.check(page, 'login');
  await fitsWidth(page, 'login');
  await page.screenshot({ path: path.join(outDir, 'console-login.png') });

  // A wrong password is refused with a message.
  await page.fill('#login-user', 'admin');
  await page.fill('#login-password', 'not the password');
  await page.click('#login-submit');
  await page.waitForSelector('#login-error:has-text("invalid user name or password")');
  await axe.check(page, 'login refused');
  await page.fill('#login-password', password);
  await page.click('#login-submit');
  await page.waitForSelector('#app-view:not([hidden])');
  // The home screen first, an ARIA tab list the arrow keys move through.
  await page.waitForSelector('#tab-home:not([hidden]) #home-summary li');
  await page.focus('#tabbtn-home');
  await page.keyboard.press('ArrowRight');
  await page.waitForSelector('#tabbtn-patients[aria-selected="true"]:focus');
  await page.waitForSelector('#tab-patients:not([hidden])');
  if (await page.getAttribute('#tabbtn-home', 'tabindex') !== '-1') throw new Error('the unselected tab stays in the tab order');

  // Create a patient.
  // An unknown time zone is refused at the form, nothing stored.
  await page.fill('#patient-alias', 'e2e patient, left hemiparesis');
  await page.fill('#patient-zone', 'Mars/Olympus');
  await page.click('#patient-add-submit');
  await page.waitForSelector('#patient-add-result.error:has-text("Mars/Olympus")');
  // Brisbane (UTC+10, no DST) and German, chosen in the form.
  await page.fill('#patient-zone', 'Australia/Brisbane');
  await page.selectOption('#patient-language', 'de');
  await page.click('#patient-add-submit');
  await page.waitForSelector('#patient-add-result:has-text("added")');
  const patientId = (await page.textContent('#patient-add-result')).replace('added ', '').trim();
  const patientRow = `#patients-table tr[data-patient-id="${patientId}"]`;
  await page.waitForSelector(patientRow);
  const patientText = await page.textContent(patientRow);
  if (!patientText.includes('Australia/Brisbane') || !patientText.includes('German'))
    throw new Error(`the patients table does not show the zone and language: ${patientText}`);
  if (await page.locator('#patients-table tbody tr').count() !== 1) throw new Error('the refused patient was stored');
  await axe.check(page, 'patients');
  await fitsWidth(page, 'patients');
  await page.screenshot({ path: path.join(outDir, 'console-patients.png'), fullPage: true });

  // The fake device registered itself through its DeviceInfo and is online.
  await page.click('nav button[data-tab="devices"]');
  await page.waitForSelector('#devices-table tr[data-device-id="ulrr-e2e"] td.online');
  await axe.check(page, 'devices');
  await fitsWidth(page, 'devices');
  // The live table is updated in place: the row (and a focused button in
  // it) survives the refreshes of the next 1.5 s.
  await page.focus('#devices-table tr[data-device-id="ulrr-e2e"] button');
  await page.evaluate(() => { window.e2eRow = document.querySelector('#devices-table tr[data-device-id="ulrr-e2e"]'); });
  await sleep(1500);
  const kept = await page.evaluate(() => window.e2eRow.isConnected &&
    window.e2eRow === document.querySelector('#devices-table tr[data-device-id="ulrr-e2e"]') && window.e2eRow.contains(document.activeElement));
  if (!kept) throw new Error('the device table was rebuilt: its row or the focus was lost');
  // Last seen in the clinic's zone (Los Angeles, UTC-8 or -7), not UTC nor the patient's (Brisbane).
  const seenHead = await page.textContent('#devices-table thead');
  if (!seenHead.includes('Last seen (America/Los_Angeles)')) throw new Error(`the device table's last-seen column names no zone: ${seenHead}`);
  const seen = await page.textContent('#devices-table tr[data-device-id="ulrr-e2e"] td:nth-child(9)');
  if (!/^\d{4}-\d{2}-\d{2} \d{2}:\d{2} -0[78]:00$/.test(seen)) throw new Error(`last seen not in the clinic's zone: ${seen}`);
  if (!(await page.textContent('#tab-devices .page-head')).includes("last seen in the clinic's time, America/Los_Angeles"))
    throw new Error('the devices page does not name the clinic zone of its last-seen times');
  // Every column shows at 1024 px: the table does not scroll sideways.
  const scrolls = await page.evaluate(() => { const w = document.querySelector('#devices-table').parentElement; return w.scrollWidth - w.clientWidth; });
  if (scrolls > 0) throw new Error(`the device table is ${scrolls} px wider than its box at 1024 px`);

  // Prescribe: import the example plan into the editor, break one value.
  await page.click('nav button[data-tab="prescribe"]');
  await page.waitForSelector(`#rx-patient option[value="${patientId}"]`, { state: 'attached' });
  await page.selectOption('#rx-patient', patientId);
  await page.waitForSelector('#rx-device option[value="ulrr-e2e"]', { state: 'attached' });
  await page.selectOption('#rx-device', 'ulrr-e2e');
  await page.waitForSelector('[data-path="limits.max_force_n"]');
  // Readable labels tied to their inputs, not the plan's keys.
  if (await page.locator('label', { hasText: 'Maximum force (N)' }).count() !== 1) throw new Error('no label "Maximum force (N)"');
  await page.waitForSelector('[role=group][aria-labelledby] >> text="Range of motion, X (mm) *"');
  // Presets from the device's capabilities.
  await page.waitForSelector('#rx-presets button[data-preset="Passive circle"]');
  await axe.check(page, 'prescribe (device chosen)');
  await fitsWidth(page, 'prescribe (device chosen)');
  await page.screenshot({ path: path.join(outDir, 'console-prescribe-empty.png'), fullPage: true });
  await page.click('#rx-import-box summary');
  await page.fill('#rx-import-text', readFileSync(path.join(srcDir, 'deploy/clinic/plans/ulrr-short.json'), 'utf8'));
  await page.selectOption('#rx-import-format', 'json');
  await page.click('#rx-import');
  await page.waitForSelector('[data-path="blocks[0].speed_mm_s"]');
  await page.fill('[data-path="blocks[0].speed_mm_s"]', '300');
  await page.click('#rx-issue');
  const fieldError = '[data-error-for="blocks[0].speed_mm_s"].invalid .field-error';
  await page.waitForSelector(fieldError);
  const msg = await page.textContent(fieldError);
  if (!msg.includes("patient's limits.max_speed_mm_s") || !msg.includes('[10, 150] mm/s'))
    throw new Error(`unexpected field message: ${msg}`);
  console.log('field message shown:', msg);
  await axe.check(page, 'prescribe');
  await fitsWidth(page, 'prescribe');
  await page.screenshot({ path: path.join(outDir, 'console-prescribe.png'), fullPage: true });

  // Fix it, validate, issue.
  await page.fill('[data-path="blocks[0].speed_mm_s"]', '100');
  await page.click('#rx-validate');
  await page.waitForSelector('#rx-message.ok:has-text("valid for ulrr-e2e")');
  await page.click('#rx-issue');
  await page.waitForSelector('#rx-message.ok:has-text("issued")');
  const issued = await page.textContent('#rx-message');
  const rx = issued.match(/issued (\S+) version 1/);
  if (!rx) throw new Error(`unexpected issue message: ${issued}`);
  console.log(issued);

  // The device acknowledges: the live device table shows it accepted.
  await page.click('nav button[data-tab="devices"]');
  await page.waitForSelector('#devices-table tr[data-device-id="ulrr-e2e"] td.delivery-accepted');
  const row = await page.textContent('#devices-table tr[data-device-id="ulrr-e2e"]');
  if (!row.includes(rx[1] + ' v1')) throw new Error(`device row does not show ${rx[1]} v1: ${row}`);
  console.log('device row:', row);

  // The patient's page lists it, with adherence.
  await page.click('nav button[data-tab="patients"]');
  await page.click(`#patients-table tr[data-patient-id="${patientId}"] button`);
  await page.waitForSelector('#patient-prescriptions td.delivery-accepted');
  await page.waitForSelector('#adherence-summary:has-text("prescribed sessions")');
  // This week is the patient's (Brisbane) Monday to today, in whole sessions.
  await page.waitForSelector(`#adherence-week:has-text("This week (from Monday ${brisbaneMonday()})")`);
  for (const id of ['#adherence-week', '#adherence-summary']) {
    const t = await page.textContent(id);
    if (/\d\.\d/.test(t.replace(/\d{4}-\d{2}-\d{2}/g, ''))) throw new Error(`a fraction of a session shown: ${t}`);
  }
  await page.waitForSelector('#patient-sessions-note:has-text("No recorded sessions yet")');
  // The patient's zone and language, as stored, in the detail's form; the
  // prescription's issue time in the patient's time (+10:00).
  if (await page.inputValue('#patient-edit-zone') !== 'Australia/Brisbane' || await page.inputValue('#patient-edit-language') !== 'de')
    throw new Error('the patient detail does not show the stored zone and language');
  const issuedText = await page.textContent('#patient-prescriptions tbody tr td:last-child');
  if (!/^\d{4}-\d{2}-\d{2} \d{2}:\d{2} \+10:00$/.test(issuedText)) throw new Error(`issue time not in the patient's zone: ${issuedText}`);

  // A session on the simulated device, recorded into the site database: a
  // short plan issued through the API, started as a therapist would.
  const login = await (await fetch(base + '/api/login', { method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ user: 'admin', password }) })).json();
  const call = async (method, p, body) => {
    const res = await fetch(base + p, { method, headers: { Authorization: 'Bearer ' + login.token,
      ...(body ? { 'Content-Type': 'application/json' } : {}) }, body: body ? JSON.stringify(body) : undefined });
    return { status: res.status, data: await res.json() };
  };
  await until('the simulated device online in the clinic', 40, async () =>
    (await call('GET', '/api/devices')).data.devices.some((d) => d.id === 'ulrr-sim' && d.online));
  const shortPlan = { plan_format: 1, model: 'ulrr', notes: 'e2e: one passive circle',
    limits: { rom_x_mm: [-150, 150], rom_y_mm: [150, 450], rom_z_mm: [0, 300], max_speed_mm_s: 200, max_force_n: 60 },
    schedule: { sessions_per_day: 2, sessions_per_week: 10 },
    blocks: [{ mode: 'passive_trajectory', trajectory: 'circle', speed_mm_s: 150, repetitions: 1 }] };
  const issued2 = await call('POST', '/api/prescriptions', { patient_id: patientId, device_id: 'ulrr-sim', plan: shortPlan });
  if (issued2.status !== 201) throw new Error('prescribing on ulrr-sim: ' + JSON.stringify(issued2.data));
  await until('ulrr-sim to accept the prescription', 30, async () => {
    const d = (await call('GET', '/api/devices/ulrr-sim')).data;
    return d.prescription && d.prescription.delivery === 'accepted';
  });
  await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'start']);
  // While it runs, home shows the device in session.
  await until('the home screen to show ulrr-sim in session', 20, async () => {
    await page.click('nav [data-tab="home"]');
    return page.$(`#attention-table tr[data-patient-id="${patientId}"] [data-device-id="ulrr-sim"][data-state="in_session"]`);
  });
  await page.screenshot({ path: path.join(outDir, 'console-home-in-session.png'), fullPage: true });
  const recorded = await until('the session recorded and stopped', 90, async () => {
    const r = await call('GET', '/api/sessions?patient=' + encodeURIComponent(patientId));
    const s = r.status === 200 && r.data.sessions.find((x) => x.device_id === 'ulrr-sim');
    return s && s.status === 'stopped' && s.metrics_source === 'stored' && s.metrics.samples > 0 ? s : null;
  });
  console.log('recorded session:', recorded.device_id + '/' + recorded.session_id, recorded.samples_recorded, 'samples');
  const record = (await call('GET', '/api/patients/' + encodeURIComponent(patientId))).data;
  if (record.time_zone !== 'Australia/Brisbane' || record.language !== 'de') throw new Error('patient record: ' + JSON.stringify(record));
  if (!recorded.started_local.endsWith('+10:00')) throw new Error(`the session's local start is not at +10:00: ${recorded.started_local}`);

  // The CLI reviews the same session: list, show, report, trend.
  const cli = (...args) => runOut(consoleBin, ['--server', base, '--user', 'admin', ...args],
    { REHAB_PASSWORD: password, REHAB_CONSOLE_TOKEN_FILE: path.join(work, 'console-token') });
  const sid = recorded.session_id;
  let c = await cli('sessions', 'list', '--patient', patientId);
  if (c.code !== 0 || !c.out.includes(sid) || !c.out.includes(recorded.started_local) || !c.out.includes('Australia/Brisbane'))
    throw new Error(`rehab-console sessions list (exit ${c.code}): ${c.out} ${c.err}`);
  console.log('rehab-console sessions list:\n' + c.out);
  c = await cli('sessions', 'show', 'ulrr-sim', sid);
  if (c.code !== 0 || !c.out.includes(`session ulrr-sim/${sid}`) || !c.out.includes('started ' + recorded.started_local))
    throw new Error(`rehab-console sessions show (exit ${c.code}): ${c.out} ${c.err}`);
  const reportFile = path.join(work, 'report.html');
  c = await cli('sessions', 'report', 'ulrr-sim', sid, '--output', reportFile);
  const reportHtml = existsSync(reportFile) ? readFileSync(reportFile, 'utf8') : '';
  if (c.code !== 0 || !/^<!doctype html>/i.test(reportHtml) || !reportHtml.includes('id="path-xy"'))
    throw new Error(`rehab-console sessions report (exit ${c.code}): ${c.out} ${c.err} ${reportHtml.slice(0, 200)}`);
  c = await cli('patients', 'trend', patientId);
  if (c.code !== 0 || !c.out.includes(sid)) throw new Error(`rehab-console patients trend (exit ${c.code}): ${c.out} ${c.err}`);
  c = await cli('sessions', 'show', 'ulrr-sim', 'no-such-session');
  if (c.code !== 5) throw new Error(`rehab-console sessions show of an unknown session: exit ${c.code}, expected 5`);
  console.log('rehab-console: sessions list, show, report and patients trend ok');

  // The page at home speaks German: the patient record's language, sent
  // with the prescription.
  const home = await browser.newPage();
  await home.setViewportSize({ width: 1024, height: 768 });
  home.on('pageerror', (e) => { console.error('patient page error:', e.message); failed = true; });
  await home.goto(`http://127.0.0.1:${displayPort}/`);
  await home.waitForFunction(() => document.documentElement.lang === 'de', null, { timeout: 20000 });
  const de = catalogue('de');
  await home.waitForFunction((t) => document.querySelector('#pause-label')?.textContent === t, de['btn.pause']);
  if (await home.evaluate(() => document.documentElement.dir) !== 'ltr') throw new Error('the German page is not left to right');
  const hello = await home.evaluate(() => window.__rehabDisplay.hello.language);
  if (hello.tag !== 'de' || hello.from !== 'prescription') throw new Error('the page at home: ' + JSON.stringify(hello));
  await axe.check(home, 'patient page at home (German, from the clinic)');
  await home.screenshot({ path: path.join(outDir, 'patient-page-de.png') });
  // The recorder's SessionSummary reaches the clinic over DDS: adherence counts the session.
  await until('the session counted in the adherence', 20, async () =>
    (await call('GET', '/api/patients/' + encodeURIComponent(patientId) + '/adherence?days=7')).data.completed_sessions >= 1);

  // A version ulrr-e2e refuses: an open alert on the home screen.
  const refusedPlan = { ...JSON.parse(readFileSync(path.join(srcDir, 'deploy/clinic/plans/ulrr-short.json'), 'utf8')),
    notes: 'e2e-refuse: the fake device refuses this one' };
  const refused = await call('POST', '/api/prescriptions', { patient_id: patientId, device_id: 'ulrr-e2e',
    prescription_id: rx[1], base_version: 1, plan: refusedPlan });
  if (refused.status !== 201) throw new Error('issuing the version to refuse: ' + JSON.stringify(refused.data));
  await until('ulrr-e2e to refuse version 2', 30, async () =>
    (await call('GET', '/api/prescriptions/' + rx[1])).data.delivery === 'rejected');

  // Home: the patient with the device, the last session's headline metric, adherence.
  await page.click('nav [data-tab="home"]');
  const homeRow = `#attention-table tr[data-patient-id="${patientId}"]`;
  await until('the home screen to show the session', 30, async () => {
    await page.click('nav [data-tab="home"]');
    const t = await page.textContent(homeRow).catch(() => '');
    return t.includes('Tracking error') && /1 of \d+ due so far/.test(t) && t.includes(`Prescription ${rx[1]} v2 refused`) ? t : null;
  });
  // Adherence this week (from the patient's Monday), whole sessions, no fraction.
  const adhCell = await page.textContent(`${homeRow} td:nth-child(4)`);
  if (!adhCell.includes(`this week, from Monday ${brisbaneMonday()}`) || /\d\.\d/.test(adhCell.replace(/\d{4}-\d{2}-\d{2}/g, '')))
    throw new Error(`home adherence not this week in whole sessions: ${adhCell}`);
  if (!(await page.textContent('#attention-table thead')).includes('Adherence this week')) throw new Error('home adherence column not "this week"');
  await page.waitForSelector(`${homeRow} [data-device-id="ulrr-sim"]`);
  console.log('home row:', await page.textContent(homeRow));
  await axe.check(page, 'home');
  await fitsWidth(page, 'home');
  await page.screenshot({ path: path.join(outDir, 'console-home.png'), fullPage: true });
  // An emergency stop on the simulated device: the patient's device shows faulted, an open alert.
  await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'estop']);
  await until('the home screen to show ulrr-sim faulted', 20, async () => {
    await page.click('nav [data-tab="home"]');
    return (await page.$(`${homeRow} [data-device-id="ulrr-sim"][data-state="faulted"]`)) &&
      (await page.textContent(`${homeRow} td[data-alerts]`)).includes('ulrr-sim: Faulted');
  });
  await axe.check(page, 'home (device faulted)');
  await page.screenshot({ path: path.join(outDir, 'console-home-faulted.png'), fullPage: true });

  // A device's page, with the mount point of its calibration panel.
  await page.click('nav [data-tab="devices"]');
  await page.click('#devices-table tr[data-device-id="ulrr-sim"] button');
  await page.waitForSelector('#tab-device:not([hidden]) #device-title:has-text("ulrr-sim")');
  await page.waitForSelector('#calibration-panel', { state: 'attached' });
  const facts = await page.textContent('#device-facts');
  if (!/Last seen\d{4}-\d{2}-\d{2} \d{2}:\d{2} -0[78]:00 \(America\/Los_Angeles\)/.test(facts))
    throw new Error(`the device page's last seen is not in the clinic's zone: ${facts}`);
  await axe.check(page, 'device');
  await fitsWidth(page, 'device');
  await page.screenshot({ path: path.join(outDir, 'console-device.png'), fullPage: true });
  await page.click('nav [data-tab="devices"]');
  await page.screenshot({ path: path.join(outDir, 'console-devices.png'), fullPage: true });

  // The console: the patient's sessions with the headline metrics, the trend plots.
  await page.click('nav button[data-tab="patients"]');
  await page.click(`#patients-table tr[data-patient-id="${patientId}"] button`);
  const sessionRow = `#patient-sessions tr[data-session-id="${recorded.session_id}"][data-device-id="ulrr-sim"]`;
  await page.waitForSelector(sessionRow);
  await page.waitForSelector('#adherence-summary:has-text("1 of")');
  const rowText = await page.textContent(sessionRow);
  // The headline metric as the API gives it (SI), shown in mm.
  const md = (recorded.metrics.tracking_md[0] * 1000).toFixed(2) + ' mm';
  if (!rowText.includes('stopped') || !rowText.includes(md)) throw new Error(`session row without 'stopped' and ${md}: ${rowText}`);
  // Its start in the patient's time, as a person reads it.
  const startedShown = recorded.started_local.replace(/T(\d{2}:\d{2}).*([+-]\d{2}:\d{2})$/, ' $1 $2');
  if (!startedShown.endsWith(' +10:00') || !rowText.includes(startedShown)) throw new Error(`session row without ${startedShown}: ${rowText}`);
  await page.waitForSelector('#patient-trend svg#trend-tracking');
  const trendPoints = await page.getAttribute('#patient-trend svg#trend-tracking', 'data-points');
  if (!(Number(trendPoints) > 0)) throw new Error(`trend plot without points: ${trendPoints}`);
  const trendDate = await page.textContent('#patient-trend svg#trend-tracking text.tick.date');
  if (!/^\d{4}-\d{2}-\d{2}$/.test(trendDate)) throw new Error(`trend axis tick is not a date: ${trendDate}`);
  await page.screenshot({ path: path.join(outDir, 'console-patient-sessions.png'), fullPage: true });
  await axe.check(page, 'patient');
  await fitsWidth(page, 'patient');
  // A time zone the server does not know is refused at the detail; the
  // stored one stays.
  await page.fill('#patient-edit-zone', 'Mars/Olympus');
  await page.click('#patient-settings-save');
  await page.waitForSelector('#patient-settings-result.error:has-text("Mars/Olympus")');
  if ((await call('GET', '/api/patients/' + encodeURIComponent(patientId))).data.time_zone !== 'Australia/Brisbane')
    throw new Error('a refused time zone changed the patient record');
  await page.fill('#patient-edit-zone', 'Australia/Brisbane');
  // Arabic from the console: the page at home turns right to left.
  await page.selectOption('#patient-edit-language', 'ar');
  await page.click('#patient-settings-save');
  await page.waitForSelector('#patient-settings-result.ok:has-text("Arabic")');
  await axe.check(page, 'patient (settings saved)');
  await home.waitForFunction(() => document.documentElement.lang === 'ar' && document.documentElement.dir === 'rtl', null, { timeout: 20000 });
  const ar = catalogue('ar');
  await home.waitForFunction((t) => document.querySelector('#pause-label')?.textContent === t, ar['btn.pause']);
  const stop = await home.locator('#btn-stop').boundingBox(), pause = await home.locator('#btn-pause').boundingBox();
  console.log('patient page at home in Arabic: Pause at x', Math.round(pause.x), ', Stop at x', Math.round(stop.x));
  await axe.check(home, 'patient page at home (Arabic, from the clinic)');
  await home.screenshot({ path: path.join(outDir, 'patient-page-ar.png') });

  // The session's page: its blocks and its report, every plot drawn.
  await page.click(`${sessionRow} button`);
  await page.waitForSelector('#tab-session:not([hidden]) #session-report svg#path-xy');
  await page.waitForSelector('#session-title:has-text("ulrr-sim/' + recorded.session_id + '")');
  const blocks = await page.$$('#session-blocks tbody tr');
  if (blocks.length !== 1) throw new Error(`expected the plan's one block, got ${blocks.length}`);
  // Readable words, not the plan's keys; the times' zone named.
  const blockText = await blocks[0].textContent();
  if (!blockText.includes('Passive trajectory') || blockText.includes('passive_trajectory')) throw new Error(`block row: ${blockText}`);
  if (!(await page.textContent('#session-summary')).includes('times in Australia/Brisbane')) throw new Error('the session summary does not name the zone');
  const plots = await page.evaluate(() => [...document.querySelectorAll('#session-report svg.plot-svg')].map((svg) => ({
    id: svg.id, points: Number(svg.dataset.points), height: svg.getBoundingClientRect().height,
    drawn: [...svg.querySelectorAll('path.series')].reduce((a, p) => a + p.getTotalLength(), 0) })));
  for (const id of ['path-xy', 'joint-angles', 'joint-linear', 'interaction-force', 'rom']) {
    const p = plots.find((x) => x.id === id);
    if (!p || !(p.points > 0) || !(p.height > 100)) throw new Error(`report plot ${id}: ${JSON.stringify(p)}`);
    if (id !== 'rom' && !(p.drawn > 100)) throw new Error(`report plot ${id} drawn too short: ${JSON.stringify(p)}`);
  }
  // The frame is unfilled: the page's stylesheet applies to the report.
  const frameFill = await page.evaluate(() => getComputedStyle(document.querySelector('#session-report svg .frame')).fill);
  if (frameFill !== 'none') throw new Error(`report frame filled (${frameFill}): the report styles are missing`);
  console.log('report plots:', plots.map((p) => p.id + ':' + p.points).join(' '));
  await page.screenshot({ path: path.join(outDir, 'console-session-report.png'), fullPage: true });
  await axe.check(page, 'session');
  await fitsWidth(page, 'session');
  await page.click('#session-back');
  await page.waitForSelector('#tab-patients:not([hidden]) #patient-trend svg#trend-rom');
  await page.locator('#patient-trend').screenshot({ path: path.join(outDir, 'console-patient-trend.png') });

  // Calibration from the device's page, on the idle simulated device: 3 s
  // is the shortest capture that still moves the ULRR enough for a fit (in
  // 1 s and 2 s the handle has not left the excitation's start: refused as
  // not identifiable). The browser's capture is the console's default, 20 s:
  // axe-core and the screenshot run while it captures, and at load 13-19 on
  // 2 cores 8 s ended before they did. The CLI's capture stays short.
  const calSeconds = 20;
  const cliCalSeconds = 8;
  // The home screen's emergency stop above is cleared first: an e-stopped
  // device does not move through the excitation.
  await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'rearm']);
  await until('ulrr-sim out of its session and rearmed', 20, async () => {
    const d = (await call('GET', '/api/devices/ulrr-sim')).data;
    return d.online && d.live && !d.live.session_id && d.live.safety === 'ok';
  });
  const versionBefore = (await call('GET', '/api/devices/ulrr-sim')).data.calibration_version;
  // The device's page (the table's Open button) holds the calibration panel.
  const openCalibration = async () => {
    await page.click('nav button[data-tab="devices"]');
    await page.click('#devices-table tr[data-device-id="ulrr-sim"] button');
    await page.waitForSelector('#tab-device:not([hidden]) #calibration-panel[data-device="ulrr-sim"] #cal-form');
  };
  await openCalibration();
  await page.fill('#cal-duration', String(calSeconds));
  await page.click('#cal-start');
  // The capture's progress as the service publishes it over DDS.
  await page.waitForSelector('#calibration-panel[data-state="capturing"] #cal-progress-text:has-text("excitation running")',
    { timeout: 30000 });
  const progressText = await page.textContent('#cal-progress-text');
  if (!new RegExp(`of ${calSeconds}\\.0 s captured`).test(progressText)) throw new Error(`progress text: ${progressText}`);
  console.log('calibration progress:', progressText);
  await page.locator('#calibration-panel').screenshot({ path: path.join(outDir, 'console-device-calibration-capturing.png') });
  await axe.check(page, 'device calibration (capturing)');
  if (await page.getAttribute('#calibration-panel', 'data-state') !== 'capturing')
    throw new Error('the capture ended before axe-core and the screenshot saw it: lengthen calSeconds');
  await page.waitForSelector('#calibration-panel[data-state="succeeded"] #cal-result:not([hidden])', { timeout: 60000 });
  const fitted = await page.$$eval('#cal-result tbody tr', (rows) => rows.map((r) => [...r.cells].map((c) => c.textContent)));
  if (fitted.length !== 3 || !fitted[2][1].endsWith(' mm') || !fitted[0][1].endsWith(' deg'))
    throw new Error(`fitted offsets table: ${JSON.stringify(fitted)}`);
  const job = (await call('GET', '/api/devices/ulrr-sim/calibration')).data;
  const truth = [1.2, -0.8, 3.0];
  job.result.offsets.forEach((v, k) => {
    if (!(Math.abs(v - truth[k]) < 0.5)) throw new Error(`offset ${k + 1} ${v}, true ${truth[k]}: ${JSON.stringify(job.result)}`);
  });
  console.log('calibration result:', JSON.stringify(fitted));
  await axe.check(page, 'device calibration');
  await fitsWidth(page, 'device calibration');
  await page.locator('#calibration-panel').screenshot({ path: path.join(outDir, 'console-device-calibration.png') });
  await page.click('#cal-accept');
  await page.waitForSelector('#calibration-panel[data-state="applied"]', { timeout: 30000 });
  const applied = (await call('GET', '/api/devices/ulrr-sim')).data;
  if (applied.calibration_version !== job.result.version || applied.calibration_version === versionBefore)
    throw new Error(`the device reports calibration version ${applied.calibration_version}, not ${job.result.version}`);
  const steps = (await call('GET', '/api/audit?entity_type=device&entity_id=ulrr-sim&limit=50')).data.entries
    .map((e) => e.action).filter((a) => a.startsWith('calibration.')).reverse();
  if (steps.join(' ') !== 'calibration.request calibration.result calibration.accept calibration.applied')
    throw new Error(`calibration audit: ${steps.join(' ')}`);
  console.log('calibration applied: version', applied.calibration_version, '; audit:', steps.join(' '));
  await axe.check(page, 'device calibration (applied)');

  // The same from the CLI: `calibrate --wait` prints the capture's progress
  // as the service publishes it, then the fit (offsets, standard
  // deviations, residuals) or why it was refused; a fitted one is accepted
  // during a session (the device refuses it) and again after it (applied).
  c = await cli('calibrate', '--device-id', 'ulrr-sim', '--duration', String(cliCalSeconds), '--wait');
  console.log(`rehab-console calibrate --wait (exit ${c.code}):\n${c.out}${c.err}`);
  if (!new RegExp(`captured \\d+\\.\\d of ${cliCalSeconds}\\.0 s, excitation running`).test(c.out))
    throw new Error('rehab-console calibrate --wait printed no progress');
  if ((c.out.match(/: (succeeded|refused|failed)$/gm) || []).length !== 1) throw new Error('rehab-console calibrate --wait: the final state not printed once');
  if (c.code === 0) {
    if (!/^\s+axis\s+offset\s+stddev\s+rms before\s+rms after$/m.test(c.out) || !/^\s+lift\s+-?\d+\.\d{4} mm\s+\d+\.\d{4} mm/m.test(c.out))
      throw new Error('rehab-console calibrate --wait: no table of offsets and standard deviations');
    const req = c.out.match(/--request (\S+)/);
    if (!req) throw new Error('rehab-console calibrate --wait: no request id to accept or reject');
    // Accepted while a session runs, the device refuses it, saying why
    // (exit 7); accepted again once the session has ended, it applies it.
    await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'start']);
    await until('ulrr-sim in a session block', 20, async () => {
      const l = (await call('GET', '/api/devices/ulrr-sim')).data.live;
      return l && l.session_id && l.mode === 'passive_trajectory';
    });
    const busy = await cli('calibration', 'accept', '--device-id', 'ulrr-sim', '--request', req[1], '--wait');
    console.log(`rehab-console calibration accept --wait in a session (exit ${busy.code}): ${busy.out}${busy.err}`);
    if (busy.code !== 7 || !/: device_refused: .+/.test(busy.out)) throw new Error('the device did not refuse a calibration during a session');
    await until('ulrr-sim out of its session', 60, async () => {
      const l = (await call('GET', '/api/devices/ulrr-sim')).data.live;
      return l && !l.session_id;
    });
    const retry = await cli('calibration', 'accept', '--device-id', 'ulrr-sim', '--request', req[1], '--wait');
    console.log(`rehab-console calibration accept --wait after it (exit ${retry.code}): ${retry.out}${retry.err}`);
    if (retry.code !== 0 || !retry.out.includes(': applied')) throw new Error('the retried calibration was not applied');
    await until('ulrr-sim to report the retried calibration', 20, async () =>
      (await call('GET', '/api/devices/ulrr-sim')).data.calibration_version !== applied.calibration_version);
  } else if (c.code !== 6 || !/result version \S+: (refused|failed)/.test(c.out)) {
    throw new Error(`rehab-console calibrate --wait: exit ${c.code}`);
  }
  const cliSteps = (await call('GET', '/api/audit?entity_type=device&entity_id=ulrr-sim&limit=50')).data.entries
    .map((e) => e.action).filter((a) => a.startsWith('calibration.')).reverse().slice(4);
  const wantSteps = c.code === 0
    ? 'calibration.request calibration.result calibration.accept calibration.refused calibration.accept calibration.applied'
    : 'calibration.request calibration.result';
  if (cliSteps.join(' ') !== wantSteps) throw new Error(`CLI calibration audit: ${cliSteps.join(' ')}, expected ${wantSteps}`);
  // Then a 1 s capture: too short to identify the offsets, refused (it
  // comes last: a capture right after it starts from where it stopped and
  // moves too little); the home screen lists it among the patient's open
  // alerts.
  await openCalibration();
  await page.fill('#cal-duration', '1');
  await page.click('#cal-start');
  await page.waitForSelector('#calibration-panel:is([data-state="refused"], [data-state="failed"])', { timeout: 60000 });
  console.log('short calibration:', await page.textContent('#cal-state'));
  await axe.check(page, 'device calibration (refused)');
  await page.locator('#calibration-panel').screenshot({ path: path.join(outDir, 'console-device-calibration-refused.png') });
  await until('the home screen to show the refused calibration', 30, async () => {
    await page.click('nav [data-tab="home"]');
    const t = await page.textContent(`${homeRow} td[data-alerts]`).catch(() => '');
    return /ulrr-sim: calibration fit (refused|failed)/.test(t) ? t : null;
  });
  console.log('home alerts:', await page.textContent(`${homeRow} td[data-alerts]`));
  await page.screenshot({ path: path.join(outDir, 'console-home-calibration-refused.png'), fullPage: true });
  // The fake device goes away: home shows it offline.
  fakeDevice.kill('SIGTERM');
  await until('the home screen to show ulrr-e2e offline', 30, async () => {
    await page.click('nav [data-tab="home"]');
    return page.$(`${homeRow} [data-device-id="ulrr-e2e"][data-state="offline"]`);
  });
  await axe.check(page, 'home (device offline)');
  await page.screenshot({ path: path.join(outDir, 'console-home-offline.png'), fullPage: true });
  // A session the site database does not get: the recorder stops, a longer
  // session starts, and once the clinic's recording_stale_after (10 s) has
  // passed home shows the device in session but not recorded, an open alert.
  recorder.kill('SIGTERM');
  const rxSim = issued2.data.prescription;
  const longPlan = { ...shortPlan, notes: 'e2e: four passive circles', blocks: [{ ...shortPlan.blocks[0], repetitions: 4 }] };
  const issued3 = await call('POST', '/api/prescriptions', { patient_id: patientId, device_id: 'ulrr-sim',
    prescription_id: rxSim.id, base_version: rxSim.version, plan: longPlan });
  if (issued3.status !== 201) throw new Error('prescribing the longer plan on ulrr-sim: ' + JSON.stringify(issued3.data));
  await until('ulrr-sim to accept the longer plan', 30, async () => {
    const d = (await call('GET', '/api/devices/ulrr-sim')).data;
    return d.prescription && d.prescription.version === rxSim.version + 1 && d.prescription.delivery === 'accepted';
  });
  await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'start']);
  await until('the home screen to show ulrr-sim in session, not recorded', 45, async () => {
    await page.click('nav [data-tab="home"]');
    return (await page.$(`${homeRow} [data-device-id="ulrr-sim"][data-state="not_recorded"]`)) &&
      (await page.textContent(`${homeRow} td[data-alerts]`)).includes('ulrr-sim: session not recorded');
  });
  await axe.check(page, 'home (session not recorded)');
  await page.screenshot({ path: path.join(outDir, 'console-home-not-recorded.png'), fullPage: true });
  await run(cmdBin, ['--device-id', 'ulrr-sim', '--issuer', 'e2e', 'stop']);
  console.log('screenshots in', outDir);
  axe.assertClean();
  if (overflows.length) throw new Error('wider than the 1024 px viewport: ' + overflows.join(', '));
  console.log('e2e: ok');
} catch (e) {
  console.error('e2e: FAILED:', e.message);
  failed = true;
} finally {
  if (browser) await browser.close().catch(() => {});
  cleanup();
  rmSync(work, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
