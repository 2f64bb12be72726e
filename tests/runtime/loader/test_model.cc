#include "test_model.h"

#include <cstring>

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/crc32c.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/int4_layout.h"
#include "smodp/models/int8_layout.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/memory_plan.h"
#include "smodp/runtime/model.h"

namespace smodp::testing {
namespace {

uint64_t field_pos(const uint8_t* base, const void* table, flatbuffers::voffset_t vt) {
  const auto* t = static_cast<const flatbuffers::Table*>(table);
  const auto fo = t->GetOptionalFieldOffset(vt);
  return fo ? static_cast<uint64_t>(reinterpret_cast<const uint8_t*>(t) + fo - base) : 0;
}

void put_u32(uint8_t* p, uint32_t v) {
  std::memcpy(p, &v, 4);
}

// An int4 weight: values in [-7, 7] from the counter, scales per channel and group, zero for
// padding channels (models/int4_layout.h).
flatbuffers::Offset<fb::Tensor> add_i4(flatbuffers::FlatBufferBuilder& b,
                                       const models::TensorSpec& s, uint64_t* counter) {
  const int64_t out = s.shape[0], in = s.shape[1], groups = models::i4_groups(in);
  const uint32_t stride = models::i4_row_stride(in);
  const size_t n = static_cast<size_t>(models::i4_data_bytes(out, stride));
  uint8_t* buf = nullptr;
  b.ForceVectorAlignment(n, 1, 64);
  const auto data = b.CreateUninitializedVector(n, 1, &buf);
  std::memset(buf, 0, n);
  for (int64_t r = 0; r < out; ++r)
    for (int64_t j = 0; j < in; ++j)
      models::i4_store(buf, r, j, stride,
                       static_cast<int>(models::noise_word(7, (*counter)++) % 15) - 7);
  const uint32_t data_crc = models::crc32c(0, buf, n);
  std::vector<float> scales(models::i4_scale_count(out, in), 0.0f);
  for (int64_t r = 0; r < out; ++r)
    for (int64_t g = 0; g < groups; ++g)
      scales[models::i4_scale_index(r, g, groups)] = 0.01f * static_cast<float>(1 + (r + g) % 5);
  const uint32_t scales_crc = models::crc32c(0, scales.data(), scales.size() * 4);
  const auto sc = b.CreateVector(scales);
  const auto name = b.CreateString(s.name);
  const auto shape = b.CreateVector(s.shape, static_cast<size_t>(s.rank));
  return fb::CreateTensor(b, name, fb::DType::I4, shape, stride,
                          flatbuffers::Offset<flatbuffers::Vector<uint8_t>>(data), sc, data_crc,
                          scales_crc, 0.004f, 0.07f);
}

}  // namespace

models::ModelConfig tiny_config() {
  models::ModelConfig c;
  std::strcpy(c.name, "tiny");
  return c;
}

std::vector<uint8_t> build_test_model(const models::ModelConfig& cfg, const TestModelOptions& o) {
  flatbuffers::FlatBufferBuilder b(1 << 20);
  b.ForceDefaults(true);
  std::vector<flatbuffers::Offset<fb::Tensor>> tensors;
  uint64_t counter = 0;
  models::for_each_tensor(cfg, [&](const models::TensorSpec& s) {
    const bool q4 = s.is_linear() && o.int4_experts && s.is_expert();
    const bool q = s.is_linear() && (o.int8_all_linear || (o.int8_experts && s.is_expert()));
    uint8_t* buf = nullptr;
    if (q4) {
      tensors.push_back(add_i4(b, s, &counter));
    } else if (q) {
      const int64_t out = s.shape[0], in = s.shape[1];
      const uint32_t stride = models::i8_row_stride(in);
      const size_t n = static_cast<size_t>(models::i8_data_bytes(out, stride));
      b.ForceVectorAlignment(n, 1, 64);
      const auto data = b.CreateUninitializedVector(n, 1, &buf);
      std::memset(buf, 0, n);
      for (int64_t r = 0; r < out; ++r)
        for (int64_t j = 0; j < in; ++j)
          buf[models::i8_offset(r, j, stride)] = static_cast<uint8_t>(
              static_cast<int8_t>(static_cast<int>(models::noise_word(7, counter++) % 255) - 127));
      const uint32_t data_crc = models::crc32c(0, buf, n);
      std::vector<float> scales(static_cast<size_t>(out));
      for (int64_t r = 0; r < out; ++r) scales[r] = 0.001f * static_cast<float>(1 + r % 7);
      const uint32_t scales_crc = models::crc32c(0, scales.data(), scales.size() * 4);
      const auto sc = b.CreateVector(scales);
      const auto name = b.CreateString(s.name);
      const auto shape = b.CreateVector(s.shape, static_cast<size_t>(s.rank));
      tensors.push_back(fb::CreateTensor(b, name, fb::DType::I8, shape, stride,
                                         flatbuffers::Offset<flatbuffers::Vector<uint8_t>>(data),
                                         sc, data_crc, scales_crc, 0.0005f, 0.004f));
    } else {
      const size_t n = 4 * static_cast<size_t>(s.numel());
      b.ForceVectorAlignment(n, 1, 64);
      const auto data = b.CreateUninitializedVector(n, 1, &buf);
      for (int64_t i = 0; i < s.numel(); ++i) {
        const float v =
            0.1f *
            static_cast<float>(static_cast<int>(models::noise_word(7, counter++) % 2001) - 1000) /
            1000.0f;
        std::memcpy(buf + 4 * i, &v, 4);
      }
      const uint32_t data_crc = models::crc32c(0, buf, n);
      const auto name = b.CreateString(s.name);
      const auto shape = b.CreateVector(s.shape, static_cast<size_t>(s.rank));
      tensors.push_back(fb::CreateTensor(b, name, fb::DType::F32, shape, 0,
                                         flatbuffers::Offset<flatbuffers::Vector<uint8_t>>(data), 0,
                                         data_crc, 0, 0.0f, 0.0f));
    }
  });
  const auto tensor_vec = b.CreateVector(tensors);

  std::vector<flatbuffers::Offset<fb::Task>> tasks;
  for (int i = 0; i < o.tasks; ++i) {
    const std::string name = "task" + std::to_string(i);
    const std::string instr = "instruction number " + std::to_string(i);
    std::vector<float> e(static_cast<size_t>(cfg.text_dim), 0.1f * static_cast<float>(i));
    tasks.push_back(
        fb::CreateTask(b, b.CreateString(name), b.CreateString(instr), b.CreateVector(e)));
  }
  std::vector<flatbuffers::Offset<fb::Skill>> skills;
  for (int i = 0; i < o.skills; ++i) {
    std::vector<float> e(static_cast<size_t>(cfg.text_dim), 0.0f);
    e[static_cast<size_t>(i % cfg.text_dim)] = 1.0f;
    skills.push_back(
        fb::CreateSkill(b, b.CreateString("skill " + std::to_string(i)), b.CreateVector(e)));
  }
  const auto task_vec = b.CreateVector(tasks);
  const auto skill_vec = b.CreateVector(skills);

  runtime::MemoryPlan plan;
  runtime::plan_memory(cfg, &plan);
  std::vector<flatbuffers::Offset<fb::PlanBuffer>> bufs;
  for (int i = 0; i < plan.count; ++i)
    bufs.push_back(fb::CreatePlanBuffer(b, b.CreateString(plan.buffers[i].name),
                                        plan.buffers[i].offset, plan.buffers[i].size));
  const auto plan_off = fb::CreateMemoryPlan(
      b, plan.planner_version, static_cast<uint64_t>(plan.arena_bytes + o.plan_arena_delta),
      plan.alignment, b.CreateVector(bufs));
  const auto prov = fb::CreateProvenance(
      b, b.CreateString("0"), b.CreateString("test"), b.CreateString("test builder"),
      b.CreateString("0"), b.CreateString("2000-01-01T00:00:00Z"), b.CreateString("experts"));
  const auto channels = b.CreateVector(cfg.cnn_channels, static_cast<size_t>(cfg.cnn_stages));
  const auto name = b.CreateString(cfg.name);
  fb::ConfigBuilder cb(b);
  cb.add_name(name);
  cb.add_d_model(cfg.d_model);
  cb.add_n_layers(cfg.n_layers);
  cb.add_n_heads(cfg.n_heads);
  cb.add_n_experts(cfg.n_experts);
  cb.add_top_k(cfg.top_k);
  cb.add_expert_hidden(cfg.expert_hidden);
  cb.add_router_hidden(cfg.router_hidden);
  cb.add_router_temperature(cfg.router_temperature);
  cb.add_renormalize_gates(cfg.renormalize_gates);
  cb.add_attention(static_cast<fb::Attention>(cfg.attention));
  cb.add_routing(static_cast<fb::Routing>(cfg.routing));
  cb.add_horizon(cfg.horizon);
  cb.add_action_dim(cfg.action_dim);
  cb.add_proprio_dim(cfg.proprio_dim);
  cb.add_n_exec(cfg.n_exec);
  cb.add_n_views(cfg.n_views);
  cb.add_n_frames(cfg.n_frames);
  cb.add_image_size(cfg.image_size);
  cb.add_tokens_per_view(cfg.tokens_per_view);
  cb.add_pool_cells(cfg.pool_cells);
  cb.add_prediction(static_cast<uint8_t>(cfg.prediction));
  cb.add_goal_film(cfg.goal_film);
  cb.add_cnn_channels(channels);
  cb.add_gn_groups(cfg.gn_groups);
  cb.add_text_dim(cfg.text_dim);
  cb.add_skill_hidden(cfg.skill_hidden);
  cb.add_train_steps(cfg.train_steps);
  cb.add_infer_steps(cfg.infer_steps);
  cb.add_schedule(static_cast<fb::Schedule>(cfg.schedule));
  cb.add_lambda_lb(cfg.lambda_lb);
  cb.add_lambda_inter(cfg.lambda_inter);
  cb.add_lambda_intra(cfg.lambda_intra);
  cb.add_contrastive_temperature(cfg.contrastive_temperature);
  cb.add_keep_ratio(cfg.keep_ratio);
  cb.add_intra_layers_mask(cfg.intra_layers_mask);
  const auto config = cb.Finish();

  fb::ModelBuilder mb(b);
  mb.add_format_version(o.format_version ? o.format_version : o.int4_experts ? 3u : 2u);
  mb.add_config(config);
  mb.add_plan(plan_off);
  mb.add_tensors(tensor_vec);
  mb.add_tasks(task_vec);
  mb.add_skills(skill_vec);
  mb.add_provenance(prov);
  mb.add_file_crc(0);
  fb::FinishModelBuffer(b, mb.Finish());
  std::vector<uint8_t> file(b.GetBufferPointer(), b.GetBufferPointer() + b.GetSize());
  refresh_checksums(file);
  return file;
}

void refresh_checksums(std::vector<uint8_t>& file) {
  uint8_t* base = file.data();
  const fb::Model* m = fb::GetModel(base);
  for (const fb::Tensor* t : *m->tensors()) {
    put_u32(base + field_pos(base, t, fb::Tensor::VT_DATA_CRC),
            models::crc32c(0, t->data()->data(), t->data()->size()));
    const uint32_t sc =
        t->scales() ? models::crc32c(0, t->scales()->data(), 4 * t->scales()->size()) : 0u;
    put_u32(base + field_pos(base, t, fb::Tensor::VT_SCALES_CRC), sc);
  }
  const uint64_t at = field_pos(base, m, fb::Model::VT_FILE_CRC);
  put_u32(base + at, 0);
  put_u32(base + at, runtime::file_crc32c(base, file.size(), at));
}

}  // namespace smodp::testing
