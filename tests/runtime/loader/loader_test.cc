// The loader accepts exactly the valid files and rejects every damaged one with an error code
// and a message, never a crash (this suite also runs under AddressSanitizer).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/int4_layout.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model.h"
#include "test_model.h"

namespace smodp {
namespace {

using runtime::ErrorCode;
using runtime::LoadOptions;
using runtime::ModelView;
using runtime::Status;
using testing::build_test_model;
using testing::refresh_checksums;
using testing::tiny_config;

Status load(const std::vector<uint8_t>& f, ModelView* v = nullptr, bool verify = true) {
  ModelView local;
  LoadOptions o;
  o.verify_checksums = verify;
  return runtime::load_model(f.data(), f.size(), v ? v : &local, o);
}

bool contains(const char* hay, const char* needle) {
  return std::strstr(hay, needle) != nullptr;
}

// The file offset of the first data byte of tensor `name`.
size_t data_offset(const std::vector<uint8_t>& f, const char* name) {
  const fb::Model* m = fb::GetModel(f.data());
  for (const fb::Tensor* t : *m->tensors())
    if (t->name()->str() == name) return static_cast<size_t>(t->data()->data() - f.data());
  ADD_FAILURE() << "no tensor " << name;
  return 0;
}

TEST(Loader, LoadsAValidFileAndExposesEveryTensorInListOrder) {
  const auto cfg = tiny_config();
  const auto file = build_test_model(cfg);
  ModelView v;
  const Status s = load(file, &v);
  ASSERT_TRUE(s.ok()) << s.message;
  EXPECT_TRUE(v.checksums_verified());
  EXPECT_STREQ(v.config().name, "tiny");
  EXPECT_EQ(v.file_bytes(), file.size());
  const auto specs = models::tensor_list(cfg);
  ASSERT_EQ(v.tensor_count(), static_cast<int>(specs.size()));
  for (int i = 0; i < v.tensor_count(); ++i) {
    const auto t = v.tensor(i);
    EXPECT_STREQ(t.name, specs[i].name);
    EXPECT_EQ(t.rank, specs[i].rank);
    EXPECT_EQ((t.data - file.data()) % 64, 0) << t.name;
    EXPECT_EQ(v.find_tensor(t.name), i);
    if (specs[i].is_expert() && specs[i].is_linear()) {
      EXPECT_EQ(t.type, runtime::TensorType::kI8) << t.name;
      EXPECT_EQ(t.row_stride % 64, 0u);
      EXPECT_GE(t.row_stride, specs[i].shape[1]);
      ASSERT_NE(t.scales, nullptr);
    } else {
      EXPECT_EQ(t.type, runtime::TensorType::kF32) << t.name;
      EXPECT_EQ(t.data_bytes, static_cast<size_t>(4 * specs[i].numel()));
    }
  }
  EXPECT_EQ(v.find_tensor("no.such.tensor"), -1);
  EXPECT_STREQ(v.tensor(-1).name, "");
  EXPECT_STREQ(v.tensor(v.tensor_count()).name, "");
  runtime::MemoryPlan plan;
  ASSERT_TRUE(runtime::plan_memory(cfg, &plan).ok());
  EXPECT_EQ(v.arena_bytes(), plan.arena_bytes);
  EXPECT_EQ(v.plan().count, plan.count);
  ASSERT_EQ(v.task_count(), 2);
  EXPECT_EQ(v.find_task("task1"), 1);
  EXPECT_EQ(v.find_task("instruction number 0"), 0);
  EXPECT_EQ(v.find_task("unknown"), -1);
  ASSERT_EQ(v.skill_count(), 2);
  EXPECT_STREQ(v.skill(1).label, "skill 1");
  EXPECT_FLOAT_EQ(v.skill(1).embedding[1], 1.0f);
}

TEST(Loader, PeekArenaBytesReadsThePlanWithoutLoading) {
  const auto cfg = tiny_config();
  const auto file = build_test_model(cfg);
  runtime::MemoryPlan plan;
  ASSERT_TRUE(runtime::plan_memory(cfg, &plan).ok());
  uint64_t arena = 0;
  ASSERT_TRUE(runtime::peek_arena_bytes(file.data(), file.size(), &arena).ok());
  EXPECT_EQ(arena, plan.arena_bytes);
  // The plan sits near the start of the file: a prefix is enough to size the arena.
  EXPECT_TRUE(runtime::peek_arena_bytes(file.data(), 4096, &arena).ok());
  EXPECT_EQ(arena, plan.arena_bytes);
  EXPECT_FALSE(runtime::peek_arena_bytes(file.data(), 7, &arena).ok());
  EXPECT_EQ(runtime::peek_arena_bytes(nullptr, 10, &arena).code, ErrorCode::kInvalidArgument);
}

TEST(Loader, OtherConfigsAndDtypeMixesLoad) {
  auto cfg = tiny_config();
  testing::TestModelOptions o;
  o.int8_all_linear = true;
  o.tasks = 0;
  o.skills = 0;
  EXPECT_TRUE(load(build_test_model(cfg, o)).ok());
  o.int8_all_linear = false;
  o.int8_experts = false;
  EXPECT_TRUE(load(build_test_model(cfg, o)).ok());
  cfg.routing = models::RoutingMode::kDense;
  ModelView v;
  const auto dense = build_test_model(cfg);  // the view points into these bytes
  const Status s = load(dense, &v);
  ASSERT_TRUE(s.ok()) << s.message;
  EXPECT_GE(v.find_tensor("layers.0.ffn.fc1.weight"), 0);
  EXPECT_EQ(v.find_tensor("layers.0.experts.0.fc1.weight"), -1);
}

TEST(Loader, RejectsNullUnalignedAndTinyInputs) {
  const auto file = build_test_model(tiny_config());
  ModelView v;
  EXPECT_EQ(runtime::load_model(nullptr, 100, &v).code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(runtime::load_model(file.data(), file.size(), nullptr).code,
            ErrorCode::kInvalidArgument);
  std::vector<uint8_t> shifted(file.size() + 8);
  std::memcpy(shifted.data() + 1, file.data(), file.size());
  EXPECT_EQ(runtime::load_model(shifted.data() + 1, file.size(), &v).code,
            ErrorCode::kInvalidArgument);
  const uint64_t zero = 0;
  EXPECT_EQ(runtime::load_model(&zero, 0, &v).code, ErrorCode::kCorruptModel);
}

TEST(Loader, RejectsAWrongIdentifier) {
  auto file = build_test_model(tiny_config());
  std::memcpy(file.data() + 4, "XXXX", 4);
  const Status s = load(file);
  EXPECT_EQ(s.code, ErrorCode::kCorruptModel);
  EXPECT_TRUE(contains(s.message, "identifier 'XXXX'")) << s.message;
}

TEST(Loader, RejectsAnotherFormatVersion) {
  testing::TestModelOptions o;
  // Version 1 stored int8 weights row by row: such a file must not be read as blocks.
  for (uint32_t version : {1u, 4u}) {
    o.format_version = version;
    const Status s = load(build_test_model(tiny_config(), o));
    EXPECT_EQ(s.code, ErrorCode::kUnsupportedModel);
    EXPECT_TRUE(contains(s.message, ("format version " + std::to_string(version)).c_str()))
        << s.message;
    EXPECT_TRUE(contains(s.message, "re-convert")) << s.message;
  }
}

TEST(Loader, LoadsInt4ExpertsFromAVersion3File) {
  auto cfg = tiny_config();
  cfg.expert_hidden = 40;  // fc1 [40, 64]: padding channels; fc2 [64, 40]: padding inputs
  testing::TestModelOptions o;
  o.int4_experts = true;
  const auto file = build_test_model(cfg, o);
  ModelView v;
  const Status s = load(file, &v);
  ASSERT_TRUE(s.ok()) << s.message;
  EXPECT_EQ(v.flatbuffer()->format_version(), 3u);
  const auto specs = models::tensor_list(cfg);
  int int4 = 0;
  for (int i = 0; i < v.tensor_count(); ++i) {
    const auto t = v.tensor(i);
    if (!(specs[i].is_expert() && specs[i].is_linear())) {
      EXPECT_EQ(t.type, runtime::TensorType::kF32) << t.name;
      continue;
    }
    ++int4;
    EXPECT_EQ(t.type, runtime::TensorType::kI4) << t.name;
    EXPECT_EQ(t.row_stride, models::i4_row_stride(specs[i].shape[1])) << t.name;
    EXPECT_EQ(t.data_bytes, models::i4_data_bytes(specs[i].shape[0], t.row_stride));
    EXPECT_EQ(t.scale_count(), models::i4_scale_count(specs[i].shape[0], specs[i].shape[1]));
    EXPECT_EQ((t.data - file.data()) % 64, 0) << t.name;
  }
  EXPECT_EQ(int4, 2 * cfg.n_layers * cfg.n_experts);
  // The version-2 files of every other dtype mix still load (RejectsAnotherFormatVersion and
  // LoadsAValidFile... cover them); an int4 tensor in a version-2 file does not.
  o.format_version = 2;
  const Status old = load(build_test_model(cfg, o));
  EXPECT_EQ(old.code, ErrorCode::kCorruptModel);
  EXPECT_TRUE(contains(old.message, "needs format version 3")) << old.message;
}

TEST(Loader, Int4ValueChecksCatchWhatChecksumsCannot) {
  auto cfg = tiny_config();
  cfg.expert_hidden = 40;
  testing::TestModelOptions o;
  o.int4_experts = true;
  const auto good = build_test_model(cfg, o);
  ASSERT_TRUE(load(good).ok());
  auto expect_corrupt = [](std::vector<uint8_t> f, const char* a, const char* b) {
    refresh_checksums(f);
    const Status s = load(f);
    EXPECT_EQ(s.code, ErrorCode::kCorruptModel) << s.message;
    EXPECT_TRUE(contains(s.message, a) && contains(s.message, b)) << s.message;
  };
  const char* fc1 = "layers.0.experts.1.fc1.weight";  // [40, 64]: row_stride 32
  const char* fc2 = "layers.1.experts.0.fc2.weight";  // [64, 40]: row_stride 32
  {
    // Byte 4 * 3 + 1 of vector 0: input 1 (low nibble) of channel 3; 0x8 is -8.
    auto f = good;
    uint8_t& b = f[data_offset(f, fc1) + 4 * 3 + 1];
    b = static_cast<uint8_t>((b & 0xf0) | 0x08);
    expect_corrupt(f, fc1, "weight 1 of channel 3 is -8");
  }
  {
    // The high nibble of the same byte is input 5 of channel 3.
    auto f = good;
    uint8_t& b = f[data_offset(f, fc1) + 4 * 3 + 1];
    b = static_cast<uint8_t>((b & 0x0f) | 0x80);
    expect_corrupt(f, fc1, "weight 5 of channel 3 is -8");
  }
  {
    // Channels 40..47 of fc1's third block are padding: byte 4 * 9 of the block's first
    // vector is input 0 of channel 41. Blocks are 16 * 32 bytes.
    auto f = good;
    f[data_offset(f, fc1) + 2 * 16 * 32 + 4 * 9] = 0x10;
    expect_corrupt(f, fc1, "weight 4 of channel 41 is padding");
  }
  {
    // fc2's inputs 40..63 are padding: vector 5 (inputs 40..47), channel 2, high nibble of
    // byte k = 3 is input 47.
    auto f = good;
    f[data_offset(f, fc2) + 5 * 64 + 4 * 2 + 3] = 0x70;
    expect_corrupt(f, fc2, "weight 47 of channel 2 is padding");
  }
  auto scales_at = [](std::vector<uint8_t>& f, const char* name) -> float* {
    const fb::Model* m = fb::GetModel(f.data());
    for (const fb::Tensor* u : *m->tensors())
      if (u->name()->str() == name)
        return reinterpret_cast<float*>(
            f.data() + (reinterpret_cast<const uint8_t*>(u->scales()->data()) - f.data()));
    return nullptr;
  };
  {
    // fc1 has 2 groups: block 0's scales are 32 floats, group 1's channel 5 at 16 + 5.
    auto f = good;
    scales_at(f, fc1)[16 + 5] = -0.5f;
    expect_corrupt(f, fc1, "scale of channel 5, group 1 is not a finite positive");
  }
  {
    // Block 2 (channels 32..47) starts at float 64; channel 44 of group 0 is padding.
    auto f = good;
    scales_at(f, fc1)[64 + 12] = 1.0f;
    expect_corrupt(f, fc1, "scale of channel 44, group 0 is of a padding channel");
  }
}

TEST(Loader, RejectsAPlanThatDiffersFromTheRuntimes) {
  testing::TestModelOptions o;
  o.plan_arena_delta = 64;
  const Status s = load(build_test_model(tiny_config(), o));
  EXPECT_EQ(s.code, ErrorCode::kUnsupportedModel);
  EXPECT_TRUE(contains(s.message, "re-convert")) << s.message;
  EXPECT_TRUE(contains(s.message, "arena_bytes")) << s.message;
}

TEST(Loader, NamesTheTensorWhoseDataFailsItsChecksum) {
  auto file = build_test_model(tiny_config());
  file[data_offset(file, "layers.1.experts.2.fc2.weight") + 5] ^= 0x10;
  Status s = load(file);
  EXPECT_EQ(s.code, ErrorCode::kChecksumMismatch);
  EXPECT_TRUE(contains(s.message, "layers.1.experts.2.fc2.weight")) << s.message;
  // Without checksums the (still in range) damage goes unnoticed: checksums are the net.
  EXPECT_TRUE(load(file, nullptr, false).ok());
}

TEST(Loader, ValueChecksCatchWhatChecksumsCannot) {
  testing::TestModelOptions o;
  o.int8_all_linear = true;
  const auto good = build_test_model(tiny_config(), o);
  ASSERT_TRUE(load(good).ok());
  // A file whose checksums were computed over bad values must still be rejected.
  auto expect_corrupt = [](std::vector<uint8_t> f, const char* a, const char* b) {
    refresh_checksums(f);
    const Status s = load(f);
    EXPECT_EQ(s.code, ErrorCode::kCorruptModel) << s.message;
    EXPECT_TRUE(contains(s.message, a) && contains(s.message, b)) << s.message;
  };
  {
    auto f = good;
    f[data_offset(f, "layers.0.experts.1.fc1.weight") + 3] = 0x80;
    expect_corrupt(f, "layers.0.experts.1.fc1.weight", "-128");
  }
  {
    // ctx.proprio is [64, 9]: inputs 9..63 of each channel are padding. Byte 3 * 64 + 4 * 5
    // is input 12 of channel 5 (group 3 of block 0).
    auto f = good;
    f[data_offset(f, "ctx.proprio.weight") + 3 * 64 + 4 * 5] = 1;
    expect_corrupt(f, "ctx.proprio.weight", "padding");
  }
  {
    // head.out is [7, 64]: channels 7..15 of its one block are padding. Byte 4 * 7 is input 0
    // of channel 7.
    auto f = good;
    f[data_offset(f, "head.out.weight") + 4 * 7] = 1;
    expect_corrupt(f, "head.out.weight", "channel 7 is padding");
  }
  {
    // Input 1 of channel 6, a weight: -128 is out of range there as well.
    auto f = good;
    f[data_offset(f, "head.out.weight") + 4 * 6 + 1] = 0x80;
    expect_corrupt(f, "head.out.weight", "weight 1 of channel 6 is -128");
  }
  {
    auto f = good;
    const float nan = std::nanf("");
    std::memcpy(f.data() + data_offset(f, "ctx.pos") + 8, &nan, 4);
    expect_corrupt(f, "ctx.pos", "not finite");
  }
  {
    auto f = good;
    const fb::Model* m = fb::GetModel(f.data());
    for (const fb::Tensor* u : *m->tensors()) {
      if (u->name()->str() != "head.out.weight") continue;
      const size_t at = reinterpret_cast<const uint8_t*>(u->scales()->data()) - f.data();
      const float zero = 0.0f;
      std::memcpy(f.data() + at + 4, &zero, 4);
    }
    expect_corrupt(f, "head.out.weight", "scale of row 1");
  }
}

}  // namespace
}  // namespace smodp
