// Shared parts of `smodp demo`'s two pipelines: stage banners with their times, conversion
// with given task and skill tables, and the per-expert memory and profile of a model.
#pragma once

#include <chrono>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"

namespace smodp::cli::demo {

using Clock = std::chrono::steady_clock;

// "== [i/n] what" on stdout, and at each later banner (and at finish()) the previous stage's
// wall time, so a log shows where the minutes went.
class Stages {
 public:
  explicit Stages(int n) : n_(n), t0_(Clock::now()), stage_t0_(t0_) {}
  void begin(const std::string& what);
  void finish();  // ends the last stage
  double minutes() const;
  // "[i/n] what" of the running stage ("" before the first), for error messages.
  std::string current() const;
  const std::vector<std::pair<std::string, double>>& times() const { return times_; }

 private:
  int n_, i_ = 0;
  Clock::time_point t0_, stage_t0_;
  std::string current_;
  std::vector<std::pair<std::string, double>> times_;  // stage, seconds
};

// Converts `ck` to out (quantize q), the tables given; prints one line.
void convert_to(const models::Checkpoint& ck, const std::string& source_name, converter::Quantize q,
                const std::vector<converter::TaskEntry>& tasks,
                const std::vector<converter::SkillEntry>& skills, const std::string& out);

// Bytes of int8 weights and scales per (layer, expert) of a model file, as a table.
void expert_memory_table(const std::string& model);

// Activation frequency (context / action rows) and latency per (layer, expert) from a profile
// report (profile::build_report), and the routing-by-skill line.
void print_expert_profile(const nlohmann::ordered_json& report);

// Writes a stage's result marker: the options it ran with. done() is true when the marker
// matches, i.e. the stage's outputs in `dir` can be reused.
bool done(const std::string& dir, const std::string& stamp);
void mark_done(const std::string& dir, const std::string& stamp);

}  // namespace smodp::cli::demo
