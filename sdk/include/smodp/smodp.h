/* The SMoDP C API (libsmodp.so): load a .smodp model file and sample action chunks from C, or
 * from any language with a C FFI. One handle per policy; a handle is not thread-safe, use one
 * per thread. Every call returns a status code; smodp_last_error() gives the message of the
 * last failure.
 *
 * ABI rules: only smodp_* symbols are exported, and the library's SONAME changes only with
 * SMODP_VERSION_MAJOR. Every struct passed in or out starts with `struct_size`, which the
 * caller sets (the *_init functions do it): the library reads and writes only the first
 * struct_size bytes, so a caller built against an older header keeps working when later
 * versions append fields (they take their defaults). Fields are never removed or reordered
 * within a major version.
 */
#ifndef SMODP_SMODP_H_
#define SMODP_SMODP_H_

#include <stddef.h>
#include <stdint.h>

#include "smodp/version.h"

#if defined(__GNUC__)
#define SMODP_API __attribute__((visibility("default")))
#else
#define SMODP_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef enum smodp_status {
  SMODP_OK = 0,
  SMODP_ERR_INVALID_ARGUMENT = 1, /* a null pointer, a bad size, an unknown option value */
  SMODP_ERR_CORRUPT_MODEL = 2,    /* the file is not a valid .smodp */
  SMODP_ERR_CHECKSUM = 3,         /* a data segment fails its CRC */
  SMODP_ERR_UNSUPPORTED_MODEL = 4,
  SMODP_ERR_ARENA_TOO_SMALL = 5, /* a caller-provided arena smaller than the model's plan */
  SMODP_ERR_BAD_OBSERVATION = 6, /* wrong image count or size, NaN/Inf proprio */
  SMODP_ERR_UNKNOWN_TASK = 7,    /* task name not in the model's task table */
  SMODP_ERR_INTERNAL = 8,
  SMODP_ERR_IO = 9,                /* the file cannot be opened, mapped or allocated for */
  SMODP_ERR_BUFFER_TOO_SMALL = 10, /* out_actions holds fewer than horizon * action_dim */
} smodp_status;

typedef struct smodp_policy smodp_policy; /* opaque */

typedef struct smodp_options {
  size_t struct_size;   /* sizeof(smodp_options); set by smodp_options_init */
  const char* kernel;   /* "auto" (NULL too), "scalar", "avx2", "vnni" or "neon" */
  int fp32;             /* nonzero: require a float32 model (the verification path) */
  int verify_checksums; /* nonzero (default): check every segment's CRC at load */
  int threads;          /* threads act() computes on, the calling thread included (default 1) */
  /* A caller-provided arena: 64-byte aligned, at least smodp_arena_bytes() of the model,
   * outliving the handle. NULL (default): smodp_open allocates it. */
  void* arena;
  size_t arena_bytes;
} smodp_options;

typedef struct smodp_model_info {
  size_t struct_size; /* sizeof(smodp_model_info); set by smodp_model_info_init */
  int horizon, action_dim, n_exec;
  int n_views, n_frames, image_size; /* images per act: n_views * n_frames */
  int proprio_dim, text_dim;
  int n_layers, n_experts, top_k;
  int task_count;
  size_t arena_bytes;
} smodp_model_info;

/* One observation and its goal. images[v * n_frames + f]: RGB uint8 HWC of width x height,
 * top row first; a size other than the model's is centre-cropped and area-resized (builds with
 * OpenCV; otherwise it must match). The goal is `task` (a name or instruction of the model's
 * table) or, if `task` is NULL, `embedding` of embedding_dim (= text_dim) values. */
typedef struct smodp_observation {
  size_t struct_size; /* sizeof(smodp_observation); set by smodp_observation_init */
  const uint8_t* const* images;
  int n_images;
  int width, height;
  const float* proprio;
  int proprio_dim;
  const char* task;
  const float* embedding;
  int embedding_dim;
} smodp_observation;

#define SMODP_MAX_EXPERT_SLOTS 512
#define SMODP_LABEL_LEN 128

typedef struct smodp_act_info {
  size_t struct_size; /* sizeof(smodp_act_info); set by smodp_act_info_init */
  int horizon, action_dim;
  int skill_index; /* nearest entry of the model's skill table, -1 if it has none */
  float skill_cosine;
  char skill_label[SMODP_LABEL_LEN]; /* truncated, always NUL-terminated */
  int n_layers, top_k;
  int32_t experts[SMODP_MAX_EXPERT_SLOTS]; /* n_layers x top_k, ascending per layer */
  float gates[SMODP_MAX_EXPERT_SLOTS];
} smodp_act_info;

/* The library's version, "MAJOR.MINOR.PATCH"; compare with SMODP_VERSION_STRING to detect a
 * header/library mismatch. */
SMODP_API const char* smodp_version(void);

/* Defaults and struct_size: kernel "auto", fp32 0, verify_checksums 1, threads 1, no arena. */
SMODP_API void smodp_options_init(smodp_options* options);
SMODP_API void smodp_model_info_init(smodp_model_info* info);
SMODP_API void smodp_observation_init(smodp_observation* observation);
SMODP_API void smodp_act_info_init(smodp_act_info* info);

/* The arena bytes a model's plan asks for, read from the file without loading it, to size a
 * caller-provided arena before smodp_open. */
SMODP_API smodp_status smodp_arena_bytes(const char* path, size_t* out_bytes);

/* Maps and verifies `path`, sets up the arena (the caller's or a new one) and creates the
 * policy. `options` may be NULL (defaults). On failure *out is NULL. */
SMODP_API smodp_status smodp_open(const char* path, const smodp_options* options,
                                  smodp_policy** out);

SMODP_API smodp_status smodp_info(const smodp_policy* policy, smodp_model_info* out);

/* Samples one chunk. The same observation and seed give the same chunk bit for bit. Writes
 * horizon * action_dim floats, row-major, to out_actions (capacity out_len floats); out_info
 * may be NULL. A rejected observation leaves the policy as it was. */
SMODP_API smodp_status smodp_act(smodp_policy* policy, const smodp_observation* observation,
                                 uint64_t seed, float* out_actions, size_t out_len,
                                 smodp_act_info* out_info);

/* Forgets the last result (e.g. between episodes); the handle stays usable. */
SMODP_API smodp_status smodp_reset(smodp_policy* policy);

/* The message of the last failed call on `policy`, or of the last failed smodp_open /
 * smodp_arena_bytes on this thread if `policy` is NULL. "" when there was none. Valid until
 * the next call. */
SMODP_API const char* smodp_last_error(const smodp_policy* policy);

SMODP_API const char* smodp_status_string(smodp_status status);

SMODP_API void smodp_close(smodp_policy* policy); /* NULL is fine */

#ifdef __cplusplus
}
#endif

#endif /* SMODP_SMODP_H_ */
