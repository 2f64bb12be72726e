// smodp_trainer_parity: the loss terms and every parameter gradient of one batch, for the
// comparison with the PyTorch reference (trainer/torch/parity.py implements the same CLI).
//
//   smodp_trainer_parity --params p.safetensors --batch b.safetensors --out grads.safetensors
//                        --losses losses.json [--config tiny] [--pred pred.safetensors]
//                        [--double] [--threads 2] [--time N]
#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/safetensors.h"
#include "smodp/models/tensors.h"
#include "smodp/trainer/ops_model.h"

namespace {

using smodp::models::SafeTensorsFile;

smodp::trainer::Batch read_batch(const std::string& path, const smodp::models::ModelConfig& cfg) {
  const SafeTensorsFile f = SafeTensorsFile::read(path);
  smodp::trainer::Batch b;
  b.images = f.to_f32("images");
  b.proprio = f.to_f32("proprio");
  b.goal = f.to_f32("goal");
  b.x0 = f.to_f32("x0");
  b.eps = f.to_f32("eps");
  b.skill = f.to_f32("skill");
  if (f.find("weight")) b.weight = f.to_f32("weight");  // optional: L_diff's per-sample weights
  const std::vector<float> t = f.to_f32("t");
  b.size = static_cast<int>(t.size());
  for (float v : t) b.t.push_back(static_cast<int>(std::lround(v)));
  return b;
}

template <class T>
int run(const smodp::models::Checkpoint& ck, const smodp::trainer::Batch& batch,
        const std::string& out, const std::string& losses_path, const std::string& pred_path,
        int threads, int repeat) {
  using Core = smodp::trainer::ModelCore<T>;
  typename Core::Params params, grads;
  for (const auto& [name, v] : ck.tensors) params[name].assign(v.begin(), v.end());
  Core core(ck.config);
  const smodp::trainer::LossTerms l = core.forward_backward(params, batch, &grads, threads);
  if (repeat > 0) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < repeat; ++r) core.forward_backward(params, batch, &grads, threads);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::fprintf(stderr, "forward_backward: %.2f ms per batch of %d (%d threads, mean of %d)\n",
                 ms / repeat, batch.size, threads, repeat);
  }

  smodp::models::SafeTensorsWriter w;
  for (const auto& spec : smodp::models::tensor_list(ck.config)) {
    auto it = grads.find(spec.name);
    if (it == grads.end()) continue;
    std::vector<float> f(it->second.begin(), it->second.end());
    w.add_f32(spec.name, std::vector<int64_t>(spec.shape, spec.shape + spec.rank), f.data());
  }
  w.write(out);

  nlohmann::json j = {
      {"total", l.total}, {"diff", l.diff}, {"lb", l.lb}, {"inter", l.inter}, {"intra", l.intra}};
  std::ofstream(losses_path) << j.dump(2) << "\n";

  if (!pred_path.empty()) {
    std::vector<T> z;
    std::vector<std::vector<T>> logits;
    const std::vector<T> eps = core.predict(params, batch, &z, &logits, threads);
    const auto& c = ck.config;
    smodp::models::SafeTensorsWriter p;
    std::vector<float> e(eps.begin(), eps.end()), zf(z.begin(), z.end());
    p.add_f32("eps_hat", {batch.size, c.horizon, c.action_dim}, e.data());
    p.add_f32("z_hat", {batch.size, c.text_dim}, zf.data());
    for (size_t li = 0; li < logits.size(); ++li) {
      std::vector<float> lf(logits[li].begin(), logits[li].end());
      p.add_f32("psi." + std::to_string(li), {batch.size, c.total_tokens(), c.n_experts},
                lf.data());
    }
    p.write(pred_path);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Loss terms and gradients of one batch (parity with the PyTorch reference)"};
  std::string params, batch_path, out, losses, config, pred;
  bool use_double = false;
  int threads = 2, repeat = 0;
  app.add_option("--params", params, "checkpoint (safetensors)")->required();
  app.add_option("--batch", batch_path, "batch (safetensors)")->required();
  app.add_option("--out", out, "gradients (safetensors)")->required();
  app.add_option("--losses", losses, "loss terms (JSON)")->required();
  app.add_option("--config", config, "config name or JSON path, if the checkpoint has none");
  app.add_option("--pred", pred, "also write eps_hat, z_hat and router logits psi.<layer>");
  app.add_flag("--double", use_double, "compute in float64");
  app.add_option("--threads", threads, "worker threads");
  app.add_option("--time", repeat, "also time this many extra forward/backward passes");
  CLI11_PARSE(app, argc, argv);
  try {
    smodp::models::ModelConfig cfg;
    const smodp::models::ModelConfig* override_cfg = nullptr;
    if (!config.empty()) {
      cfg = smodp::models::load_config(config);
      override_cfg = &cfg;
    }
    const smodp::models::Checkpoint ck = smodp::models::read_checkpoint(params, override_cfg);
    const smodp::trainer::Batch batch = read_batch(batch_path, ck.config);
    return use_double ? run<double>(ck, batch, out, losses, pred, threads, repeat)
                      : run<float>(ck, batch, out, losses, pred, threads, repeat);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp_trainer_parity: %s\n", e.what());
    return 1;
  }
}
