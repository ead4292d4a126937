// RehabLink clinic console: plain JavaScript against rehab-clinic's JSON API
// (the same API as rehab-console). No framework, nothing fetched from elsewhere.
'use strict';

const state = { token: sessionStorage.getItem('rehab-token') || '', schema: null, base: null, poll: null };
const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('data-')) e.setAttribute(k, v);
    else e[k] = v;
  }
  for (const c of children) e.append(c);
  return e;
}

async function api(method, path, body) {
  const headers = {};
  if (state.token) headers.Authorization = 'Bearer ' + state.token;
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  const res = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = await res.json(); } catch (e) { data = { error: { message: 'the server sent no JSON (HTTP ' + res.status + ')' } }; }
  if (res.status === 401 && path !== '/api/login') { showLogin((data.error && data.error.message) || 'log in again'); }
  return { status: res.status, ok: res.ok, data };
}

function errorText(r) { return (r.data && r.data.error && r.data.error.message) || ('HTTP ' + r.status); }

// ------------------------------------------------------------ login
function showLogin(message) {
  state.token = '';
  sessionStorage.removeItem('rehab-token');
  if (state.poll) { clearInterval(state.poll); state.poll = null; }
  $('app-view').hidden = true;
  $('whoami').hidden = true;
  $('login-view').hidden = false;
  $('login-error').textContent = message || '';
}

async function showApp() {
  const me = await api('GET', '/api/me');
  if (!me.ok) return;
  $('whoami-name').textContent = me.data.id + ' (' + me.data.role + ')';
  $('whoami').hidden = false;
  $('login-view').hidden = true;
  $('app-view').hidden = false;
  await refreshPatients();
  await refreshDevices();
  state.poll = setInterval(refreshDevices, 1000);
}

$('login-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const r = await api('POST', '/api/login', { user: $('login-user').value, password: $('login-password').value });
  if (!r.ok) { $('login-error').textContent = errorText(r); return; }
  state.token = r.data.token;
  sessionStorage.setItem('rehab-token', state.token);
  $('login-password').value = '';
  $('login-error').textContent = '';
  showApp();
});
$('logout').addEventListener('click', async () => { await api('POST', '/api/logout', {}); showLogin('logged out'); });

for (const b of document.querySelectorAll('nav button')) {
  b.addEventListener('click', () => {
    showTab(b.dataset.tab);
    if (b.dataset.tab === 'prescribe') loadEditorChoices();
  });
}

// ------------------------------------------------------------ patients
async function refreshPatients() {
  const r = await api('GET', '/api/patients');
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  const body = $('patients-table').querySelector('tbody');
  body.replaceChildren();
  for (const p of r.data.patients) {
    const show = el('button', { type: 'button', text: 'Details' });
    show.addEventListener('click', () => showPatient(p.id));
    body.append(el('tr', { 'data-patient-id': p.id }, el('td', { text: p.id }), el('td', { text: p.alias }),
      el('td', { text: p.therapist_id }), el('td', {}, show)));
  }
}

$('patient-add').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const body = { alias: $('patient-alias').value };
  if ($('patient-id').value) body.id = $('patient-id').value;
  const r = await api('POST', '/api/patients', body);
  if (!r.ok) { $('patient-add-result').textContent = errorText(r); $('patient-add-result').className = 'error'; return; }
  $('patient-add-result').textContent = 'added ' + r.data.id;
  $('patient-add-result').className = 'ok';
  $('patient-alias').value = '';
  $('patient-id').value = '';
  await refreshPatients();
});

