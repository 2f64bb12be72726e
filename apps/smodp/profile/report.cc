// profile.json: the tables of docs/profiling.md built from a profiled session.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>

#include "profile.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/tools.h"

namespace smodp::profile {
namespace {

using nlohmann::ordered_json;

struct ProfEventsView {
  const runtime::ProfEvent* e;
  size_t n;
};

double cosine(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0, na = 0, nb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    d += a[i] * b[i];
    na += a[i] * a[i];
    nb += b[i] * b[i];
  }
  return d / (std::max(std::sqrt(na), 1e-12) * std::max(std::sqrt(nb), 1e-12));
}

struct Bytes {
  uint64_t int8 = 0, int4 = 0, scales = 0, f32 = 0;
  uint64_t total() const { return int8 + int4 + scales + f32; }
  void add(const Bytes& b) { int8 += b.int8, int4 += b.int4, scales += b.scales, f32 += b.f32; }
};

// Bytes a tensor occupies in the file: its data vector and, for int8 and int4, its scales.
Bytes tensor_bytes(const runtime::TensorRef& t) {
  Bytes b;
  b.scales = t.scale_count() * sizeof(float);
  if (t.type == runtime::TensorType::kI8)
    b.int8 = t.data_bytes;
  else if (t.type == runtime::TensorType::kI4)
    b.int4 = t.data_bytes;
  else
    b.f32 = t.data_bytes;
  return b;
}

ordered_json memory_json(const Session& s, const std::vector<int64_t>& hw) {
  const auto& v = s.view();
  const auto& c = v.config();
  ordered_json m;
  m["file_bytes"] = v.file_bytes();
  std::map<int, Bytes> modules;
  int i = 0;
  models::for_each_tensor(c, [&](const models::TensorSpec& spec) {
    const Bytes b = tensor_bytes(v.tensor(i++));
    Bytes& mb = modules[static_cast<int>(spec.module)];
    mb.add(b);
  });
  uint64_t tensors = 0;
  ordered_json mods = ordered_json::array();
  for (const auto& [mod, b] : modules) {
    mods.push_back({{"module", models::to_string(static_cast<models::Module>(mod))},
                    {"int8_bytes", b.int8},
                    {"int4_bytes", b.int4},
                    {"scale_bytes", b.scales},
                    {"f32_bytes", b.f32},
                    {"bytes", b.total()}});
    tensors += b.total();
  }
  // Table payloads: strings and embeddings of the task and skill tables.
  uint64_t tables = 0;
  for (int t = 0; t < v.task_count(); ++t) {
    const auto task = v.task(t);
    tables += std::strlen(task.name) + std::strlen(task.instruction) + 4ull * c.text_dim;
  }
  for (int k = 0; k < v.skill_count(); ++k)
    tables += std::strlen(v.skill(k).label) + 4ull * c.text_dim;
  // The plan's payload: per buffer its name and two 64-bit fields.
  uint64_t plan = 0;
  for (int b = 0; b < v.plan().count; ++b) plan += std::strlen(v.plan().buffers[b].name) + 16;
  const uint64_t rest =
      v.file_bytes() - std::min<uint64_t>(v.file_bytes(), tensors + tables + plan);
  m["sections"] = ordered_json::array({{{"section", "tensors"}, {"bytes", tensors}},
                                       {{"section", "tables"}, {"bytes", tables}},
                                       {{"section", "plan"}, {"bytes", plan}},
                                       {{"section", "metadata"}, {"bytes", rest}}});
  m["modules"] = mods;

  ordered_json bufs = ordered_json::array();
  uint64_t used = 0;
  for (int b = 0; b < v.plan().count; ++b) {
    const auto& pb = v.plan().buffers[b];
    const int64_t h = b < static_cast<int>(hw.size()) ? hw[b] : -1;
    used += static_cast<uint64_t>(h + 1);
    bufs.push_back({{"name", pb.name},
                    {"offset", pb.offset},
                    {"size", pb.size},
                    {"high_water", h + 1},
                    {"used", pb.size ? static_cast<double>(h + 1) / pb.size : 0.0}});
  }
  m["arena"] = {{"bytes", v.arena_bytes()}, {"touched_bytes", used}, {"buffers", bufs}};
  const runtime::ProcessMemory pm = runtime::process_memory();
  m["process"] = {{"peak_rss_bytes", pm.peak_rss}, {"rss_bytes", pm.rss}};
  return m;
}

}  // namespace

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const size_t n = std::min(a.size(), b.size());
  if (n < 2) return 0.0;
  double ma = 0, mb = 0;
  for (size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= n, mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < n; ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  if (saa <= 0 || sbb <= 0) return 0.0;
  return sab / std::sqrt(saa * sbb);
}

