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
    else if (k.startsWith('data-') || k.startsWith('aria-') || k === 'role' || k === 'for') e.setAttribute(k, v);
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
  if (state.homePoll) { clearInterval(state.homePoll); state.homePoll = null; }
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
  showTab('home');
  await refreshPatients();
  await refreshDevices();
  await refreshHome();
  state.poll = setInterval(refreshDevices, 1000);
  state.homePoll = setInterval(() => { if (state.tab === 'home') refreshHome(); }, 10000);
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

// ARIA tabs (WAI-ARIA Authoring Practices): the selected tab is the one in
// the tab order, the arrow keys, Home and End move between tabs.
const TABS = () => [...document.querySelectorAll('[role=tablist] [role=tab]')];
function openTab(name) {
  showTab(name);
  if (name === 'prescribe') loadEditorChoices();
  if (name === 'home') refreshHome();
}
for (const b of TABS()) {
  b.addEventListener('click', () => openTab(b.dataset.tab));
  b.addEventListener('keydown', (ev) => {
    const all = TABS(), i = all.indexOf(b);
    const to = { ArrowRight: i + 1, ArrowLeft: i - 1, Home: 0, End: all.length - 1 }[ev.key];
    if (to === undefined) return;
    ev.preventDefault();
    const t = all[(to + all.length) % all.length];
    t.focus();
    openTab(t.dataset.tab);
  });
}

// ------------------------------------------------------------ patients
// The languages the patient's page at home ships (rehab-display), each
// named in English and in itself; '' leaves it to the device's display.
const LANGUAGES = [
  ['', "The device's own"], ['en', 'English'], ['es', 'Spanish (Español)'],
  ['de', 'German (Deutsch)'], ['it', 'Italian (Italiano)'], ['zh-Hans', 'Chinese, Simplified (简体中文)'], ['ar', 'Arabic (العربية)'],
];
const languageName = (tag) => (LANGUAGES.find(([t]) => t === tag) || [tag, tag || 'the device\'s own'])[1];
for (const s of document.querySelectorAll('select.language')) {
  s.replaceChildren(...LANGUAGES.map(([v, t]) => el('option', { value: v, text: t })));
}
// Time-zone names offered as suggestions (any IANA name is accepted; the
// server checks it against its tzdata).
try {
  $('zone-list').replaceChildren(...Intl.supportedValuesOf('timeZone').map((z) => el('option', { value: z })));
} catch (e) { /* an older browser: no suggestions */ }

// An instant (UTC, ISO 8601) as people read it in an IANA zone: the local
// date and time with its offset ("2026-12-24 18:06 +10:00"); the UTC text
// when the browser does not know the zone.
function localTime(utc, zone) {
  if (!utc) return '';
  const t = new Date(utc);
  if (!zone || Number.isNaN(t.getTime())) return utc;
  try {
    const parts = Object.fromEntries(new Intl.DateTimeFormat('en-CA', { timeZone: zone, year: 'numeric', month: '2-digit', day: '2-digit',
      hour: '2-digit', minute: '2-digit', hourCycle: 'h23', timeZoneName: 'longOffset' }).formatToParts(t).map((p) => [p.type, p.value]));
    const off = parts.timeZoneName === 'GMT' ? '+00:00' : parts.timeZoneName.replace('GMT', '');
    return parts.year + '-' + parts.month + '-' + parts.day + ' ' + parts.hour + ':' + parts.minute + ' ' + off;
  } catch (e) { return utc; }
}

// A local time from the API ("2026-12-25T00:13:33.333+10:00") as people
// read it: "2026-12-25 00:13 +10:00" (date, minutes, the offset kept).
function localText(t) {
  const m = /^(\d{4}-\d{2}-\d{2})T(\d{2}:\d{2})(?::\d{2}(?:\.\d+)?)?(Z|[+-]\d{2}:\d{2})$/.exec(t || '');
  return m ? m[1] + ' ' + m[2] + ' ' + (m[3] === 'Z' ? 'UTC' : m[3]) : (t || '');
}

// The patient's week (Monday to today, in their zone) in whole sessions, as
// a therapist counts them: "This week (from Monday 2026-03-09): 2 of 3
// sessions due so far (67 %), 5 prescribed this week".
function weekText(w) {
  if (!w) return '';
  const pct = w.adherence_percent === null ? '' : ' (' + Math.round(w.adherence_percent) + ' %)';
  const due = w.expected_whole_sessions === 0 ? w.completed_sessions + ' done, none due yet'
    : w.completed_sessions + ' of ' + w.expected_whole_sessions + (w.expected_whole_sessions === 1 ? ' session' : ' sessions') + ' due so far' + pct;
  return 'This week (from Monday ' + w.start_date + '): ' + due + ', ' + w.week_whole_sessions + ' prescribed this week';
}

