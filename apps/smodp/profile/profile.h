// `smodp profile`: a model run under the runtime's profiler, and the report built from it
// (docs/profiling.md): per-(layer, expert) table, per-op breakdown, the denoising timeline,
// memory (file sections, arena high-water marks, peak RSS), routing statistics by skill, and
// the files profile.json, trace.json and the PNG pictures.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "smodp/runtime/model.h"
#include "smodp/runtime/model_file.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/profiler.h"

namespace smodp::profile {

struct SessionOptions {
  std::string model;  // .smodp file
  std::string kernel = "auto";
  bool dense_experts = false;
  int threads = 1;
  int max_chunks = 256;  // chunks kept in the event log (the rest only in the totals)
};

// What one profiled chunk saw: where it came from, the annotated skill (if known) and the
// policy's routing of the action chunk.
struct ChunkRecord {
  std::string source;            // "demo <key>", "episode <task>/<i>" or "random"
  int time_step = 0;             // step of the demo or episode the observation is from
  std::string annotated;         // the annotation's skill label at that step, "" if unknown
  int predicted = -1;            // index into the model's skill table
  std::vector<int32_t> experts;  // n_layers x top_k, the action chunk's experts
};

// A model mapped read-only, an arena filled with a pattern before the policy is created (for
// the high-water marks) and a policy with the profiler attached.
class Session {
 public:
  // Throws std::runtime_error with a clear message on any failure.
  explicit Session(const SessionOptions& opts);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  const runtime::ModelView& view() const { return view_; }
  const models::ModelConfig& config() const { return view_.config(); }
  const runtime::Profiler& profiler() const { return prof_; }
  const std::vector<ChunkRecord>& records() const { return records_; }
  int find_task(const std::string& name_or_instruction) const;

  // One profiled chunk; throws on a policy error.
  const runtime::ActResult& act(const runtime::Observation& obs, const runtime::Goal& goal,
                                uint64_t seed, const std::string& source, int time_step,
                                const std::string& annotated);
  // A deterministic random observation of chunk `i` (for --random).
  void act_random(int i);

  // Highest byte of each plan buffer written so far (-1: untouched), from the pattern
  // written before the first chunk; the first chunk is replayed over a second pattern so a
  // byte that happened to equal the first is not missed.
  std::vector<int64_t> arena_high_water();

 private:
  void fill_pattern(uint8_t pattern);
  std::vector<int64_t> scan(uint8_t pattern) const;

  SessionOptions opts_;
  runtime::ModelFile model_;
  const runtime::ModelView& view_ = model_.view();
  uint8_t* arena_ = nullptr;
  std::vector<uint64_t> prof_mem_;
  runtime::Profiler prof_;
  runtime::Policy policy_;
  runtime::ActResult last_;
  std::vector<ChunkRecord> records_;
  // The first chunk's inputs, kept to replay it over the second pattern.
  std::vector<std::vector<uint8_t>> first_images_;
  std::vector<float> first_proprio_, first_goal_;
  int first_task_ = -1;
  uint64_t first_seed_ = 0;
  bool have_first_ = false;
};

// The whole report as JSON (the content of profile.json). `high_water` per plan buffer.
nlohmann::ordered_json build_report(const Session& s, const std::vector<int64_t>& high_water);
// The report's tables as text, for the terminal.
std::string report_text(const nlohmann::ordered_json& report);
// The event log in Chrome's trace event format ("X" events, microseconds).
nlohmann::json chrome_trace(const runtime::Profiler& p, const std::string& model_name);

// Pictures (OpenCV, PNG). Each returns false if the report has nothing to draw.
bool draw_skill_heatmap(const nlohmann::ordered_json& report, const std::string& path);
bool draw_skill_timeline(const Session& s, const std::string& path);
bool draw_expert_latency(const nlohmann::ordered_json& report, const std::string& path);

// Writes DIR/profile.json, DIR/trace.json (Chrome trace) and the pictures; returns the report
// and, in `pictures`, the names of the PNGs drawn. Throws if no chunk was profiled.
nlohmann::ordered_json write_report_files(Session& s, const std::string& dir,
                                          std::vector<std::string>* pictures);

// Specialisation of the action chunk's routing over the chunks with an annotated skill, per
// layer: distinct expert sets, entropy of the set (bits), the most common expert's share of
// chunks, and the normalised mutual information I/sqrt(H H) of the set with the skill label
// and with its verb (skill_verb).
nlohmann::ordered_json specialisation_json(const std::vector<ChunkRecord>& records, int n_layers,
                                           int top_k);
// The verb of a skill label: its first word, or two for "pick up" / "put down".
std::string skill_verb(const std::string& label);

// Pearson correlation of two equally long series; 0 when either is constant or n < 2.
double pearson(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace smodp::profile

namespace smodp::profile {

// --data: the policy at every `every`-th step of each demonstration; the annotated skill is
// the annotation's label at that step. Stops after `limit` chunks (0: no limit).
void run_demos(Session& s, const std::string& data, const std::string& annotations, int every,
               int limit);
// --sim: closed-loop episodes of a simulated suite (receding horizon), the annotated skill at
// each chunk being the label of a scripted expert that watches the same state (its actions are
// not executed). Stops after `limit` chunks (0: no limit).
void run_sim(Session& s, const std::string& suite, int episodes, int limit, uint64_t seed);

}  // namespace smodp::profile