ordered_json build_report(const Session& s, const std::vector<int64_t>& hw) {
  const auto& v = s.view();
  const auto& c = v.config();
  const auto& p = s.profiler();
  const int L = c.n_layers, E = c.has_moe() ? c.n_experts : 0, K = c.top_k;
  ordered_json r;
  r["model"] = {{"name", c.name},
                {"d_model", c.d_model},
                {"n_layers", L},
                {"n_experts", c.n_experts},
                {"top_k", K},
                {"horizon", c.horizon},
                {"infer_steps", c.infer_steps},
                {"context_tokens", c.context_tokens()},
                {"routing", models::to_string(c.routing)},
                {"attention", models::to_string(c.attention)}};
  r["chunks"] = p.chunks();
  r["events"] = {{"recorded", p.event_count()},
                 {"capacity", p.event_capacity()},
                 {"dropped", p.dropped_events()}};

  // Per-call samples from the event log.
  const ProfEventsView ev{p.events(), p.event_count()};
  std::vector<double> chunk_ms;
  std::vector<std::vector<double>> expert_us(static_cast<size_t>(L) * std::max(E, 1));
  for (size_t i = 0; i < ev.n; ++i) {
    const auto& e = ev.e[i];
    if (e.op == runtime::ProfOp::kChunk) chunk_ms.push_back(e.dur_ns / 1e6);
    if (e.op == runtime::ProfOp::kExpert)
      expert_us[e.layer * E + e.expert].push_back(e.dur_ns / 1e3);
  }
  const double chunk_ns = static_cast<double>(p.op(runtime::ProfOp::kChunk).ns);
  double sum = 0;
  for (double x : chunk_ms) sum += x;
  r["chunk_ms"] = {{"mean", chunk_ms.empty() ? 0.0 : sum / chunk_ms.size()},
                   {"p50", runtime::percentile(chunk_ms, 0.5)},
                   {"p99", runtime::percentile(chunk_ms, 0.99)},
                   {"samples", chunk_ms.size()}};

  // The (layer, expert) table.
  std::vector<Bytes> eb(static_cast<size_t>(L) * std::max(E, 1));
  std::vector<uint64_t> params(eb.size());
  int ti = 0;
  models::for_each_tensor(c, [&](const models::TensorSpec& spec) {
    if (spec.is_expert()) {
      const Bytes b = tensor_bytes(v.tensor(ti));
      Bytes& x = eb[spec.layer * E + spec.expert];
      x.add(b);
      params[spec.layer * E + spec.expert] += spec.numel();
    }
    ++ti;
  });
  ordered_json experts = ordered_json::array();
  for (int l = 0; l < L; ++l) {
    uint64_t ctx_all = 0, act_all = 0;
    for (int e = 0; e < E; ++e)
      ctx_all += p.expert(l, e).context_tokens, act_all += p.expert(l, e).action_tokens;
    // Each token goes to k experts: tokens of the layer = routed slots / k.
    const double ctx_tokens = static_cast<double>(ctx_all) / K,
                 act_tokens = static_cast<double>(act_all) / K;
    for (int e = 0; e < E; ++e) {
      const auto& st = p.expert(l, e);
      const auto& us = expert_us[l * E + e];
      const Bytes& b = eb[l * E + e];
      ordered_json x;
      x["layer"] = l;
      x["expert"] = e;
      x["parameters"] = params[l * E + e];
      x["int8_bytes"] = b.int8;
      x["int4_bytes"] = b.int4;
      x["scale_bytes"] = b.scales;
      x["f32_bytes"] = b.f32;
      x["weight_bytes"] = b.total();
      x["calls"] = st.calls;
      x["calls_per_chunk"] = p.chunks() ? static_cast<double>(st.calls) / p.chunks() : 0.0;
      x["context_tokens"] = st.context_tokens;
      x["action_tokens"] = st.action_tokens;
      x["computed_tokens"] = st.computed_tokens;
      x["tokens_per_call"] = st.calls ? static_cast<double>(st.computed_tokens) / st.calls : 0.0;
      const double all = ctx_tokens + act_tokens;
      x["activation"] = {{"context", ctx_tokens > 0 ? st.context_tokens / ctx_tokens : 0.0},
                         {"action", act_tokens > 0 ? st.action_tokens / act_tokens : 0.0},
                         {"all", all > 0 ? (st.context_tokens + st.action_tokens) / all : 0.0}};
      double mean_us = st.calls ? st.ns / 1e3 / st.calls : 0.0;
      x["time_us"] = {{"total", st.ns / 1e3},
                      {"mean", mean_us},
                      {"p50", runtime::percentile(us, 0.5)},
                      {"p99", runtime::percentile(us, 0.99)}};
      x["chunk_share"] = chunk_ns > 0 ? st.ns / chunk_ns : 0.0;
      x["weight_bytes_read"] = st.weight_bytes;
      experts.push_back(x);
    }
  }
  r["experts"] = experts;

  ordered_json ops = ordered_json::array();
  for (int o = 0; o < runtime::kProfOpCount; ++o) {
    const auto op = static_cast<runtime::ProfOp>(o);
    const auto& st = p.op(op);
    ops.push_back({{"op", runtime::to_string(op)},
                   {"calls", st.calls},
                   {"total_ms", st.ns / 1e6},
                   {"per_chunk_ms", p.chunks() ? st.ns / 1e6 / p.chunks() : 0.0},
                   {"chunk_share", chunk_ns > 0 ? st.ns / chunk_ns : 0.0},
                   {"span", op == runtime::ProfOp::kStep || op == runtime::ProfOp::kChunk}});
  }
  r["ops"] = ops;

  // The denoising timeline: the context part and every step of the first logged chunk
  // relative to its start, and each step's mean duration over all logged chunks.
  ordered_json tl;
  uint64_t t0 = 0;
  bool found = false;
  std::vector<double> step_sum(c.infer_steps, 0.0);
  std::vector<int> step_n(c.infer_steps, 0);
  ordered_json first = ordered_json::array();
  for (size_t i = 0; i < ev.n; ++i) {
    const auto& e = ev.e[i];
    if (e.op == runtime::ProfOp::kChunk && e.chunk == 0) t0 = e.start_ns, found = true;
  }
  for (size_t i = 0; i < ev.n; ++i) {
    const auto& e = ev.e[i];
    if (e.op != runtime::ProfOp::kStep) continue;
    step_sum[e.step] += e.dur_ns / 1e3;
    ++step_n[e.step];
    if (found && e.chunk == 0)
      first.push_back(
          {{"step", e.step}, {"start_us", (e.start_ns - t0) / 1e3}, {"dur_us", e.dur_ns / 1e3}});
  }
  ordered_json means = ordered_json::array();
  for (int i = 0; i < c.infer_steps; ++i)
    means.push_back(step_n[i] ? step_sum[i] / step_n[i] : 0.0);
  tl["first_chunk_steps"] = first;
  tl["step_mean_us"] = means;
  tl["context_mean_us"] = 0.0;
  {
    double ctx = 0;
    int n = 0;
    for (size_t i = 0; i < ev.n; ++i) {
      const auto& e = ev.e[i];
      if (e.op == runtime::ProfOp::kChunk)
        ++n;
      else if (e.step < 0 && e.op != runtime::ProfOp::kOutput)
        ctx += e.dur_ns / 1e3;
    }
    tl["context_mean_us"] = n ? ctx / n : 0.0;
  }
  r["timeline"] = tl;
  r["memory"] = memory_json(s, hw);

  // Routing by skill: the annotated label when known, else the predicted one.
  ordered_json routing;
  std::map<std::string, std::vector<const ChunkRecord*>> by;
  int labelled = 0, correct = 0;
  for (const auto& rec : s.records()) {
    const std::string pred = rec.predicted >= 0 ? v.skill(rec.predicted).label : "";
    const std::string key = rec.annotated.empty() ? pred : rec.annotated;
    if (!rec.annotated.empty()) labelled++, correct += rec.annotated == pred;
    if (!key.empty() && !rec.experts.empty()) by[key].push_back(&rec);
  }
  routing["grouped_by"] = labelled ? "annotated skill" : "predicted skill";
  routing["skill_accuracy"] = labelled ? static_cast<double>(correct) / labelled : 0.0;
  routing["labelled_chunks"] = labelled;
  ordered_json cols = ordered_json::array();
  for (int l = 0; l < L; ++l)
    for (int e = 0; e < E; ++e) cols.push_back("L" + std::to_string(l) + "E" + std::to_string(e));
  routing["columns"] = cols;
  ordered_json skills = ordered_json::array();
  std::vector<std::string> names;
  std::vector<std::vector<double>> act;
  for (const auto& [label, recs] : by) {
    std::vector<double> a(static_cast<size_t>(L) * E, 0.0);
    for (const auto* rec : recs)
      for (int l = 0; l < L; ++l)
        for (int j = 0; j < K; ++j) a[l * E + rec->experts[l * K + j]] += 1.0;
    for (double& x : a) x /= recs.size();
    skills.push_back({{"skill", label}, {"chunks", recs.size()}, {"activation", a}});
    names.push_back(label);
    act.push_back(a);
  }
  routing["skills"] = skills;

  // Label similarity (cosine of the skill-table embeddings) against usage similarity (cosine
  // of the activation vectors) over skill pairs; skills not in the table are left out.
  std::vector<int> table(names.size(), -1);
  for (size_t i = 0; i < names.size(); ++i)
    for (int k = 0; k < v.skill_count(); ++k)
      if (names[i] == v.skill(k).label) table[i] = k;
  std::vector<double> lab, use;
  ordered_json pairs = ordered_json::array();
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size(); ++j) {
      if (table[i] < 0 || table[j] < 0) continue;
      std::vector<double> ui(c.text_dim), uj(c.text_dim);
      for (int d = 0; d < c.text_dim; ++d)
        ui[d] = v.skill(table[i]).embedding[d], uj[d] = v.skill(table[j]).embedding[d];
      lab.push_back(cosine(ui, uj));
      use.push_back(cosine(act[i], act[j]));
      pairs.push_back({{"a", names[i]},
                       {"b", names[j]},
                       {"label_cosine", lab.back()},
                       {"usage_cosine", use.back()}});
    }
  routing["similarity"] = {
      {"pairs", pairs}, {"pearson", pearson(lab, use)}, {"n_pairs", lab.size()}};
  routing["specialisation"] = specialisation_json(s.records(), L, K);
  r["routing"] = routing;
  return r;
}

