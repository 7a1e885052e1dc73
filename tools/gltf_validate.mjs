// Run the Khronos glTF Validator on one file; print the report's issue counts as JSON and exit 0 when the
// file has no errors, 1 when it has, 2 when the file or the validator cannot be read.
// Usage: node tools/gltf_validate.mjs FILE.glb   (needs `npm install` in tools/, or NODE_PATH to a
// node_modules that holds gltf-validator)
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const file = process.argv[2];
if (!file) {
  console.error("usage: node gltf_validate.mjs FILE");
  process.exit(2);
}
let validator;
try {
  validator = require("gltf-validator");
} catch (err) {
  console.error(`gltf-validator is not installed (${err.code || err.message})`);
  process.exit(2);
}
try {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, { maxIssues: 100 });
  const issues = report.issues;
  const messages = issues.messages
    .filter((m) => m.severity <= 1)
    .map((m) => ({ code: m.code, severity: m.severity, pointer: m.pointer, message: m.message }));
  console.log(JSON.stringify({ errors: issues.numErrors, warnings: issues.numWarnings,
                               infos: issues.numInfos, hints: issues.numHints, messages }));
  process.exit(issues.numErrors > 0 ? 1 : 0);
} catch (err) {
  console.error(`${file}: ${err.message || err}`);
  process.exit(2);
}