async function refreshPatients() {
  const r = await api('GET', '/api/patients');
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  const body = $('patients-table').querySelector('tbody');
  body.replaceChildren();
  for (const p of r.data.patients) {
    const show = el('button', { type: 'button', class: 'btn btn-small', text: 'Details', 'aria-label': 'Details of ' + p.id });
    show.addEventListener('click', () => showPatient(p.id));
    body.append(el('tr', { 'data-patient-id': p.id }, el('td', { text: p.id }), el('td', { text: p.alias }),
      el('td', { text: p.therapist_id }), el('td', { text: p.time_zone || "the clinic's", class: 'zone' }),
      el('td', { text: languageName(p.language || ''), class: 'language' }), el('td', {}, show)));
  }
}

$('patient-add').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const body = { alias: $('patient-alias').value };
  if ($('patient-id').value) body.id = $('patient-id').value;
  if ($('patient-zone').value.trim()) body.time_zone = $('patient-zone').value.trim();
  if ($('patient-language').value) body.language = $('patient-language').value;
  const r = await api('POST', '/api/patients', body);
  if (!r.ok) { $('patient-add-result').textContent = errorText(r); $('patient-add-result').className = 'error'; return; }
  $('patient-add-result').textContent = 'added ' + r.data.id;
  $('patient-add-result').className = 'ok';
  for (const id of ['patient-alias', 'patient-id', 'patient-zone', 'patient-language']) $(id).value = '';
  await refreshPatients();
});

// The shown patient's time zone and language (PATCH with the revision
// read: a concurrent change is a conflict, said, nothing overwritten).
$('patient-settings').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const p = state.patient;
  if (!p) return;
  const out = $('patient-settings-result');
  const r = await api('PATCH', '/api/patients/' + encodeURIComponent(p.id),
    { revision: p.revision, time_zone: $('patient-edit-zone').value.trim(), language: $('patient-edit-language').value });
  if (!r.ok) { out.textContent = errorText(r); out.className = 'error'; return; }
  await refreshPatients();
  await showPatient(p.id);
  $('patient-settings-result').textContent = 'saved: time zone ' + (r.data.time_zone || "the clinic's") + ', language ' + languageName(r.data.language || '');
  $('patient-settings-result').className = 'ok';
});

