// RehabLink clinic console: a device's calibration (the device's page).
// Start a calibration, follow the capture (seconds captured of seconds
// needed, excitation running), read the fitted offsets with their standard
// deviations and the post-fit residual, accept or reject the result; the
// device applies an accepted one or refuses it with its reason.
// API: /api/devices/ID/calibration (deploy/clinic/README.md, "Calibration").
// Mounted by app.js: RehabCalibration.show(box, deviceId, api), where `api`
// is app.js's api(method, path, body) -> {status, ok, data}.
'use strict';

window.RehabCalibration = (() => {
  let timer = null;
  let current = null;  // {box, device, api}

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
    box.dataset.device = device;
    box.removeAttribute('data-state');
    const title = make('h3', { id: 'cal-title', text: 'Calibration of ' + device });
    box.setAttribute('aria-labelledby', 'cal-title');
    const form = make('form', { id: 'cal-form' },
      make('label', { for: 'cal-duration', text: 'Capture duration (s)' }),
      make('input', { id: 'cal-duration', type: 'number', min: '1', max: '600', step: '1', value: '20', required: '' }),
      make('input', { id: 'cal-excitation', type: 'checkbox', checked: '' }),
      make('label', { for: 'cal-excitation', text: 'Drive the device through the excitation' }),
      make('button', { id: 'cal-start', type: 'submit', text: 'Start calibration' }));
    form.addEventListener('submit', (ev) => { ev.preventDefault(); start(); });
    const status = make('p', { id: 'cal-state', role: 'status', 'aria-live': 'polite' });
    const progress = make('div', { id: 'cal-progress-box', hidden: '' },
      make('label', { for: 'cal-progress', text: 'Capture' }),
      make('progress', { id: 'cal-progress', max: '1', value: '0' }),
      make('span', { id: 'cal-progress-text' }));
    const result = make('table', { id: 'cal-result', hidden: '' },
      make('caption', { text: 'Fitted offsets (theta = encoder + offset)' }),
      make('thead', {}, make('tr', {}, ...['Axis', 'Offset', 'Standard deviation', 'Residual before', 'Residual after the fit']
        .map((t) => make('th', { scope: 'col', text: t })))),
      make('tbody'));
    const summary = make('p', { id: 'cal-summary', class: 'note' });
    const decide = make('div', { id: 'cal-decide', hidden: '' },
      make('button', { id: 'cal-accept', type: 'button', text: 'Accept: apply on the device' }),
      make('label', { for: 'cal-reason', text: 'Reason for a rejection' }),
      make('input', { id: 'cal-reason', type: 'text', maxlength: '256' }),
      make('button', { id: 'cal-reject', type: 'button', text: 'Reject' }));
    box.append(title, form, status, progress, result, summary, decide);
    box.querySelector('#cal-accept').addEventListener('click', () => decideOn('accept'));
    box.querySelector('#cal-reject').addEventListener('click', () => decideOn('reject'));
  }

  function render(c) {
    const box = current.box;
    const q = (s) => box.querySelector(s);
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
    const r = await current.api('GET', '/api/devices/' + encodeURIComponent(current.device) + '/calibration');
    if (r.status === 404) { current.box.querySelector('#cal-state').textContent = 'No calibration of this device yet.'; return; }
    if (!r.ok) { current.box.querySelector('#cal-state').textContent = message(r); return; }
    render(r.data);
    // Followed while something may still change.
    const moving = r.data.running || r.data.state === 'accepted';
    if (moving && !timer) timer = setInterval(refresh, 500);
    if (!moving && timer) { clearInterval(timer); timer = null; }
  }

  async function start() {
    const box = current.box;
    const body = { capture_duration_s: Number(box.querySelector('#cal-duration').value),
      run_excitation: box.querySelector('#cal-excitation').checked };
    const r = await current.api('POST', '/api/devices/' + encodeURIComponent(current.device) + '/calibration', body);
    if (!r.ok) { box.querySelector('#cal-state').textContent = message(r); box.querySelector('#cal-state').className = 'error'; return; }
    render(r.data);
    refresh();
  }

  async function decideOn(what) {
    const box = current.box;
    const body = what === 'reject' && box.querySelector('#cal-reason').value ? { reason: box.querySelector('#cal-reason').value } : {};
    const r = await current.api('POST', '/api/devices/' + encodeURIComponent(current.device) + '/calibration/' +
      encodeURIComponent(box.dataset.request) + '/' + what, body);
    if (!r.ok) { box.querySelector('#cal-state').textContent = message(r); box.querySelector('#cal-state').className = 'error'; return; }
    render(r.data);
    refresh();
  }

  return {
    // Shows the calibration panel of a device in `box`.
    show(box, device, api) {
      if (timer) { clearInterval(timer); timer = null; }
      current = { box, device, api };
      build(box, device);
      refresh();
      box.scrollIntoView({ block: 'nearest' });
    },
  };
})();
