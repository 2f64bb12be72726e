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
  const char* kernel;   /* "auto" (NULL too), "scalar", "avx2", "avxvnni", "vnni", "neon" */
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

/* ---- Executing chunks on the robot: safety limits and the action scheduler ----
 * Neither needs a policy handle: a controller links them to execute the chunks a node
 * publishes. Both allocate only in *_create. Creation errors: smodp_last_error(NULL). */

typedef struct smodp_limits smodp_limits; /* opaque */

typedef enum smodp_limit_result {
  SMODP_LIMIT_PASSED = 0,  /* unchanged */
  SMODP_LIMIT_CLIPPED = 1, /* bounded or rate-limited in at least one dimension */
  SMODP_LIMIT_HOLD = 2     /* the input had a NaN or Inf: the output is the hold action */
} smodp_limit_result;

/* Arrays hold action_dim values, or are NULL. The hold action (no usable input): hold_value
 * (NULL: zeros), except the n_hold_keep_last dimensions listed in hold_keep_last, which keep
 * their last output (a gripper command; every dimension for absolute position actions). */
typedef struct smodp_limits_options {
  size_t struct_size; /* sizeof(smodp_limits_options); set by smodp_limits_options_init */
  int action_dim;
  const float* min;      /* NULL: no lower bound */
  const float* max;      /* NULL: no upper bound */
  const float* max_step; /* largest change per step; NULL or a value <= 0: no rate limit */
  const float* hold_value;
  const int* hold_keep_last;
  int n_hold_keep_last;
} smodp_limits_options;

typedef struct smodp_limits_stats {
  size_t struct_size; /* sizeof(smodp_limits_stats); set by smodp_limits_stats_init */
  uint64_t actions, clipped, clipped_bounds, clipped_rate, nonfinite, holds;
} smodp_limits_stats;

SMODP_API void smodp_limits_options_init(smodp_limits_options* options);
SMODP_API void smodp_limits_stats_init(smodp_limits_stats* stats);
SMODP_API smodp_status smodp_limits_create(const smodp_limits_options* options, smodp_limits** out);
/* Limits action_dim floats from `in` into `out` (may be the same array); *result (may be
 * NULL) is a smodp_limit_result. */
SMODP_API smodp_status smodp_limits_apply(smodp_limits* limits, const float* in, float* out,
                                          int* result);
/* The next apply is rate-limited against `current` (the robot's command), or not at all when
 * `current` is NULL (a new episode). */
SMODP_API smodp_status smodp_limits_reset(smodp_limits* limits, const float* current);
SMODP_API smodp_status smodp_limits_get_stats(const smodp_limits* limits, smodp_limits_stats* out);
SMODP_API void smodp_limits_destroy(smodp_limits* limits); /* NULL is fine */

typedef struct smodp_scheduler smodp_scheduler; /* opaque */

typedef enum smodp_merge {
  SMODP_MERGE_REPLACE = 0,
  SMODP_MERGE_TEMPORAL_ENSEMBLE = 1, /* weights exp(-ensemble_k * i), i = 0 the oldest */
  SMODP_MERGE_BLEND = 2              /* linear cross-fade over blend_steps ticks */
} smodp_merge;

typedef enum smodp_chunk_result {
  SMODP_CHUNK_MERGED = 0,
  SMODP_CHUNK_ALL_STALE = 1, /* every action meant for a tick already executed: dropped */
  SMODP_CHUNK_REJECTED = 2   /* NaN/Inf or a horizon above max_horizon: dropped */
} smodp_chunk_result;

/* Times are nanoseconds of the clock that stamps observations. Action i of a chunk is meant
 * for the control tick nearest observation_stamp + i * dt. */
typedef struct smodp_scheduler_options {
  size_t struct_size; /* sizeof(smodp_scheduler_options); set by smodp_scheduler_options_init */
  int action_dim, max_horizon;
  double dt;                /* control period, s (default 0.05) */
  int threshold_actions;    /* request the next chunk when at most this many actions remain */
  double threshold_seconds; /* the same in seconds; the larger applies */
  int latency_aware;        /* nonzero (default): add the measured latency to the threshold */
  double request_timeout;   /* s before an unanswered request may be repeated; 0: 4*H*dt */
  int merge;                /* smodp_merge (default REPLACE) */
  double ensemble_k;        /* default 0.01 */
  int blend_steps;          /* default 3 */
  const float* hold_value;  /* as in smodp_limits_options */
  const int* hold_keep_last;
  int n_hold_keep_last;
} smodp_scheduler_options;

typedef struct smodp_scheduler_stats {
  size_t struct_size; /* sizeof(smodp_scheduler_stats); set by smodp_scheduler_stats_init */
  uint64_t ticks, holds, requests, request_timeouts, chunks, stale_chunks, rejected_chunks,
      stale_actions;
  double latency_ms_last, latency_ms_smoothed;
} smodp_scheduler_stats;

SMODP_API void smodp_scheduler_options_init(smodp_scheduler_options* options);
SMODP_API void smodp_scheduler_stats_init(smodp_scheduler_stats* stats);
SMODP_API smodp_status smodp_scheduler_create(const smodp_scheduler_options* options,
                                              smodp_scheduler** out);
SMODP_API smodp_status smodp_scheduler_reset(smodp_scheduler* s, int64_t now_ns);
/* *out_request = 1 when the caller should capture an observation and start an inference now
 * (then call smodp_scheduler_on_request with its stamp). */
SMODP_API smodp_status smodp_scheduler_should_request(smodp_scheduler* s, int64_t now_ns,
                                                      int* out_request);
SMODP_API smodp_status smodp_scheduler_on_request(smodp_scheduler* s, int64_t observation_stamp_ns);
/* horizon rows of action_dim floats; *result (may be NULL) is a smodp_chunk_result. */
SMODP_API smodp_status smodp_scheduler_add_chunk(smodp_scheduler* s, const float* actions,
                                                 int horizon, int64_t observation_stamp_ns,
                                                 int64_t now_ns, int* result);
/* Writes the action of the tick nearest now_ns to out (action_dim floats); *held (may be
 * NULL) is 1 when nothing was planned and out is the hold action. */
SMODP_API smodp_status smodp_scheduler_tick(smodp_scheduler* s, int64_t now_ns, float* out,
                                            int* held);
SMODP_API smodp_status smodp_scheduler_get_stats(const smodp_scheduler* s,
                                                 smodp_scheduler_stats* out);
SMODP_API void smodp_scheduler_destroy(smodp_scheduler* s); /* NULL is fine */

#ifdef __cplusplus
}
#endif

#endif /* SMODP_SMODP_H_ */
