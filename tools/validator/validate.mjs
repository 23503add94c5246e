// Validate a glTF file with the Khronos glTF-Validator; prints the JSON report.
// usage: node tools/validator/validate.mjs FILE
import fs from 'fs';
import path from 'path';
import validator from 'gltf-validator';
const file = process.argv[2];
const data = new Uint8Array(fs.readFileSync(file));
const dir = path.dirname(file);
const report = await validator.validateBytes(data, {
  uri: path.basename(file),
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    fs.readFile(path.resolve(dir, decodeURIComponent(uri)), (err, d) => err ? reject(err.toString()) : resolve(new Uint8Array(d)));
  }),
});
process.stdout.write(JSON.stringify(report));
