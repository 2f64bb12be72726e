/* The SMoDP C API: load a .smodp model file and sample action chunks from C (or any language
 * with a C FFI). One handle per policy; a handle is not thread-safe, use one per thread.
 * Every call returns a status code; smodp_last_error() gives the message of the last failure.
 */
#ifndef SMODP_SMODP_H_
#define SMODP_SMODP_H_

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum smodp_status {
  SMODP_OK = 0,
  SMODP_ERR_INVALID_ARGUMENT = 1, /* a null pointer, a bad size, an unknown option value */
  SMODP_ERR_CORRUPT_MODEL = 2,    /* the file is not a valid .smodp */
  SMODP_ERR_CHECKSUM = 3,         /* a data segment fails its CRC */
  SMODP_ERR_UNSUPPORTED_MODEL = 4,
  SMODP_ERR_ARENA_TOO_SMALL = 5,
  SMODP_ERR_BAD_OBSERVATION = 6, /* wrong image count or size, NaN/Inf proprio */
  SMODP_ERR_UNKNOWN_TASK = 7,    /* task name not in the model's task table */
  SMODP_ERR_INTERNAL = 8,
  SMODP_ERR_IO = 9,                /* the file cannot be opened, mapped or allocated for */
  SMODP_ERR_BUFFER_TOO_SMALL = 10, /* out_actions holds fewer than horizon * action_dim */
} smodp_status;

typedef struct smodp_policy smodp_policy; /* opaque */

typedef struct smodp_options {
  const char* kernel;   /* "auto" (NULL too), "scalar", "avx2", "vnni" or "neon" */
  int fp32;             /* nonzero: require a float32 model (the verification path) */
  int verify_checksums; /* nonzero (default): check every segment's CRC at load */
} smodp_options;

typedef struct smodp_model_info {
  int horizon, action_dim, n_exec;
  int n_views, n_frames, image_size; /* images per act: n_views * n_frames */
  int proprio_dim, text_dim;
  int n_layers, n_experts, top_k;
  int task_count;
  size_t arena_bytes;
} smodp_model_info;

#define SMODP_MAX_EXPERT_SLOTS 512
#define SMODP_LABEL_LEN 128

typedef struct smodp_act_info {
  int horizon, action_dim;
  int skill_index; /* nearest entry of the model's skill table, -1 if it has none */
  float skill_cosine;
  char skill_label[SMODP_LABEL_LEN]; /* truncated, always NUL-terminated */
  int n_layers, top_k;
  int32_t experts[SMODP_MAX_EXPERT_SLOTS]; /* n_layers x top_k, ascending per layer */
  float gates[SMODP_MAX_EXPERT_SLOTS];
} smodp_act_info;

/* Fills the defaults: kernel "auto", fp32 0, verify_checksums 1. */
void smodp_options_init(smodp_options* options);

/* Maps and verifies `path`, allocates the arena its plan asks for. `options` may be NULL. */
smodp_status smodp_open(const char* path, const smodp_options* options, smodp_policy** out);

smodp_status smodp_info(const smodp_policy* policy, smodp_model_info* out);

/* Samples one chunk. images[v * n_frames + f]: RGB uint8 HWC of width x height, top row
 * first; a size other than the model's is centre-cropped and area-resized (builds with
 * OpenCV; otherwise it must match). The goal is `task` (a name or instruction of the model's
 * table) or, if `task` is NULL, `embedding` of embedding_dim (= text_dim) values. The same
 * inputs and seed give the same chunk. Writes horizon * action_dim floats to out_actions
 * (capacity out_len floats); out_info may be NULL. */
smodp_status smodp_act(smodp_policy* policy, const uint8_t* const* images, int n_images, int width,
                       int height, const float* proprio, int proprio_dim, const char* task,
                       const float* embedding, int embedding_dim, uint64_t seed, float* out_actions,
                       size_t out_len, smodp_act_info* out_info);

/* The message of the last failed call on `policy`, or of the last failed smodp_open on this
 * thread if `policy` is NULL. "" when there was none. Valid until the next call. */
const char* smodp_last_error(const smodp_policy* policy);

const char* smodp_status_string(smodp_status status);

void smodp_close(smodp_policy* policy); /* NULL is fine */

#ifdef __cplusplus
}
#endif

#endif /* SMODP_SMODP_H_ */
