// Patient-facing words. Short sentences, no jargon; the technical code is
// shown small underneath for the therapist or support.

const PATHS = {
  square: 'Square',
  circle: 'Circle',
  arc: 'Arc',
  eight: 'Figure eight',
  cooperative_circle: 'Circle',
};

const ADL = {
  jar: { title: 'Open and close the jar', hint: 'Turn the lid one way, then back.' },
  ladle: { title: 'Stir the pot', hint: 'Stir slowly in circles, anticlockwise.' },
  pitcher: { title: 'Pour from the pitcher', hint: 'Tip the pitcher to pour, then bring it back up.' },
  book: { title: 'Turn the page', hint: 'Turn the page over, then back.' },
  cup: { title: 'Pour from the cup', hint: 'Tip the cup to pour, then bring it back up.' },
  screwdriver: { title: 'Use the screwdriver', hint: 'Turn to tighten, then to loosen.' },
};

export function adlInfo(task) {
  return ADL[task] ?? null;
}

// Title and subtitle of a block.
export function blockText(block, model) {
  if (!block) return { title: 'Exercise', sub: '' };
  const shape = PATHS[block.trajectory];
  switch (block.mode) {
    case 'passive_trajectory':
      if (model === 'spindle' || block.trajectory === 'adl_profile') {
        const a = ADL[block.adl];
        return { title: a ? a.title : 'Guided movement', sub: 'The device guides your hand. Relax and follow it.' };
      }
      return { title: `${shape ?? 'Path'}: guided`, sub: 'The robot guides your arm along the blue path. Relax and follow it.' };
    case 'cooperative_spring':
      // SPINDLE's spring is about the start orientation: no path to follow.
      if (model === 'spindle') {
        return { title: 'Turn the handle: you lead', sub: 'Move the handle yourself; the device pulls gently back to the start.' };
      }
      return { title: `${shape ?? 'Path'}: you lead`, sub: 'Move the handle along the blue path yourself.' };
    case 'assist_as_needed':
      if (model === 'spindle') {
        const a = ADL[block.adl];
        return { title: a ? a.title : 'Movement', sub: 'Do the movement; the device helps if you need it.' };
      }
      return { title: `${shape ?? 'Path'}: with help`, sub: 'Follow the blue path; the robot helps if you need it.' };
    case 'admittance': {
      const a = ADL[block.adl];
      return { title: a ? a.title : 'Free movement', sub: a ? a.hint : 'Move the handle freely.' };
    }
    case 'rom_assessment':
      return { title: 'How far can you move?', sub: 'Move as far as is comfortable in every direction. Never force it.' };
    case 'hold':
      return { title: 'Hold still', sub: 'Keep your hand on the handle.' };
    default:
      return { title: 'Exercise', sub: '' };
  }
}

// Why the device stopped, in words, and what to do.
const FAULTS = {
  protective_stop_commanded: ['Stop was pressed.', 'The device is holding still. Relax your arm.'],
  emergency_stop: ['The emergency stop was pressed.', 'When it is safe, release the emergency stop button and call your therapist.'],
  range_of_motion: ['You moved beyond the range your therapist set.', 'Relax your arm and let the handle rest. The exercise needs to be restarted.'],
  joint_position_limit: ['The device reached the end of its range.', 'Relax your arm and let the handle rest.'],
  handle_force_limit: ['You pushed or pulled the handle too hard.', 'Relax your hand. Gentle movements are enough.'],
  speed_limit: ['The handle moved too fast.', 'Relax your arm. Move slowly and smoothly.'],
  joint_velocity_limit: ['The device moved too fast.', 'Relax your arm and let the handle rest.'],
  joint_torque_limit: ['The device needed too much force.', 'Relax your arm and let the handle rest.'],
  singularity: ['The handle reached a position the device cannot control well.', 'Relax your arm and let the handle rest.'],
  kinematic_inconsistency: ['The device detected a problem with its sensors.', 'Let go of the handle and call your therapist or support.'],
  clinic_link_lost: ['The connection to the clinic was lost.', 'Stay relaxed. Call your therapist if it does not come back.'],
  command_deadline_missed: ['The device stopped receiving its instructions.', 'Stay relaxed. Call your therapist if it does not come back.'],
  loop_overrun_streak: ['The device controller ran too slowly.', 'Let go of the handle and call your therapist or support.'],
  drive_fault: ['A motor reported a fault.', 'Let go of the handle and call your therapist or support.'],
  drive_heartbeat_lost: ['A motor stopped answering.', 'Let go of the handle and call your therapist or support.'],
  drive_emcy: ['A motor reported a fault.', 'Let go of the handle and call your therapist or support.'],
  can_bus_off: ['The device lost contact with its motors.', 'Let go of the handle and call your therapist or support.'],
  sensor_fault: ['A sensor of the device failed.', 'Let go of the handle and call your therapist or support.'],
  hardware_fault: ['The device has a technical fault.', 'Let go of the handle and call your therapist or support.'],
};

