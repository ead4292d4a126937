// Everything on the page but the exercise view: the status bar, overlays,
// banners, the Pause and Stop buttons (mouse, touch, keyboard) and the
// screen-reader announcements. DOM writes happen only when a value changes.
import { store, currentBlock, deviceModel, linkStateOf } from './store.js';
import { blockText, describeView, stopText, warningText } from './text.js';
import { t, fmtClock, fmtInt, fmtPercent } from './i18n.js';

const STOP_SAFETY = new Set(['protective_stop', 'emergency_stop', 'fault']);
const ACTIVE_PHASES = new Set(['running', 'paused', 'rest']);

const $ = (id) => document.getElementById(id);

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}
// The attribute, not the property: SVG elements (the pictograms) have no
// `hidden` property.
function show(el, on) {
  if (el.hasAttribute('hidden') === on) el.toggleAttribute('hidden', !on);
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
      btnPause: $('btn-pause'), pauseLabel: $('pause-label'), pauseIcon: $('pause-icon'), resumeIcon: $('resume-icon'),
      btnStop: $('btn-stop'), doneIcon: $('done-icon'),
      feedback: $('cmd-feedback'), announce: $('announce'),
    };
    const hand = new URLSearchParams(location.search).get('hand');
    if (hand === 'left' || hand === 'right') this.el.app.classList.replace('hand-end', `hand-${hand}`);

    this.lastReps = null;
    this.lastPhase = null;
    this.lastBlock = null;
    this.pauseAction = 'pause';
    this.feedbackKey = null;  // the last command's feedback (cmd.*)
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
    this.feedbackKey = action === 'stop' ? 'cmd.stopping' : action === 'pause' ? 'cmd.pausing' : 'cmd.resuming';
    const ack = await this.link.command(action);
    this.busy[kind] = false;
    if (ack?.ok && ack.readers > 0) {
      setClass(fb, 'cmd-feedback good');
      this.feedbackKey = action === 'stop' ? 'cmd.stop_sent' : action === 'pause' ? 'cmd.pause_sent' : 'cmd.resume_sent';
    } else if (ack?.ok) {
      setClass(fb, 'cmd-feedback bad');
      this.feedbackKey = 'cmd.not_received';
    } else {
      setClass(fb, 'cmd-feedback bad');
      this.feedbackKey = 'cmd.unreachable';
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

    // Kept as a key: a change of language re-words it too.
    setText(e.feedback, this.feedbackKey ? t(this.feedbackKey) : '');
    setClass(e.link, `link link-${link}`);
    setText(e.linkText, t(link === 'up' ? 'link.live' : link === 'stale' ? 'link.stale' : 'link.reconnecting'));
    show(e.stale, link !== 'up' && (this.link.everOpen || link === 'down'));
    if (link === 'down') {
      setText(e.staleTitle, t('banner.down.title'));
      setText(e.staleText, t('banner.down.text'));
    } else if (!f?.state) {
      setText(e.staleTitle, t('banner.waiting.title'));
      setText(e.staleText, t('banner.waiting.text'));
    } else {
      setText(e.staleTitle, t('banner.stale.title'));
      setText(e.staleText, t('banner.stale.text'));
    }

    if (!f) return;
    const s = f.s;
    const block = currentBlock();
    const phase = s.phase;
    const inSession = ACTIVE_PHASES.has(phase);
    const stopped = f.state && (STOP_SAFETY.has(f.safety) || f.mode === 'protective_stop');

    // Title.
    const bt = inSession || phase === 'complete' || phase === 'stopped' || phase === 'aborted'
      ? blockText(block, model) : { title: t(f.state ? 'wait.ready' : 'wait.waiting'), sub: '' };
    const blockOf = s.blocks ? ` · ${t('block.of', { n: fmtInt(s.block + 1), total: fmtInt(s.blocks) })}` : '';
    setText(e.title, bt.title);
    setText(e.sub, inSession ? `${bt.sub}${blockOf}` : bt.sub);

    // Repetitions or time.
    if (inSession && s.total > 0) {
      setText(e.repsLabel, t('metric.reps'));
      setText(e.reps, t('reps.of', { done: fmtInt(s.done), total: fmtInt(s.total) }));
      setText(e.repsLeft, s.total > s.done ? t('reps.to_go', { n: fmtInt(s.total - s.done) }) : t('reps.all_done'));
    } else if (inSession && s.duration > 0) {
      setText(e.repsLabel, t('metric.time_left'));
      setText(e.reps, fmtClock(s.duration - s.elapsed));
      setText(e.repsLeft, t('reps.done', { n: fmtInt(s.done) }));
    } else {
      setText(e.repsLabel, t('metric.reps'));
      setText(e.reps, t('metric.none'));
      setText(e.repsLeft, '');
    }
    if (inSession && this.lastReps !== null && s.block === this.lastBlock && s.done > this.lastReps) {
      this.announce(s.total > 0 ? t('say.rep_of', { done: fmtInt(s.done), total: fmtInt(s.total) })
        : t('say.rep', { done: fmtInt(s.done) }));
    }
    this.lastReps = s.done;
    this.lastBlock = s.block;

    // Score: time on target in this exercise.
    const sc = f.score;
    if (sc.time_s > 0.5) {
      setText(e.score, fmtPercent(Math.round(sc.pct)));
    } else {
      setText(e.score, t('metric.none'));
    }
    // Ticks and crosses as well as words: state never by colour alone.
    setText(e.scoreSub, sc.active ? (sc.on ? `✓ ${t('score.on_now')}` : `✗ ${t('score.off_now')}`) : '');

    // Guidance line over the view.
    let guide = '';
    let cls = 'guidance';
    if (sc.active && link === 'up' && !stopped) {
      const spindle = model === 'spindle';
      guide = sc.on ? `✓ ${t(spindle ? 'guide.on_shape' : 'guide.on_path')}` : t(spindle ? 'guide.back_shape' : 'guide.back_path');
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
      setText(e.doneTitle, t(phase === 'complete' ? 'done.title' : 'done.ended'));
      show(e.doneIcon, phase === 'complete');
      const pct = sc.time_s > 0.5 ? ` ${t('done.score', { percent: fmtPercent(Math.round(sc.pct)) })}` : '';
      // The device's detail is its own (English) word: shown as it came.
      setText(e.doneText, phase === 'complete' ? `${t('done.let_go')}${pct}`
        : `${s.detail ? `${t('done.reason', { detail: s.detail })} ` : ''}${t('done.let_go')}`);
    }
    show(e.pause, !st && phase === 'paused');
    show(e.rest, !st && phase === 'rest');
    if (phase === 'rest') {
      setText(e.restCount, s.rest_total > 0 ? fmtClock(s.rest_left) : '');
      const next = store.hello?.plan?.blocks?.[s.block + 1];
      setText(e.restNext, next ? t('rest.next', { title: blockText(next, model).title }) : t('rest.relax'));
    }
    show(e.wait, !st && !finished && !inSession);
    if (!inSession && !finished) {
      setText(e.waitTitle, t(f.state ? 'wait.ready' : 'wait.waiting'));
      setText(e.waitText, t(f.state ? 'wait.ready.text' : 'wait.waiting.text'));
    }
    const warn = f.state && !stopped && f.safety === 'warning';
    show(e.warning, warn);
    if (warn) setText(e.warning, warningText(f));

    // Buttons.
    const canPause = this.link.open && inSession && !stopped;
    if (e.btnPause.disabled === canPause) e.btnPause.disabled = !canPause;
    this.pauseAction = phase === 'paused' ? 'resume' : 'pause';
    setText(e.pauseLabel, t(phase === 'paused' ? 'btn.resume' : 'btn.pause'));
    show(e.pauseIcon, phase !== 'paused');
    show(e.resumeIcon, phase === 'paused');

    if (phase !== this.lastPhase) {
      if (this.lastPhase !== null) {
        const say = { paused: 'say.paused', rest: 'say.rest', complete: 'say.complete', running: 'say.running' };
        if (say[phase]) this.announce(t(say[phase]));
      }
      this.lastPhase = phase;
    }
  }
}
