#include "demo_common.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <stdexcept>

#include "smodp/models/atomic_file.h"
#include "smodp/models/safetensors.h"
#include "smodp/models/tensors.h"
#include "smodp/sdk/policy_runner.h"

namespace smodp::cli::demo {

void Stages::begin(const std::string& what) {
  finish();
  current_ = what;
  stage_t0_ = Clock::now();
  std::printf("\n== [%d/%d] %s\n", ++i_, n_, what.c_str());
  std::fflush(stdout);
}

void Stages::finish() {
  if (current_.empty()) return;
  const double s = std::chrono::duration<double>(Clock::now() - stage_t0_).count();
  times_.emplace_back(current_, s);
  std::printf("  (%.0f s)\n", s);
  std::fflush(stdout);
  current_.clear();
}

std::string Stages::current() const {
  return current_.empty() ? ""
                          : "[" + std::to_string(i_) + "/" + std::to_string(n_) + "] " + current_;
}

double Stages::minutes() const {
  return std::chrono::duration<double>(Clock::now() - t0_).count() / 60.0;
}

void convert_to(const models::Checkpoint& ck, const std::string& source_name, converter::Quantize q,
                const std::vector<converter::TaskEntry>& tasks,
                const std::vector<converter::SkillEntry>& skills, const std::string& out) {
  converter::ConvertOptions co;
  co.quantize = q;
  co.tasks = tasks;
  co.skills = skills;
  co.source_name = source_name;
  const auto r = converter::convert(ck, co);
  models::write_file_atomic(out, r.data(), r.size());
  std::printf("  %s: %.2f MiB (quantize %s, weights %.2f MiB as float32)\n", out.c_str(),
              r.size() / 1048576.0, converter::to_string(q), r.summary.f32_bytes / 1048576.0);
}

void expert_memory_table(const std::string& model) {
  std::unique_ptr<sdk::PolicyRunner> runner;
  if (const auto s = sdk::PolicyRunner::load(model, sdk::RunnerOptions(), &runner); !s.ok())
    throw std::runtime_error(s.message);
  const auto& v = runner->view();
  const auto& cfg = v.config();
  std::printf("  %-6s %-7s %12s %12s\n", "layer", "expert", "int8 bytes", "scale bytes");
  for (int l = 0; l < cfg.n_layers; ++l)
    for (int e = 0; e < cfg.n_experts; ++e) {
      uint64_t data = 0, scales = 0;
      int i = 0;
      models::for_each_tensor(cfg, [&](const models::TensorSpec& s) {
        if (s.layer == l && s.expert == e && s.is_linear()) {
          const auto t = v.tensor(i);
          data += t.data_bytes;
          if (t.scales) scales += static_cast<uint64_t>(t.shape[0]) * 4;
        }
        ++i;
      });
      std::printf("  %-6d %-7d %12llu %12llu\n", l, e, static_cast<unsigned long long>(data),
                  static_cast<unsigned long long>(scales));
    }
  std::printf("  file %.2f MiB, arena %.2f MiB\n", v.file_bytes() / 1048576.0,
              v.arena_bytes() / 1048576.0);
}

void print_expert_profile(const nlohmann::ordered_json& r) {
  std::printf("  %-6s %-7s %9s %9s %10s %10s %7s\n", "layer", "expert", "act.ctx", "act.act",
              "us/call", "p99 us", "share");
  for (const auto& x : r["experts"])
    std::printf("  %-6d %-7d %9.3f %9.3f %10.1f %10.1f %6.1f%%\n", x["layer"].get<int>(),
                x["expert"].get<int>(), x["activation"]["context"].get<double>(),
                x["activation"]["action"].get<double>(), x["time_us"]["mean"].get<double>(),
                x["time_us"]["p99"].get<double>(), 100 * x["chunk_share"].get<double>());
  const auto& rt = r["routing"];
  std::printf(
      "  chunk %.2f ms median; routing grouped by %s over %zu skills, predicted-skill "
      "accuracy %.1f %%, label vs expert-usage similarity Pearson %.3f\n",
      r["chunk_ms"]["p50"].get<double>(), rt["grouped_by"].get<std::string>().c_str(),
      rt["skills"].size(), 100 * rt["skill_accuracy"].get<double>(),
      rt["similarity"]["pearson"].get<double>());
}

bool done(const std::string& dir, const std::string& stamp) {
  std::ifstream f(dir + "/.demo_stage");
  const std::string have((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return have == stamp;
}

void mark_done(const std::string& dir, const std::string& stamp) {
  models::write_file_atomic(dir + "/.demo_stage", stamp.data(), stamp.size());
}

}  // namespace smodp::cli::demo
