// validate_gltf.mjs — runs the Khronos glTF-Validator on each file given; prints a
// one-line summary per file (and the errors), exits 1 if any file has errors.
// usage: node tests/validate_gltf.mjs NODE_MODULES_DIR FILE...
import { createRequire } from 'module';
import fs from 'fs';
import path from 'path';

const [modules, ...files] = process.argv.slice(2);
const require = createRequire(path.resolve(modules, 'noop.js'));
const validator = require('gltf-validator');
let bad = 0;
for (const f of files) {
  const bytes = new Uint8Array(fs.readFileSync(f));
  const report = await validator.validateBytes(bytes, {
    uri: f,
    maxIssues: 200,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.resolve(path.dirname(f), decodeURIComponent(uri)), (err, data) =>
          err ? reject(err.toString()) : resolve(new Uint8Array(data)));
      }),
  });
  const i = report.issues;
  console.log(`${f}: errors ${i.numErrors}, warnings ${i.numWarnings}, infos ${i.numInfos}, hints ${i.numHints}`);
  for (const m of i.messages) if (m.severity <= 1) console.log(`  [${m.severity ? 'warning' : 'error'}] ${m.code} ${m.pointer || ''}: ${m.message}`);
  if (i.numErrors) bad = 1;
}
process.exit(bad);
