// `smodp embed`'s library against a local encoder server (fake_embedder.py): the table holds
// every label and instruction as unit vectors the trainer reads, failures are retried or
// reported, and a failed run resumes without asking again for what it has.
#include "smodp/annotate/embed.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fixture.h"
#include "smodp/annotate/annotate.h"
#include "smodp/models/safetensors.h"
#if SMODP_TEST_WITH_TRAINER
#include "smodp/trainer/embeddings.h"
#endif

namespace smodp::annotate {
namespace {

namespace fs = std::filesystem;
using annotate_test::FakeVlm;
using nlohmann::json;

std::string temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("smodp_embed_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

// Annotations with three labels (one repeated) and a tasks table with two instructions.
void write_inputs(const std::string& dir) {
  AnnotationFile f;
  f["cups/demo_0"] = {2,
                      {{1, 0.0, 1.0, "pick up red cup"}, {2, 1.0, 2.0, "place red cup on plate"}}};
  f["cups/demo_1"] = {2, {{1, 0.0, 1.0, "pick up red cup"}, {2, 1.0, 2.5, "open the drawer"}}};
  write_annotation_file(f, dir + "/ann.json");
  std::ofstream(dir + "/tasks.json") << R"([{"name": "cups", "instruction": "stack the cups"},
    {"name": "drawer", "instruction": "open the top drawer"}])";
}

std::string scenario(int dim, const json& responses = json::array()) {
  return json{{"model", "enc-1"}, {"dim", dim}, {"responses", responses}}.dump();
}

EmbedOptions options(const FakeVlm& server, const std::string& dir, const std::string& out) {
  EmbedOptions o;
  o.endpoint = server.endpoint();
  o.model = "enc-1";
  o.texts = texts_to_embed(dir + "/ann.json", dir + "/tasks.json");
  o.out_path = out;
  o.backoff_s = 0.01;
  o.verbose = false;
  return o;
}

double dot(const float* a, const float* b, int n) {
  double s = 0;
  for (int i = 0; i < n; ++i) s += static_cast<double>(a[i]) * b[i];
  return s;
}

TEST(Embed, EveryLabelAndInstructionBecomesAUnitVectorTheTrainerReads) {
  const std::string dir = temp_dir("table");
  write_inputs(dir);
  FakeVlm server(scenario(48), dir, "fake_embedder.py");
  EmbedOptions o = options(server, dir, dir + "/table.safetensors");
  o.dim = 16;
  o.batch = 2;
  const EmbedReport r = embed_texts(o);
  EXPECT_EQ(r.texts, 5);
  EXPECT_EQ(r.requested, 5);
  EXPECT_EQ(r.server_dim, 48);
  EXPECT_EQ(r.dim, 16);
  EXPECT_EQ(server.log_lines().size(), 3u);  // ceil(5 / 2) requests
  const auto f = models::SafeTensorsFile::read(o.out_path);
  const auto labels = json::parse(f.metadata().at("labels")).get<std::vector<std::string>>();
  const std::vector<std::string> want = {"open the drawer", "open the top drawer",
                                         "pick up red cup", "place red cup on plate",
                                         "stack the cups"};
  EXPECT_EQ(labels, want);
  EXPECT_EQ(f.metadata().at("smodp.embed.model"), "enc-1");
  const std::vector<float> e = f.to_f32("embeddings");
  ASSERT_EQ(e.size(), 5u * 16);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(dot(&e[i * 16], &e[i * 16], 16), 1.0, 1e-5);
  EXPECT_FALSE(fs::exists(o.out_path + ".partial.json"));
#if SMODP_TEST_WITH_TRAINER
  const auto table = trainer::EmbeddingTable::load(o.out_path, 16);
  EXPECT_EQ(table.embed("stack the cups"), std::vector<float>(e.begin() + 64, e.begin() + 80));
  EXPECT_THROW(trainer::EmbeddingTable::load(o.out_path, 32), trainer::EmbeddingError);
#endif
  // The same table as JSON, for people who want to read it.
  o.out_path = dir + "/table.json";
  embed_texts(o);
  std::ifstream in(o.out_path);
  const json j = json::parse(in);
  EXPECT_EQ(j.size(), 5u);
  EXPECT_NEAR(j["stack the cups"][0].get<double>(), e[64], 1e-6);
}

TEST(Embed, TheProjectionKeepsWhichTextsAreSimilar) {
  const std::string dir = temp_dir("projection");
  write_inputs(dir);
  FakeVlm server(scenario(512), dir, "fake_embedder.py");
  EmbedOptions full = options(server, dir, dir + "/full.safetensors");
  EmbedOptions small = options(server, dir, dir + "/small.safetensors");
  small.dim = 128;
  embed_texts(full);
  embed_texts(small);
  const auto a = models::SafeTensorsFile::read(full.out_path).to_f32("embeddings");
  const auto b = models::SafeTensorsFile::read(small.out_path).to_f32("embeddings");
  double worst = 0;
  for (int i = 0; i < 5; ++i)
    for (int j = i + 1; j < 5; ++j)
      worst = std::max(
          worst, std::abs(dot(&a[i * 512], &a[j * 512], 512) - dot(&b[i * 128], &b[j * 128], 128)));
  // Random projection to 128 dimensions: cosine errors of a few 1/sqrt(128).
  EXPECT_LT(worst, 0.3);
  // "pick up red cup" and "place red cup on plate" share words; "stack the cups" does not.
  EXPECT_GT(dot(&b[2 * 128], &b[3 * 128], 128), dot(&b[2 * 128], &b[4 * 128], 128));
}

TEST(Embed, TransientFailuresAndInvalidAnswersAreRetried) {
  const std::string dir = temp_dir("retry");
  write_inputs(dir);
  const json responses = {{{"status", 503}, {"body", "loading"}},
                          {{"raw", "<html>proxy error</html>"}},
                          {{"drop_last", true}},
                          {{"zero", true}},
                          {{"ok", true}}};
  FakeVlm server(scenario(8, responses), dir, "fake_embedder.py");
  EmbedOptions o = options(server, dir, dir + "/t.safetensors");
  o.batch = 8;
  const EmbedReport r = embed_texts(o);
  EXPECT_EQ(r.retried, 4);
  EXPECT_EQ(server.log_lines().size(), 5u);
  o.retries = 2;
  o.out_path = dir + "/t2.safetensors";
  FakeVlm again(scenario(8, responses), temp_dir("retry_again"), "fake_embedder.py");
  o.endpoint = again.endpoint();
  try {
    embed_texts(o);
    FAIL() << "three bad answers in a row were accepted";
  } catch (const AnnotateError& e) {
    EXPECT_NE(std::string(e.what()).find("returned 4 embeddings for 5 inputs"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out_path));
}

TEST(Embed, AClientErrorStopsAtOnceWithTheServersMessage) {
  const std::string dir = temp_dir("client_error");
  write_inputs(dir);
  FakeVlm server(scenario(8, {{{"status", 404}, {"body", "model 'enc-1' not found"}}}), dir,
                 "fake_embedder.py");
  EmbedOptions o = options(server, dir, dir + "/t.safetensors");
  try {
    embed_texts(o);
    FAIL();
  } catch (const AnnotateError& e) {
    EXPECT_NE(std::string(e.what()).find("HTTP 404: model 'enc-1' not found"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(server.log_lines().size(), 1u);
}

TEST(Embed, AFailedRunResumesWithoutAskingAgain) {
  const std::string dir = temp_dir("resume");
  write_inputs(dir);
  const std::string out = dir + "/t.safetensors";
  {
    FakeVlm flaky(scenario(8, {{{"ok", true}}, {{"ok", true}}, {{"status", 400}, {"body", "x"}}}),
                  dir, "fake_embedder.py");
    EmbedOptions o = options(flaky, dir, out);
    o.batch = 2;
    EXPECT_THROW(embed_texts(o), AnnotateError);
    EXPECT_TRUE(fs::exists(out + ".partial.json"));
    EXPECT_FALSE(fs::exists(out));
  }
  FakeVlm good(scenario(8), dir, "fake_embedder.py");
  EmbedOptions o = options(good, dir, out);
  o.batch = 2;
  o.model = "enc-2";  // another encoder must not mix with the saved vectors
  EXPECT_THROW(embed_texts(o), AnnotateError);
  o.model = "enc-1";
  const EmbedReport r = embed_texts(o);  // the same encoder behind another address
  EXPECT_EQ(r.resumed, 4);
  EXPECT_EQ(r.requested, 1);
  EXPECT_EQ(good.log_lines().size(), 1u);
  EXPECT_EQ(models::SafeTensorsFile::read(out).find("embeddings")->shape[0], 5);
  EXPECT_FALSE(fs::exists(out + ".partial.json"));
}

TEST(Embed, ParseRejectsWhatIsNotOneVectorPerInput) {
  using detail::parse_embeddings;
  const auto v = parse_embeddings(
      R"({"data": [{"index": 1, "embedding": [3, 4]}, {"index": 0, "embedding": [1, 2]}]})", 2);
  EXPECT_EQ(v, (std::vector<std::vector<float>>{{1, 2}, {3, 4}}));  // "index" orders them
  EXPECT_THROW(parse_embeddings(R"({"data": [{"index": 0, "embedding": [1]},
                                             {"index": 1, "embedding": [1, 2]}]})",
                                2),
               AnnotateError);  // dimensions differ
  EXPECT_THROW(parse_embeddings(R"({"data": [{"index": 0, "embedding": [1]},
                                             {"index": 0, "embedding": [2]}]})",
                                2),
               AnnotateError);  // repeated index
  EXPECT_THROW(parse_embeddings(R"({"data": [{"index": 0, "embedding": ["a"]}]})", 1),
               AnnotateError);
  EXPECT_THROW(parse_embeddings(R"({"error": "busy"})", 1), AnnotateError);
  EXPECT_THROW(parse_embeddings("not json", 1), AnnotateError);
  EXPECT_EQ(detail::embeddings_url("http://h:1/v1/"), "http://h:1/v1/embeddings");
  EXPECT_EQ(detail::embeddings_url("http://h:1"), "http://h:1/v1/embeddings");
  EXPECT_EQ(detail::embeddings_url("http://h:1/v1/embeddings"), "http://h:1/v1/embeddings");
}

}  // namespace
}  // namespace smodp::annotate
