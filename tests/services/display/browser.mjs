// Headless Chromium as the display tests and the latency benchmark launch it:
// the Debian chromium, software rendering only (no GPU here), WebGL through
// SwiftShader, nothing that would reach the network on its own.
export const CHROMIUM = '/usr/bin/chromium';

export function launchChromium(chromium) {
  // launch() gives Chromium a new empty --user-data-dir of its own.
  return chromium.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
      '--disable-sync', '--no-first-run', '--enable-unsafe-swiftshader', '--use-angle=swiftshader',
      ...(process.env.REHAB_CHROMIUM_ARGS ?? '').split(' ').filter(Boolean)],
  });
}
