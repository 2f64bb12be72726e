// `smodp act`: one action chunk from a model file, printed as JSON.

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "smodp/models/diffusion.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/model_file.h"
#include "smodp/runtime/policy.h"

namespace smodp::cli {
namespace {

// Floats printed with 9 significant digits: round-trips float32 and is the same text on every
// run, so two outputs compare byte for byte.
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

std::string array(const float* v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

std::string quoted(const char* s) {
  return nlohmann::json(s ? s : "").dump();
}

// The trace as JSON, built outside act() by copying what the callbacks receive.
struct TraceLog {
  std::vector<std::string> noise, skill, routing, steps;
};

runtime::TraceSink trace_sink(TraceLog* log) {
  runtime::TraceSink t;
  t.user = log;
  t.on_noise = [](void* u, const float* x, int h, int a) {
    static_cast<TraceLog*>(u)->noise.push_back(array(x, h * a));
  };
  t.on_skill = [](void* u, const float* z, int n) {
    static_cast<TraceLog*>(u)->skill.push_back(array(z, n));
  };
  t.on_routing = [](void* u, int step, int layer, const float* logits, int e,
                    const int32_t* experts, const float* gates, int k) {
    std::string ex = "[";
    for (int i = 0; i < k; ++i) ex += (i ? ", " : "") + std::to_string(experts[i]);
    static_cast<TraceLog*>(u)->routing.push_back(
        "{\"step\": " + std::to_string(step) + ", \"layer\": " + std::to_string(layer) +
        ", \"logits\": " + array(logits, e) + ", \"experts\": " + ex +
        "], \"gates\": " + array(gates, k) + "}");
  };
  t.on_step = [](void* u, int step, int timestep, const float* eps, const float* x, int h, int a) {
    static_cast<TraceLog*>(u)->steps.push_back(
        "{\"step\": " + std::to_string(step) + ", \"timestep\": " + std::to_string(timestep) +
        ", \"eps\": " + array(eps, h * a) + ", \"x\": " + array(x, h * a) + "}");
  };
  return t;
}

std::string join(const std::vector<std::string>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ",\n    " : "\n    ") + v[i];
  return s + (v.empty() ? "]" : "\n  ]");
}

}  // namespace

int run_act(int argc, char** argv) {
  CLI::App app{
      "Sample one action chunk from a .smodp model and print it as JSON on stdout "
      "(timings on stderr).",
      "smodp act"};
  std::string model, obs_path, task, trace_path, kernel = "auto";
  int task_index = -1;
  uint64_t seed = 0;
  bool random = false, fp32 = false, dense = false;
  app.add_option("--model,-m", model, "model file (.smodp)")->required();
  auto* obs_opt = app.add_option("--obs", obs_path,
                                 "observation JSON: {\"images\": [[HWC uint8...], ...], "
                                 "\"proprio\": [...], \"task\": name | \"embedding\": [...]}");
  app.add_flag("--random", random, "a random observation (seeded by --seed) instead of --obs")
      ->excludes(obs_opt);
  app.add_option("--task", task, "task name or instruction from the model's task table");
  app.add_option("--task-index", task_index, "task index in the model's task table");
  app.add_option("--seed", seed, "seed of the chunk's initial noise")->required();
  app.add_flag("--fp32", fp32, "float32 verification path (needs a --quantize none model)");
  app.add_flag("--dense", dense, "run every expert on every token with masked gates");
  app.add_option("--kernel", kernel, "kernel path: auto, scalar, avx2, avxvnni, vnni, neon")
      ->capture_default_str();
  app.add_option("--trace", trace_path, "write the chunk's trace (noise, skill, routing, steps)");
  CLI11_PARSE(app, argc, argv);
  if (!random && obs_path.empty()) {
    std::fprintf(stderr, "smodp act: give --obs FILE or --random\n");
    return 2;
  }
  runtime::PolicyOptions opts;
  if (!runtime::parse_kernel_path(kernel.c_str(), &opts.kernel)) {
    std::fprintf(stderr, "smodp act: unknown kernel path '%s'\n", kernel.c_str());
    return 2;
  }
  opts.fp32 = fp32;
  opts.dense_experts = dense;

  const auto t0 = std::chrono::steady_clock::now();
  runtime::ModelFile file;
  runtime::Status s = runtime::ModelFile::open(model.c_str(), &file);
  if (!s.ok()) {
    std::fprintf(stderr, "smodp act: %s\n", s.message);
    return 1;
  }
  const runtime::ModelView& view = file.view();
  const auto& c = view.config();

  // Observation and goal.
  std::vector<std::vector<uint8_t>> images(c.n_views * c.n_frames);
  std::vector<float> proprio(c.proprio_dim), embedding;
  const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
  if (random) {
    // Deterministic from the seed, so `--random --seed S` names one observation.
    for (size_t i = 0; i < images.size(); ++i) {
      images[i].resize(px);
      for (size_t k = 0; k < px; ++k)
        images[i][k] = static_cast<uint8_t>(models::noise_word(seed ^ 0x5eed, i * px + k) >> 56);
    }
    for (int i = 0; i < c.proprio_dim; ++i)
      proprio[i] = static_cast<float>(
          static_cast<double>(models::noise_word(seed ^ 0xf00d, i) >> 11) * 0x1p-53 * 2 - 1);
  } else {
    try {
      std::ifstream in(obs_path);
      if (!in) throw std::runtime_error("cannot open " + obs_path);
      const auto j = nlohmann::json::parse(in);
      const auto& ims = j.at("images");
      if (!ims.is_array() || ims.size() != images.size())
        throw std::runtime_error("\"images\" must hold " + std::to_string(images.size()) +
                                 " images (views x frames)");
      for (size_t i = 0; i < images.size(); ++i) {
        const auto& im = ims[i];
        if (im.size() != px)
          throw std::runtime_error("image " + std::to_string(i) + " has " +
                                   std::to_string(im.size()) + " values, the model needs " +
                                   std::to_string(px) + " (HWC, " + std::to_string(c.image_size) +
                                   "x" + std::to_string(c.image_size) + "x3)");
        for (const auto& v : im) {
          const int x = v.get<int>();
          if (x < 0 || x > 255) throw std::runtime_error("pixel values must be 0..255");
          images[i].push_back(static_cast<uint8_t>(x));
        }
      }
      proprio = j.at("proprio").get<std::vector<float>>();
      if (j.contains("embedding")) embedding = j["embedding"].get<std::vector<float>>();
      if (j.contains("task") && task.empty()) task = j["task"].get<std::string>();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "smodp act: %s: %s\n", obs_path.c_str(), e.what());
      return 1;
    }
  }
  runtime::Goal goal;
  if (!embedding.empty()) {
    goal = runtime::Goal::raw(embedding.data(), static_cast<int>(embedding.size()));
  } else if (!task.empty()) {
    const int i = view.find_task(task.c_str());
    if (i < 0) {
      std::fprintf(stderr, "smodp act: the model has no task '%s'\n", task.c_str());
      return 1;
    }
    goal = runtime::Goal::task(i);
  } else if (task_index >= 0 || view.task_count() > 0) {
    goal = runtime::Goal::task(task_index >= 0 ? task_index : 0);
  } else {
    // No task table and no goal given: a zero goal embedding, said so on stderr.
    embedding.assign(c.text_dim, 0.0f);
    goal = runtime::Goal::raw(embedding.data(), c.text_dim);
    std::fprintf(stderr, "act: the model has no task table; using a zero goal embedding\n");
  }

