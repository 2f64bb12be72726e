#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <string>

#include "smodp/converter/convert.h"
#include "smodp/converter/to_checkpoint.h"
#include "smodp/models/atomic_file.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/safetensors.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/model_file.h"

namespace smodp::cli {

namespace {

// True if `path` holds a .smodp model (its FlatBuffer identifier), false for anything else.
bool is_model_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  char head[8] = {};
  return f.read(head, sizeof head) && std::string(head + 4, 4) == "SMDP";
}

// .smodp -> checkpoint (+ its task and skill tables as <out>.tasks.json / <out>.skills.json).
int model_to_checkpoint(const std::string& input, const std::string& out) {
  runtime::ModelFile model;
  if (const runtime::Status s = runtime::ModelFile::open(input.c_str(), &model); !s.ok())
    throw std::runtime_error(s.message);
  const auto ck = converter::checkpoint_from_model(model.view());
  models::write_checkpoint(ck, out);
  std::string stem = out;
  if (stem.size() > 12 && stem.compare(stem.size() - 12, 12, ".safetensors") == 0)
    stem.resize(stem.size() - 12);
  const std::string tasks = ck.metadata.at("smodp.tasks"), skills = ck.metadata.at("smodp.skills");
  models::write_file_atomic(stem + ".tasks.json", tasks.data(), tasks.size());
  models::write_file_atomic(stem + ".skills.json", skills.data(), skills.size());
  int int8 = 0, int4 = 0;
  for (int i = 0; i < model.view().tensor_count(); ++i) {
    int8 += model.view().tensor(i).type == runtime::TensorType::kI8;
    int4 += model.view().tensor(i).type == runtime::TensorType::kI4;
  }
  const std::string dequantised =
      int4 > 0 ? std::to_string(int8) + " int8 and " + std::to_string(int4) + " int4"
               : std::to_string(int8) + " int8";
  std::printf(
      "convert: wrote %s: config %s, %lld parameters as float32 (%s tensors dequantised), "
      "n_exec %d; task and skill tables in %s.tasks.json, %s.skills.json\n",
      out.c_str(), ck.config.name, static_cast<long long>(models::parameter_count(ck.config)),
      dequantised.c_str(), ck.config.n_exec, stem.c_str(), stem.c_str());
  return 0;
}

}  // namespace

int run_convert(int argc, char** argv) {
  CLI::App app{
      "Convert a checkpoint (safetensors) into a .smodp model file: int8 (or int4) weights, "
      "64-byte aligned tensors, the runtime's memory plan, task and skill tables, "
      "checksums and provenance. The result is verified by loading it. Given a .smodp "
      "file instead, writes it back as a float32 checkpoint (int8 and int4 weights dequantised, "
      "exactly as the runtime uses them) with its task and skill tables, to train on from "
      "a deployed model.",
      "smodp convert"};
  std::string input, config, out, quantize = "experts", tasks_path, skills_path, created;
  app.add_option("checkpoint", input, "input checkpoint (.safetensors), or a .smodp model")
      ->required();
  app.add_option("--config,-c", config,
                 "config name or JSON; must match the config stored in the checkpoint");
  app.add_option("-o,--out", out,
                 "output model file (.smodp); a .safetensors checkpoint for a .smodp input")
      ->required();
  app.add_option("--quantize,-q", quantize,
                 "int8 weights: experts (default), all linear, none; experts-int4: the experts' "
                 "weights int4 with a scale per 32 inputs, everything else as with experts")
      ->check(CLI::IsMember({"none", "experts", "all", "experts-int4"}))
      ->capture_default_str();
  app.add_option("--tasks", tasks_path,
                 "JSON list of {name, instruction, embedding?}: the model's task table");
  app.add_option("--skills", skills_path,
                 "JSON list of labels or {label, embedding?}: the skill read-out table");
  int n_exec = 0;
  app.add_option("--n-exec", n_exec,
                 "actions executed per chunk before replanning, stored in the model for eval and "
                 "the DDS node (default: the config's)");
  app.add_option("--created-utc", created,
                 "provenance timestamp to record instead of now (reproducible files)");
  CLI11_PARSE(app, argc, argv);
  try {
    if (is_model_file(input)) {
      if (!config.empty() || !tasks_path.empty() || !skills_path.empty() || n_exec != 0 ||
          quantize != "experts")
        throw std::runtime_error(
            "a .smodp input is written back as a checkpoint; --config, --quantize, --tasks, "
            "--skills and --n-exec apply to checkpoint inputs only");
      return model_to_checkpoint(input, out);
    }
    const auto t0 = std::chrono::steady_clock::now();
    converter::ConvertOptions opts;
    converter::parse_quantize(quantize, &opts.quantize);
    opts.created_utc = created;
    opts.progress = stdout;
    const auto slash = input.find_last_of('/');
    opts.source_name = slash == std::string::npos ? input : input.substr(slash + 1);
    models::Checkpoint ck;
    {
      // One read serves both the hash and the parse; the raw bytes are dropped before
      // packing so a large model needs its floats and its output in memory, not three copies.
      auto bytes = models::read_file(input);
      opts.source_sha256 = converter::sha256_hex(bytes.data(), bytes.size());
      const auto f = models::SafeTensorsFile::parse(std::move(bytes), input);
      models::ModelConfig given;
      if (!config.empty()) given = models::load_config(config);
      ck = models::checkpoint_from_safetensors(f, input, config.empty() ? nullptr : &given);
    }
    if (n_exec != 0) {
      if (n_exec < 1 || n_exec > ck.config.horizon)
        throw std::runtime_error("--n-exec must be in [1, " + std::to_string(ck.config.horizon) +
                                 "] (the horizon), got " + std::to_string(n_exec));
      ck.config.n_exec = n_exec;
    }
    if (!tasks_path.empty())
      opts.tasks = converter::load_tasks_file(tasks_path, ck.config.text_dim);
    if (!skills_path.empty())
      opts.skills = converter::load_skills_file(skills_path, ck.config.text_dim);
    std::printf("convert: %s, config %s, %lld parameters, quantize %s\n", input.c_str(),
                ck.config.name, static_cast<long long>(models::parameter_count(ck.config)),
                quantize.c_str());
    std::fflush(stdout);
    const auto res = converter::convert(ck, opts);
    models::write_file_atomic(out, res.data(), res.size());
    const auto& s = res.summary;
    uint64_t arena = 0;
    runtime::peek_arena_bytes(res.data(), res.size(), &arena);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf(
        "convert: wrote %s: %zu bytes (weights %.1f MiB as f32 -> %.1f MiB, %.1f%%), "
        "arena %llu bytes, file CRC-32C 0x%08x, %.1f s\n",
        out.c_str(), res.size(), s.f32_bytes / 1048576.0, s.file_weight_bytes / 1048576.0,
        100.0 * s.file_weight_bytes / (s.f32_bytes ? s.f32_bytes : 1),
        static_cast<unsigned long long>(arena), res.file_crc, secs);
    const std::string counts = s.tensors_int4 > 0 ? std::to_string(s.tensors_int4) + " int4"
                                                  : std::to_string(s.tensors_quantized) + " int8";
    std::printf(
        "quantization: %s tensors, max abs error %.4g, relative L2 error max %.4g mean "
        "%.4g; %zu tasks, %zu skills; verified by loading\n",
        counts.c_str(), s.max_abs_error, s.max_rel_l2_error, s.mean_rel_l2_error, opts.tasks.size(),
        opts.skills.size());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp convert: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace smodp::cli
