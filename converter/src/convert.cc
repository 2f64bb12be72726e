// Packs a checkpoint into a .smodp FlatBuffer. The builder writes back to front, so tensors
// are created first (they end up at the end of the file) and the small tables last (at the
// start, where a partial read or peek_arena_bytes finds them).
#include "smodp/converter/convert.h"

#include <cmath>
#include <cstring>
#include <ctime>

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/config_json.h"
#include "smodp/models/crc32c.h"
#include "smodp/models/int4_layout.h"
#include "smodp/models/int8_layout.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/model.h"

#ifndef SMODP_TOOL_VERSION
#define SMODP_TOOL_VERSION "unknown"
#endif

namespace smodp::converter {
namespace {

constexpr uint32_t kAlign = 64;

fb::DType dtype_of(const models::TensorSpec& s, Quantize q) {
  if (!s.is_linear()) return fb::DType::F32;
  if (q == Quantize::kAll || (q == Quantize::kExperts && s.is_expert())) return fb::DType::I8;
  if (q == Quantize::kExpertsInt4 && s.is_expert()) return fb::DType::I4;
  return fb::DType::F32;
}

uint64_t file_bytes_of(const models::TensorSpec& s, Quantize q) {
  switch (dtype_of(s, q)) {
    case fb::DType::I8:
      return models::i8_data_bytes(s.shape[0], models::i8_row_stride(s.shape[1])) + 4 * s.shape[0];
    case fb::DType::I4:
      return models::i4_data_bytes(s.shape[0], models::i4_row_stride(s.shape[1])) +
             4 * models::i4_scale_count(s.shape[0], s.shape[1]);
    default:
      return 4 * static_cast<uint64_t>(s.numel());
  }
}

using TensorOffset = flatbuffers::Offset<fb::Tensor>;
using DataOffset = flatbuffers::Offset<flatbuffers::Vector<uint8_t>>;

void set_errors(TensorReport* rep, double err_sq, double ref_sq, double max_abs) {
  rep->max_abs_error = static_cast<float>(max_abs);
  rep->rel_l2_error = ref_sq > 0.0 ? static_cast<float>(std::sqrt(err_sq / ref_sq)) : 0.0f;
}

// The three tensor writers: each creates the data vector first (its `buf` is only valid until
// the builder's next write), then the scales, name and shape, and fills in `rep`.
// The rest of an int8 or int4 tensor once its data vector is filled: checksums (while `buf`
// is still valid), scales, name and shape; the errors are already in `rep`.
TensorOffset finish_quantized(flatbuffers::FlatBufferBuilder& b, const models::TensorSpec& s,
                              fb::DType dtype, uint32_t stride, DataOffset data, const uint8_t* buf,
                              size_t n, const std::vector<float>& scales, TensorReport* rep) {
  const uint32_t data_crc = models::crc32c(0, buf, n);
  const uint32_t scales_crc = models::crc32c(0, scales.data(), scales.size() * 4);
  rep->bytes = n + scales.size() * 4;
  const auto sc = b.CreateVector(scales);
  const auto name = b.CreateString(s.name);
  const auto shape = b.CreateVector(s.shape, static_cast<size_t>(s.rank));
  return fb::CreateTensor(b, name, dtype, shape, stride, data, sc, data_crc, scales_crc,
                          rep->max_abs_error, rep->rel_l2_error);
}

TensorOffset write_i8(flatbuffers::FlatBufferBuilder& b, const models::TensorSpec& s,
                      const float* w, TensorReport* rep) {
  const int64_t out = s.shape[0], in = s.shape[1];
  const uint32_t stride = models::i8_row_stride(in);
  const size_t n = static_cast<size_t>(models::i8_data_bytes(out, stride));
  std::vector<float> scales(static_cast<size_t>(out));
  uint8_t* buf = nullptr;
  b.ForceVectorAlignment(n, 1, kAlign);
  const auto data = b.CreateUninitializedVector(n, 1, &buf);
  // Each row is quantised on its own, then scattered into the interleaved layout
  // (models/int8_layout.h); padding channels and inputs stay zero.
  std::memset(buf, 0, n);
  std::vector<int8_t> row(stride);
  double err_sq = 0.0, ref_sq = 0.0, max_abs = 0.0;
  for (int64_t r = 0; r < out; ++r) {
    scales[r] = quantize_row(w + r * in, in, stride, row.data(), &err_sq, &ref_sq, &max_abs);
    for (int64_t i = 0; i < in; ++i)
      buf[models::i8_offset(r, i, stride)] = static_cast<uint8_t>(row[i]);
  }
  rep->int8 = true;
  set_errors(rep, err_sq, ref_sq, max_abs);
  return finish_quantized(b, s, fb::DType::I8, stride, data, buf, n, scales, rep);
}

TensorOffset write_i4(flatbuffers::FlatBufferBuilder& b, const models::TensorSpec& s,
                      const float* w, TensorReport* rep) {
  const int64_t out = s.shape[0], in = s.shape[1], groups = models::i4_groups(in);
  const uint32_t stride = models::i4_row_stride(in);
  const size_t n = static_cast<size_t>(models::i4_data_bytes(out, stride));
  // Padding channels keep zero scales (docs/format.md).
  std::vector<float> scales(static_cast<size_t>(models::i4_scale_count(out, in)), 0.0f);
  uint8_t* buf = nullptr;
  b.ForceVectorAlignment(n, 1, kAlign);
  const auto data = b.CreateUninitializedVector(n, 1, &buf);
  std::memset(buf, 0, n);
  std::vector<int8_t> row(static_cast<size_t>(in));
  std::vector<float> row_scales(static_cast<size_t>(groups));
  double err_sq = 0.0, ref_sq = 0.0, max_abs = 0.0;
  for (int64_t r = 0; r < out; ++r) {
    quantize_row_i4(w + r * in, in, row.data(), row_scales.data(), &err_sq, &ref_sq, &max_abs);
    for (int64_t i = 0; i < in; ++i) models::i4_store(buf, r, i, stride, row[i]);
    for (int64_t g = 0; g < groups; ++g)
      scales[models::i4_scale_index(r, g, groups)] = row_scales[g];
  }
  rep->int4 = true;
  set_errors(rep, err_sq, ref_sq, max_abs);
  return finish_quantized(b, s, fb::DType::I4, stride, data, buf, n, scales, rep);
}

TensorOffset write_f32(flatbuffers::FlatBufferBuilder& b, const models::TensorSpec& s,
                       const float* w, TensorReport* rep) {
  const size_t n = 4 * static_cast<size_t>(s.numel());
  uint8_t* buf = nullptr;
  b.ForceVectorAlignment(n, 1, kAlign);
  const auto data = b.CreateUninitializedVector(n, 1, &buf);
  std::memcpy(buf, w, n);  // little-endian hosts, as the format
  const uint32_t data_crc = models::crc32c(0, buf, n);
  rep->bytes = n;
  const auto name = b.CreateString(s.name);
  const auto shape = b.CreateVector(s.shape, static_cast<size_t>(s.rank));
  return fb::CreateTensor(b, name, fb::DType::F32, shape, 0, DataOffset(data), 0, data_crc, 0, 0.0f,
                          0.0f);
}

void check_embedding(const std::vector<float>& e, int dim, const std::string& what, bool unit) {
  if (static_cast<int>(e.size()) != dim)
    throw ConvertError(what + ": embedding has " + std::to_string(e.size()) +
                       " values, the model's text_dim is " + std::to_string(dim));
  double sq = 0.0;
  for (float x : e) {
    if (!std::isfinite(x)) throw ConvertError(what + ": embedding holds a non-finite value");
    sq += static_cast<double>(x) * x;
  }
  if (unit && std::fabs(sq - 1.0) > 1e-3)
    throw ConvertError(what + ": skill embeddings must be unit length");
}

flatbuffers::Offset<fb::Config> write_config(flatbuffers::FlatBufferBuilder& b,
                                             const models::ModelConfig& c) {
  auto name = b.CreateString(c.name);
  auto channels = b.CreateVector(c.cnn_channels, static_cast<size_t>(c.cnn_stages));
  fb::ConfigBuilder cb(b);
  cb.add_name(name);
  cb.add_d_model(c.d_model);
  cb.add_n_layers(c.n_layers);
  cb.add_n_heads(c.n_heads);
  cb.add_n_experts(c.n_experts);
  cb.add_top_k(c.top_k);
  cb.add_expert_hidden(c.expert_hidden);
  cb.add_router_hidden(c.router_hidden);
  cb.add_router_temperature(c.router_temperature);
  cb.add_renormalize_gates(c.renormalize_gates);
  cb.add_attention(static_cast<fb::Attention>(c.attention));
  cb.add_routing(static_cast<fb::Routing>(c.routing));
  cb.add_horizon(c.horizon);
  cb.add_action_dim(c.action_dim);
  cb.add_proprio_dim(c.proprio_dim);
  cb.add_n_exec(c.n_exec);
  cb.add_n_views(c.n_views);
  cb.add_n_frames(c.n_frames);
  cb.add_image_size(c.image_size);
  cb.add_tokens_per_view(c.tokens_per_view);
  cb.add_pool_cells(c.pool_cells);
  cb.add_prediction(static_cast<uint8_t>(c.prediction));
  cb.add_goal_film(c.goal_film);
  cb.add_cnn_channels(channels);
  cb.add_gn_groups(c.gn_groups);
  cb.add_text_dim(c.text_dim);
  cb.add_skill_hidden(c.skill_hidden);
  cb.add_train_steps(c.train_steps);
  cb.add_infer_steps(c.infer_steps);
  cb.add_schedule(static_cast<fb::Schedule>(c.schedule));
  cb.add_lambda_lb(c.lambda_lb);
  cb.add_lambda_inter(c.lambda_inter);
  cb.add_lambda_intra(c.lambda_intra);
  cb.add_contrastive_temperature(c.contrastive_temperature);
  cb.add_keep_ratio(c.keep_ratio);
  cb.add_intra_layers_mask(c.intra_layers_mask);
  cb.add_load_balance(static_cast<uint8_t>(c.load_balance));
  return cb.Finish();
}

flatbuffers::Offset<fb::MemoryPlan> write_plan(flatbuffers::FlatBufferBuilder& b,
                                               const runtime::MemoryPlan& p) {
  std::vector<flatbuffers::Offset<fb::PlanBuffer>> bufs;
  for (int i = 0; i < p.count; ++i)
    bufs.push_back(fb::CreatePlanBuffer(b, b.CreateString(p.buffers[i].name), p.buffers[i].offset,
                                        p.buffers[i].size));
  return fb::CreateMemoryPlan(b, p.planner_version, p.arena_bytes, p.alignment,
                              b.CreateVector(bufs));
}

// Reports progress at every 10% of the float32 bytes packed.
class Progress {
 public:
  Progress(FILE* out, uint64_t total)
      : out_(total >= (64ull << 20) ? out : nullptr), total_(total) {}
  void add(uint64_t bytes, int done, int count) {
    if (!out_) return;
    seen_ += bytes;
    const int decile = static_cast<int>(seen_ * 10 / total_);
    if (decile > decile_) {
      decile_ = decile;
      std::fprintf(out_, "convert: %3d%% of the weights packed (%d/%d tensors)\n", decile * 10,
                   done, count);
      std::fflush(out_);
    }
  }

