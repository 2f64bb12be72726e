#include "smodp/trainer/train_state.h"

#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "smodp/models/checkpoint.h"
#include "smodp/models/tensors.h"

namespace smodp::trainer {
namespace {

namespace fs = std::filesystem;

constexpr const char* kStaged = ".staged";

std::string join(const std::string& dir, const char* file) {
  return (fs::path(dir) / file).string();
}

models::Checkpoint as_checkpoint(const models::ModelConfig& cfg, const TensorMap& tensors,
                                 const TrainState& s, const char* weights) {
  models::Checkpoint ck;
  ck.config = cfg;
  ck.tensors = tensors;
  ck.metadata = s.metadata;
  ck.metadata["smodp.step"] = std::to_string(s.step);
  ck.metadata["smodp.weights"] = weights;
  return ck;
}

int64_t meta_int(const models::SafeTensorsFile& f, const std::string& key,
                 const std::string& what) {
  auto it = f.metadata().find(key);
  if (it == f.metadata().end()) throw std::runtime_error(what + ": no metadata '" + key + "'");
  try {
    return std::stoll(it->second);
  } catch (const std::exception&) {
    throw std::runtime_error(what + ": metadata '" + key + "' is not an integer");
  }
}

void rename_or_throw(const std::string& from, const std::string& to) {
  if (std::rename(from.c_str(), to.c_str()) != 0)
    throw std::runtime_error("cannot rename " + from + " to " + to);
}

}  // namespace

void save_train_state(const std::string& dir, const models::ModelConfig& cfg, const TrainState& s,
                      bool export_ema) {
  fs::create_directories(dir);
  const std::string ckpt = join(dir, kCheckpointFile), opt = join(dir, kOptimizerFile);

  models::SafeTensorsWriter w;
  w.set_metadata("smodp.step", std::to_string(s.step));
  w.set_metadata("smodp.seed", std::to_string(s.seed));
  w.set_metadata("smodp.batch", std::to_string(s.batch));
  w.set_metadata("smodp.freeze", to_string(s.freeze));
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.17g", s.elapsed_s);
  w.set_metadata("smodp.elapsed_s", buf);
  // The sampler draws batch k from (seed, k) alone; nothing else to store for it.
  w.set_metadata("smodp.rng", "counter-based; state = (smodp.seed, smodp.step)");
  for (const auto& spec : models::tensor_list(cfg)) {
    const std::vector<int64_t> shape(spec.shape, spec.shape + spec.rank);
    auto m = s.adam_m.find(spec.name);
    if (m != s.adam_m.end()) {
      w.add_f32(std::string("adam.m.") + spec.name, shape, m->second.data());
      w.add_f32(std::string("adam.v.") + spec.name, shape, s.adam_v.at(spec.name).data());
    }
    w.add_f32(std::string("ema.") + spec.name, shape, s.ema.at(spec.name).data());
  }

  // Stage both files completely (each written and synced by its writer), then move them into
  // place back to back; load_train_state repairs the one-rename window.
  models::write_checkpoint(as_checkpoint(cfg, s.params, s, "raw"), ckpt + kStaged);
  w.write(opt + kStaged);
  rename_or_throw(ckpt + kStaged, ckpt);
  rename_or_throw(opt + kStaged, opt);

  models::write_checkpoint(
      as_checkpoint(cfg, export_ema ? s.ema : s.params, s, export_ema ? "ema" : "raw"),
      join(dir, kModelFile));
}

bool has_train_state(const std::string& dir) {
  return fs::exists(join(dir, kCheckpointFile)) &&
         (fs::exists(join(dir, kOptimizerFile)) ||
          fs::exists(join(dir, kOptimizerFile) + std::string(kStaged)));
}

TrainState load_train_state(const std::string& dir, const models::ModelConfig& cfg) {
  const std::string ckpt = join(dir, kCheckpointFile), opt = join(dir, kOptimizerFile);
  if (!fs::exists(ckpt))
    throw std::runtime_error(dir + ": no " + kCheckpointFile + " to resume from");
  models::Checkpoint ck = models::read_checkpoint(ckpt, &cfg);
  TrainState s;
  s.params = std::move(ck.tensors);
  auto it = ck.metadata.find("smodp.step");
  if (it == ck.metadata.end())
    throw std::runtime_error(ckpt + ": no smodp.step (not a training checkpoint)");
  s.step = std::stoll(it->second);
  for (const auto& [k, v] : ck.metadata)
    if (k != "smodp.step" && k != "smodp.weights" && k != models::kConfigMetadataKey)
      s.metadata[k] = v;

  // A kill between the two renames leaves the new optimiser state staged: finish the move.
  const std::string staged = opt + kStaged;
  if (fs::exists(staged)) {
    const auto f = models::SafeTensorsFile::read(staged);
    if (meta_int(f, "smodp.step", staged) == s.step) rename_or_throw(staged, opt);
  }
  if (!fs::exists(opt))
    throw std::runtime_error(dir + ": no " + kOptimizerFile + " to resume from");
  const auto f = models::SafeTensorsFile::read(opt);
  const int64_t ostep = meta_int(f, "smodp.step", opt);
  if (ostep != s.step)
    throw std::runtime_error(opt + " is at step " + std::to_string(ostep) + " but " + ckpt +
                             " at step " + std::to_string(s.step) + "; the pair is inconsistent");
  s.seed = static_cast<uint64_t>(std::stoull(f.metadata().at("smodp.seed")));
  s.batch = static_cast<int>(meta_int(f, "smodp.batch", opt));
  if (!parse_freeze(f.metadata().at("smodp.freeze"), &s.freeze))
    throw std::runtime_error(opt + ": unknown smodp.freeze");
  s.elapsed_s = std::stod(f.metadata().at("smodp.elapsed_s"));
  for (const auto& spec : models::tensor_list(cfg)) {
    const std::string n = spec.name;
    if (!f.find("ema." + n)) throw std::runtime_error(opt + ": no tensor ema." + n);
    s.ema[n] = f.to_f32("ema." + n);
    if (static_cast<int64_t>(s.ema[n].size()) != spec.numel())
      throw std::runtime_error(opt + ": ema." + n + " has the wrong size");
    if (f.find("adam.m." + n)) {
      s.adam_m[n] = f.to_f32("adam.m." + n);
      s.adam_v[n] = f.to_f32("adam.v." + n);
      if (static_cast<int64_t>(s.adam_m[n].size()) != spec.numel() ||
          static_cast<int64_t>(s.adam_v[n].size()) != spec.numel())
        throw std::runtime_error(opt + ": adam moments of " + n + " have the wrong size");
    }
  }
  return s;
}

}  // namespace smodp::trainer