const SAFETY_TITLES = {
  protective_stop: 'Stopped for your safety',
  emergency_stop: 'Emergency stop',
  fault: 'Stopped: technical fault',
};

const AXES = {
  ulrr: ['left-right', 'forward-back', 'height'],
  spindle: ['tilt left-right', 'tilt forward-back', 'turn'],
};

function fmtValue(model, axis, v) {
  if (model === 'ulrr') {
    return axis === null || axis <= 2 ? `${(v * 1000).toFixed(0)} mm` : String(v);
  }
  return `${(v * 180 / Math.PI).toFixed(0)}°`;
}

// {title, reason, action, tech} for the stop overlay.
export function stopText(frame, model) {
  const code = frame.fault && frame.fault !== 'none' ? frame.fault
    : (frame.faults?.length ? frame.faults[frame.faults.length - 1].code : 'none');
  const f = FAULTS[code];
  const detail = frame.faults?.find((x) => x.code === code);
  let tech = `Code: ${code === 'none' ? frame.safety : code}`;
  if (detail) {
    const axisName = detail.axis !== null && AXES[model] ? ` (${AXES[model][detail.axis]})` : '';
    const units = ['range_of_motion', 'joint_position_limit', 'speed_limit'].includes(code) && detail.limit
      ? ` · ${fmtValue(model, detail.axis, detail.measured)} against a limit of ${fmtValue(model, detail.axis, detail.limit)}`
      : '';
    tech += `${axisName}${units}`;
    if (detail.message) tech += ` · ${detail.message}`;
  }
  let title = SAFETY_TITLES[frame.safety] ?? 'Stopped for your safety';
  if (code === 'protective_stop_commanded') title = 'Stopped';
  return {
    title,
    reason: f ? f[0] : 'The safety system stopped the device.',
    action: f ? f[1] : 'Relax your arm and let the handle rest. Call your therapist if you need help.',
    tech,
  };
}

export function warningText(frame) {
  const w = frame.faults?.find((x) => x.severity === 'warning');
  if (w && FAULTS[w.code]) return `Careful: ${FAULTS[w.code][0].replace(/\.$/, '')} soon. Slow down.`;
  return 'Careful: you are close to a limit. Slow down.';
}

export function fmtClock(seconds) {
  const s = Math.max(0, Math.ceil(seconds));
  return `${Math.floor(s / 60)}:${String(s % 60).padStart(2, '0')}`;
}

// The exercise view's accessible description (aria-label), from the frame.
export function describeView(model, frame) {
  if (model === 'spindle') {
    if (!frame?.state) return '3D view of the handle. Waiting for the device.';
    const deg = frame.score?.active ? ` You are ${Math.round((frame.score.err * 180) / Math.PI)} degrees from the target.` : '';
    return `3D view of the handle and the object you hold; the see-through copy shows the target.${deg}`;
  }
  if (!frame?.state) return 'Top view of the exercise. Waiting for the device.';
  const err = frame.score?.active ? ` The handle is ${(frame.score.err * 1000).toFixed(0)} millimetres from the target.` : '';
  return `Top view of the exercise: the blue line is the path, the round marker is your handle.${err}`;
}
