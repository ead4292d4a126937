// Patient-facing words, from the message catalogues (i18n.js, locales/):
// short sentences, no jargon; the technical code is shown small underneath
// for the therapist or support. Keys are the bridge's enumeration names
// (names.hpp: modes, trajectories, ADL tasks, fault codes), never English.
import { t, fmtMm, fmtDeg } from './i18n.js';

const ADL_TASKS = new Set(['jar', 'ladle', 'pitcher', 'book', 'cup', 'screwdriver']);
const PATHS = new Set(['square', 'circle', 'arc', 'eight', 'cooperative_circle']);
const FAULTS = new Set(['protective_stop_commanded', 'emergency_stop', 'range_of_motion', 'joint_position_limit',
  'handle_force_limit', 'speed_limit', 'joint_velocity_limit', 'joint_torque_limit', 'singularity',
  'kinematic_inconsistency', 'clinic_link_lost', 'command_deadline_missed', 'loop_overrun_streak', 'drive_fault',
  'drive_heartbeat_lost', 'drive_emcy', 'can_bus_off', 'sensor_fault', 'hardware_fault']);
const WARNINGS = new Set(['range_of_motion', 'joint_position_limit', 'handle_force_limit', 'speed_limit']);

export function adlInfo(task) {
  return ADL_TASKS.has(task) ? { title: t(`adl.${task}`), hint: t(`adl.${task}.hint`) } : null;
}

// Title and subtitle of a block.
export function blockText(block, model) {
  if (!block) return { title: t('block.exercise'), sub: '' };
  const shape = PATHS.has(block.trajectory) ? t(`path.${block.trajectory}`) : t('block.path');
  const a = adlInfo(block.adl);
  switch (block.mode) {
    case 'passive_trajectory':
      if (model === 'spindle' || block.trajectory === 'adl_profile') {
        return { title: a ? a.title : t('block.guided_movement'), sub: t('block.sub.guided_device') };
      }
      return { title: t('block.guided', { shape }), sub: t('block.sub.guided_robot') };
    case 'cooperative_spring':
      // SPINDLE's spring is about the start orientation: no path to follow.
      if (model === 'spindle') return { title: t('block.spindle_spring'), sub: t('block.sub.spindle_spring') };
      return { title: t('block.you_lead', { shape }), sub: t('block.sub.you_lead') };
    case 'assist_as_needed':
      if (model === 'spindle') return { title: a ? a.title : t('block.movement'), sub: t('block.sub.help_device') };
      return { title: t('block.with_help', { shape }), sub: t('block.sub.help_robot') };
    case 'admittance':
      return { title: a ? a.title : t('block.free'), sub: a ? a.hint : t('block.sub.free') };
    case 'rom_assessment':
      return { title: t('block.rom'), sub: t('block.sub.rom') };
    case 'hold':
      return { title: t('block.hold'), sub: t('block.sub.hold') };
    default:
      return { title: t('block.exercise'), sub: '' };
  }
}

// The patient's words for a fault code (the reason line), or null.
export function faultReason(code) {
  return FAULTS.has(code) ? t(`fault.${code}`) : null;
}

function fmtValue(model, axis, v) {
  if (model === 'ulrr') return axis === null || axis <= 2 ? fmtMm(v) : String(v);
  return fmtDeg(v);
}

// {title, reason, action, tech} for the stop overlay.
export function stopText(frame, model) {
  const code = frame.fault && frame.fault !== 'none' ? frame.fault
    : (frame.faults?.length ? frame.faults[frame.faults.length - 1].code : 'none');
  const known = FAULTS.has(code);
  const detail = frame.faults?.find((x) => x.code === code);
  // The code stays as the device names it: it is for support, not translated.
  let tech = t('stop.tech.code', { code: code === 'none' ? frame.safety : code });
  if (detail) {
    const axisName = detail.axis !== null && (model === 'ulrr' || model === 'spindle') && detail.axis <= 2
      ? ` (${t(`axis.${model}.${detail.axis}`)})` : '';
    const units = ['range_of_motion', 'joint_position_limit', 'speed_limit'].includes(code) && detail.limit
      ? ` · ${t('stop.tech.against', { measured: fmtValue(model, detail.axis, detail.measured), limit: fmtValue(model, detail.axis, detail.limit) })}`
      : '';
    tech += `${axisName}${units}`;
    // The device's own message is English technical text: for support.
    if (detail.message) tech += ` · ${detail.message}`;
  }
  let title = t('stop.title');
  if (frame.safety === 'emergency_stop' || frame.safety === 'fault') title = t(`stop.title.${frame.safety}`);
  if (code === 'protective_stop_commanded') title = t('stop.title.pressed');
  return {
    title,
    reason: known ? t(`fault.${code}`) : t('stop.reason.generic'),
    action: known ? t(`fault.${code}.action`) : t('stop.action.generic'),
    tech,
  };
}

export function warningText(frame) {
  const w = frame.faults?.find((x) => x.severity === 'warning');
  if (w && WARNINGS.has(w.code)) return t('banner.warning', { what: t(`fault.${w.code}.warning`) });
  return t('banner.warning.generic');
}

// The exercise view's accessible description (aria-label), from the frame.
export function describeView(model, frame) {
  if (model === 'spindle') {
    if (!frame?.state) return t('view.spindle.waiting');
    const err = frame.score?.active ? ` ${t('view.spindle.error', { angle: fmtDeg(frame.score.err, true) })}` : '';
    return `${t('view.spindle')}${err}`;
  }
  if (!frame?.state) return t('view.ulrr.waiting');
  const err = frame.score?.active ? ` ${t('view.ulrr.error', { distance: fmtMm(frame.score.err, true) })}` : '';
  return `${t('view.ulrr')}${err}`;
}
