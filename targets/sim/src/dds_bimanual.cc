// The bimanual robot over DDS, lockstep: its four cameras and 14 joints out, the node's chunks
// of 14 joint targets in, with the chunk seeds of `smodp eval --robot bimanual`.
#include <stdexcept>

#include "dds_robot_impl.h"
#include "sim_random.h"
#include "smodp/sim/bimanual_env.h"

namespace smodp::sim {

DdsEpisode DdsRobot::run_bimanual_episode(BimanualEnv& env, const BimanualSuite& suite, int t,
                                          int e, uint64_t seed) {
  Impl& I = *impl_;
  if (I.opts.robot != "bimanual")
    throw std::runtime_error("sim: this DDS robot was made for the single arm");
  if (I.opts.realtime.rate_hz > 0)
    throw std::runtime_error("sim: the bimanual robot runs lockstep only (no --rate)");
  DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  const uint64_t base = bimanual_eval_chunk_seed(seed, t, e);
  const uint32_t task_id = I.send_task(suite.tasks[t].instruction, base);
  env.reset(bimanual_initial_state(suite, t, e));
  BimanualObservation ob;
  ReceivedChunk chunk;
  int in_chunk = 0;
  const auto publish = [&](int64_t stamp) {
    const uint8_t* images[4];
    for (int v = 0; v < 4; ++v) images[v] = ob.images[v].data();
    I.publish_images(images, ob.image_size, stamp);
    double qpos[kBimanualDim];
    for (int i = 0; i < kBimanualDim; ++i) qpos[i] = ob.qpos[i];
    I.publish_joints(kBimanualJointNames, qpos, kBimanualDim, stamp);
  };
  while (!env.done()) {
    if (in_chunk >= chunk.n_exec) {
      env.observe(&ob);
      I.request_chunk(task_id, base + static_cast<uint64_t>(out.chunks), publish, &chunk, &out);
      in_chunk = 0;
      if (chunk.action_dim != kBimanualDim)
        throw std::runtime_error("sim: the node plans " + std::to_string(chunk.action_dim) +
                                 "-D actions; the bimanual robot takes 14 joint targets");
    }
    const float* a = chunk.actions.data() + static_cast<size_t>(in_chunk) * kBimanualDim;
    out.action_digest = digest_action(out.action_digest, a, kBimanualDim);
    env.step(a);
    ++in_chunk;
  }
  out.success = env.success();
  out.steps = env.steps();
  return out;
}

}  // namespace smodp::sim
