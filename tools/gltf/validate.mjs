// Validates glTF/GLB files with the Khronos glTF Validator and prints one JSON summary per
// file: {file, errors, warnings, infos, hints, has_skins, animations, messages}. Exits 1 if any
// file has an error, 2 on a usage or read failure. Usage: node validate.mjs FILE...
import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate.mjs FILE.glb|FILE.gltf...');
  process.exit(2);
}
let failed = false;
for (const file of files) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    externalResourceFunction: (uri) =>
      Promise.resolve(new Uint8Array(fs.readFileSync(path.resolve(path.dirname(file), decodeURIComponent(uri))))),
  });
  const issues = report.issues;
  const info = report.info ?? {};
  const summary = {
    file,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    has_skins: info.hasSkins ?? false,
    animations: info.animationCount ?? 0,
    messages: issues.messages.slice(0, 20).map((m) => `${m.severity} ${m.code} ${m.pointer ?? ''}: ${m.message}`),
  };
  console.log(JSON.stringify(summary));
  if (issues.numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
