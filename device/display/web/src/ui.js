// Everything on the page but the exercise view: the status bar, overlays,
// banners, the Pause and Stop buttons (mouse, touch, keyboard) and the
// screen-reader announcements. DOM writes happen only when a value changes.
import { store, currentBlock, deviceModel, linkStateOf } from './store.js';
import { blockText, describeView, stopText, warningText, fmtClock } from './text.js';

const STOP_SAFETY = new Set(['protective_stop', 'emergency_stop', 'fault']);
const ACTIVE_PHASES = new Set(['running', 'paused', 'rest']);

const $ = (id) => document.getElementById(id);

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}
function show(el, on) {
  if (el.hidden === on) el.hidden = !on;
}
function setClass(el, cls) {
  if (el.className !== cls) el.className = cls;
}

export class Ui {
  constructor(link) {
    this.link = link;
    this.el = {
      app: $('app'), title: $('block-title'), sub: $('block-sub'),
      repsLabel: $('reps-label'), reps: $('reps-value'), repsLeft: $('reps-left'),
      score: $('score-value'), scoreSub: $('score-sub'),
      link: $('link'), linkText: $('link-text'),
      view: $('view'), guidance: $('guidance'),
      stale: $('banner-stale'), staleTitle: $('stale-title'), staleText: $('stale-text'), warning: $('banner-warning'),
      wait: $('overlay-wait'), waitTitle: $('wait-title'), waitText: $('wait-text'),
      rest: $('overlay-rest'), restCount: $('rest-count'), restNext: $('rest-next'),
      pause: $('overlay-pause'), done: $('overlay-done'), doneTitle: $('done-title'), doneText: $('done-text'),
      stop: $('overlay-stop'), stopTitle: $('stop-title'), stopReason: $('stop-reason'), stopAction: $('stop-action'),
      stopTech: $('stop-tech'),
      btnPause: $('btn-pause'), pauseLabel: $('pause-label'), pauseIcon: $('pause-icon'), btnStop: $('btn-stop'),
      feedback: $('cmd-feedback'), announce: $('announce'),
    };
    const hand = new URLSearchParams(location.search).get('hand');
    if (hand === 'left') this.el.app.classList.replace('hand-right', 'hand-left');

    this.lastReps = null;
    this.lastPhase = null;
    this.lastBlock = null;
    this.pauseAction = 'pause';
    this.busy = { pause: false, stop: false };

    this.el.btnPause.addEventListener('click', () => this.press(this.pauseAction));
    this.el.btnStop.addEventListener('click', () => this.press('stop'));
    document.addEventListener('keydown', (ev) => {
      if (ev.repeat || ev.ctrlKey || ev.altKey || ev.metaKey) return;
      const k = ev.key.toLowerCase();
      if (k === 's' || k === 'escape') {
        ev.preventDefault();
        this.press('stop');
      } else if (k === 'p') {
        ev.preventDefault();
        if (!this.el.btnPause.disabled) this.press(this.pauseAction);
      }
    });
  }

  announce(text) {
    // Re-setting the same text would not be announced again.
    this.el.announce.textContent = '';
    setTimeout(() => { this.el.announce.textContent = text; }, 30);
  }

  async press(action) {
    const kind = action === 'stop' ? 'stop' : 'pause';
    if (this.busy[kind] && kind !== 'stop') return;  // Stop is never held back
    this.busy[kind] = true;
    const fb = this.el.feedback;
    setClass(fb, 'cmd-feedback');
    setText(fb, action === 'stop' ? 'Stopping…' : action === 'pause' ? 'Pausing…' : 'Resuming…');
    const ack = await this.link.command(action);
    this.busy[kind] = false;
    if (ack?.ok && ack.readers > 0) {
      setClass(fb, 'cmd-feedback good');
      setText(fb, action === 'stop' ? 'Stop sent to the device.' : action === 'pause' ? 'Pause sent.' : 'Resume sent.');
    } else if (ack?.ok) {
      setClass(fb, 'cmd-feedback bad');
      setText(fb, 'The device did not receive it. If you need to stop, use the emergency stop button on the device.');
    } else {
      setClass(fb, 'cmd-feedback bad');
      setText(fb, 'Could not reach the device. If you need to stop, use the emergency stop button on the device.');
    }
  }

  // Live, stale (the device sends nothing new) or down (no bridge).
  linkState(nowPerf) {
    return linkStateOf(this.link, nowPerf);
  }

