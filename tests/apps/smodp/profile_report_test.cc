// The report of `smodp profile` on a converted model whose routing is forced (router weights
// zero, output bias picking experts 0 and 2): exact token counts and calls, per-expert bytes
// that add up to the file's expert weights, arena high-water marks, trace and pictures.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "profile.h"
#include "smodp/converter/convert.h"
#include "smodp/converter/describe.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/text_encoder.h"

namespace smodp::profile {
namespace {

namespace fs = std::filesystem;

// A tiny model file (int8 experts) with forced routing, written once per test binary.
const std::string& forced_model_file() {
  static const std::string path = [] {
    auto ck = models::init_checkpoint(models::load_config("tiny"), 7);
    const auto& c = ck.config;
    for (int l = 0; l < c.n_layers; ++l) {
      const std::string r = "layers." + std::to_string(l) + ".router.";
      for (const char* n : {"fc1.weight", "fc1.bias", "fc2.weight", "fc2.bias"})
        std::fill(ck.at(r + n).begin(), ck.at(r + n).end(), 0.0f);
      ck.at(r + "fc2.bias")[0] = 3.0f;
      ck.at(r + "fc2.bias")[2] = 2.0f;
    }
    converter::ConvertOptions o;
    for (const char* t : {"pick up the cube", "open the drawer"})
      o.tasks.push_back({t, t, models::lexical_embedding(t, c.text_dim)});
    for (const char* s : {"approach the cube", "pick up the cube", "open the drawer"})
      o.skills.push_back({s, models::lexical_embedding(s, c.text_dim)});
    const auto r = converter::convert(ck, o);
    const std::string p = (fs::temp_directory_path() /
                           ("smodp_profile_test_" + std::to_string(::getpid()) + ".smodp"))
                              .string();
    std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(r.data()), r.size());
    return p;
  }();
  return path;
}

const nlohmann::ordered_json* find(const nlohmann::ordered_json& arr, const char* key,
                                   const std::string& value) {
  for (const auto& x : arr)
    if (x[key].get<std::string>() == value) return &x;
  return nullptr;
}

TEST(Report, ForcedRoutingIsExact) {
  SessionOptions so;
  so.model = forced_model_file();
  Session s(so);
  const int chunks = 3;
  for (int i = 0; i < chunks; ++i) s.act_random(i);
  const auto report = build_report(s, s.arena_high_water());
  const auto& c = s.config();
  const uint64_t S = c.infer_steps, H = c.horizon, Tc = c.context_tokens();
  ASSERT_EQ(report["experts"].size(), static_cast<size_t>(c.n_layers * c.n_experts));
  for (const auto& x : report["experts"]) {
    const int e = x["expert"].get<int>();
    const bool chosen = e == 0 || e == 2;
    SCOPED_TRACE(x.dump());
    EXPECT_EQ(x["calls"].get<uint64_t>(), chosen ? chunks * (1 + S) : 0);
    EXPECT_EQ(x["context_tokens"].get<uint64_t>(), chosen ? chunks * Tc : 0);
    EXPECT_EQ(x["action_tokens"].get<uint64_t>(), chosen ? chunks * S * H : 0);
    // Every token goes to experts 0 and 2: both are active for all of them.
    EXPECT_DOUBLE_EQ(x["activation"]["context"].get<double>(), chosen ? 1.0 : 0.0);
    EXPECT_DOUBLE_EQ(x["activation"]["action"].get<double>(), chosen ? 1.0 : 0.0);
    const uint64_t params = 2ull * c.d_model * c.expert_hidden + c.expert_hidden + c.d_model;
    EXPECT_EQ(x["parameters"].get<uint64_t>(), params);
    EXPECT_EQ(x["weight_bytes_read"].get<uint64_t>(),
              x["calls"].get<uint64_t>() * x["weight_bytes"].get<uint64_t>());
  }
  // The skill groups: every chunk used experts 0 and 2 in every layer.
  for (const auto& sk : report["routing"]["skills"])
    for (size_t j = 0; j < sk["activation"].size(); ++j)
      EXPECT_DOUBLE_EQ(sk["activation"][j].get<double>(), j % 4 == 0 || j % 4 == 2 ? 1.0 : 0.0);
}

TEST(Report, MemoryAddsUp) {
  SessionOptions so;
  so.model = forced_model_file();
  Session s(so);
  s.act_random(0);
  const auto r = build_report(s, s.arena_high_water());
  const auto& m = r["memory"];
  // Per-expert bytes add up exactly to the file's expert weights, as the converter's own
  // description of the file counts them.
  uint64_t experts = 0;
  for (const auto& x : r["experts"]) {
    EXPECT_EQ(x["weight_bytes"].get<uint64_t>(), x["int8_bytes"].get<uint64_t>() +
                                                     x["scale_bytes"].get<uint64_t>() +
                                                     x["f32_bytes"].get<uint64_t>());
    EXPECT_GT(x["int8_bytes"].get<uint64_t>(), 0u);
    experts += x["weight_bytes"].get<uint64_t>();
  }
  const auto* mod = find(m["modules"], "module", "experts");
  ASSERT_NE(mod, nullptr);
  EXPECT_EQ(experts, (*mod)["bytes"].get<uint64_t>());
  const auto desc = converter::describe_model(s.view());
  uint64_t described = 0;
  for (const auto& x : desc["modules"])
    if (x["module"] == "experts")
      described = x["int8_data_bytes"].get<uint64_t>() + x["scale_bytes"].get<uint64_t>() +
                  x["f32_bytes"].get<uint64_t>();
  EXPECT_EQ(experts, described);
  uint64_t sections = 0;
  for (const auto& x : m["sections"]) sections += x["bytes"].get<uint64_t>();
  EXPECT_EQ(sections, m["file_bytes"].get<uint64_t>());

  // High-water marks: the chunk's outputs are written in full, nothing past a buffer's end.
  const auto& c = s.config();
  for (const auto& b : m["arena"]["buffers"])
    EXPECT_LE(b["high_water"].get<uint64_t>(), b["size"].get<uint64_t>()) << b.dump();
  const auto* out = find(m["arena"]["buffers"], "name", "out.actions");
  ASSERT_NE(out, nullptr);
  EXPECT_EQ((*out)["high_water"].get<uint64_t>(), 4ull * c.horizon * c.action_dim);
  const auto* h = find(m["arena"]["buffers"], "name", "seq.h");
  EXPECT_EQ((*h)["high_water"].get<uint64_t>(), 4ull * c.total_tokens() * c.d_model);
  EXPECT_GT(m["process"]["peak_rss_bytes"].get<uint64_t>(), 0u);
}

TEST(Report, TraceAndPictures) {
  SessionOptions so;
  so.model = forced_model_file();
  Session s(so);
  for (int i = 0; i < 2; ++i) s.act_random(i);
  const auto r = build_report(s, s.arena_high_water());
  const auto t = chrome_trace(s.profiler(), "tiny");
  size_t x = 0, steps = 0;
  for (const auto& e : t["traceEvents"]) {
    if (e["ph"] != "X") continue;
    ++x;
    EXPECT_TRUE(e.contains("ts") && e.contains("dur") && e.contains("pid") && e.contains("tid"));
    EXPECT_GE(e["ts"].get<double>(), 0.0);
    steps += e["cat"] == "span" && e["name"].get<std::string>().rfind("step ", 0) == 0;
  }
  EXPECT_EQ(x, s.profiler().event_count());
  EXPECT_EQ(steps, 2u * s.config().infer_steps);
  EXPECT_EQ(r["timeline"]["first_chunk_steps"].size(), static_cast<size_t>(s.config().infer_steps));

  const fs::path dir =
      fs::temp_directory_path() / ("smodp_profile_png_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  ASSERT_TRUE(draw_skill_heatmap(r, (dir / "heat.png").string()));
  ASSERT_TRUE(draw_skill_timeline(s, (dir / "timeline.png").string()));
  ASSERT_TRUE(draw_expert_latency(r, (dir / "latency.png").string()));
  for (const char* f : {"heat.png", "timeline.png", "latency.png"})
    EXPECT_FALSE(cv::imread((dir / f).string()).empty()) << f;
  fs::remove_all(dir);
}

// The session's arena patterns must not change what the policy computes.
TEST(Report, SessionChunkEqualsPlainPolicy) {
  SessionOptions so;
  so.model = forced_model_file();
  Session s(so);
  const auto& c = s.config();
  const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
  std::vector<std::vector<uint8_t>> images(c.n_views * c.n_frames, std::vector<uint8_t>(px));
  std::vector<const uint8_t*> ptrs;
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t k = 0; k < px; ++k) images[i][k] = static_cast<uint8_t>((i * 31 + k * 7) & 0xff);
    ptrs.push_back(images[i].data());
  }
  std::vector<float> proprio(c.proprio_dim, 0.2f);
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = proprio.data();
  obs.proprio_dim = c.proprio_dim;
  const int n = c.horizon * c.action_dim;
  std::vector<float> profiled;
  for (int round = 0; round < 2; ++round) {  // also after the high-water replay
    const auto& r = s.act(obs, runtime::Goal::task(1), 42, "test", 0, "");
    profiled.assign(r.actions, r.actions + n);
    if (round == 0) s.arena_high_water();
  }
  std::vector<uint8_t> arena_mem(s.view().arena_bytes() + 64);
  void* arena = arena_mem.data() + (64 - reinterpret_cast<uintptr_t>(arena_mem.data()) % 64) % 64;
  runtime::Policy plain;
  ASSERT_TRUE(runtime::Policy::create(s.view(), arena, s.view().arena_bytes(), {}, &plain).ok());
  runtime::ActResult r;
  ASSERT_TRUE(plain.act(obs, runtime::Goal::task(1), 42, &r).ok());
  for (int i = 0; i < n; ++i) EXPECT_EQ(profiled[i], r.actions[i]) << i;
}

