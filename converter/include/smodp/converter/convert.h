// Checkpoint -> .smodp model file: int8 quantisation, 64-byte aligned packing, the memory
// plan, task and skill tables, checksums, provenance and the quantisation report.
#pragma once

#include <flatbuffers/flatbuffers.h>

#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "smodp/models/checkpoint.h"

namespace smodp::converter {

struct ConvertError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Which linear weights become int8: none, the experts' (TensorSpec::is_expert), or all;
// kExpertsInt4 makes the experts' int4 (a scale per group of 32 inputs) and nothing else
// quantised, as kExperts does with int8.
enum class Quantize : uint8_t { kNone = 0, kExperts = 1, kAll = 2, kExpertsInt4 = 3 };
const char* to_string(Quantize q);
bool parse_quantize(const std::string& s, Quantize* out);

struct TaskEntry {
  std::string name;
  std::string instruction;
  std::vector<float> embedding;  // text_dim values (the goal embedding g, as given)
};

struct SkillEntry {
  std::string label;
  std::vector<float> embedding;  // text_dim values, unit length
};

struct ConvertOptions {
  Quantize quantize = Quantize::kExperts;
  std::vector<TaskEntry> tasks;
  std::vector<SkillEntry> skills;
  std::string source_sha256;  // of the checkpoint file, hex
  std::string source_name;    // its file name
  std::string created_utc;    // ISO 8601; empty: now
  std::string tool_version;   // empty: this build's version
  // Verify the result with runtime::load_model (all checks and checksums) before returning.
  bool verify = true;
  // One line per 10% of the weights packed, for models above 64 MiB of float32 weights.
  FILE* progress = nullptr;
};

// int8 symmetric per-output-channel quantisation of one [out, in] matrix, row-major (the
// file stores it in 16-channel blocks instead, models/int8_layout.h; convert() scatters each
// row there).
struct QuantizedMatrix {
  int64_t out = 0, in = 0;
  uint32_t row_stride = 0;     // round_up(in, 64)
  std::vector<int8_t> q;       // out * row_stride, padding zero
  std::vector<float> scales;   // out
  float max_abs_error = 0.0f;  // max |w - scale * q|
  float rel_l2_error = 0.0f;   // |w - deq|_2 / |w|_2 (0 for an all-zero matrix)
};
// scale = max|row| / 127 (1 for an all-zero row); q = round-half-even(w / scale) clamped to
// [-127, 127], computed in double precision.
QuantizedMatrix quantize_rows(const float* w, int64_t out, int64_t in);
// Writes row r of the quantisation of `w` into q_row (row_stride bytes) and returns its scale;
// accumulates the squared error and |w|^2 and the max abs error. Used by convert() to quantise
// straight into the output buffer.
float quantize_row(const float* w, int64_t in, uint32_t row_stride, int8_t* q_row, double* err_sq,
                   double* ref_sq, double* max_abs);

// int4 symmetric quantisation of one row of `in` weights, a scale per group of 32 inputs:
// scale_g = max|w_g| / 7 (1 for an all-zero group), q = round-half-even(w / scale_g) clamped
// to [-7, 7], in double precision. Writes q[0, in) and scales[0, ceil(in / 32)); accumulates
// the squared error, |w|^2 and the max abs error as quantize_row does.
void quantize_row_i4(const float* w, int64_t in, int8_t* q, float* scales, double* err_sq,
                     double* ref_sq, double* max_abs);

struct TensorReport {
  std::string name;
  bool int8 = false;   // stored as int8
  bool int4 = false;   // stored as int4
  uint64_t bytes = 0;  // data + scales in the file
  float max_abs_error = 0.0f;
  float rel_l2_error = 0.0f;
};

struct QuantSummary {
  int tensors_quantized = 0;  // int8 and int4
  int tensors_int4 = 0;
  float max_abs_error = 0.0f;
  float max_rel_l2_error = 0.0f;
  float mean_rel_l2_error = 0.0f;
  uint64_t f32_bytes = 0;          // all weights as float32
  uint64_t file_weight_bytes = 0;  // their data and scales in the file
};

struct ConvertResult {
  flatbuffers::DetachedBuffer buffer;  // the file; 64-byte aligned data relative to its start
  std::vector<TensorReport> report;    // tensor-list order
  QuantSummary summary;
  uint32_t file_crc = 0;

  const uint8_t* data() const { return buffer.data(); }
  size_t size() const { return buffer.size(); }
};

// Throws ConvertError on an invalid task/skill table or a result that fails to load.
ConvertResult convert(const models::Checkpoint& ckpt, const ConvertOptions& opts);

// The task and skill files of `smodp convert` (formats in docs/format.md). Embeddings that are
// absent come from models::lexical_embedding. Throws ConvertError naming the file and entry.
std::vector<TaskEntry> parse_tasks_json(const std::string& text, int text_dim,
                                        const std::string& what = "tasks");
std::vector<SkillEntry> parse_skills_json(const std::string& text, int text_dim,
                                          const std::string& what = "skills");
std::vector<TaskEntry> load_tasks_file(const std::string& path, int text_dim);
std::vector<SkillEntry> load_skills_file(const std::string& path, int text_dim);

// SHA-256 (FIPS 180-4), lower-case hex.
std::string sha256_hex(const void* data, size_t n);

// Current UTC time as "YYYY-MM-DDTHH:MM:SSZ".
std::string utc_now();

}  // namespace smodp::converter
