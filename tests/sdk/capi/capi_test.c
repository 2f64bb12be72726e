/* The C API from C: open a model, describe it, sample chunks (also from frames of another
 * size), and get clear status codes for bad input. Usage: capi_test model.smodp task */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "smodp/smodp.h"

static int failures = 0;
#define CHECK(cond)                                                            \
  do {                                                                         \
    if (!(cond)) {                                                             \
      fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
      ++failures;                                                              \
    }                                                                          \
  } while (0)

/* The observation struct filled from the values a test varies. */
static smodp_status act(smodp_policy* p, const uint8_t* const* images, int n, int w, int h,
                        const float* proprio, int proprio_dim, const char* task,
                        const float* embedding, int embedding_dim, uint64_t seed, float* out,
                        size_t len, smodp_act_info* info) {
  smodp_observation obs;
  smodp_observation_init(&obs);
  obs.images = images;
  obs.n_images = n;
  obs.width = w;
  obs.height = h;
  obs.proprio = proprio;
  obs.proprio_dim = proprio_dim;
  obs.task = task;
  obs.embedding = embedding;
  obs.embedding_dim = embedding_dim;
  return smodp_act(p, &obs, seed, out, len, info);
}

static void fill(uint8_t* p, size_t n, unsigned seed) {
  for (size_t i = 0; i < n; ++i) {
    seed = seed * 1664525u + 1013904223u;
    p[i] = (uint8_t)(seed >> 24);
  }
}

