/* Loads a .smodp policy through the C API, samples one action chunk from a synthetic
 * observation (mid-grey frames, zero joint state) and prints it.
 * Usage: smodp_example_c model.smodp [task] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "smodp/smodp.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s model.smodp [task]\n", argv[0]);
    return 2;
  }
  if (strcmp(smodp_version(), SMODP_VERSION_STRING) != 0)
    fprintf(stderr, "warning: header %s, library %s\n", SMODP_VERSION_STRING, smodp_version());

  smodp_policy* policy = NULL;
  smodp_status s = smodp_open(argv[1], NULL, &policy);
  if (s != SMODP_OK) {
    fprintf(stderr, "smodp_open: %s: %s\n", smodp_status_string(s), smodp_last_error(NULL));
    return 1;
  }
  smodp_model_info info;
  smodp_model_info_init(&info);
  smodp_info(policy, &info);

  const int n_images = info.n_views * info.n_frames;
  const size_t frame = (size_t)info.image_size * info.image_size * 3;
  unsigned char* pixels = malloc(frame * n_images);
  const uint8_t** images = malloc(sizeof(*images) * n_images);
  float* proprio = calloc((size_t)info.proprio_dim, sizeof(float));
  float* goal = calloc((size_t)info.text_dim, sizeof(float));
  const size_t n_actions = (size_t)info.horizon * info.action_dim;
  float* actions = malloc(sizeof(float) * n_actions);
  memset(pixels, 128, frame * n_images);
  for (int i = 0; i < n_images; ++i) images[i] = pixels + i * frame;

  smodp_observation obs;
  smodp_observation_init(&obs);
  obs.images = images;
  obs.n_images = n_images;
  obs.width = obs.height = info.image_size;
  obs.proprio = proprio;
  obs.proprio_dim = info.proprio_dim;
  if (argc > 2) {
    obs.task = argv[2];
  } else {
    obs.embedding = goal;
    obs.embedding_dim = info.text_dim;
  }
  smodp_act_info act;
  smodp_act_info_init(&act);
  s = smodp_act(policy, &obs, 1, actions, n_actions, &act);
  if (s != SMODP_OK) {
    fprintf(stderr, "smodp_act: %s: %s\n", smodp_status_string(s), smodp_last_error(policy));
  } else {
    printf("smodp %s: %d x %d actions, skill '%s', experts of layer 0:", smodp_version(),
           info.horizon, info.action_dim, act.skill_label);
    for (int k = 0; k < act.top_k; ++k) printf(" %d", act.experts[k]);
    printf("\n");
    for (int t = 0; t < info.horizon; ++t) {
      for (int j = 0; j < info.action_dim; ++j)
        printf("%s%9.5f", j ? " " : "", actions[t * info.action_dim + j]);
      printf("\n");
    }
  }
  smodp_close(policy);
  free(actions);
  free(goal);
  free(proprio);
  free(images);
  free(pixels);
  return s == SMODP_OK ? 0 : 1;
}
