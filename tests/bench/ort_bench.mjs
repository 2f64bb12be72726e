// ONNX Runtime (Node.js) latency of one SMoDP action chunk over the graphs of
// trainer/torch/export_onnx.py, running the sampler loop its sidecar describes: the context
// graph once, then the denoiser once per DDIM timestep. Prints one JSON line.
//
//   SMODP_ORT_DIR=~/.cache/smodp-peers node ort_bench.mjs --dir EXPORT --obs obs.json
//       [--threads 1] [--chunks 20] [--warmup 2] [--unrolled] [--no-spin]
//
// SMODP_ORT_DIR is the folder `npm install onnxruntime-node` was run in; the package is
// looked up there so that nothing is installed into the source tree.
import fs from 'node:fs';
import path from 'node:path';
import {createRequire} from 'node:module';

function args(argv) {
  const a = {threads: 1, chunks: 20, warmup: 2, unrolled: false, spin: true};
  for (let i = 0; i < argv.length; ++i) {
    const k = argv[i];
    if (k === '--unrolled') a.unrolled = true;
    else if (k === '--no-spin') a.spin = false;
    else if (k.startsWith('--') && i + 1 < argv.length) a[k.slice(2)] = argv[++i];
    else throw new Error(`unknown argument ${k}`);
  }
  for (const k of ['threads', 'chunks', 'warmup']) a[k] = Number(a[k]);
  if (!a.dir || !a.obs) throw new Error('give --dir EXPORT and --obs obs.json');
  return a;
}

function loadOrt() {
  const dir = process.env.SMODP_ORT_DIR;
  if (!dir) throw new Error('SMODP_ORT_DIR (the folder holding node_modules/onnxruntime-node) is not set');
  return createRequire(path.join(path.resolve(dir), 'index.js'))('onnxruntime-node');
}

function percentile(sorted, q) {
  // Linear interpolation between closest ranks, as numpy's default.
  const pos = (sorted.length - 1) * q, lo = Math.floor(pos), hi = Math.ceil(pos);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo);
}

async function main() {
  const a = args(process.argv.slice(2));
  const ort = loadOrt();
  const side = JSON.parse(fs.readFileSync(path.join(a.dir, 'smodp_onnx.json'), 'utf8'));
  const cfg = side.config;
  const obs = JSON.parse(fs.readFileSync(a.obs, 'utf8'));
  const n = cfg.n_views * cfg.n_frames, s = cfg.image_size;
  const px = new Uint8Array(n * s * s * 3);
  obs.images.forEach((im, i) => px.set(im, i * s * s * 3));
  const H = cfg.horizon, A = cfg.action_dim;
  const feedsObs = {
    images: new ort.Tensor('uint8', px, [1, n, s, s, 3]),
    proprio: new ort.Tensor('float32', Float32Array.from(obs.proprio), [1, cfg.proprio_dim]),
    goal: new ort.Tensor('float32', Float32Array.from(obs.embedding), [1, cfg.text_dim]),
  };
  const noise = new ort.Tensor('float32', Float32Array.from(obs.noise), [1, H, A]);
  const opts = {intraOpNumThreads: a.threads, interOpNumThreads: 1, executionMode: 'sequential',
                graphOptimizationLevel: 'all'};
  // Worker threads that spin between operators take a core from whatever else runs; on a
  // shared machine --no-spin makes them sleep instead.
  if (!a.spin) opts.extra = {session: {intra_op: {allow_spinning: '0'}}};
  let chunk;
  if (a.unrolled) {
    const sess = await ort.InferenceSession.create(path.join(a.dir, 'chunk.onnx'), opts);
    chunk = async () => (await sess.run({...feedsObs, noise})).actions.data;
  } else {
    const ctx = await ort.InferenceSession.create(path.join(a.dir, 'context.onnx'), opts);
    const den = await ort.InferenceSession.create(path.join(a.dir, 'denoiser.onnx'), opts);
    const denInputs = side.graphs['denoiser.onnx'].inputs.map((i) => i.name);
    const steps = side.sampler.timesteps.map(
        (t) => new ort.Tensor('int64', BigInt64Array.from([BigInt(t)]), [1]));
    const scale = side.normalization.action_scale, offset = side.normalization.action_offset;
    chunk = async () => {
      const c = await ctx.run(feedsObs);
      const feeds = {};
      for (const k of denInputs) if (k in c) feeds[k] = c[k];
      let x = noise;
      for (const t of steps) x = (await den.run({...feeds, x_t: x, timestep: t})).x_prev;
      const out = new Float32Array(H * A);
      for (let i = 0; i < H * A; ++i) out[i] = x.data[i] * scale[i % A] + offset[i % A];
      return out;
    };
  }
  let actions;
  for (let i = 0; i < a.warmup; ++i) actions = await chunk();
  const ms = [];
  for (let i = 0; i < a.chunks; ++i) {
    const t0 = process.hrtime.bigint();
    actions = await chunk();
    ms.push(Number(process.hrtime.bigint() - t0) / 1e6);
  }
  ms.sort((x, y) => x - y);
  const r3 = (v) => Math.round(v * 1000) / 1000;
  console.log(JSON.stringify({
    engine: 'onnxruntime-node', version: ort.env.versions?.common ?? null, config: cfg.name,
    graphs: a.unrolled ? 'chunk' : 'context+denoiser', threads: a.threads, spin: a.spin,
    chunks: a.chunks,
    median_ms: r3(percentile(ms, 0.5)), p99_ms: r3(percentile(ms, 0.99)), min_ms: r3(ms[0]),
    actions: Array.from(actions, (v) => Math.round(v * 1e6) / 1e6),
  }));
}

main().catch((e) => {
  console.error(`ort_bench: ${e.message}`);
  process.exit(1);
});