std::string report_text(const ordered_json& r) {
  std::string out;
  char line[256];
  auto add = [&](const char* fmt, auto... a) {
    std::snprintf(line, sizeof(line), fmt, a...);
    out += line;
  };
  add("model %s, %d chunks, chunk %.3f ms mean, %.3f ms p50, %.3f ms p99\n",
      r["model"]["name"].get<std::string>().c_str(), r["chunks"].get<int>(),
      r["chunk_ms"]["mean"].get<double>(), r["chunk_ms"]["p50"].get<double>(),
      r["chunk_ms"]["p99"].get<double>());
  add("\n%-5s %-6s %9s %10s %9s %6s %6s %8s %9s %9s %9s %9s %6s\n", "layer", "expert", "params",
      "int8/4 B", "scale B", "act.c", "act.a", "tok/call", "total ms", "mean us", "p50 us",
      "p99 us", "share");
  for (const auto& x : r["experts"])
    add("%-5d %-6d %9llu %10llu %9llu %6.3f %6.3f %8.1f %9.3f %9.1f %9.1f %9.1f %5.1f%%\n",
        x["layer"].get<int>(), x["expert"].get<int>(), x["parameters"].get<unsigned long long>(),
        // int8 or int4 data: a file has one or the other for its experts.
        x["int8_bytes"].get<unsigned long long>() + x["int4_bytes"].get<unsigned long long>(),
        x["scale_bytes"].get<unsigned long long>(), x["activation"]["context"].get<double>(),
        x["activation"]["action"].get<double>(), x["tokens_per_call"].get<double>(),
        x["time_us"]["total"].get<double>() / 1e3, x["time_us"]["mean"].get<double>(),
        x["time_us"]["p50"].get<double>(), x["time_us"]["p99"].get<double>(),
        100 * x["chunk_share"].get<double>());
  add("\n%-16s %8s %12s %8s\n", "op", "calls", "ms/chunk", "share");
  for (const auto& o : r["ops"])
    add("%-16s %8llu %12.4f %7.1f%%%s\n", o["op"].get<std::string>().c_str(),
        o["calls"].get<unsigned long long>(), o["per_chunk_ms"].get<double>(),
        100 * o["chunk_share"].get<double>(), o["span"].get<bool>() ? "  (span)" : "");
  const auto& tl = r["timeline"];
  add("\ndenoising timeline: context %.1f us, then steps (mean us):",
      tl["context_mean_us"].get<double>());
  for (const auto& s : tl["step_mean_us"]) add(" %.1f", s.get<double>());
  const auto& m = r["memory"];
  add("\n\nfile %llu bytes:", m["file_bytes"].get<unsigned long long>());
  for (const auto& s : m["sections"])
    add(" %s %llu", s["section"].get<std::string>().c_str(), s["bytes"].get<unsigned long long>());
  add("\narena %llu bytes, %llu touched; peak RSS %.1f MiB\n",
      m["arena"]["bytes"].get<unsigned long long>(),
      m["arena"]["touched_bytes"].get<unsigned long long>(),
      m["process"]["peak_rss_bytes"].get<double>() / 1048576.0);
  add("%-16s %10s %10s %7s\n", "buffer", "size", "high-water", "used");
  for (const auto& b : m["arena"]["buffers"])
    add("%-16s %10llu %10lld %6.1f%%\n", b["name"].get<std::string>().c_str(),
        b["size"].get<unsigned long long>(), b["high_water"].get<long long>(),
        100 * b["used"].get<double>());
  const auto& rt = r["routing"];
  add("\nrouting by %s: %zu skills", rt["grouped_by"].get<std::string>().c_str(),
      rt["skills"].size());
  if (rt["labelled_chunks"].get<int>() > 0)
    add(", predicted-skill accuracy %.1f%%", 100 * rt["skill_accuracy"].get<double>());
  add("; label vs usage similarity: Pearson %.3f over %zu pairs\n",
      rt["similarity"]["pearson"].get<double>(), rt["similarity"]["n_pairs"].get<size_t>());
  const auto& sp = rt["specialisation"];
  if (sp["chunks"].get<int>() > 0) {
    add("specialisation of the action chunk's routing over %d annotated chunks (%zu skills, %zu "
        "verbs):\n",
        sp["chunks"].get<int>(), sp["skills"].get<size_t>(), sp["verbs"].get<size_t>());
    add("  layer  sets  entropy bits  top expert share  NMI skill  NMI verb\n");
    for (const auto& l : sp["layers"])
      add("  %-5d %5zu  %12.3f  %16.3f  %9.3f  %8.3f\n", l["layer"].get<int>(),
          l["distinct_sets"].get<size_t>(), l["set_entropy_bits"].get<double>(),
          l["top_expert_share"].get<double>(), l["nmi_skill"].get<double>(),
          l["nmi_verb"].get<double>());
  }
  return out;
}

}  // namespace smodp::profile