async function showPatient(id) {
  const r = await api('GET', '/api/patients/' + encodeURIComponent(id));
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  $('patient-detail').hidden = false;
  $('patient-detail-id').textContent = id;
  const rx = $('patient-prescriptions').querySelector('tbody');
  rx.replaceChildren();
  for (const v of r.data.prescriptions) {
    rx.append(el('tr', {}, el('td', { text: v.id }), el('td', { text: String(v.version) }), el('td', { text: v.device_id }),
      el('td', { text: v.active ? 'active' : 'revoked' }),
      el('td', { text: v.delivery + (v.delivery_reason ? ': ' + v.delivery_reason : ''), class: 'delivery-' + v.delivery }),
      el('td', { text: v.issued_utc })));
  }
  showPatientSessions(id);
  showPatientTrend(id);
  const a = await api('GET', '/api/patients/' + encodeURIComponent(id) + '/adherence?days=7');
  if (!a.ok) { $('adherence-summary').textContent = errorText(a); return; }
  const pct = a.data.adherence_percent === null ? 'n/a' : a.data.adherence_percent + ' %';
  $('adherence-summary').textContent = a.data.completed_sessions + ' of ' + a.data.expected_sessions +
    ' prescribed sessions completed (' + pct + '), ' + a.data.partial_sessions + ' partial';
  const days = $('adherence-days').querySelector('tbody');
  days.replaceChildren();
  for (const d of a.data.per_day) {
    days.append(el('tr', {}, el('td', { text: d.date }), el('td', { text: String(d.completed) }),
      el('td', { text: String(d.partial) }), el('td', { text: String(d.sessions_per_day) + (d.over_daily_limit ? ' (exceeded)' : '') })));
  }
}

// ------------------------------------------------------------ sessions and results
// From the site database the recorder writes (GET /api/sessions...): the
// same content and reports as rehab-review. Metrics are SI in the API; shown
// in mm (ULRR) or degrees (SPINDLE) as the reports do.
const PAGE = 20;
function display(unit) { return unit === 'rad' ? { scale: 180 / Math.PI, text: 'deg' } : { scale: 1000, text: 'mm' }; }
function shown(v, unit, digits) {
  if (v === null || v === undefined) return '-';
  const d = display(unit);
  return (v * d.scale).toFixed(digits) + ' ' + d.text;
}