  update(nowPerf, hasView) {
    const e = this.el;
    const f = store.frame;
    const model = deviceModel();
    const link = this.linkState(nowPerf);

    setClass(e.link, `link link-${link}`);
    setText(e.linkText, link === 'up' ? 'Live' : link === 'stale' ? 'No live data' : 'Reconnecting');
    show(e.stale, link !== 'up' && (this.link.everOpen || link === 'down'));
    if (link === 'down') {
      setText(e.staleTitle, 'No connection to the device service.');
      setText(e.staleText, 'Reconnecting. Do not rely on the screen; the device keeps its own safety limits.');
    } else if (!f?.state) {
      setText(e.staleTitle, 'Waiting for the device.');
      setText(e.staleText, 'Check that the device is switched on.');
    } else {
      setText(e.staleTitle, 'No live data from the device.');
      setText(e.staleText, 'What you see may be out of date. Do not rely on the screen.');
    }

    if (!f) return;
    const s = f.s;
    const block = currentBlock();
    const phase = s.phase;
    const inSession = ACTIVE_PHASES.has(phase);
    const stopped = f.state && (STOP_SAFETY.has(f.safety) || f.mode === 'protective_stop');

    // Title.
    const bt = inSession || phase === 'complete' || phase === 'stopped' || phase === 'aborted'
      ? blockText(block, model) : { title: f.state ? 'Ready' : 'Waiting for the device', sub: '' };
    const blockOf = s.blocks ? ` · Exercise ${s.block + 1} of ${s.blocks}` : '';
    setText(e.title, bt.title);
    setText(e.sub, inSession ? `${bt.sub}${blockOf}` : bt.sub);

    // Repetitions or time.
    if (inSession && s.total > 0) {
      setText(e.repsLabel, 'Repetitions');
      setText(e.reps, `${s.done} / ${s.total}`);
      setText(e.repsLeft, s.total > s.done ? `${s.total - s.done} to go` : 'all done');
    } else if (inSession && s.duration > 0) {
      setText(e.repsLabel, 'Time left');
      setText(e.reps, fmtClock(s.duration - s.elapsed));
      setText(e.repsLeft, `${s.done} done`);
    } else {
      setText(e.repsLabel, 'Repetitions');
      setText(e.reps, '–');
      setText(e.repsLeft, '');
    }
    if (inSession && this.lastReps !== null && s.block === this.lastBlock && s.done > this.lastReps) {
      this.announce(s.total > 0 ? `Repetition ${s.done} of ${s.total} done.` : `Repetition ${s.done} done.`);
    }
    this.lastReps = s.done;
    this.lastBlock = s.block;

    // Score: time on target in this exercise.
    const sc = f.score;
    if (sc.time_s > 0.5) {
      setText(e.score, `${Math.round(sc.pct)}%`);
    } else {
      setText(e.score, '–');
    }
    setText(e.scoreSub, sc.active ? (sc.on ? '✓ on target now' : '✗ off target') : '');

    // Guidance line over the view.
    let guide = '';
    let cls = 'guidance';
    if (sc.active && link === 'up' && !stopped) {
      const target = model === 'spindle' ? 'the blue shape' : 'the blue path';
      guide = sc.on ? `✓ On ${target}` : `Move back to ${target}`;
      cls = sc.on ? 'guidance on' : 'guidance off';
    }
    setText(e.guidance, guide);
    setClass(e.guidance, cls);
    // Twice a second at most: a screen reader reads it on demand, and a
    // changed label costs the page an accessibility update each frame.
    if (hasView && (nowPerf - (this.labelAt ?? -Infinity) >= 500 || !f.state)) {
      const label = describeView(model, f);
      if (label !== this.lastLabel) e.view.setAttribute('aria-label', label);
      this.lastLabel = label;
      this.labelAt = nowPerf;
    }

    // Overlays, most important first.
    const st = stopped ? stopText(f, model) : null;
    show(e.stop, !!st);
    if (st) {
      setText(e.stopTitle, st.title);
      setText(e.stopReason, st.reason);
      setText(e.stopAction, st.action);
      setText(e.stopTech, st.tech);
    }
    const finished = phase === 'complete' || phase === 'stopped' || phase === 'aborted';
    show(e.done, !st && finished);
    if (finished) {
      setText(e.doneTitle, phase === 'complete' ? 'Session complete. Well done!' : 'The session has ended');
      const pct = sc.time_s > 0.5 ? ` You were on target ${Math.round(sc.pct)}% of the time in the last exercise.` : '';
      setText(e.doneText, phase === 'complete' ? `You can let go of the handle.${pct}`
        : `${s.detail ? `Reason: ${s.detail}. ` : ''}You can let go of the handle.`);
    }
    show(e.pause, !st && phase === 'paused');
    show(e.rest, !st && phase === 'rest');
    if (phase === 'rest') {
      setText(e.restCount, s.rest_total > 0 ? fmtClock(s.rest_left) : '');
      const next = store.hello?.plan?.blocks?.[s.block + 1];
      setText(e.restNext, next ? `Next: ${blockText(next, model).title}` : 'Relax your arm.');
    }
    show(e.wait, !st && !finished && !inSession);
    if (!inSession && !finished) {
      setText(e.waitTitle, f.state ? 'Ready' : 'Waiting for the device');
      setText(e.waitText, f.state ? 'Your exercise starts from the device or your therapist.'
        : 'The device is not sending data yet.');
    }
    const warn = f.state && !stopped && f.safety === 'warning';
    show(e.warning, warn);
    if (warn) setText(e.warning, warningText(f));

    // Buttons.
    const canPause = this.link.open && inSession && !stopped;
    if (e.btnPause.disabled === canPause) e.btnPause.disabled = !canPause;
    this.pauseAction = phase === 'paused' ? 'resume' : 'pause';
    setText(e.pauseLabel, phase === 'paused' ? 'Resume' : 'Pause');
    setText(e.pauseIcon, phase === 'paused' ? '▶' : '❚❚');

    if (phase !== this.lastPhase) {
      if (this.lastPhase !== null) {
        const say = { paused: 'Paused.', rest: 'Rest.', complete: 'Session complete. Well done!', running: 'Exercise running.' };
        if (say[phase]) this.announce(say[phase]);
      }
      this.lastPhase = phase;
    }
  }
}
