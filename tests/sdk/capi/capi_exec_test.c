/* The C API's limits and scheduler, compiled and run as C: no model needed. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "smodp/smodp.h"

static int failures = 0;
#define CHECK(c)                                                            \
  do {                                                                      \
    if (!(c)) {                                                             \
      fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #c); \
      failures++;                                                           \
    }                                                                       \
  } while (0)

#define MS 1000000LL

static void test_limits(void) {
  const float lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1}, step[3] = {0.5f, 0, 0};
  const int keep[1] = {2};
  smodp_limits_options o;
  smodp_limits_options_init(&o);
  o.action_dim = 3;
  o.min = lo;
  o.max = hi;
  o.max_step = step;
  o.hold_keep_last = keep;
  o.n_hold_keep_last = 1;
  smodp_limits* l = NULL;
  CHECK(smodp_limits_create(&o, &l) == SMODP_OK && l != NULL);
  float a[3] = {-1.0f, 4.0f, 1.0f}, out[3];
  int r = -1;
  CHECK(smodp_limits_apply(l, a, out, &r) == SMODP_OK && r == SMODP_LIMIT_CLIPPED);
  CHECK(out[1] == 1.0f);
  a[0] = 1.0f;
  a[1] = 0.0f;
  CHECK(smodp_limits_apply(l, a, out, &r) == SMODP_OK && r == SMODP_LIMIT_CLIPPED);
  CHECK(fabsf(out[0] + 0.5f) < 1e-6f);
  a[1] = NAN;
  CHECK(smodp_limits_apply(l, a, out, &r) == SMODP_OK && r == SMODP_LIMIT_HOLD);
  CHECK(out[0] == 0.0f && out[1] == 0.0f && out[2] == 1.0f);
  smodp_limits_stats st;
  smodp_limits_stats_init(&st);
  CHECK(smodp_limits_get_stats(l, &st) == SMODP_OK);
  CHECK(st.actions == 3 && st.clipped == 2 && st.nonfinite == 1);
  smodp_limits_destroy(l);

  /* Bad options: a clear message, no handle. */
  const float bad_hi[3] = {-2, 1, 1};
  o.max = bad_hi;
  l = (smodp_limits*)&o;
  CHECK(smodp_limits_create(&o, &l) == SMODP_ERR_INVALID_ARGUMENT && l == NULL);
  CHECK(strstr(smodp_last_error(NULL), "min[0] is above max[0]") != NULL);
  /* A caller built against a header that knew only struct_size and action_dim. */
  smodp_limits_options old;
  smodp_limits_options_init(&old);
  old.action_dim = 2;
  old.struct_size = offsetof(smodp_limits_options, min);
  CHECK(smodp_limits_create(&old, &l) == SMODP_OK);
  smodp_limits_destroy(l);
}

static void test_scheduler(void) {
  smodp_scheduler_options o;
  smodp_scheduler_options_init(&o);
  CHECK(o.dt == 0.05 && o.latency_aware == 1 && o.blend_steps == 3);
  o.action_dim = 1;
  o.max_horizon = 4;
  o.threshold_actions = 1;
  o.latency_aware = 0;
  o.merge = SMODP_MERGE_BLEND;
  o.blend_steps = 1;
  smodp_scheduler* s = NULL;
  CHECK(smodp_scheduler_create(&o, &s) == SMODP_OK && s != NULL);
  CHECK(smodp_scheduler_reset(s, 0) == SMODP_OK);
  int want = 0, r = -1, held = -1;
  CHECK(smodp_scheduler_should_request(s, 0, &want) == SMODP_OK && want == 1);
  smodp_scheduler_on_request(s, 0);
  const float c1[4] = {0, 1, 2, 3}, c2[4] = {10, 11, 12, 13};
  CHECK(smodp_scheduler_add_chunk(s, c1, 4, 0, 30 * MS, &r) == SMODP_OK && r == SMODP_CHUNK_MERGED);
  float a = -1;
  smodp_scheduler_tick(s, 0, &a, &held);
  CHECK(a == 0.0f && held == 0);
  smodp_scheduler_tick(s, 50 * MS, &a, &held);
  smodp_scheduler_tick(s, 100 * MS, &a, &held);
  CHECK(smodp_scheduler_should_request(s, 100 * MS, &want) == SMODP_OK && want == 1);
  /* c2 observed at tick 2, arriving before tick 3: row 1 blends with c1's row 3. */
  CHECK(smodp_scheduler_add_chunk(s, c2, 4, 100 * MS, 140 * MS, &r) == SMODP_OK);
  smodp_scheduler_tick(s, 150 * MS, &a, &held);
  CHECK(fabsf(a - (0.5f * 3 + 0.5f * 11)) < 1e-5f);
  smodp_scheduler_tick(s, 200 * MS, &a, &held);
  smodp_scheduler_tick(s, 250 * MS, &a, &held);
  CHECK(a == 13.0f && held == 0);
  smodp_scheduler_tick(s, 300 * MS, &a, &held);
  CHECK(held == 1 && a == 0.0f);
  CHECK(smodp_scheduler_add_chunk(s, c1, 4, 0, 310 * MS, &r) == SMODP_OK &&
        r == SMODP_CHUNK_ALL_STALE);
  smodp_scheduler_stats st;
  smodp_scheduler_stats_init(&st);
  CHECK(smodp_scheduler_get_stats(s, &st) == SMODP_OK);
  CHECK(st.ticks == 7 && st.holds == 1 && st.chunks == 2 && st.stale_chunks == 1 &&
        st.stale_actions == 1);
  smodp_scheduler_destroy(s);
  o.merge = 7;
  CHECK(smodp_scheduler_create(&o, &s) == SMODP_ERR_INVALID_ARGUMENT && s == NULL);
  CHECK(strstr(smodp_last_error(NULL), "merge") != NULL);
}

int main(void) {
  test_limits();
  test_scheduler();
  if (failures)
    fprintf(stderr, "%d checks failed\n", failures);
  else
    printf("capi exec: all checks passed\n");
  return failures ? 1 : 0;
}
