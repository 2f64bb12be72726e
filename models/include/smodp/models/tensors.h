// The one list of tensors of an SMoDP model (names follow a PyTorch state dict; linear
// weights are [out, in], convolutions [out, in, kh, kw]).
//
// for_each_tensor() does not allocate, so the runtime's loader can walk it; tensor_list() is
// the convenience for tools.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "smodp/models/config.h"

namespace smodp::models {

inline constexpr int kMaxRank = 4;
inline constexpr int kTensorNameLen = 64;

// What a tensor is, so tools can treat families alike (quantise, report, freeze).
enum class TensorRole : uint8_t {
  kLinearWeight = 0,  // [out, in]; int8-quantisable
  kBias = 1,
  kNormWeight = 2,  // LayerNorm / GroupNorm gamma
  kNormBias = 3,    // LayerNorm / GroupNorm beta
  kConvWeight = 4,
  kEmbedding = 5,  // learned positions, view embeddings, the skill query
  kStatistic = 6,  // normalisation statistics (not trained)
};

// The part of the model a tensor belongs to, for per-module reports.
enum class Module : uint8_t {
  kVision = 0,
  kContext = 1,
  kSkill = 2,
  kCondition = 3,
  kAction = 4,
  kTime = 5,
  kAttention = 6,
  kRouter = 7,
  kExpert = 8,
  kDenseFfn = 9,
  kNorm = 10,  // the layer norms of the transformer layers
  kHead = 11,
  kStats = 12,
};
inline constexpr int kModuleCount = 13;
const char* to_string(Module m);
const char* to_string(TensorRole r);

struct TensorSpec {
  char name[kTensorNameLen];
  int rank;
  int64_t shape[kMaxRank];
  TensorRole role;
  Module module;
  int layer;   // transformer layer, -1 elsewhere
  int expert;  // expert index, -1 elsewhere

  int64_t numel() const {
    int64_t n = 1;
    for (int i = 0; i < rank; ++i) n *= shape[i];
    return n;
  }
  bool is_expert() const { return module == Module::kExpert; }
  bool is_linear() const { return role == TensorRole::kLinearWeight; }
};

using TensorVisitor = void (*)(const TensorSpec& spec, void* user);

// Visits every tensor of `cfg` in the canonical order. The config must be valid.
void for_each_tensor(const ModelConfig& cfg, TensorVisitor visit, void* user);

template <typename Fn>
void for_each_tensor(const ModelConfig& cfg, Fn&& fn) {
  for_each_tensor(
      cfg, [](const TensorSpec& s, void* u) { (*static_cast<Fn*>(u))(s); }, &fn);
}

std::vector<TensorSpec> tensor_list(const ModelConfig& cfg);
int tensor_count(const ModelConfig& cfg);
int64_t parameter_count(const ModelConfig& cfg);  // excludes statistics
std::string shape_string(const TensorSpec& s);    // "[64, 32]"

}  // namespace smodp::models