  void* arena = std::aligned_alloc(runtime::kArenaAlignment, (view.arena_bytes() + 63) / 64 * 64);
  TraceLog log;
  const runtime::TraceSink sink = trace_sink(&log);
  if (!trace_path.empty()) opts.trace = &sink;
  runtime::Policy policy;
  s = runtime::Policy::create(view, arena, view.arena_bytes(), opts, &policy);
  if (!s.ok()) {
    std::fprintf(stderr, "smodp act: %s: %s\n", runtime::to_string(s.code), s.message);
    std::free(arena);
    return 1;
  }
  std::vector<const uint8_t*> ptrs;
  for (auto& im : images) ptrs.push_back(im.data());
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = proprio.data();
  obs.proprio_dim = static_cast<int>(proprio.size());
  const auto t1 = std::chrono::steady_clock::now();
  runtime::ActResult r;
  s = policy.act(obs, goal, seed, &r);
  const auto t2 = std::chrono::steady_clock::now();
  if (!s.ok()) {
    std::fprintf(stderr, "smodp act: %s: %s\n", runtime::to_string(s.code), s.message);
    std::free(arena);
    return 1;
  }

  std::string out = "{\n  \"model\": " + quoted(c.name) + ",\n  \"seed\": " + std::to_string(seed) +
                    ",\n  \"horizon\": " + std::to_string(r.horizon) +
                    ",\n  \"action_dim\": " + std::to_string(r.action_dim) + ",\n  \"actions\": [";
  for (int i = 0; i < r.horizon; ++i)
    out += (i ? ",\n    " : "\n    ") + array(r.actions + i * r.action_dim, r.action_dim);
  out += "\n  ],\n  \"skill\": {\"index\": " + std::to_string(r.skill_index) +
         ", \"label\": " + (r.skill_label ? quoted(r.skill_label) : "null") +
         ", \"cosine\": " + num(r.skill_cosine) + "},\n  \"z_hat\": " + array(r.z_hat, r.text_dim) +
         ",\n  \"experts\": [";
  for (int l = 0; l < (r.top_k ? r.n_layers : 0); ++l) {
    std::string ex = "[";
    for (int j = 0; j < r.top_k; ++j)
      ex += (j ? ", " : "") + std::to_string(r.experts[l * r.top_k + j]);
    out += (l ? ", " : "") + ex + "]";
  }
  out += "],\n  \"gates\": [";
  for (int l = 0; l < (r.top_k ? r.n_layers : 0); ++l)
    out += (l ? ", " : "") + array(r.gates + l * r.top_k, r.top_k);
  out += "]\n}\n";
  std::fputs(out.c_str(), stdout);

  if (!trace_path.empty()) {
    std::ofstream t(trace_path);
    t << "{\n  \"noise\": " << (log.noise.empty() ? "null" : log.noise[0])
      << ",\n  \"z_hat\": " << (log.skill.empty() ? "null" : log.skill[0])
      << ",\n  \"routing\": " << join(log.routing) << ",\n  \"steps\": " << join(log.steps)
      << "\n}\n";
    if (!t) {
      std::fprintf(stderr, "smodp act: cannot write %s\n", trace_path.c_str());
      std::free(arena);
      return 1;
    }
  }
  const double ms_load = std::chrono::duration<double, std::milli>(t1 - t0).count();
  const double ms_act = std::chrono::duration<double, std::milli>(t2 - t1).count();
  std::fprintf(stderr, "act: %s, kernel %s, load+create %.2f ms, chunk %.2f ms\n", c.name,
               runtime::to_string(policy.kernel_path()), ms_load, ms_act);
  std::free(arena);
  return 0;
}

}  // namespace smodp::cli