 private:
  FILE* out_;
  uint64_t total_, seen_ = 0;
  int decile_ = 0;
};

}  // namespace

const char* to_string(Quantize q) {
  switch (q) {
    case Quantize::kNone:
      return "none";
    case Quantize::kExperts:
      return "experts";
    case Quantize::kAll:
      return "all";
    case Quantize::kExpertsInt4:
      return "experts-int4";
  }
  return "?";
}

bool parse_quantize(const std::string& s, Quantize* out) {
  for (Quantize q : {Quantize::kNone, Quantize::kExperts, Quantize::kAll, Quantize::kExpertsInt4})
    if (s == to_string(q)) return *out = q, true;
  return false;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

ConvertResult convert(const models::Checkpoint& ck, const ConvertOptions& o) {
  const models::ModelConfig& cfg = ck.config;
  char err[200];
  if (!models::validate(cfg, err, sizeof(err))) throw ConvertError(std::string("config: ") + err);
  for (size_t i = 0; i < o.tasks.size(); ++i) {
    const std::string what = "task '" + o.tasks[i].name + "'";
    if (o.tasks[i].name.empty() || o.tasks[i].instruction.empty())
      throw ConvertError("task " + std::to_string(i) + ": name and instruction must not be empty");
    check_embedding(o.tasks[i].embedding, cfg.text_dim, what, false);
  }
  for (const auto& k : o.skills) {
    if (k.label.empty()) throw ConvertError("a skill label is empty");
    check_embedding(k.embedding, cfg.text_dim, "skill '" + k.label + "'", true);
  }
  runtime::MemoryPlan plan;
  const runtime::Status ps = runtime::plan_memory(cfg, &plan);
  if (!ps.ok()) throw ConvertError(std::string("memory plan: ") + ps.message);

  const auto specs = models::tensor_list(cfg);
  uint64_t estimate = 1 << 16, f32_total = 0;
  for (const auto& s : specs) {
    const auto& w = ck.at(s.name);
    if (static_cast<int64_t>(w.size()) != s.numel())
      throw ConvertError("tensor '" + std::string(s.name) + "' has " + std::to_string(w.size()) +
                         " values, its shape " + models::shape_string(s) + " needs " +
                         std::to_string(s.numel()));
    estimate += file_bytes_of(s, o.quantize) + 2 * kAlign + 256;
    f32_total += 4 * static_cast<uint64_t>(s.numel());
  }
  estimate += (o.tasks.size() + o.skills.size()) * (4 * static_cast<uint64_t>(cfg.text_dim) + 256);
  if (estimate >= FLATBUFFERS_MAX_BUFFER_SIZE)
    throw ConvertError("the model file would be about " + std::to_string(estimate >> 20) +
                       " MiB, over the format's 2 GiB limit; quantise more tensors");

  // Reserving the whole file up front avoids the builder's grow-and-copy on large models.
  flatbuffers::FlatBufferBuilder b(static_cast<size_t>(estimate));
  b.ForceDefaults(true);  // file_crc must be present even while it is still zero

  ConvertResult res;
  QuantSummary& sum = res.summary;
  Progress progress(o.progress, f32_total);
  std::vector<flatbuffers::Offset<fb::Tensor>> tensors;
  double rel_sum = 0.0;
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto& s = specs[i];
    const float* w = ck.at(s.name).data();
    TensorReport rep;
    rep.name = s.name;
    const fb::DType dt = dtype_of(s, o.quantize);
    const TensorOffset t = dt == fb::DType::I8   ? write_i8(b, s, w, &rep)
                           : dt == fb::DType::I4 ? write_i4(b, s, w, &rep)
                                                 : write_f32(b, s, w, &rep);
    if (rep.int8 || rep.int4) {
      ++sum.tensors_quantized;
      sum.tensors_int4 += rep.int4;
      sum.max_abs_error = std::max(sum.max_abs_error, rep.max_abs_error);
      sum.max_rel_l2_error = std::max(sum.max_rel_l2_error, rep.rel_l2_error);
      rel_sum += rep.rel_l2_error;
    }
    tensors.push_back(t);
    sum.f32_bytes += 4 * static_cast<uint64_t>(s.numel());
    sum.file_weight_bytes += rep.bytes;
    res.report.push_back(std::move(rep));
    progress.add(4 * static_cast<uint64_t>(s.numel()), static_cast<int>(i + 1),
                 static_cast<int>(specs.size()));
  }
  sum.mean_rel_l2_error =
      sum.tensors_quantized ? static_cast<float>(rel_sum / sum.tensors_quantized) : 0.0f;
  const auto tensor_vec = b.CreateVector(tensors);

  std::vector<flatbuffers::Offset<fb::Task>> tasks;
  for (const auto& t : o.tasks)
    tasks.push_back(fb::CreateTask(b, b.CreateString(t.name), b.CreateString(t.instruction),
                                   b.CreateVector(t.embedding)));
  const auto task_vec = b.CreateVector(tasks);
  std::vector<flatbuffers::Offset<fb::Skill>> skills;
  for (const auto& k : o.skills)
    skills.push_back(fb::CreateSkill(b, b.CreateString(k.label), b.CreateVector(k.embedding)));
  const auto skill_vec = b.CreateVector(skills);

  const auto prov = fb::CreateProvenance(
      b, b.CreateString(o.source_sha256), b.CreateString(o.source_name),
      b.CreateString("smodp convert"),
      b.CreateString(o.tool_version.empty() ? SMODP_TOOL_VERSION : o.tool_version),
      b.CreateString(o.created_utc.empty() ? utc_now() : o.created_utc),
      b.CreateString(to_string(o.quantize)));
  // In the order CreateQuantSummary adds them; tensors_int4 only when there are int4 tensors,
  // so float32 and int8 files stay byte for byte what earlier converters wrote.
  fb::QuantSummaryBuilder qb(b);
  qb.add_file_weight_bytes(sum.file_weight_bytes);
  qb.add_f32_bytes(sum.f32_bytes);
  if (sum.tensors_int4 > 0) qb.add_tensors_int4(sum.tensors_int4);
  qb.add_mean_rel_l2_error(sum.mean_rel_l2_error);
  qb.add_max_rel_l2_error(sum.max_rel_l2_error);
  qb.add_max_abs_error(sum.max_abs_error);
  qb.add_tensors_quantized(sum.tensors_quantized);
  const auto quant = qb.Finish();
  const auto plan_off = write_plan(b, plan);
  const auto config = write_config(b, cfg);

  fb::ModelBuilder mb(b);
  // The lowest version that holds the file's dtypes: only int4 needs 3 (runtime/model.h).
  mb.add_format_version(sum.tensors_int4 > 0 ? 3u : runtime::kMinFormatVersion);
  mb.add_config(config);
  mb.add_plan(plan_off);
  mb.add_tensors(tensor_vec);
  mb.add_tasks(task_vec);
  mb.add_skills(skill_vec);
  mb.add_provenance(prov);
  mb.add_quant(quant);
  mb.add_file_crc(0);
  fb::FinishModelBuffer(b, mb.Finish());

  res.buffer = b.Release();
  uint8_t* file = res.buffer.data();
  const auto* table = reinterpret_cast<const flatbuffers::Table*>(fb::GetModel(file));
  const uint64_t crc_at =
      static_cast<uint64_t>(reinterpret_cast<const uint8_t*>(table) +
                            table->GetOptionalFieldOffset(fb::Model::VT_FILE_CRC) - file);
  res.file_crc = runtime::file_crc32c(file, res.buffer.size(), crc_at);
  for (int i = 0; i < 4; ++i) file[crc_at + i] = static_cast<uint8_t>(res.file_crc >> (8 * i));

  if (o.verify) {
    runtime::ModelView view;
    const runtime::Status st = runtime::load_model(file, res.buffer.size(), &view);
    if (!st.ok())
      throw ConvertError(std::string("the converted model fails to load (a converter bug): ") +
                         st.message);
  }
  return res;
}

}  // namespace smodp::converter
