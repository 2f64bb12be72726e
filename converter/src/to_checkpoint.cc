#include "smodp/converter/to_checkpoint.h"

#include <nlohmann/json.hpp>

#include "smodp/models/int4_layout.h"
#include "smodp/models/int8_layout.h"

namespace smodp::converter {
namespace {

// int4: each weight times its (channel, group) scale, as the runtime's kernel applies it.
std::vector<float> dequantize_i4(const runtime::TensorRef& t) {
  const int64_t out = t.shape[0], in = t.shape[1], groups = models::i4_groups(in);
  std::vector<float> w(static_cast<size_t>(out * in));
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i)
      w[o * in + i] = t.scales[models::i4_scale_index(o, i / models::kI4Group, groups)] *
                      static_cast<float>(models::i4_value(t.data, o, i, t.row_stride));
  return w;
}

std::vector<float> dequantize(const runtime::TensorRef& t) {
  const int64_t out = t.shape[0];
  int64_t in = 1;
  for (int i = 1; i < t.rank; ++i) in *= t.shape[i];
  std::vector<float> w(static_cast<size_t>(out * in));
  const int8_t* q = t.i8();
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i)
      w[o * in + i] = t.scales[o] * static_cast<float>(q[models::i8_offset(o, i, t.row_stride)]);
  return w;
}

std::vector<float> embedding(const float* v, int n) {
  return std::vector<float>(v, v + n);
}

}  // namespace

models::Checkpoint checkpoint_from_model(const runtime::ModelView& view) {
  models::Checkpoint ck;
  ck.config = view.config();
  for (int i = 0; i < view.tensor_count(); ++i) {
    const runtime::TensorRef t = view.tensor(i);
    if (t.type == runtime::TensorType::kI8) {
      ck.tensors[t.name] = dequantize(t);
    } else if (t.type == runtime::TensorType::kI4) {
      ck.tensors[t.name] = dequantize_i4(t);
    } else {
      const size_t n = t.data_bytes / sizeof(float);
      ck.tensors[t.name] = std::vector<float>(t.f32(), t.f32() + n);
    }
  }
  ck.metadata["smodp.tasks"] = tasks_to_json(task_table(view));
  ck.metadata["smodp.skills"] = skills_to_json(skill_table(view));
  return ck;
}

std::vector<TaskEntry> task_table(const runtime::ModelView& view) {
  std::vector<TaskEntry> tasks;
  for (int i = 0; i < view.task_count(); ++i) {
    const runtime::TaskRef t = view.task(i);
    tasks.push_back({t.name, t.instruction, embedding(t.embedding, view.config().text_dim)});
  }
  return tasks;
}

std::vector<SkillEntry> skill_table(const runtime::ModelView& view) {
  std::vector<SkillEntry> skills;
  for (int i = 0; i < view.skill_count(); ++i) {
    const runtime::SkillRef s = view.skill(i);
    skills.push_back({s.label, embedding(s.embedding, view.config().text_dim)});
  }
  return skills;
}

std::string tasks_to_json(const std::vector<TaskEntry>& tasks) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& t : tasks)
    j.push_back({{"name", t.name}, {"instruction", t.instruction}, {"embedding", t.embedding}});
  return j.dump(1);
}

std::string skills_to_json(const std::vector<SkillEntry>& skills) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& s : skills) j.push_back({{"label", s.label}, {"embedding", s.embedding}});
  return j.dump(1);
}

}  // namespace smodp::converter
