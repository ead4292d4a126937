// ULRR top view (2D canvas): the target path of the block, the tolerance
// band, the robot's guide point, the live cursor and its recent trail.
// Device base frame seen from above: +x to the right, +y away from the
// patient (up on the screen), metres (device/kinematics/trajectory.hpp).
// Never mirrored for a right-to-left language: it is the robot's own frame.
import { t as tr } from './i18n.js';

const COLORS = {
  grid: '#243040',
  band: 'rgba(92, 225, 230, 0.18)',
  path: '#5ce1e6',
  arrow: '#5ce1e6',
  start: '#ffffff',
  guide: '#ffffff',
  on: '#3ddc84',
  off: '#ffd23f',
  stale: '#8a949e',
  outline: '#000000',
};
const TRAIL_FRAMES = 90;        // 1.5 s at 60 frames per second
const MARGIN_M = 0.05;

// Draws into a canvas; the owner reports the view's CSS size with resize().
export class UlrrView {
  constructor(canvas, size) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d', { alpha: false });
    this.path = [];
    this.tolerance = 0.015;
    this.trail = [];
    this.bounds = null;
    this.cssW = 0;
    this.cssH = 0;
    this.dpr = 1;
    this.resize(size);
  }

  // size: {w, h} in CSS pixels, dpr (device pixels per CSS pixel, at most 2).
  resize({ w, h, dpr }) {
    this.dpr = Math.min(dpr || 1, 2);
    this.cssW = Math.max(1, w);
    this.cssH = Math.max(1, h);
    this.canvas.width = Math.round(this.cssW * this.dpr);
    this.canvas.height = Math.round(this.cssH * this.dpr);
    this.needsDraw = true;
  }

  setBlock(block, toleranceM) {
    this.path = block?.path ?? [];
    this.tolerance = toleranceM ?? 0.015;
    this.trail = [];
    this.bounds = null;
    this.needsDraw = true;
  }

  computeBounds(p) {
    let xs = this.path.map((q) => q[0]);
    let ys = this.path.map((q) => q[1]);
    if (!xs.length) {
      // No path (hold, assessment): a window around the handle.
      const cx = p ? p[0] : 0;
      const cy = p ? p[1] : 0.3;
      xs = [cx - 0.15, cx + 0.15];
      ys = [cy - 0.15, cy + 0.15];
    }
    return {
      x0: Math.min(...xs) - MARGIN_M, x1: Math.max(...xs) + MARGIN_M,
      y0: Math.min(...ys) - MARGIN_M, y1: Math.max(...ys) + MARGIN_M,
    };
  }

  transform() {
    const b = this.bounds;
    const w = this.cssW;
    const h = this.cssH;
    const scale = Math.min(w / (b.x1 - b.x0), h / (b.y1 - b.y0));
    const cx = (b.x0 + b.x1) / 2;
    const cy = (b.y0 + b.y1) / 2;
    return {
      scale,
      x: (x) => w / 2 + (x - cx) * scale,
      y: (y) => h / 2 - (y - cy) * scale,
    };
  }

  draw(frame, { stale }) {
    const ctx = this.ctx;
    const p = frame?.state ? frame.p : null;
    if (!this.bounds) this.bounds = this.computeBounds(p);
    if (p) {
      this.trail.push([p[0], p[1]]);
      if (this.trail.length > TRAIL_FRAMES) this.trail.shift();
    }
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    ctx.fillStyle = '#151c24';
    ctx.fillRect(0, 0, this.cssW, this.cssH);
    const t = this.transform();

    // 50 mm grid: a sense of scale without competing with the path.
    ctx.strokeStyle = COLORS.grid;
    ctx.lineWidth = 1;
    const b = this.bounds;
    ctx.beginPath();
    for (let x = Math.ceil(b.x0 / 0.05) * 0.05; x <= b.x1; x += 0.05) {
      ctx.moveTo(t.x(x), 0);
      ctx.lineTo(t.x(x), this.cssH);
    }
    for (let y = Math.ceil(b.y0 / 0.05) * 0.05; y <= b.y1; y += 0.05) {
      ctx.moveTo(0, t.y(y));
      ctx.lineTo(this.cssW, t.y(y));
    }
    ctx.stroke();

    if (this.path.length > 1) {
      ctx.lineJoin = 'round';
      ctx.lineCap = 'round';
      // Tolerance band: where the cursor counts as on target.
      ctx.strokeStyle = COLORS.band;
      ctx.lineWidth = Math.max(8, 2 * this.tolerance * t.scale);
      this.strokePath(t);
      ctx.strokeStyle = COLORS.path;
      ctx.lineWidth = 6;
      this.strokePath(t);
      this.drawArrows(t);
      // Start point.
      const s = this.path[0];
      ctx.strokeStyle = COLORS.start;
      ctx.lineWidth = 4;
      ctx.beginPath();
      ctx.arc(t.x(s[0]), t.y(s[1]), 14, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.fillStyle = COLORS.start;
      ctx.font = '600 20px system-ui, sans-serif';
      ctx.textAlign = 'left';
      ctx.textBaseline = 'middle';
      ctx.fillText(tr('view.start'), t.x(s[0]) + 22, t.y(s[1]) + 2);
    }

    if (!frame?.state) return;
    const onTarget = frame.score?.on;
    const color = stale ? COLORS.stale : (frame.score?.active ? (onTarget ? COLORS.on : COLORS.off) : COLORS.on);

    // Guide point: where the robot's reference is (guided and assisted blocks).
    if (frame.mode === 'passive_trajectory' || frame.mode === 'assist_as_needed') {
      const r = frame.ref;
      ctx.setLineDash([6, 6]);
      ctx.strokeStyle = COLORS.guide;
      ctx.lineWidth = 3;
      ctx.beginPath();
      ctx.arc(t.x(r[0]), t.y(r[1]), 24, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.setLineDash([]);
    }

    // Trail, fading out.
    for (let i = 1; i < this.trail.length; i++) {
      const a = this.trail[i - 1];
      const c = this.trail[i];
      ctx.strokeStyle = stale ? 'rgba(138,148,158,0.5)' : `rgba(255, 210, 63, ${(0.6 * i) / this.trail.length})`;
      ctx.lineWidth = 5;
      ctx.beginPath();
      ctx.moveTo(t.x(a[0]), t.y(a[1]));
      ctx.lineTo(t.x(c[0]), t.y(c[1]));
      ctx.stroke();
    }

    // Cursor: a large disc, black and white rims for contrast on any background.
    const cx = t.x(p[0]);
    const cy = t.y(p[1]);
    ctx.fillStyle = color;
    ctx.strokeStyle = COLORS.outline;
    ctx.lineWidth = 4;
    ctx.beginPath();
    ctx.arc(cx, cy, 18, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    ctx.strokeStyle = '#ffffff';
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.arc(cx, cy, 23, 0, 2 * Math.PI);
    ctx.stroke();
    if (stale) {
      ctx.fillStyle = '#000';
      ctx.font = '800 22px system-ui, sans-serif';
      ctx.textAlign = 'center';
      ctx.textBaseline = 'middle';
      ctx.fillText('?', cx, cy + 1);
    } else if (frame.score?.active && !onTarget) {
      // Off target: a cross inside, so the state does not rest on colour.
      ctx.strokeStyle = '#000';
      ctx.lineWidth = 4;
      ctx.beginPath();
      ctx.moveTo(cx - 7, cy - 7);
      ctx.lineTo(cx + 7, cy + 7);
      ctx.moveTo(cx + 7, cy - 7);
      ctx.lineTo(cx - 7, cy + 7);
      ctx.stroke();
    }
  }

  strokePath(t) {
    const ctx = this.ctx;
    ctx.beginPath();
    ctx.moveTo(t.x(this.path[0][0]), t.y(this.path[0][1]));
    for (let i = 1; i < this.path.length; i++) ctx.lineTo(t.x(this.path[i][0]), t.y(this.path[i][1]));
    ctx.stroke();
  }

  // Chevrons along the path show the direction of travel.
  drawArrows(t) {
    const ctx = this.ctx;
    const pts = this.path;
    const cum = [0];
    for (let i = 1; i < pts.length; i++) {
      cum.push(cum[i - 1] + Math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]));
    }
    const total = cum[cum.length - 1];
    if (total <= 0) return;
    const n = 10;
    ctx.fillStyle = COLORS.arrow;
    ctx.strokeStyle = '#0a0e13';
    ctx.lineWidth = 2;
    let j = 1;
    for (let k = 1; k < n; k++) {
      const s = (k / n) * total;
      while (j < cum.length - 1 && cum[j] < s) j++;
      const a = pts[j - 1];
      const b = pts[j];
      const seg = cum[j] - cum[j - 1];
      const u = seg > 0 ? (s - cum[j - 1]) / seg : 0;
      const x = t.x(a[0] + u * (b[0] - a[0]));
      const y = t.y(a[1] + u * (b[1] - a[1]));
      const ang = Math.atan2(-(b[1] - a[1]), b[0] - a[0]);
      ctx.save();
      ctx.translate(x, y);
      ctx.rotate(ang);
      ctx.beginPath();
      ctx.moveTo(12, 0);
      ctx.lineTo(-8, -10);
      ctx.lineTo(-3, 0);
      ctx.lineTo(-8, 10);
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
      ctx.restore();
    }
  }
}
