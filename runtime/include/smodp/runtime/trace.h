// A trace of one chunk's intermediate values, for debugging and for comparing the runtime with
// other implementations. Plain function pointers called synchronously from act(); every array
// is valid only during the call. Any callback may be null. The runtime allocates nothing for
// tracing; a sink that copies the values does so on its own account.
#pragma once

#include <cstdint>

namespace smodp::runtime {

struct TraceSink {
  void* user = nullptr;
  // The initial noise x_S (horizon x action_dim, row-major), before the first step.
  void (*on_noise)(void* user, const float* x, int horizon, int action_dim) = nullptr;
  // The predicted skill embedding z_hat.
  void (*on_skill)(void* user, const float* z_hat, int text_dim) = nullptr;
  // The action chunk's routing at layer `layer`: the router logits of the chunk row
  // (n_experts values, before the temperature) and the chosen experts with their gates.
  // step is -1 when the routing is fixed for the whole chunk (routing: skill), otherwise
  // the denoising step index.
  void (*on_routing)(void* user, int step, int layer, const float* logits, int n_experts,
                     const int32_t* experts, const float* gates, int top_k) = nullptr;
  // The model output at denoising step `step` (diffusion timestep `timestep`; eps_hat, or v_hat
  // for a config with prediction v) and the sample after that step's DDIM update, both
  // horizon x action_dim.
  void (*on_step)(void* user, int step, int timestep, const float* eps, const float* x, int horizon,
                  int action_dim) = nullptr;
};

}  // namespace smodp::runtime