TEST(Report, PearsonOfKnownSeries) {
  EXPECT_NEAR(pearson({1, 2, 3, 4}, {2, 4, 6, 8}), 1.0, 1e-12);
  EXPECT_NEAR(pearson({1, 2, 3, 4}, {4, 3, 2, 1}), -1.0, 1e-12);
  EXPECT_NEAR(pearson({1, 2, 3}, {1, 3, 2}), 0.5, 1e-12);
  EXPECT_EQ(pearson({1, 1, 1}, {1, 2, 3}), 0.0);  // constant: undefined, reported as 0
  EXPECT_EQ(pearson({1}, {2}), 0.0);
}

ChunkRecord routed(const std::string& skill, std::vector<int32_t> experts) {
  ChunkRecord r;
  r.annotated = skill;
  r.experts = std::move(experts);
  return r;
}

// Specialisation measures on routings whose answer is known: layer 0 routes by skill exactly,
// layer 1 always to the same pair, layer 2 by verb only.
TEST(Report, SpecialisationOfKnownRoutings) {
  std::vector<ChunkRecord> recs;
  for (int rep = 0; rep < 5; ++rep) {
    recs.push_back(routed("pick up red cube", {0, 1, 2, 3, 0, 1}));
    recs.push_back(routed("pick up blue cube", {1, 2, 2, 3, 0, 1}));
    recs.push_back(routed("place red cube", {2, 3, 2, 3, 2, 3}));
    recs.push_back(routed("place blue cube", {0, 3, 2, 3, 2, 3}));
  }
  recs.push_back(routed("", {0, 1, 0, 1, 0, 1}));  // unannotated: left out
  const auto sp = specialisation_json(recs, 3, 2);
  EXPECT_EQ(sp["chunks"].get<int>(), 20);
  EXPECT_EQ(sp["skills"].get<int>(), 4);
  EXPECT_EQ(sp["verbs"].get<int>(), 2);
  const auto& l = sp["layers"];
  ASSERT_EQ(l.size(), 3u);
  EXPECT_EQ(l[0]["distinct_sets"].get<int>(), 4);
  EXPECT_NEAR(l[0]["set_entropy_bits"].get<double>(), 2.0, 1e-12);
  EXPECT_NEAR(l[0]["nmi_skill"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(l[0]["nmi_verb"].get<double>(), std::sqrt(1.0 / 2.0), 1e-12);  // I=1, H=2 and 1
  EXPECT_EQ(l[1]["distinct_sets"].get<int>(), 1);
  EXPECT_EQ(l[1]["set_entropy_bits"].get<double>(), 0.0);
  EXPECT_EQ(l[1]["top_expert_share"].get<double>(), 1.0);
  EXPECT_EQ(l[1]["nmi_skill"].get<double>(), 0.0);
  EXPECT_NEAR(l[2]["nmi_verb"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(l[2]["nmi_skill"].get<double>(), std::sqrt(1.0 / 2.0), 1e-12);
  EXPECT_EQ(skill_verb("pick up red cube"), "pick up");
  EXPECT_EQ(skill_verb("approach the bowl"), "approach");
  EXPECT_EQ(skill_verb("place"), "place");
}

}  // namespace
}  // namespace smodp::profile