// A report (self-contained HTML from the API) shown inside the page: its
// body's elements are taken over (scripts never run: the page's policy and
// DOMParser), its inline styles are replaced by style.css's .report rules.
function showReport(box, html) {
  const doc = new DOMParser().parseFromString(html, 'text/html');
  box.replaceChildren(...[...doc.body.childNodes].map((n) => document.importNode(n, true)));
}
// A report as a file download (prints on A4 from any browser).
function download(html, name) {
  const url = URL.createObjectURL(new Blob([html], { type: 'text/html' }));
  const a = el('a', { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
async function fetchReport(path) {
  const headers = state.token ? { Authorization: 'Bearer ' + state.token } : {};
  const res = await fetch(path, { headers });
  if (res.ok) return { ok: true, html: await res.text() };
  let message = 'HTTP ' + res.status;
  try { const j = await res.json(); message = (j.error && j.error.message) || message; } catch (e) { /* not JSON */ }
  return { ok: false, status: res.status, message };
}

async function showPatientSessions(id, offset = 0) {
  const body = $('patient-sessions').querySelector('tbody');
  if (offset === 0) body.replaceChildren();
  const r = await api('GET', '/api/sessions?patient=' + encodeURIComponent(id) + '&limit=' + PAGE + '&offset=' + offset);
  if (!r.ok) { $('patient-sessions-note').textContent = errorText(r); $('patient-sessions-more').hidden = true; return; }
  for (const s of r.data.sessions) {
    const m = s.metrics || {};
    const open = el('button', { type: 'button', text: 'Open' });
    open.addEventListener('click', () => showSession(id, s.device_id, s.session_id));
    body.append(el('tr', { 'data-session-id': s.session_id, 'data-device-id': s.device_id },
      el('td', { text: s.started_local || s.started_utc }), el('td', { text: s.device_id }), el('td', { text: s.session_id }),
      el('td', { text: s.status, class: 'session-' + s.status }), el('td', { text: String(s.blocks_completed) }),
      el('td', { text: String(m.repetitions ?? '-') }),
      el('td', { text: shown(m.tracking_md && m.tracking_md[0], m.unit, 2) }),
      el('td', { text: shown(m.rom && m.rom[0], m.unit, 0) }),
      el('td', { text: String(s.samples_lost) }), el('td', {}, open)));
  }
  const seen = offset + r.data.sessions.length;
  $('patient-sessions-note').textContent = r.data.total === 0 ? 'No recorded sessions yet.'
    : 'Showing the ' + seen + ' most recent of ' + r.data.total + ' recorded sessions.';
  const more = $('patient-sessions-more');
  more.hidden = seen >= r.data.total;
  more.onclick = () => showPatientSessions(id, seen);
}

async function showPatientTrend(id) {
  const box = $('patient-trend');
  box.replaceChildren();
  $('patient-trend-download').hidden = true;
  const r = await fetchReport('/api/patients/' + encodeURIComponent(id) + '/trend/report');
  if (!r.ok) { box.append(el('p', { class: 'note', text: r.status === 404 ? 'No trend yet: no recorded sessions.' : r.message })); return; }
  showReport(box, r.html);
  $('patient-trend-download').hidden = false;
  $('patient-trend-download').onclick = () => download(r.html, 'patient-' + id + '.html');
}

function showTab(name) {
  for (const o of document.querySelectorAll('nav button')) o.classList.toggle('active', o.dataset.tab === name);
  for (const t of document.querySelectorAll('.tab')) t.hidden = t.id !== 'tab-' + name;
}

async function showSession(patientId, device, session) {
  const path = '/api/sessions/' + encodeURIComponent(device) + '/' + encodeURIComponent(session);
  const r = await api('GET', path);
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  showTab('session');
  $('session-back').onclick = () => showTab('patients');
  const j = r.data, s = j.session;
  $('session-title').textContent = device + '/' + session;
  $('session-summary').textContent = 'Patient ' + s.patient_id + ', prescription ' + s.prescription_id + ' v' +
    s.prescription_version + '; started ' + (s.started_local || s.started_utc) + ', ' + (s.ended_utc ? 'ended ' + (s.ended_local || s.ended_utc) : 'not ended') +
    ' (' + s.status + '); ' + s.samples_recorded + ' samples, ' + s.samples_lost + ' lost in ' + s.gaps + ' gap(s); metrics ' +
    j.metrics_source + '.';
  const blocks = $('session-blocks').querySelector('tbody');
  blocks.replaceChildren(...j.blocks.map((b) => el('tr', {}, el('td', { text: String(b.block_index + 1) }),
    el('td', { text: b.mode }), el('td', { text: b.started_local || b.started_utc }), el('td', { text: b.ended_local || b.ended_utc || '' }),
    el('td', { text: String(b.repetitions) }))));
  const events = $('session-events').querySelector('tbody');
  events.replaceChildren(
    ...j.faults.map((f) => el('tr', { class: 'fault' }, el('td', { text: f.local || f.utc }),
      el('td', { text: 'fault ' + f.code + (f.active ? ' raised: ' : ' cleared: ') + f.message }))),
    ...j.gaps.map((g) => el('tr', { class: 'gap' }, el('td', { text: g.after_local || g.after_utc }),
      el('td', { text: g.count + ' sample(s) lost from sequence ' + g.first_missing }))));
  $('session-events').hidden = j.faults.length + j.gaps.length === 0;
  const box = $('session-report');
  box.replaceChildren(el('p', { class: 'note', text: 'loading the report...' }));
  const rep = await fetchReport(path + '/report');
  if (!rep.ok) { box.replaceChildren(el('p', { class: 'error', text: rep.message })); return; }
  showReport(box, rep.html);
  $('session-download').onclick = () => download(rep.html, 'session-' + device + '-' + session + '.html');
}

// ------------------------------------------------------------ devices (live)
// Whether the running session reaches the site database (the recorder's
// reports, compared by the clinic with the state it receives itself).
const RECORDING_TEXT = {
  recorded: 'recorded', not_recorded: 'NOT RECORDED', pending: 'starting',
  idle: '', offline: '',
};
function recordingCell(rec) {
  const st = (rec && rec.state) || 'offline';
  const attrs = { text: RECORDING_TEXT[st] ?? st, class: 'recording recording-' + st };
  if (st === 'not_recorded') {
    attrs.title = rec.stored_utc ? 'the recorder stored nothing new of this session since ' + rec.stored_utc
      : 'no recorder reported storing this device';
  }
  return attrs;
}
async function refreshDevices() {
  if (!state.token) return;
  const r = await api('GET', '/api/devices');
  if (!r.ok) return;
  const body = $('devices-table').querySelector('tbody');
  body.replaceChildren();
  for (const d of r.data.devices) {
    const rx = d.prescription;
    const live = d.live || {};
    body.append(el('tr', { 'data-device-id': d.id },
      el('td', { text: d.id }), el('td', { text: d.model }),
      el('td', { text: d.online ? 'online' : 'offline', class: d.online ? 'online' : 'offline' }),
      el('td', { text: live.mode || '' }), el('td', { text: live.safety || '' }),
      el('td', recordingCell(d.recording)),
      el('td', { text: d.assigned_patient_id }),
      el('td', { text: rx ? rx.id + ' v' + rx.version + (rx.active ? '' : ' (revoked)') : 'none' }),
      el('td', { text: rx ? rx.delivery + (rx.delivery_reason ? ': ' + rx.delivery_reason : '') : '', class: rx ? 'delivery delivery-' + rx.delivery : 'delivery' }),
      el('td', { text: d.last_seen_utc }),
      el('td', {}, calibrateButton(d.id))));
  }
}
// The device's calibration panel (calibration.js).
function calibrateButton(id) {
  const b = el('button', { type: 'button', text: 'Calibrate', 'data-calibrate': id });
  b.setAttribute('aria-label', 'Calibrate ' + id);
  b.addEventListener('click', () => window.RehabCalibration.show($('device-calibration'), id, api));
  return b;
}

// ------------------------------------------------------------ prescription editor
async function loadEditorChoices() {
  const [p, d] = await Promise.all([api('GET', '/api/patients'), api('GET', '/api/devices')]);
  if (!p.ok || !d.ok) return;
  const keepP = $('rx-patient').value, keepD = $('rx-device').value;
  $('rx-patient').replaceChildren(el('option', { value: '', text: '(patient)' }),
    ...p.data.patients.map((x) => el('option', { value: x.id, text: x.id + (x.alias ? ' - ' + x.alias : '') })));
  $('rx-device').replaceChildren(el('option', { value: '', text: '(device)' }),
    ...d.data.devices.map((x) => el('option', { value: x.id, text: x.id + ' (' + x.model + ')' })));
  $('rx-patient').value = keepP;
  $('rx-device').value = keepD;
}

$('rx-device').addEventListener('change', () => loadSchema());
$('rx-patient').addEventListener('change', () => findBase());

async function loadSchema() {
  const id = $('rx-device').value;
  state.schema = null;
  $('rx-limits').replaceChildren(el('legend', { text: 'Patient safety limits' }));
  $('rx-schedule').replaceChildren(el('legend', { text: 'Schedule' }));
  $('rx-blocks').replaceChildren();
  if (!id) return;
  const r = await api('GET', '/api/devices/' + encodeURIComponent(id) + '/schema');
  if (!r.ok) { $('rx-message').textContent = errorText(r); return; }
  state.schema = r.data;
  for (const f of r.data.limits) $('rx-limits').append(fieldFor('limits', f));
  for (const f of r.data.schedule) $('rx-schedule').append(fieldFor('schedule', f));
  $('rx-limits').append(el('p', { class: 'note', text: 'Device limits from ' + r.data.source }));
  await findBase();
}

// The prescription in force for this patient and device, if any: the editor
// then issues a new version of it, based on its latest version.
async function findBase() {
  state.base = null;
  $('rx-base').textContent = '';
  const p = $('rx-patient').value, d = $('rx-device').value;
  if (!p || !d) return;
  const r = await api('GET', '/api/prescriptions?patient_id=' + encodeURIComponent(p) + '&device_id=' + encodeURIComponent(d));
  if (!r.ok) return;
  const cur = r.data.prescriptions.find((v) => v.active);
  if (cur) {
    state.base = { id: cur.id, version: cur.version };
    $('rx-base').textContent = 'new version of ' + cur.id + ' (based on version ' + cur.version + ')';
  }
}

function unitLabel(f) { return f.unit ? ' [' + f.unit + ']' : ''; }

function fieldFor(prefix, f) {
  const path = prefix + '.' + f.key;
  const box = el('div', { class: 'field', 'data-error-for': path });
  const label = el('label', { text: f.key + unitLabel(f) + (f.required ? ' *' : '') });
  box.append(label);
  const hint = f.min !== undefined ? 'device: ' + f.min + ' .. ' + f.max : '';
  if (f.pair) {
    box.append(el('input', { type: 'text', inputMode: 'decimal', 'data-path': path + '[0]', placeholder: 'lower', title: hint }));
    box.append(el('input', { type: 'text', inputMode: 'decimal', 'data-path': path + '[1]', placeholder: 'upper', title: hint }));
  } else if (f.choices) {
    const s = el('select', { 'data-path': path });
    if (!f.required) s.append(el('option', { value: '', text: f.default ? '(default: ' + f.default + ')' : '(none)' }));
    for (const c of f.choices) s.append(el('option', { value: c, text: c }));
    box.append(s);
  } else if (f.date) {
    box.append(el('input', { type: 'date', 'data-path': path }));
  } else {
    const ph = f.default !== undefined ? 'default ' + f.default : '';
    box.append(el('input', { type: 'text', inputMode: 'decimal', 'data-path': path, placeholder: ph, title: hint }));
  }
  box.append(el('span', { class: 'field-error' }));
  return box;
}

function modeFields(mode) {
  const m = state.schema && state.schema.modes.find((x) => x.mode === mode);
  return m ? m.fields : [];
}

function addBlock(values = {}) {
  if (!state.schema) { $('rx-message').textContent = 'choose a device first'; return; }
  const i = $('rx-blocks').children.length;
  const block = el('div', { class: 'block', 'data-block': String(i) });
  const mode = el('select', { 'data-path': 'blocks[' + i + '].mode', class: 'mode' });
  for (const m of state.schema.modes) mode.append(el('option', { value: m.mode, text: m.mode }));
  if (values.mode) mode.value = values.mode;
  const remove = el('button', { type: 'button', text: 'Remove' });
  remove.addEventListener('click', () => { const all = readBlocks(); all.splice(i, 1); renderBlocks(all); });
  const fields = el('div', { class: 'fields' });
  const modeBox = el('div', { class: 'field', 'data-error-for': 'blocks[' + i + '].mode' }, el('label', { text: 'mode' }), mode, el('span', { class: 'field-error' }));
  block.append(el('h4', { text: 'Block ' + (i + 1) + ' ' }, remove), modeBox, fields);
  const fill = (vals) => {
    fields.replaceChildren();
    for (const f of modeFields(mode.value)) fields.append(fieldFor('blocks[' + i + ']', f));
    setValues(block, 'blocks[' + i + ']', vals);
  };
  mode.addEventListener('change', () => fill({}));
  $('rx-blocks').append(block);
  fill(values);
}

function renderBlocks(list) {
  $('rx-blocks').replaceChildren();
  for (const b of list) addBlock(b);
}

$('rx-add-block').addEventListener('click', () => addBlock());

function setValues(root, prefix, obj) {
  for (const [k, v] of Object.entries(obj || {})) {
    if (Array.isArray(v)) {
      v.forEach((x, j) => { const e = root.querySelector('[data-path="' + prefix + '.' + k + '[' + j + ']"]'); if (e) e.value = String(x); });
    } else {
      const e = root.querySelector('[data-path="' + prefix + '.' + k + '"]');
      if (e) e.value = String(v);
    }
  }
}

function valueOf(e) {
  const raw = e.value.trim();
  if (raw === '') return undefined;
  if (e.tagName === 'SELECT' || e.type === 'date' || e.tagName === 'TEXTAREA') return raw;
  const n = Number(raw);
  return Number.isFinite(n) ? n : raw;  // the server names a non-number
}

function readSection(root, prefix) {
  const out = {};
  for (const e of root.querySelectorAll('[data-path]')) {
    const path = e.dataset.path;
    if (!path.startsWith(prefix + '.')) continue;
    const rest = path.slice(prefix.length + 1);
    const v = valueOf(e);
    const m = rest.match(/^(\w+)\[(\d)\]$/);
    if (m) {
      out[m[1]] = out[m[1]] || [undefined, undefined];
      out[m[1]][Number(m[2])] = v;
    } else if (v !== undefined) {
      out[rest] = v;
    }
  }
  for (const [k, v] of Object.entries(out)) {
    if (Array.isArray(v) && v.every((x) => x === undefined)) delete out[k];
    else if (Array.isArray(v)) out[k] = v.map((x) => (x === undefined ? null : x));
  }
  return out;
}

function readBlocks() {
  return [...$('rx-blocks').children].map((b, i) => readSection(b, 'blocks[' + i + ']'));
}

function readPlan() {
  const plan = { plan_format: 1, limits: readSection($('rx-limits'), 'limits'), schedule: readSection($('rx-schedule'), 'schedule'), blocks: readBlocks() };
  const notes = $('rx-notes').value.trim();
  if (notes) plan.notes = notes;
  return plan;
}

function loadPlan(plan) {
  for (const e of document.querySelectorAll('#rx-limits [data-path], #rx-schedule [data-path]')) e.value = '';
  setValues($('rx-limits'), 'limits', plan.limits);
  setValues($('rx-schedule'), 'schedule', plan.schedule);
  $('rx-notes').value = plan.notes || '';
  renderBlocks(plan.blocks || []);
}

function clearErrors() {
  for (const f of document.querySelectorAll('#rx-form .field')) {
    f.classList.remove('invalid');
    const s = f.querySelector('.field-error');
    if (s) s.textContent = '';
  }
  $('rx-errors').replaceChildren();
  $('rx-message').textContent = '';
  $('rx-message').className = '';
}

// Each message goes to its field: the exact path, else the path without an
// index ("limits.rom_x_mm[0]" -> "limits.rom_x_mm"); others are listed below.
function showErrors(r) {
  const fields = (r.data.error && r.data.error.fields) || [];
  $('rx-message').textContent = errorText(r);
  $('rx-message').className = 'error';
  for (const f of fields) {
    const text = f.message + (f.allowed ? ' (allowed: ' + f.allowed + ')' : '');
    const candidates = [f.path, f.path.replace(/\[\d\]$/, '')];
    let box = null;
    for (const c of candidates) { box = document.querySelector('#rx-form [data-error-for="' + c + '"]'); if (box) break; }
    if (box) {
      box.classList.add('invalid');
      const s = box.querySelector('.field-error');
      s.textContent = (s.textContent ? s.textContent + '; ' : '') + (box.dataset.errorFor === f.path ? '' : f.path + ': ') + text;
    } else {
      $('rx-errors').append(el('li', { text: (f.path || 'plan') + ': ' + text, 'data-path': f.path }));
    }
  }
}

async function submit(validateOnly) {
  clearErrors();
  const body = { patient_id: $('rx-patient').value, device_id: $('rx-device').value, plan: readPlan() };
  if (state.base) { body.prescription_id = state.base.id; body.base_version = state.base.version; }
  const r = await api('POST', validateOnly ? '/api/prescriptions/validate' : '/api/prescriptions', body);
  if (!r.ok) {
    showErrors(r);
    if (r.status === 409) $('rx-message').textContent += ' - your edits are kept in the form.';
    return;
  }
  $('rx-message').className = 'ok';
  if (validateOnly) {
    $('rx-message').textContent = 'valid for ' + body.device_id + ' (limits: ' + r.data.limits_source + ')';
  } else {
    const v = r.data.prescription;
    $('rx-message').textContent = 'issued ' + v.id + ' version ' + v.version + ' to ' + v.device_id + ' (delivery: ' + v.delivery + ')';
    state.base = { id: v.id, version: v.version };
    $('rx-base').textContent = 'new version of ' + v.id + ' (based on version ' + v.version + ')';
  }
}
$('rx-validate').addEventListener('click', () => submit(true));
$('rx-issue').addEventListener('click', () => submit(false));

$('rx-import').addEventListener('click', async () => {
  clearErrors();
  if (!state.schema) { $('rx-message').textContent = 'choose a device first'; return; }
  const r = await api('POST', '/api/plans/parse', { plan_text: $('rx-import-text').value, plan_format: $('rx-import-format').value });
  if (!r.ok) { showErrors(r); return; }
  loadPlan(r.data.plan);
  $('rx-message').textContent = 'plan loaded: check it, then validate or issue';
});

// ------------------------------------------------------------ start
if (state.token) showApp(); else showLogin('');
