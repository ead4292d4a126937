// RehabLink clinic console: a device's calibration (the device's page).
// Start a calibration, follow the capture (seconds captured of seconds
// needed, excitation running), read the fitted offsets with their standard
// deviations and the post-fit residual, accept or reject the result; the
// device applies an accepted one or refuses it with its reason.
// API: /api/devices/ID/calibration (deploy/clinic/README.md, "Calibration").
// Mounted on the device's page: on app.js's 'rehab:device-shown' event
// ({detail: {id, device, api}}) the panel fills #calibration-panel, where
// `api` is app.js's api(method, path, body) -> {status, ok, data}. It also
// adds the home screen's calibration alerts (a fit that failed or was
// refused, a calibration the device refused) through state.alertSources.
'use strict';

window.RehabCalibration = (() => {
  let timer = null;
  let current = null;  // {box, device, api}
  // Bumped by a start or a decision: a GET sent before it answers with the
  // job as it was, which must not overwrite the new one.
  let epoch = 0;
  // The latest calibration seen per device, for the home screen's alerts:
  // device id -> {job (the API's calibration or null), at (ms)}.
  const seen = new Map();
  const ALERT_STALE_MS = 10000;

  function make(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === 'text') e.textContent = v;
      else if (k === 'class') e.className = v;
      else e.setAttribute(k, v);
    }
    for (const c of children) e.append(c);
    return e;
  }
  const fmt = (v, digits) => (v === null || v === undefined ? '-' : Number(v).toFixed(digits));
  const message = (r) => (r.data && r.data.error && r.data.error.message) || ('HTTP ' + r.status);
  const STATE_TEXT = {
    sending: 'sending the request', requested: 'requested: waiting for the calibration service',
    queued: 'queued behind another calibration', preparing: 'the calibration service is preparing',
    capturing: 'capturing', fitting: 'fitting the offsets', succeeded: 'fit succeeded: accept or reject it',
    failed: 'the fit failed', refused: 'the fit was refused (offsets not identifiable from the data)',
    accepted: 'accepted: waiting for the device to apply it', applied: 'applied by the device',
    device_refused: 'the device refused it', rejected: 'rejected', undelivered: 'not delivered',
  };

  function build(box, device) {
    box.replaceChildren();
    box.hidden = false;
    box.classList.add('calibration');
    box.setAttribute('role', 'region');
    box.removeAttribute('aria-label');
    box.dataset.device = device;
    box.removeAttribute('data-state');
    const title = make('h3', { id: 'cal-title', text: 'Calibration of ' + device });
    box.setAttribute('aria-labelledby', 'cal-title');
    const form = make('form', { id: 'cal-form' },
      make('label', { for: 'cal-duration', text: 'Capture duration (s)' }),
      make('input', { id: 'cal-duration', type: 'number', min: '1', max: '600', step: '1', value: '20', required: '' }),
      make('input', { id: 'cal-excitation', type: 'checkbox', checked: '' }),
      make('label', { for: 'cal-excitation', text: 'Drive the device through the excitation' }),
      make('button', { id: 'cal-start', class: 'btn', type: 'submit', text: 'Start calibration' }));
    form.addEventListener('submit', (ev) => { ev.preventDefault(); start(); });
    const status = make('p', { id: 'cal-state', role: 'status', 'aria-live': 'polite' });
    const progress = make('div', { id: 'cal-progress-box', hidden: '' },
      make('label', { for: 'cal-progress', text: 'Capture' }),
      make('progress', { id: 'cal-progress', max: '1', value: '0' }),
      make('span', { id: 'cal-progress-text' }));
    const result = make('table', { id: 'cal-result', class: 'data compact', hidden: '' },
      make('caption', { text: 'Fitted offsets (theta = encoder + offset)' }),
      make('thead', {}, make('tr', {}, ...['Axis', 'Offset', 'Standard deviation', 'Residual before', 'Residual after the fit']
        .map((t) => make('th', { scope: 'col', text: t })))),
      make('tbody'));
    const summary = make('p', { id: 'cal-summary', class: 'note' });
    const decide = make('div', { id: 'cal-decide', hidden: '' },
      make('button', { id: 'cal-accept', class: 'btn', type: 'button', text: 'Accept: apply on the device' }),
      make('label', { for: 'cal-reason', text: 'Reason for a rejection' }),
      make('input', { id: 'cal-reason', type: 'text', maxlength: '256' }),
      make('button', { id: 'cal-reject', class: 'btn', type: 'button', text: 'Reject' }));
    box.append(title, form, status, progress, result, summary, decide);
    box.querySelector('#cal-accept').addEventListener('click', () => decideOn('accept'));
    box.querySelector('#cal-reject').addEventListener('click', () => decideOn('reject'));
  }

  function render(c) {
    const box = current.box;
    const q = (s) => box.querySelector(s);
    seen.set(current.device, { job: c, at: Date.now() });
    box.dataset.state = c.state;
    box.dataset.request = c.request_id;
    q('#cal-state').textContent = 'Calibration ' + c.request_id + ': ' + (STATE_TEXT[c.state] || c.state) +
      (c.reason ? ' (' + c.reason + ')' : '');
    q('#cal-state').className = ['failed', 'refused', 'device_refused', 'undelivered'].includes(c.state) ? 'error'
      : c.state === 'applied' ? 'ok' : '';
    const p = c.progress;
    q('#cal-progress-box').hidden = !p;
    if (p) {
      q('#cal-progress').max = p.seconds_needed || c.capture_duration_s || 1;
      q('#cal-progress').value = Math.min(p.seconds_captured, p.seconds_needed || p.seconds_captured);
      q('#cal-progress-text').textContent = fmt(p.seconds_captured, 1) + ' of ' + fmt(p.seconds_needed, 1) + ' s captured' +
        (c.running && p.excitation_running ? ', excitation running' : '') + ' (' + p.device_samples + ' device and ' +
        p.mocap_samples + ' motion-capture samples)';
    }
    const r = c.result;
    const ok = r && r.status === 'succeeded';
    q('#cal-result').hidden = !ok;
    const body = q('#cal-result tbody');
    body.replaceChildren();
    if (ok) {
      c.axes.forEach((ax, k) => body.append(make('tr', {}, make('th', { scope: 'row', text: ax.name }),
        ...[[r.offsets, 4], [r.offsets_stddev, 4], [r.rms_before, 3], [r.rms_after, 3]]
          .map(([a, d]) => make('td', { text: fmt(a[k], d) + ' ' + ax.unit })))));
    }
    q('#cal-summary').textContent = r ? 'Result version ' + r.version + ' (' + r.status + ')' +
      (r.message ? ': ' + r.message : '') + (ok ? '; ' + r.samples + ' samples, ' + r.outliers + ' outliers.' : '') : '';
    q('#cal-decide').hidden = !(c.state === 'succeeded' || c.state === 'device_refused');
    q('#cal-start').disabled = c.running;
  }

  async function refresh() {
    if (!current) return;
    const asked = current, at = epoch;
    const r = await current.api('GET', '/api/devices/' + encodeURIComponent(current.device) + '/calibration');
    if (asked !== current || at !== epoch) return;
    if (r.status === 404) { seen.set(current.device, { job: null, at: Date.now() }); current.box.querySelector('#cal-state').textContent = 'No calibration of this device yet.'; return; }
    if (!r.ok) { current.box.querySelector('#cal-state').textContent = message(r); return; }
    render(r.data);
    // Followed while something may still change.
    const moving = r.data.running || r.data.state === 'accepted';
    if (moving && !timer) timer = setInterval(refresh, 500);
    if (!moving && timer) { clearInterval(timer); timer = null; }
  }

  async function start() {
    const box = current.box;
    ++epoch;
    const body = { capture_duration_s: Number(box.querySelector('#cal-duration').value),
      run_excitation: box.querySelector('#cal-excitation').checked };
    const r = await current.api('POST', '/api/devices/' + encodeURIComponent(current.device) + '/calibration', body);
    if (!r.ok) { box.querySelector('#cal-state').textContent = message(r); box.querySelector('#cal-state').className = 'error'; return; }
    render(r.data);
    refresh();
  }

  async function decideOn(what) {
    const box = current.box;
    ++epoch;
    const body = what === 'reject' && box.querySelector('#cal-reason').value ? { reason: box.querySelector('#cal-reason').value } : {};
    const r = await current.api('POST', '/api/devices/' + encodeURIComponent(current.device) + '/calibration/' +
      encodeURIComponent(box.dataset.request) + '/' + what, body);
    if (!r.ok) { box.querySelector('#cal-state').textContent = message(r); box.querySelector('#cal-state').className = 'error'; return; }
    render(r.data);
    refresh();
  }

  // Home screen alerts (app.js's alertsOf calls this for each patient's
  // row, synchronously): from what was last seen of each device's
  // calibration; a device not seen for ALERT_STALE_MS is read again in the
  // background, so its alert shows from the next refresh of the home screen.
  const ALERT = {
    failed: ['warn', 'calibration fit failed'],
    refused: ['warn', 'calibration fit refused (offsets not identifiable)'],
    device_refused: ['danger', 'calibration refused by the device'],
  };
  const reading = new Set();
  async function reread(id) {
    if (reading.has(id)) return;
    reading.add(id);
    try {
      const r = await api('GET', '/api/devices/' + encodeURIComponent(id) + '/calibration');
      if (r.ok || r.status === 404) seen.set(id, { job: r.ok ? r.data : null, at: Date.now() });
    } finally { reading.delete(id); }
  }
  function alertsOf(row) {
    const out = [];
    for (const d of row.devices || []) {
      const s = seen.get(d.id);
      if (!s || Date.now() - s.at > ALERT_STALE_MS) reread(d.id);
      const a = s && s.job && ALERT[s.job.state];
      if (a) out.push({ level: a[0], text: d.id + ': ' + a[1] + (s.job.reason ? ': ' + s.job.reason : '') });
    }
    return out;
  }
  if (typeof state === 'object' && Array.isArray(state.alertSources)) state.alertSources.push(alertsOf);

  const panel = {
    // Shows the calibration panel of a device in `box`.
    show(box, device, api) {
      if (timer) { clearInterval(timer); timer = null; }
      current = { box, device, api };
      build(box, device);
      refresh();
    },
  };
  document.addEventListener('rehab:device-shown', (ev) => {
    const box = document.getElementById('calibration-panel');
    if (box) panel.show(box, ev.detail.id, ev.detail.api);
  });
  return panel;
})();
