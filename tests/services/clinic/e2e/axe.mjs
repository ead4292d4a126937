// axe-core (npm, pinned by npm-setup.sh) on a page driven by playwright-core:
// one call per screen, a count per impact printed for each, and a failure
// (thrown by `assertClean`) when any screen has a serious or critical
// violation. Reusable by any browser test: give it the npm prefix that holds
// axe-core.
//
//   const axe = loadAxe(npmDir, 'out/axe.json');  // the counts per screen also kept in that file (optional)
//   await axe.check(page, 'home');          // prints "axe home: critical 0, serious 0, ..."
//   axe.assertClean();                        // throws naming every screen and rule at fault
//
// The script is evaluated through the DevTools protocol (page.evaluate), so
// the page's Content-Security-Policy (script-src 'self') does not block it.
import { createRequire } from 'node:module';
import { readFileSync, writeFileSync } from 'node:fs';
import path from 'node:path';

const IMPACTS = ['critical', 'serious', 'moderate', 'minor'];
const FAILING = new Set(['critical', 'serious']);

export function loadAxe(npmDir, jsonFile) {
  const req = createRequire(path.join(npmDir, 'package.json'));
  const file = req.resolve('axe-core/axe.min.js');
  const source = readFileSync(file, 'utf8');
  const version = JSON.parse(readFileSync(req.resolve('axe-core/package.json'), 'utf8')).version;
  const screens = [];

  // Runs every WCAG 2.x A/AA rule and the best practices on what is shown
  // (axe skips hidden elements), returns the counts per impact.
  async function check(page, screen) {
    const hasAxe = await page.evaluate(() => typeof window.axe === 'object');
    if (!hasAxe) await page.evaluate(source);
    const violations = await page.evaluate(async () => {
      const r = await window.axe.run(document, { resultTypes: ['violations'] });
      return r.violations.map((v) => ({ id: v.id, impact: v.impact, help: v.help,
        nodes: v.nodes.map((n) => n.target.join(' ')).slice(0, 5), count: v.nodes.length }));
    });
    const counts = Object.fromEntries(IMPACTS.map((i) => [i, 0]));
    for (const v of violations) counts[v.impact] = (counts[v.impact] || 0) + v.count;
    screens.push({ screen, counts, violations });
    if (jsonFile) writeFileSync(jsonFile, JSON.stringify({ axe_core: version, screens }, null, 2));
    console.log(`axe ${screen}: ` + IMPACTS.map((i) => `${i} ${counts[i]}`).join(', '));
    for (const v of violations) {
      console.log(`  ${v.impact} ${v.id} (${v.count}): ${v.help} -- ${v.nodes.join(', ')}`);
    }
    return counts;
  }

  function assertClean() {
    const bad = [];
    for (const s of screens) {
      for (const v of s.violations) if (FAILING.has(v.impact)) bad.push(`${s.screen}: ${v.impact} ${v.id} (${v.count})`);
    }
    console.log(`axe-core ${version}: ${screens.length} screens checked, ${bad.length} serious or critical rule failure(s)`);
    if (bad.length) throw new Error('axe-core found serious or critical violations: ' + bad.join('; '));
  }

  return { check, assertClean, version, screens };
}