async function showPatient(id) {
  const r = await api('GET', '/api/patients/' + encodeURIComponent(id));
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  $('patient-detail').hidden = false;
  $('patient-detail-id').textContent = id;
  state.patient = r.data;
  const zone = r.data.time_zone_in_effect;
  $('patient-edit-zone').value = r.data.time_zone || '';
  $('patient-edit-zone').placeholder = "the clinic's (" + zone + ')';
  $('patient-edit-zone-hint').textContent = 'In effect: ' + zone + (r.data.time_zone ? '' : ", the clinic's") + '; empty: the clinic\'s';
  $('patient-edit-language').value = r.data.language || '';
  $('patient-settings-result').textContent = '';
  // Opened from a list: the detail is where the keyboard and the eye go next.
  $('patient-detail-title').focus({ preventScroll: true });
  $('patient-detail').scrollIntoView({ block: 'start' });
  const rx = $('patient-prescriptions').querySelector('tbody');
  rx.replaceChildren();
  for (const v of r.data.prescriptions) {
    rx.append(el('tr', {}, el('td', { text: v.id }), el('td', { text: String(v.version) }), el('td', { text: v.device_id }),
      el('td', { text: v.active ? 'active' : 'revoked' }),
      el('td', { text: v.delivery + (v.delivery_reason ? ': ' + v.delivery_reason : ''), class: 'delivery-' + v.delivery }),
      el('td', { text: localTime(v.issued_utc, zone), title: v.issued_utc })));
  }
  showPatientSessions(id);
  showPatientTrend(id);
  const a = await api('GET', '/api/patients/' + encodeURIComponent(id) + '/adherence?days=7');
  if (!a.ok) { $('adherence-summary').textContent = errorText(a); $('adherence-week').textContent = ''; return; }
  $('adherence-week').textContent = weekText(a.data.week) + (a.data.week.partial_sessions ? ', ' + a.data.week.partial_sessions + ' partial' : '');
  $('adherence-summary').textContent = 'Last 7 days (' + a.data.from_date + ' to ' + a.data.to_date + '): ' +
    a.data.completed_sessions + ' of ' + a.data.expected_whole_sessions + ' prescribed sessions completed, ' +
    a.data.partial_sessions + ' partial';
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
    const open = el('button', { type: 'button', class: 'btn btn-small', text: 'Open', 'aria-label': 'Open session ' + s.session_id });
    open.addEventListener('click', () => showSession(id, s.device_id, s.session_id));
    body.append(el('tr', { 'data-session-id': s.session_id, 'data-device-id': s.device_id },
      el('td', { text: localText(s.started_local || s.started_utc), class: 'nowrap' }), el('td', { text: s.device_id }), el('td', { text: s.session_id }),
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

// Shows one panel: a tab's, or a page under a tab (a session under
// Patients, a device under Devices), whose tab stays selected.
const PARENT_TAB = { session: 'patients', device: 'devices' };
function showTab(name) {
  state.tab = name;
  const tab = PARENT_TAB[name] || name;
  for (const o of TABS()) {
    const on = o.dataset.tab === tab;
    o.classList.toggle('active', on);
    o.setAttribute('aria-selected', on ? 'true' : 'false');
    o.tabIndex = on ? 0 : -1;
  }
  for (const t of document.querySelectorAll('.tab')) t.hidden = t.id !== 'tab-' + name;
}

const METRICS_SOURCE_TEXT = { stored: 'metrics as the recorder stored them', computed: 'metrics computed from the samples' };
async function showSession(patientId, device, session) {
  const path = '/api/sessions/' + encodeURIComponent(device) + '/' + encodeURIComponent(session);
  const r = await api('GET', path);
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  showTab('session');
  $('session-back').onclick = () => showTab('patients');
  const j = r.data, s = j.session;
  $('session-title').textContent = device + '/' + session;
  $('session-summary').textContent = 'Patient ' + s.patient_id + ', prescription ' + s.prescription_id + ' v' +
    s.prescription_version + '; started ' + localText(s.started_local || s.started_utc) + ', ' + (s.ended_utc ? 'ended ' + localText(s.ended_local || s.ended_utc) : 'not ended') +
    ' (' + s.status + '); ' + s.samples_recorded + ' samples, ' + s.samples_lost + ' lost in ' + s.gaps + ' gap(s); ' +
    (METRICS_SOURCE_TEXT[j.metrics_source] || 'metrics ' + j.metrics_source) + '; times in ' + j.time_zone + '.';
  const blocks = $('session-blocks').querySelector('tbody');
  blocks.replaceChildren(...j.blocks.map((b) => el('tr', {}, el('td', { text: String(b.block_index + 1) }),
    el('td', { text: modeText(b.mode) }), el('td', { text: localText(b.started_local || b.started_utc) }), el('td', { text: localText(b.ended_local || b.ended_utc || '') }),
    el('td', { text: String(b.repetitions) }))));
  const events = $('session-events').querySelector('tbody');
  events.replaceChildren(
    ...j.faults.map((f) => el('tr', { class: 'fault' }, el('td', { text: localText(f.local || f.utc) }),
      el('td', { text: 'fault ' + f.code + (f.active ? ' raised: ' : ' cleared: ') + f.message }))),
    ...j.gaps.map((g) => el('tr', { class: 'gap' }, el('td', { text: localText(g.after_local || g.after_utc) }),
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
  const attrs = { text: RECORDING_TEXT[st] ?? st, class: 'recording recording-' + st, title: '' };
  if (st === 'not_recorded') {
    attrs.title = rec.stored_utc ? 'the recorder stored nothing new of this session since ' + rec.stored_utc
      : 'no recorder reported storing this device';
  }
  return attrs;
}
const MODE_TEXT = {
  passive_trajectory: 'Passive trajectory', cooperative_spring: 'Cooperative spring', admittance: 'Admittance',
  assist_as_needed: 'Assist as needed', rom_assessment: 'Range-of-motion assessment', idle: 'Idle',
};
const modeText = (m) => MODE_TEXT[m] || humanWords(m || '');
const SAFETY_TEXT = { ok: 'OK', warning: 'Warning', protective_stop: 'Protective stop', emergency_stop: 'Emergency stop', fault: 'Fault' };
const humanWords = (s) => (s ? s.charAt(0).toUpperCase() + s.slice(1).replace(/_/g, ' ') : '');

// What a therapist wants to know of a device first: online, in session,
// offline, not recorded (a running session the site database misses), faulted.
function deviceState(d) {
  const live = d.live || {};
  if (!d.online) return { key: 'offline', text: 'Offline', badge: 'muted' };
  if ((live.fault && live.fault !== 'none') || ['fault', 'emergency_stop', 'protective_stop'].includes(live.safety)) {
    return { key: 'faulted', text: 'Faulted: ' + humanWords(live.fault && live.fault !== 'none' ? live.fault : live.safety), badge: 'danger' };
  }
  if (d.recording && d.recording.state === 'not_recorded') return { key: 'not_recorded', text: 'In session, not recorded', badge: 'danger' };
  if (live.session_id) return { key: 'in_session', text: 'In session', badge: 'info' };
  return { key: 'online', text: 'Online', badge: 'ok' };
}

// The table is updated in place: one row per device, kept across refreshes,
// cells rewritten only when their text changes, so focus, selection and a
// screen reader's position are not disturbed every second.
function setCell(td, attrs) {
  const text = attrs.text ?? '';
  if (td.textContent !== text) td.textContent = text;
  const cls = attrs.class || '';
  if (td.className !== cls) td.className = cls;
  const title = attrs.title || '';
  if ((td.getAttribute('title') || '') !== title) { if (title) td.setAttribute('title', title); else td.removeAttribute('title'); }
}
const DEVICE_COLUMNS = 9;
function deviceRow(body, id) {
  let tr = body.querySelector('tr[data-device-id="' + CSS.escape(id) + '"]');
  if (tr) return tr;
  tr = el('tr', { 'data-device-id': id });
  for (let i = 0; i < DEVICE_COLUMNS; ++i) tr.append(el('td'));
  const open = el('button', { type: 'button', class: 'btn btn-small', text: 'Open', 'aria-label': 'Open device ' + id });
  open.addEventListener('click', () => showDevice(id));
  tr.append(el('td', {}, open));
  body.append(tr);
  return tr;
}
function deviceCells(d) {
  const rx = d.prescription;
  const live = d.live || {};
  return [
    { text: d.id, class: 'who nowrap', title: d.model },
    { text: d.online ? 'online' : 'offline', class: d.online ? 'online' : 'offline' },
    { text: modeText(live.mode) }, { text: SAFETY_TEXT[live.safety] || live.safety || '' },
    recordingCell(d.recording),
    { text: d.assigned_patient_id, class: 'nowrap' },
    { text: rx ? rx.id + ' v' + rx.version + (rx.active ? '' : ' (revoked)') : 'none', class: 'nowrap' },
    { text: rx ? rx.delivery + (rx.delivery_reason ? ': ' + rx.delivery_reason : '') : '', class: rx ? 'delivery delivery-' + rx.delivery : 'delivery' },
    { text: localText(d.last_seen_local), title: d.last_seen_utc || '' }];
}
async function refreshDevices() {
  if (!state.token) return;
  const r = await api('GET', '/api/devices');
  if (!r.ok) return;
  state.devices = r.data.devices;
  // Last-seen times are the clinic's (a device belongs to no patient).
  const zone = r.data.devices.length ? r.data.devices[0].time_zone : '';
  for (const z of document.querySelectorAll('.devices-zone')) if (zone && z.textContent !== zone) z.textContent = zone;
  const body = $('devices-table').querySelector('tbody');
  const seen = new Set();
  for (const d of r.data.devices) {
    seen.add(d.id);
    const tr = deviceRow(body, d.id);
    deviceCells(d).forEach((c, i) => setCell(tr.children[i], c));
  }
  for (const tr of [...body.children]) if (!seen.has(tr.dataset.deviceId)) tr.remove();
  if (state.tab === 'device' && state.deviceId) renderDevice(r.data.devices.find((d) => d.id === state.deviceId));
}

// A device's page. Other panels of the device (calibration, calibration.js)
// mount into #calibration-panel and listen for 'rehab:device-shown'
// ({detail: {id, device, api}}) on document.
async function showDevice(id) {
  state.deviceId = id;
  const r = await api('GET', '/api/devices/' + encodeURIComponent(id));
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  showTab('device');
  $('device-back').onclick = () => showTab('devices');
  $('device-title').textContent = id;
  renderDevice(r.data);
  document.dispatchEvent(new CustomEvent('rehab:device-shown', { detail: { id, device: r.data, api } }));
}
function renderDevice(d) {
  if (!d) return;
  const st = deviceState(d);
  const live = d.live || {};
  const rx = d.prescription;
  const facts = [
    ['State', st.text], ['Model', d.model], ['Serial', d.serial || '-'], ['Patient', d.assigned_patient_id || 'not assigned'],
    ['Mode', live.mode ? modeText(live.mode) : '-'], ['Safety', SAFETY_TEXT[live.safety] || live.safety || '-'],
    ['Session', live.session_id ? live.session_id + ', block ' + (live.block_index + 1) + ', repetition ' + live.repetition : '-'],
    ['Recording', RECORDING_TEXT[(d.recording || {}).state] || '-'],
    ['Prescription', rx ? rx.id + ' v' + rx.version + ' (' + rx.delivery + (rx.delivery_reason ? ': ' + rx.delivery_reason : '') + ')' : 'none'],
    ['Last seen', d.last_seen_local ? localText(d.last_seen_local) + ' (' + d.time_zone + ')' : '-']];
  const dl = $('device-facts');
  if (dl.children.length !== facts.length * 2) {
    dl.replaceChildren(...facts.flatMap(([k]) => [el('dt', { text: k }), el('dd')]));
  }
  facts.forEach(([, v], i) => { const dd = dl.children[2 * i + 1]; if (dd.textContent !== v) dd.textContent = v; });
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
  $('rx-presets').replaceChildren();
  $('rx-form').hidden = true;
  $('rx-empty').hidden = false;
  if (!id) return;
  const r = await api('GET', '/api/devices/' + encodeURIComponent(id) + '/schema');
  if (!r.ok) { $('rx-message').textContent = errorText(r); return; }
  state.schema = r.data;
  $('rx-limits').append(el('p', { class: 'note', text: 'This patient\'s limits, inside the device\'s own (from ' + r.data.source + '). Fields marked * are required.' }));
  for (const f of r.data.limits) $('rx-limits').append(fieldFor('limits', f));
  for (const f of r.data.schedule) $('rx-schedule').append(fieldFor('schedule', f));
  renderPresets();
  $('rx-form').hidden = false;
  $('rx-empty').hidden = true;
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

// Readable names for the plan's keys: the key without its unit suffix names
// the quantity, the schema's unit is shown in brackets ("rom_x_mm" with unit
// mm -> "Range of motion, X (mm)"). A key without a name here shows as words.
const KEY_NAMES = {
  rom_x: 'Range of motion, X', rom_y: 'Range of motion, Y', rom_z: 'Range of motion, Z',
  max_speed: 'Maximum speed', max_force: 'Maximum force', max_torque: 'Maximum torque',
  sessions_per_day: 'Sessions per day', sessions_per_week: 'Sessions per week', start_date: 'Start date', end_date: 'End date',
  trajectory: 'Path', adl_task: 'Activity (ADL task)', size: 'Path size', amplitude: 'Amplitude', speed: 'Speed',
  k: 'Spring stiffness', mass: 'Mass', inertia: 'Inertia', damping: 'Damping', gain: 'Assistance gain',
  deadband: 'Dead band', repetitions: 'Repetitions', duration: 'Duration', rest: 'Rest after the block', mode: 'Mode',
};
const UNIT_SUFFIX = /_(mm_s|deg_s|n_s_mm|nm_s_deg|n_mm|nm_deg|kg_m2|mm|deg|n|nm|kg|s)$/;
const ROM_AXES_SPINDLE = { rom_x: 'Range of motion about X', rom_y: 'Range of motion about Y', rom_z: "Range of motion about Z'" };
function keyName(key) {
  if (KEY_NAMES[key]) return KEY_NAMES[key];
  const base = key.replace(UNIT_SUFFIX, '');
  if (key.endsWith('_deg') && ROM_AXES_SPINDLE[base]) return ROM_AXES_SPINDLE[base];
  return KEY_NAMES[base] || humanWords(base);
}
function fieldLabel(f) { return keyName(f.key) + (f.unit && f.unit !== '1' && f.unit !== '-' ? ' (' + f.unit + ')' : ''); }
const CHOICE_TEXT = { adl_profile: 'ADL profile', coop_circle: 'Cooperative circle', none: 'None' };
const choiceText = (c) => CHOICE_TEXT[c] || humanWords(c);
let fieldSeq = 0;

function fieldFor(prefix, f) {
  const path = prefix + '.' + f.key;
  const id = 'f' + (++fieldSeq);
  const box = el('div', { class: 'field', 'data-error-for': path });
  const name = fieldLabel(f) + (f.required ? ' *' : '');
  const range = f.min !== undefined ? 'Device range ' + f.min + ' to ' + f.max + (f.unit && f.unit !== '1' ? ' ' + f.unit : '') : '';
  const hint = range + (f.default !== undefined && !f.choices ? (range ? '; ' : '') + 'default ' + f.default : '') + (f.one_of ? (range ? '; ' : '') + 'repetitions or duration' : '');
  const hintId = id + '-hint';
  const described = hint ? { 'aria-describedby': hintId } : {};
  if (f.pair) {
    const gid = id + '-label';
    box.append(el('span', { class: 'label', id: gid, text: name }));
    box.setAttribute('role', 'group');
    box.setAttribute('aria-labelledby', gid);
    box.append(el('div', { class: 'pair' },
      el('input', { type: 'text', inputMode: 'decimal', 'data-path': path + '[0]', placeholder: 'lower', 'aria-label': keyName(f.key) + ', lower' + (f.unit ? ' (' + f.unit + ')' : ''), ...described }),
      el('span', { text: 'to', 'aria-hidden': 'true' }),
      el('input', { type: 'text', inputMode: 'decimal', 'data-path': path + '[1]', placeholder: 'upper', 'aria-label': keyName(f.key) + ', upper' + (f.unit ? ' (' + f.unit + ')' : ''), ...described })));
  } else {
    box.append(el('label', { for: id, text: name }));
    if (f.choices) {
      const s = el('select', { id, 'data-path': path });
      if (!f.required) s.append(el('option', { value: '', text: f.default ? '(default: ' + choiceText(f.default) + ')' : '(none)' }));
      for (const c of f.choices) s.append(el('option', { value: c, text: choiceText(c) }));
      box.append(s);
    } else if (f.date) {
      box.append(el('input', { id, type: 'date', 'data-path': path }));
    } else {
      box.append(el('input', { id, type: 'text', inputMode: 'decimal', 'data-path': path, ...described }));
    }
  }
  if (hint) box.append(el('span', { class: 'hint', id: hintId, text: hint }));
  box.append(el('span', { class: 'field-error', 'aria-live': 'polite' }));
  return box;
}

function modeFields(mode) {
  const m = state.schema && state.schema.modes.find((x) => x.mode === mode);
  return m ? m.fields : [];
}

// Presets for the common blocks, offered when the device has the mode and
// the choice (ULRR: the papers' paths; SPINDLE: the ADL presets). They
// fill the form only: the device's limits still validate every value.
const PRESETS = {
  ulrr: [
    { name: 'Passive square', block: { mode: 'passive_trajectory', trajectory: 'square', speed_mm_s: 100, repetitions: 5, rest_s: 10 } },
    { name: 'Passive circle', block: { mode: 'passive_trajectory', trajectory: 'circle', speed_mm_s: 100, repetitions: 5, rest_s: 10 } },
    { name: 'Cooperative spring circle', block: { mode: 'cooperative_spring', trajectory: 'coop_circle', k_n_mm: 0.02, duration_s: 120, rest_s: 10 } },
    { name: 'Free movement (admittance)', block: { mode: 'admittance', mass_kg: 2, damping_n_s_mm: 0.02, duration_s: 120, rest_s: 10 } },
    { name: 'Assist as needed, eight', block: { mode: 'assist_as_needed', trajectory: 'eight', gain: 0.5, repetitions: 5, rest_s: 10 } },
    { name: 'Range-of-motion assessment', block: { mode: 'rom_assessment', duration_s: 60 } },
  ],
  spindle: [
    { name: 'Passive jar opening', block: { mode: 'passive_trajectory', adl_task: 'jar', trajectory: 'adl_profile', repetitions: 10, rest_s: 10 } },
    { name: 'Passive pitcher pouring', block: { mode: 'passive_trajectory', adl_task: 'pitcher', trajectory: 'adl_profile', repetitions: 10, rest_s: 10 } },
    { name: 'Cup (admittance)', block: { mode: 'admittance', adl_task: 'cup', duration_s: 120, rest_s: 10 } },
    { name: 'Rotational spring', block: { mode: 'cooperative_spring', k_nm_deg: 0.02, duration_s: 120, rest_s: 10 } },
    { name: 'Assist as needed, screwdriver', block: { mode: 'assist_as_needed', adl_task: 'screwdriver', trajectory: 'adl_profile', gain: 0.5, repetitions: 10, rest_s: 10 } },
    { name: 'Range-of-motion assessment', block: { mode: 'rom_assessment', duration_s: 60 } },
  ],
};
// A preset fits the device when its mode is offered and each value is one
// of the field's choices or inside its range.
function presetFits(block) {
  const fields = state.schema.modes.find((m) => m.mode === block.mode);
  if (!fields) return false;
  return Object.entries(block).every(([k, v]) => {
    if (k === 'mode') return true;
    const f = fields.fields.find((x) => x.key === k);
    if (!f) return false;
    if (f.choices) return f.choices.includes(v);
    return f.min === undefined || (v >= f.min && v <= f.max);
  });
}
function renderPresets() {
  const box = $('rx-presets');
  box.replaceChildren();
  for (const p of PRESETS[state.schema.model] || []) {
    if (!presetFits(p.block)) continue;
    const b = el('button', { type: 'button', class: 'btn btn-small', text: p.name, 'data-preset': p.name });
    b.addEventListener('click', () => { addBlock(p.block); $('rx-message').textContent = 'added "' + p.name + '": adjust it, then validate'; });
    box.append(b);
  }
}

function addBlock(values = {}) {
  if (!state.schema) { $('rx-message').textContent = 'choose a device first'; return; }
  const i = $('rx-blocks').children.length;
  const block = el('div', { class: 'block', 'data-block': String(i), role: 'group', 'aria-labelledby': 'rx-block-title-' + i });
  const modeId = 'rx-block-mode-' + i;
  const mode = el('select', { id: modeId, 'data-path': 'blocks[' + i + '].mode', class: 'mode' });
  for (const m of state.schema.modes) mode.append(el('option', { value: m.mode, text: MODE_TEXT[m.mode] || humanWords(m.mode) }));
  if (values.mode) mode.value = values.mode;
  const remove = el('button', { type: 'button', class: 'btn btn-small btn-danger', text: 'Remove', 'aria-label': 'Remove block ' + (i + 1) });
  remove.addEventListener('click', () => { const all = readBlocks(); all.splice(i, 1); renderBlocks(all); });
  const fields = el('div', { class: 'fields' });
  const modeBox = el('div', { class: 'field', 'data-error-for': 'blocks[' + i + '].mode' },
    el('label', { for: modeId, text: 'Mode' }), mode, el('span', { class: 'field-error' }));
  block.append(el('div', { class: 'block-head' }, el('h3', { id: 'rx-block-title-' + i, text: 'Block ' + (i + 1) }),
    el('span', { class: 'spacer' }), remove), modeBox, fields);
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

// ------------------------------------------------------------ home: who needs attention
// One row per patient in the caller's care: the assigned device's state,
// the last session with its headline metric, adherence this week (the
// patient's Monday to today) against the prescription, and the open alerts
// (low adherence judged on the 6 days before today); patients with alerts
// first. Alert sources are a list so other panels can add theirs
// (state.alertSources.push((row) => [{level, text}, ...])).
state.alertSources = [];
const LOW_ADHERENCE_PERCENT = 50;
function headline(s) {
  const m = (s && s.metrics) || {};
  if (m.tracking_md && m.tracking_md[0] !== null && m.tracking_md[0] !== undefined) return 'Tracking error ' + shown(m.tracking_md[0], m.unit, 1);
  if (m.rom && m.rom[0] !== null && m.rom[0] !== undefined) return 'Range of motion ' + shown(m.rom[0], m.unit, 0);
  if (m.repetitions !== undefined && m.repetitions !== null) return m.repetitions + ' repetitions';
  return '';
}
function alertsOf(row) {
  const out = [];
  for (const d of row.devices) {
    const st = deviceState(d);
    if (st.key === 'faulted') out.push({ level: 'danger', text: d.id + ': ' + st.text });
    if (st.key === 'not_recorded') out.push({ level: 'danger', text: d.id + ': session not recorded' });
  }
  // The newest version of each prescription, as the device answered it.
  for (const v of row.prescriptions || []) {
    if (v.delivery === 'rejected') out.push({ level: 'danger', text: 'Prescription ' + v.id + ' v' + v.version + ' refused' + (v.delivery_reason ? ': ' + v.delivery_reason : '') });
  }
  const s = row.last;
  if (s && s.status === 'aborted') out.push({ level: 'warn', text: 'Last session aborted' });
  if (s && s.samples_lost > 0) out.push({ level: 'warn', text: 'Last session: ' + s.samples_lost + ' samples lost' });
  // Behind only on days that have ended, and only once a whole session was
  // due: a plan on its first day, or one session a week, is not "behind".
  const e = row.adherence && row.adherence.ended_days;
  if (e && e.expected_sessions >= 1 && e.adherence_percent !== null && e.adherence_percent < LOW_ADHERENCE_PERCENT) {
    out.push({ level: 'warn', text: 'Adherence ' + Math.round(e.adherence_percent) + ' % over the 6 days before today' });
  }
  for (const src of state.alertSources) { try { out.push(...(src(row) || [])); } catch (e) { /* a panel's bug stays its own */ } }
  return out;
}
const RANK = { danger: 2, warn: 1 };
// One request (GET /api/attention): the server reads each patient's last
// session and adherence under the same access rule as their own routes.
async function refreshHome() {
  if (!state.token) return;
  const r = await api('GET', '/api/attention?days=7');
  if (!r.ok) { $('app-error').textContent = errorText(r); return; }
  const devices = new Map();
  const rows = r.data.patients.map((x) => {
    for (const d of x.devices) devices.set(d.id, d);
    const row = { patient: x.patient, devices: x.devices, prescriptions: x.prescriptions, last: x.last_session, sessionsError: x.sessions_error, adherence: x.adherence };
    row.alerts = alertsOf(row);
    row.rank = Math.max(0, ...row.alerts.map((a) => RANK[a.level] || 0));
    return row;
  });
  rows.sort((x, y) => y.rank - x.rank || y.alerts.length - x.alerts.length || x.patient.id.localeCompare(y.patient.id));
  // The summary counts every device one sees (unassigned ones too).
  for (const d of state.devices || []) if (!devices.has(d.id)) devices.set(d.id, d);
  renderHome(rows, [...devices.values()]);
}
function badge(level, text) { return el('span', { class: 'badge badge-' + level, text }); }
function renderHome(rows, devices) {
  const attention = rows.filter((r) => r.alerts.length > 0).length;
  const inSession = devices.filter((x) => ['in_session', 'not_recorded'].includes(deviceState(x).key)).length;
  const offline = devices.filter((x) => !x.online).length;
  const card = (cls, n, k) => el('li', { class: cls }, el('span', { class: 'n', text: String(n) }), el('span', { class: 'k', text: k }));
  $('home-summary').replaceChildren(card(attention ? 'attention' : '', attention, attention === 1 ? 'patient needs attention' : 'patients need attention'),
    card('', rows.length, 'patients in your care'), card('', inSession, 'devices in session'), card('', offline, 'devices offline'));
  const body = $('attention-table').querySelector('tbody');
  const trs = rows.map((r) => {
    const p = r.patient;
    const dev = r.devices.length === 0 ? [el('span', { class: 'note', text: 'no device assigned' })]
      : r.devices.map((x) => { const st = deviceState(x); return el('div', { 'data-device-id': x.id, 'data-state': st.key }, el('span', { class: 'who', text: x.id + ' ' }), badge(st.badge, st.text)); });
    const s = r.last;
    const last = s ? [el('span', { text: localText(s.started_local || s.started_utc) + ', ' + s.status }),
      el('span', { class: 'sub', text: headline(s) })]
      : [el('span', { class: 'note', text: r.sessionsError || 'no session yet' })];
    const a = r.adherence;
    const w = a && a.week;
    let adh = [el('span', { class: 'note', text: 'no prescription' })];
    if (w && w.week_whole_sessions > 0) {
      // Whole sessions due from the patient's Monday to today.
      const due = w.expected_whole_sessions;
      adh = [el('span', { text: due === 0 ? w.completed_sessions + ' done, none due yet'
        : w.completed_sessions + ' of ' + due + ' due so far' + (w.adherence_percent === null ? '' : ' (' + Math.round(w.adherence_percent) + ' %)') }),
      el('span', { class: 'sub', text: w.week_whole_sessions + ' this week, from Monday ' + w.start_date })];
      if (due > 0) {
        const pct = Math.min(100, w.adherence_percent);
        const bar = el('span', { class: 'meter ' + (pct < LOW_ADHERENCE_PERCENT ? 'low' : pct < 80 ? 'mid' : ''), 'aria-hidden': 'true' }, el('span'));
        bar.firstChild.style.width = pct + '%';
        adh.splice(1, 0, bar);
      }
    } else if (a && a.prescriptions && a.prescriptions.length > 0) {
      adh = [el('span', { class: 'note', text: 'nothing prescribed this week' })];
    }
    const alerts = r.alerts.length ? r.alerts.map((x) => badge(x.level, x.text)) : [badge('ok', 'none')];
    const open = el('button', { type: 'button', class: 'btn btn-small', text: 'Open', 'aria-label': 'Open patient ' + p.id });
    open.addEventListener('click', () => { showTab('patients'); showPatient(p.id); });
    return el('tr', { 'data-patient-id': p.id, class: r.alerts.length ? 'needs-attention' : '' },
      el('td', {}, el('span', { class: 'who', text: p.alias || p.id }), el('span', { class: 'sub', text: p.id })),
      el('td', {}, ...dev), el('td', {}, ...last), el('td', {}, ...adh),
      el('td', { 'data-alerts': String(r.alerts.length) }, ...alerts), el('td', {}, open));
  });
  // Rebuilt at most every 10 s and only when shown; the focused row's
  // button keeps its focus across a refresh.
  const focused = document.activeElement && body.contains(document.activeElement) ? document.activeElement.closest('tr').dataset.patientId : null;
  body.replaceChildren(...trs);
  if (focused) { const b = body.querySelector('tr[data-patient-id="' + CSS.escape(focused) + '"] button'); if (b) b.focus(); }
  $('home-empty').hidden = rows.length > 0;
  $('home-updated').textContent = 'Updated ' + new Date().toLocaleTimeString();
}

// ------------------------------------------------------------ start
if (state.token) showApp(); else showLogin('');
