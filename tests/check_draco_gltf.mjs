// check_draco_gltf.mjs — decodes every KHR_draco_mesh_compression primitive of each .glb
// with Google's own Draco decoder (npm draco3dgltf, independent of the tinygltf + libdraco
// path our importer uses) and checks what the glTF-Validator cannot (it does not support
// the extension): the extension is in extensionsUsed and extensionsRequired; compressed
// accessors have no bufferView; counts = decoded points / 3 × faces; component counts
// match; POSITION min/max equal the decoded extremes; the attributes listed in the
// extension are exactly the primitive's. Files without Draco primitives fail.
// usage: node tests/check_draco_gltf.mjs NODE_MODULES_DIR FILE...
import { createRequire } from 'module';
import fs from 'fs';
import path from 'path';

const [modules, ...files] = process.argv.slice(2);
const require = createRequire(path.resolve(modules, 'noop.js'));
const draco = await require('draco3dgltf').createDecoderModule({});
const comps = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };
let bad = 0;
for (const f of files) {
  const b = fs.readFileSync(f);
  const jl = b.readUInt32LE(12);
  const j = JSON.parse(b.slice(20, 20 + jl).toString());
  const bin = b.slice(28 + jl);
  const errs = [];
  const ext = 'KHR_draco_mesh_compression';
  for (const key of ['extensionsUsed', 'extensionsRequired'])
    if (!(j[key] || []).includes(ext)) errs.push(`${ext} missing from ${key}`);
  let prims = 0, points = 0;
  (j.meshes || []).forEach((mesh, mi) => mesh.primitives.forEach((p, pi) => {
    const at = `meshes[${mi}].primitives[${pi}]`;
    const e = p.extensions && p.extensions[ext];
    if (!e) { errs.push(`${at}: not Draco-compressed`); return; }
    prims++;
    const view = j.bufferViews[e.bufferView];
    const bytes = new Int8Array(bin.buffer, bin.byteOffset + (view.byteOffset || 0), view.byteLength);
    const decoder = new draco.Decoder(), buffer = new draco.DecoderBuffer(), m = new draco.Mesh();
    buffer.Init(bytes, bytes.length);
    const st = decoder.DecodeBufferToMesh(buffer, m);
    if (!st.ok()) { errs.push(`${at}: decode failed: ${st.error_msg()}`); return; }
    const np = m.num_points(), nf = m.num_faces();
    points += np;
    const names = Object.keys(p.attributes).sort().join(','), enames = Object.keys(e.attributes).sort().join(',');
    if (names !== enames) errs.push(`${at}: attributes ${names} vs extension ${enames}`);
    for (const [name, id] of Object.entries(e.attributes)) {
      const acc = j.accessors[p.attributes[name]];
      const att = decoder.GetAttributeByUniqueId(m, id);
      if (!att || att.ptr === 0) { errs.push(`${at}: ${name}: unique id ${id} not in the Draco mesh`); continue; }
      if (acc.bufferView !== undefined) errs.push(`${at}: ${name} accessor has a bufferView`);
      if (acc.count !== np) errs.push(`${at}: ${name} count ${acc.count}, Draco has ${np} points`);
      if (comps[acc.type] !== att.num_components()) errs.push(`${at}: ${name} ${acc.type} vs ${att.num_components()} components`);
      if (name === 'POSITION') {
        const arr = new draco.DracoFloat32Array();
        decoder.GetAttributeFloatForAllPoints(m, att, arr);
        for (let c = 0; c < 3; ++c) {
          let lo = Infinity, hi = -Infinity;
          for (let i = 0; i < np; ++i) { const v = arr.GetValue(3 * i + c); lo = Math.min(lo, v); hi = Math.max(hi, v); }
          if (Math.fround(lo) !== acc.min[c] || Math.fround(hi) !== acc.max[c])
            errs.push(`${at}: POSITION min/max[${c}] ${acc.min[c]}/${acc.max[c]}, decoded ${lo}/${hi}`);
        }
        draco.destroy(arr);
      }
    }
    const ia = j.accessors[p.indices];
    if (!ia || ia.bufferView !== undefined || ia.count !== 3 * nf) errs.push(`${at}: indices accessor does not match ${nf} faces`);
    draco.destroy(m), draco.destroy(buffer), draco.destroy(decoder);
  }));
  console.log(`${f}: ${prims} Draco primitives, ${points} points, ${errs.length} problems`);
  for (const e of errs.slice(0, 20)) console.log(`  ${e}`);
  if (errs.length || !prims) bad = 1;
}
process.exit(bad);
