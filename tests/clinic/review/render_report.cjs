// render_report.cjs NODE_MODULES HTML PNG: opens a report in headless Chromium
// (the Debian package), checks every plot rendered, measures it printed on
// A4 (and writes a PDF and a PNG of the print layout beside PNG), and prints a JSON digest.
const { createRequire } = require("module");
const path = require("path");
const [nodeModules, html, png] = process.argv.slice(2);
const req = createRequire(path.join(nodeModules, "noop.js"));
const { chromium } = req("playwright-core");

async function main() {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run"],
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
    const external = [];
    page.on("request", (r) => { if (!r.url().startsWith("file:")) external.push(r.url()); });
    const errors = [];
    page.on("pageerror", (e) => errors.push(e.message));
    await page.goto("file://" + path.resolve(html), { waitUntil: "load" });
    const plots = await page.evaluate(() => Array.from(document.querySelectorAll("svg.plot-svg")).map((svg) => {
      const box = svg.getBoundingClientRect();
      const series = Array.from(svg.querySelectorAll("path.series")).map((p) => ({
        name: p.getAttribute("data-name"), length: p.getTotalLength(), box: p.getBBox().width * p.getBBox().height }));
      const bars = Array.from(svg.querySelectorAll("rect.bar")).map((r) => r.getBBox().height);
      return { id: svg.id, width: box.width, height: box.height, points: Number(svg.dataset.points), series, bars };
    }));
    await page.screenshot({ path: png, fullPage: true });
    // Printed on A4 (210 mm less the 12 mm margins: 186 mm = 703 CSS px):
    // how wide the page's content is, and a PDF beside the screenshot.
    await page.emulateMedia({ media: "print" });
    await page.setViewportSize({ width: 703, height: 1000 });
    const print = await page.evaluate(() => ({
      scrollWidth: document.documentElement.scrollWidth,
      widest: Math.max(...Array.from(document.querySelectorAll("svg.plot-svg, table")).map((e) => e.getBoundingClientRect().right)),
    }));
    await page.pdf({ path: png.replace(/\.png$/, ".pdf"), format: "A4" });
    await page.screenshot({ path: png.replace(/\.png$/, "-print.png"), fullPage: true });
    console.log(JSON.stringify({ title: await page.title(), plots, external, errors, print }));
  } finally {
    await browser.close();
  }
}
main().catch((e) => { console.error("render_report: " + e.message); process.exit(1); });
