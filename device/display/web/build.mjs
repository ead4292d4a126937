// Bundles the page with esbuild (called by CMake at build time):
//   node build.mjs <node_modules dir> <output dir>
// -> <output dir>/app.js (with three.js) and app.css. No network.
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const [nodeModules, outDir] = process.argv.slice(2);
if (!nodeModules || !outDir) {
  console.error('usage: node build.mjs <node_modules dir> <output dir>');
  process.exit(2);
}
const require = createRequire(path.join(path.resolve(nodeModules), 'noop.js'));
const esbuild = require('esbuild');
const here = path.dirname(fileURLToPath(import.meta.url));

await esbuild.build({
  entryPoints: [path.join(here, 'src', 'main.js')],
  outfile: path.join(outDir, 'app.js'),
  bundle: true,
  format: 'esm',
  minify: true,
  target: ['chrome110', 'firefox115'],
  legalComments: 'eof',
  nodePaths: [path.resolve(nodeModules)],
  logLevel: 'warning',
  metafile: false,
});
