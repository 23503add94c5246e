// The three.js peer of animbake's vertex-cache benchmark:
//   node peer.mjs MODEL.glb|.gltf --fps 30 --frames F --end E --out OUT.bin [--animation I]
// loads MODEL with GLTFLoader (textures stripped: node has no DOM to decode
// them, and deformation does not use them), plays animation I with an
// AnimationMixer at t_k = min(k / fps, E) for k < F, and deforms every
// vertex of every mesh with three.js's own code (Mesh.getVertexPosition:
// morphs, then SkinnedMesh.applyBoneTransform; then matrixWorld).
// OUT.bin: float32 positions; OUT.bin.json: [{name, vertices, offset}] with
// name = node<N>_prim<P> as in animbake's vertex cache (frames x V x 3 each).
// --animation-pointer: register @needle-tools/three-animation-pointer, the
// three.js plugin for KHR_animation_pointer channels (animbake's tests use it
// as a second evaluator of node and weight pointers).
import fs from 'node:fs';
import path from 'node:path';
import { AnimationMixer, LoopOnce, Vector3 } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

// node has no ProgressEvent; three's FileLoader (data: URIs) reports progress with one
globalThis.ProgressEvent ??= class ProgressEvent {
  constructor(type, init = {}) { this.type = type; Object.assign(this, init); }
};

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : dflt;
};
const file = args[0];
const fps = Number(opt('--fps', '30'));
const frames = Number(opt('--frames', '1'));
const end = Number(opt('--end', '0'));
const out = opt('--out', 'three.bin');
const anim = Number(opt('--animation', '0'));
const withPointer = args.includes('--animation-pointer');

function stripTextures(json) {
  delete json.images; delete json.textures; delete json.samplers;
  for (const m of json.materials || []) {
    const pbr = m.pbrMetallicRoughness || {};
    delete pbr.baseColorTexture; delete pbr.metallicRoughnessTexture;
    delete m.normalTexture; delete m.occlusionTexture; delete m.emissiveTexture;
    delete m.extensions;
  }
  const keep = ['KHR_mesh_quantization', 'KHR_animation_pointer'];
  json.extensionsUsed = (json.extensionsUsed || []).filter((e) => keep.includes(e));
  json.extensionsRequired = (json.extensionsRequired || []).filter((e) => e === 'KHR_mesh_quantization');
  return json;
}

function loadBytes(p) {
  const buf = fs.readFileSync(p);
  if (buf.readUInt32LE(0) === 0x46546c67) { // 'glTF': binary container
    const jsonLen = buf.readUInt32LE(12);
    const json = stripTextures(JSON.parse(buf.subarray(20, 20 + jsonLen).toString('utf8')));
    let rest = buf.subarray(20 + jsonLen);
    let js = Buffer.from(JSON.stringify(json), 'utf8');
    js = Buffer.concat([js, Buffer.alloc((4 - (js.length % 4)) % 4, 0x20)]);
    const head = Buffer.alloc(20);
    head.writeUInt32LE(0x46546c67, 0); head.writeUInt32LE(2, 4);
    head.writeUInt32LE(20 + js.length + rest.length, 8);
    head.writeUInt32LE(js.length, 12); head.writeUInt32LE(0x4e4f534a, 16);
    const all = Buffer.concat([head, js, rest]);
    return all.buffer.slice(all.byteOffset, all.byteOffset + all.length);
  }
  const json = stripTextures(JSON.parse(buf.toString('utf8')));
  for (const b of json.buffers || []) { // external buffers -> data: URIs (no file:// fetch)
    if (b.uri && !b.uri.startsWith('data:')) {
      const bytes = fs.readFileSync(path.join(path.dirname(p), decodeURIComponent(b.uri)));
      b.uri = 'data:application/octet-stream;base64,' + bytes.toString('base64');
    }
  }
  return JSON.stringify(json);
}

const loader = new GLTFLoader();
if (withPointer) {
  const { GLTFAnimationPointerExtension } = await import('@needle-tools/three-animation-pointer');
  loader.register((parser) => new GLTFAnimationPointerExtension(parser));
}
const gltf = await new Promise((ok, fail) => loader.parse(loadBytes(file), '', ok, fail));
const scene = gltf.scene;
const assoc = gltf.parser.associations;
const meshes = [];
scene.traverse((o) => {
  if (!o.isMesh) return;
  const a = assoc.get(o) || {};
  const node = a.nodes !== undefined ? a.nodes : (assoc.get(o.parent) || {}).nodes;
  meshes.push({ o, name: `node${node}_prim${a.primitives || 0}`,
                v: o.geometry.attributes.position.count });
});
meshes.sort((a, b) => (a.name < b.name ? -1 : 1));
const mixer = new AnimationMixer(scene);
if (gltf.animations[anim]) {
  const act = mixer.clipAction(gltf.animations[anim]);
  act.setLoop(LoopOnce, 1); act.clampWhenFinished = true; act.play();
}
let total = 0;
const index = meshes.map((m) => { const e = { name: m.name, vertices: m.v, offset: total }; total += frames * m.v * 3; return e; });
const data = new Float32Array(total);
const p = new Vector3();
for (let k = 0; k < frames; k++) {
  mixer.setTime(Math.min(k / fps, end));
  scene.updateMatrixWorld(true);
  for (let i = 0; i < meshes.length; i++) {
    const { o, v } = meshes[i];
    if (o.isSkinnedMesh) o.skeleton.update();
    let off = index[i].offset + k * v * 3;
    for (let j = 0; j < v; j++) {
      o.getVertexPosition(j, p);
      p.applyMatrix4(o.matrixWorld);
      data[off++] = p.x; data[off++] = p.y; data[off++] = p.z;
    }
  }
}
fs.writeFileSync(out, Buffer.from(data.buffer));
fs.writeFileSync(out + '.json', JSON.stringify(index));