int main(int argc, char** argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: %s model.smodp task\n", argv[0]);
    return 2;
  }
  smodp_policy* p = NULL;
  smodp_options opt;
  smodp_options_init(&opt);
  CHECK(strcmp(opt.kernel, "auto") == 0 && opt.verify_checksums == 1);

  /* Failures to open: a missing file, a file that is not a model, an unknown kernel. */
  CHECK(smodp_open("/nonexistent/model.smodp", NULL, &p) == SMODP_ERR_IO && p == NULL);
  CHECK(strstr(smodp_last_error(NULL), "/nonexistent/model.smodp") != NULL);
  CHECK(smodp_open(argv[0], NULL, &p) == SMODP_ERR_CORRUPT_MODEL); /* this executable */
  CHECK(strlen(smodp_last_error(NULL)) > 0);
  opt.kernel = "quantum";
  CHECK(smodp_open(argv[1], &opt, &p) == SMODP_ERR_INVALID_ARGUMENT);
  opt.kernel = "scalar";

  smodp_status s = smodp_open(argv[1], &opt, &p);
  if (s != SMODP_OK) {
    fprintf(stderr, "smodp_open: %s: %s\n", smodp_status_string(s), smodp_last_error(NULL));
    return 1;
  }
  smodp_model_info info;
  smodp_model_info_init(&info);
  CHECK(smodp_info(p, &info) == SMODP_OK);
  CHECK(info.horizon > 0 && info.action_dim > 0 && info.arena_bytes > 0);
  const int n = info.n_views * info.n_frames, S = info.image_size;
  const size_t px = (size_t)S * S * 3;
  uint8_t* buf = malloc(px * n);
  const uint8_t* imgs[16];
  for (int i = 0; i < n; ++i) {
    fill(buf + i * px, px, 7u + i);
    imgs[i] = buf + i * px;
  }
  float proprio[64];
  for (int i = 0; i < info.proprio_dim; ++i) proprio[i] = 0.01f * i;
  const size_t len = (size_t)info.horizon * info.action_dim;
  float* a = malloc(len * sizeof(float));
  float* b = malloc(len * sizeof(float));
  smodp_act_info ai;
  smodp_act_info_init(&ai);

  s = act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, a, len, &ai);
  CHECK(s == SMODP_OK);
  if (s != SMODP_OK) fprintf(stderr, "smodp_act: %s\n", smodp_last_error(p));
  CHECK(ai.horizon == info.horizon && ai.action_dim == info.action_dim);
  CHECK(ai.n_layers == info.n_layers && ai.top_k == info.top_k);
  for (int l = 0; l < ai.n_layers; ++l)
    for (int k = 0; k < ai.top_k; ++k) {
      const int e = ai.experts[l * ai.top_k + k];
      CHECK(e >= 0 && e < info.n_experts);
    }
  for (size_t i = 0; i < len; ++i) CHECK(isfinite(a[i]));
  /* Same inputs and seed: the same chunk; another seed: another chunk. */
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, b, len, NULL) ==
        SMODP_OK);
  CHECK(memcmp(a, b, len * sizeof(float)) == 0);
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 43, b, len, NULL) ==
        SMODP_OK);
  CHECK(memcmp(a, b, len * sizeof(float)) != 0);

  /* A raw goal embedding instead of a task name. */
  float* goal = calloc((size_t)info.text_dim, sizeof(float));
  goal[0] = 1.0f;
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, NULL, goal, info.text_dim, 1, b, len,
            NULL) == SMODP_OK);
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, NULL, goal, info.text_dim + 1, 1, b, len,
            NULL) != SMODP_OK);

  /* Frames twice the size are resized to the model's before the policy sees them. */
  uint8_t* big = malloc(px * 4 * n);
  const uint8_t* bigs[16];
  for (int i = 0; i < n; ++i) {
    fill(big + i * px * 4, px * 4, 99u + i);
    bigs[i] = big + i * px * 4;
  }
  s = act(p, bigs, n, 2 * S, 2 * S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, b, len, NULL);
  CHECK(s == SMODP_OK || s == SMODP_ERR_BAD_OBSERVATION); /* the latter without OpenCV */

  /* Errors: each a code and a message, and the handle stays usable. */
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, "no such task", NULL, 0, 1, b, len,
            NULL) == SMODP_ERR_UNKNOWN_TASK);
  CHECK(strstr(smodp_last_error(p), "no such task") != NULL);
  CHECK(act(p, imgs, n - 1, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 1, b, len, NULL) ==
        SMODP_ERR_BAD_OBSERVATION);
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 1, b, len - 1, NULL) ==
        SMODP_ERR_BUFFER_TOO_SMALL);
  proprio[0] = NAN;
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 1, b, len, NULL) ==
        SMODP_ERR_BAD_OBSERVATION);
  proprio[0] = 0.0f;
  CHECK(act(p, NULL, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 1, b, len, NULL) ==
        SMODP_ERR_INVALID_ARGUMENT);
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, b, len, NULL) ==
        SMODP_OK);
  CHECK(memcmp(a, b, len * sizeof(float)) == 0);
  CHECK(strcmp(smodp_last_error(p), "") == 0);
  CHECK(strcmp(smodp_status_string(SMODP_ERR_CHECKSUM), "checksum mismatch") == 0);

  /* smodp_reset between episodes: the handle stays usable and deterministic. */
  CHECK(smodp_reset(p) == SMODP_OK);
  CHECK(act(p, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, b, len, NULL) ==
        SMODP_OK);
  CHECK(memcmp(a, b, len * sizeof(float)) == 0);
  CHECK(smodp_reset(NULL) == SMODP_ERR_INVALID_ARGUMENT);

  /* A struct without struct_size is refused, not read past its end. */
  smodp_observation bad;
  memset(&bad, 0, sizeof bad);
  CHECK(smodp_act(p, &bad, 1, b, len, NULL) == SMODP_ERR_INVALID_ARGUMENT);
  CHECK(strstr(smodp_last_error(p), "smodp_observation_init") != NULL);

  /* A caller built against an older, shorter smodp_model_info gets its prefix and nothing
   * beyond it. */
  struct {
    smodp_model_info head;
    unsigned char guard[16];
  } small;
  memset(&small, 0xAB, sizeof small);
  small.head.struct_size = offsetof(smodp_model_info, n_exec);
  CHECK(smodp_info(p, &small.head) == SMODP_OK);
  CHECK(small.head.horizon == info.horizon && small.head.action_dim == info.action_dim);
  CHECK(small.head.n_exec == (int)0xABABABAB); /* beyond its struct_size: untouched */
  CHECK(small.guard[0] == 0xAB && small.guard[15] == 0xAB);

  /* Version: the header's and the library's agree. */
  CHECK(strcmp(smodp_version(), SMODP_VERSION_STRING) == 0);

  /* A caller-provided arena: the same chunk as the library's own arena; too small is refused. */
  size_t need = 0;
  CHECK(smodp_arena_bytes(argv[1], &need) == SMODP_OK && need == info.arena_bytes);
  CHECK(smodp_arena_bytes("/nonexistent/model.smodp", &need) == SMODP_ERR_IO);
  void* arena = aligned_alloc(64, (info.arena_bytes + 63) / 64 * 64);
  smodp_options ao;
  smodp_options_init(&ao);
  ao.kernel = "scalar";
  ao.arena = arena;
  ao.arena_bytes = info.arena_bytes - 64;
  smodp_policy* q = NULL;
  CHECK(smodp_open(argv[1], &ao, &q) == SMODP_ERR_ARENA_TOO_SMALL && q == NULL);
  ao.arena_bytes = info.arena_bytes;
  CHECK(smodp_open(argv[1], &ao, &q) == SMODP_OK);
  if (q) {
    CHECK(act(q, imgs, n, S, S, proprio, info.proprio_dim, argv[2], NULL, 0, 42, b, len, NULL) ==
          SMODP_OK);
    CHECK(memcmp(a, b, len * sizeof(float)) == 0);
    smodp_close(q);
  }
  free(arena);

  smodp_close(p);
  smodp_close(NULL);
  free(a);
  free(b);
  free(buf);
  free(big);
  free(goal);
  if (failures)
    fprintf(stderr, "%d checks failed\n", failures);
  else
    printf("capi_test: all checks passed\n");
  return failures ? 1 : 0;
}
