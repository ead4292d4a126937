// The page's language: message catalogues (web/locales/<tag>.json, one per
// language, bundled; every key in every one, checked by test_display_e2e),
// `lang` and `dir` on the document, and numbers and units formatted for the
// locale (Intl.NumberFormat). The tag comes with the prescription (the
// patient record's language) or from the display's --language, in the
// bridge's hello; the closest catalogue is used, English when none is close.
import en from '../locales/en.json';
import es from '../locales/es.json';
import de from '../locales/de.json';
import it from '../locales/it.json';
import zhHans from '../locales/zh-Hans.json';
import ar from '../locales/ar.json';

export const CATALOGUES = { en, es, de, it, 'zh-Hans': zhHans, ar };
const RTL = new Set(['ar']);

let current = 'en';
let applied = false;  // the static words are in the current language
let messages = en;
let numbers = new Map();  // Intl.NumberFormat per option set, for `current`

// The catalogue for a BCP 47 tag: exact, then by language with its script
// ("zh-CN", "zh-SG", "zh" -> zh-Hans; "zh-Hant", "zh-TW" have none), then by
// language ("de-CH" -> de, "ar-EG" -> ar); English otherwise.
export function catalogueFor(tag) {
  if (typeof tag !== 'string' || !tag) return 'en';
  let loc;
  try {
    loc = new Intl.Locale(tag).maximize();
  } catch {
    return 'en';
  }
  const lang = loc.language;
  const withScript = `${lang}-${loc.script}`;
  if (CATALOGUES[withScript]) return withScript;
  if (CATALOGUES[lang] && lang !== 'zh') return lang;
  return 'en';
}

// Switches the page's language; true when it changed.
export function setLanguage(tag) {
  const c = catalogueFor(tag);
  if (c === current && applied) return false;
  applied = true;
  current = c;
  messages = CATALOGUES[c];
  numbers = new Map();
  const root = document.documentElement;
  root.lang = c;
  root.dir = RTL.has(c) ? 'rtl' : 'ltr';
  applyStatic();
  return true;
}

export function language() { return current; }

// A message with its {placeholders} filled; the English one when a key is
// missing (never the key itself on the patient's screen).
export function t(key, params) {
  let s = messages[key] ?? en[key];
  if (s === undefined) return '';
  if (params) s = s.replace(/\{(\w+)\}/g, (m, k) => (params[k] !== undefined ? String(params[k]) : m));
  return s;
}

function formatter(options) {
  const k = JSON.stringify(options);
  let f = numbers.get(k);
  if (!f) {
    f = new Intl.NumberFormat(current, options);
    numbers.set(k, f);
  }
  return f;
}

// Numbers in the locale's digits and separators.
export function fmtInt(n) { return formatter({ maximumFractionDigits: 0 }).format(n); }
export function fmtPercent(p) { return formatter({ style: 'percent', maximumFractionDigits: 0 }).format(p / 100); }
// Lengths in m shown in mm, angles in rad shown in degrees; `long` spells
// the unit out (for screen readers).
export function fmtMm(m, long = false) {
  return formatter({ style: 'unit', unit: 'millimeter', unitDisplay: long ? 'long' : 'short', maximumFractionDigits: 0 })
    .format(m * 1000);
}
export function fmtDeg(rad, long = false) {
  return formatter({ style: 'unit', unit: 'degree', unitDisplay: long ? 'long' : 'short', maximumFractionDigits: 0 })
    .format((rad * 180) / Math.PI);
}
// m:ss, in the locale's digits.
export function fmtClock(seconds) {
  const s = Math.max(0, Math.ceil(seconds));
  const two = formatter({ minimumIntegerDigits: 2, useGrouping: false });
  return `${fmtInt(Math.floor(s / 60))}:${two.format(s % 60)}`;
}

// The page's fixed words: elements with data-i18n (text), data-i18n-label
// (aria-label) and the title.
function applyStatic() {
  document.title = t('page.title');
  for (const el of document.querySelectorAll('[data-i18n]')) el.textContent = t(el.dataset.i18n);
  for (const el of document.querySelectorAll('[data-i18n-label]')) el.setAttribute('aria-label', t(el.dataset.i18nLabel));
}
