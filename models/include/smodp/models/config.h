// The model contract: every hyperparameter of an SMoDP policy.
//
// ModelConfig is a plain value type (no heap, no exceptions) so the runtime can carry it in
// its arena and build with -fno-exceptions. JSON load/save lives in config_json.h.
#pragma once

#include <cstddef>
#include <cstdint>

namespace smodp::models {

inline constexpr int kMaxCnnStages = 6;
inline constexpr int kMaxLayers = 32;
inline constexpr int kMaxExperts = 64;
inline constexpr int kNameLen = 32;

// Which tokens a token may attend to (docs/model.md §7).
enum class AttentionMode : uint8_t { kBlock = 0, kCausal = 1, kFull = 2 };

// What the router sees for the action chunk.
//   kSkill: h_skill = Wz z_hat (SMoDP); kNoise: the step embedding tau(s) (MoDE-style);
//   kDense: no MoE at all, one FFN of width top_k * expert_hidden per layer.
enum class RoutingMode : uint8_t { kSkill = 0, kNoise = 1, kDense = 2 };

enum class NoiseSchedule : uint8_t { kSquaredCosCapV2 = 0, kLinear = 1 };
// Which routing decisions L_lb balances (docs/model.md §10): every token's together, or the
// context tokens and the action chunks' rows each on their own.
enum class LoadBalance : uint8_t { kTokens = 0, kContextAndChunks = 1 };
// What the denoiser's head predicts (docs/model.md §8-§9): the noise eps, or
// v = sqrt(abar) eps - sqrt(1 - abar) x0, whose error weighs the clean chunk's error as much as
// the noise's at every step.
enum class Prediction : uint8_t { kEpsilon = 0, kV = 1 };

struct ModelConfig {
  char name[kNameLen] = "unnamed";

  // Transformer denoiser.
  int d_model = 64;                 // D
  int n_layers = 2;                 // L
  int n_heads = 4;                  // heads of every attention (D % n_heads == 0)
  int n_experts = 4;                // E
  int top_k = 2;                    // k
  int expert_hidden = 128;          // F
  int router_hidden = 32;           // hidden width of the router MLP
  float router_temperature = 1.0f;  // tau_r
  bool renormalize_gates = false;   // divide kept gates by their sum
  AttentionMode attention = AttentionMode::kBlock;
  RoutingMode routing = RoutingMode::kSkill;

  // Action chunk and proprioception.
  int horizon = 10;     // H
  int action_dim = 7;   // A
  int proprio_dim = 9;  // P
  int n_exec = 8;       // actions executed before replanning

  // Observation.
  int n_views = 2;          // V cameras
  int n_frames = 1;         // frames of history per camera
  int image_size = 64;      // square images, pixels
  int tokens_per_view = 4;  // per camera and frame
  // Cells g*g of the average pool per camera and frame (a perfect square); 0 means
  // tokens_per_view. Each token concatenates pool_cells / tokens_per_view consecutive cells.
  int pool_cells = 0;
  // The vision tokens are scaled feature by feature by 1 + ctx.film(goal) (docs/model.md §3),
  // so what a token says can depend on the instruction before any attention reads it.
  bool goal_film = false;
  int cnn_stages = 2;
  int cnn_channels[kMaxCnnStages] = {8, 16, 0, 0, 0, 0};
  int gn_groups = 4;

  // Language / skills.
  int text_dim = 32;      // U
  int skill_hidden = 64;  // hidden width of the skill predictor's FFN

  // Diffusion.
  int train_steps = 100;  // S_train
  int infer_steps = 10;   // S (DDIM)
  NoiseSchedule schedule = NoiseSchedule::kSquaredCosCapV2;
  Prediction prediction = Prediction::kEpsilon;

  // Training loss (docs/model.md §10): L_diff + lb*L_lb + inter*InterCL + intra*IntraCL.
  float lambda_lb = 0.01f;
  float lambda_inter = 0.1f;
  float lambda_intra = 0.1f;
  float contrastive_temperature = 0.1f;  // tau_c
  float keep_ratio = 0.1f;               // rho
  // Bit l set: IntraCL is applied at layer l. 0 means every layer.
  uint32_t intra_layers_mask = 0;
  LoadBalance load_balance = LoadBalance::kTokens;

  // Derived sizes (not stored in JSON).
  int head_dim() const { return d_model / n_heads; }
  int vision_cells() const { return pool_cells != 0 ? pool_cells : tokens_per_view; }
  int pool_grid() const;  // g with g*g == vision_cells(), 0 if not a square
  int cells_per_token() const { return vision_cells() / tokens_per_view; }
  int vision_token_width() const { return cells_per_token() * cnn_out_channels(); }
  int vision_tokens() const { return n_views * n_frames * tokens_per_view; }
  int context_tokens() const { return vision_tokens() + 2; }  // + proprio + goal
  int total_tokens() const { return context_tokens() + horizon; }
  int feature_size() const;  // spatial size of the last CNN stage
  int cnn_out_channels() const { return cnn_channels[cnn_stages - 1]; }
  bool has_moe() const { return routing != RoutingMode::kDense; }
  int dense_hidden() const { return top_k * expert_hidden; }
  bool intra_layer(int l) const {
    return intra_layers_mask == 0 || ((intra_layers_mask >> l) & 1u) != 0;
  }
};

// Checks every field and every relation between fields. On failure writes a message naming
// the offending key into `err` (if not null) and returns false.
bool validate(const ModelConfig& cfg, char* err, size_t err_len);

const char* to_string(AttentionMode m);
const char* to_string(RoutingMode m);
const char* to_string(NoiseSchedule s);
const char* to_string(LoadBalance b);
const char* to_string(Prediction p);
bool parse_attention(const char* s, AttentionMode* out);
bool parse_routing(const char* s, RoutingMode* out);
bool parse_schedule(const char* s, NoiseSchedule* out);
bool parse_load_balance(const char* s, LoadBalance* out);
bool parse_prediction(const char* s, Prediction* out);

}  // namespace smodp::models
