// Validates a .glb/.gltf with the Khronos glTF validator (npm gltf-validator):
//   NODE_PATH=.../node_modules node validate_gltf.js FILE
// Prints the report's issues; exits 1 when there is any error or warning.
'use strict';
const fs = require('fs');
const validator = require('gltf-validator');
const file = process.argv[2];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), { maxIssues: 50 })
  .then((report) => {
    const issues = report.issues;
    console.log(`${file}: ${issues.numErrors} errors, ${issues.numWarnings} warnings, ` +
                `${issues.numInfos} infos, ${issues.numHints} hints`);
    for (const m of issues.messages) console.log(`  ${m.severity} ${m.code} ${m.pointer || ''}: ${m.message}`);
    process.exit(issues.numErrors + issues.numWarnings > 0 ? 1 : 0);
  })
  .catch((e) => { console.error(`${file}: validator failed: ${e}`); process.exit(2); });
