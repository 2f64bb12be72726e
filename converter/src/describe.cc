#include "smodp/converter/describe.h"

#include <cstdio>
#include <map>

#include "smodp/fb/smodp_model_generated.h"
#include "smodp/models/config_json.h"
#include "smodp/models/crc32c.h"
#include "smodp/models/tensors.h"

namespace smodp::converter {
namespace {

using nlohmann::json;

struct Bytes {
  int tensors = 0;
  int64_t parameters = 0;
  uint64_t int8_data = 0, int4_data = 0, scales = 0, f32 = 0;
  uint64_t total() const { return int8_data + int4_data + scales + f32; }
  json to_json() const {
    return {{"tensors", tensors},
            {"parameters", parameters},
            {"bytes", total()},
            {"int8_data_bytes", int8_data},
            {"int4_data_bytes", int4_data},
            {"scale_bytes", scales},
            {"f32_bytes", f32}};
  }
  void add(const runtime::TensorRef& t, int64_t numel) {
    ++tensors;
    parameters += numel;
    scales += 4 * static_cast<uint64_t>(t.scale_count());
    if (t.type == runtime::TensorType::kI8)
      int8_data += t.data_bytes;
    else if (t.type == runtime::TensorType::kI4)
      int4_data += t.data_bytes;
    else
      f32 += t.data_bytes;
  }
};

const char* dtype_name(runtime::TensorType t) {
  switch (t) {
    case runtime::TensorType::kI8:
      return "int8";
    case runtime::TensorType::kI4:
      return "int4";
    default:
      return "f32";
  }
}

std::string str(const flatbuffers::String* s) {
  return s ? s->str() : std::string();
}

std::string human(uint64_t b) {
  char buf[32];
  if (b >= (1ull << 30))
    std::snprintf(buf, sizeof(buf), "%.2f GiB", b / double(1ull << 30));
  else if (b >= (1ull << 20))
    std::snprintf(buf, sizeof(buf), "%.2f MiB", b / double(1ull << 20));
  else if (b >= 1024)
    std::snprintf(buf, sizeof(buf), "%.1f KiB", b / 1024.0);
  else
    std::snprintf(buf, sizeof(buf), "%llu B", static_cast<unsigned long long>(b));
  return buf;
}

}  // namespace

json describe_model(const runtime::ModelView& m, const DescribeOptions& opts) {
  const auto& cfg = m.config();
  const auto specs = models::tensor_list(cfg);
  json r;
  r["file_bytes"] = m.file_bytes();
  r["format_version"] = m.flatbuffer()->format_version();
  r["config"] = json::parse(models::config_to_json(cfg, -1));
  r["parameters"] = models::parameter_count(cfg);
  r["tensor_count"] = m.tensor_count();

  Bytes all;
  std::map<int, Bytes> modules;
  std::map<std::pair<int, int>, Bytes> experts;
  json tensors = json::array();
  for (int i = 0; i < m.tensor_count(); ++i) {
    const auto t = m.tensor(i);
    const auto& s = specs[static_cast<size_t>(i)];
    all.add(t, s.numel());
    modules[static_cast<int>(s.module)].add(t, s.numel());
    if (s.is_expert()) experts[{s.layer, s.expert}].add(t, s.numel());
    if (opts.tensors) {
      json e = {{"name", t.name},
                {"dtype", dtype_name(t.type)},
                {"shape", std::vector<int64_t>(s.shape, s.shape + s.rank)},
                {"role", models::to_string(s.role)},
                {"module", models::to_string(s.module)},
                {"bytes", t.data_bytes + 4 * t.scale_count()},
                // Tells which tensors two model files share, e.g. frozen experts after a
                // transfer: the same values give the same CRC.
                {"data_crc32c", models::crc32c(0, t.data, t.data_bytes)}};
      if (t.quantized()) {
        e["row_stride"] = t.row_stride;
        e["max_abs_error"] = t.max_abs_error;
        e["rel_l2_error"] = t.rel_l2_error;
      }
      tensors.push_back(e);
    }
  }
  r["weight_bytes"] = all.total();
  r["weights"] = all.to_json();
  json mods = json::array();
  for (const auto& [mod, b] : modules) {
    json e = b.to_json();
    e["module"] = models::to_string(static_cast<models::Module>(mod));
    mods.push_back(e);
  }
  r["modules"] = mods;
  json ex = json::array();
  for (const auto& [key, b] : experts) {
    json e = b.to_json();
    e["layer"] = key.first;
    e["expert"] = key.second;
    ex.push_back(e);
  }
  r["experts"] = ex;

  const auto& plan = m.plan();
  json bufs = json::array();
  for (int i = 0; i < plan.count; ++i)
    bufs.push_back({{"name", plan.buffers[i].name},
                    {"offset", plan.buffers[i].offset},
                    {"size", plan.buffers[i].size}});
  r["arena_bytes"] = plan.arena_bytes;
  r["plan"] = {
      {"planner_version", plan.planner_version}, {"alignment", plan.alignment}, {"buffers", bufs}};

  json tasks = json::array();
  for (int i = 0; i < m.task_count(); ++i)
    tasks.push_back({{"name", m.task(i).name}, {"instruction", m.task(i).instruction}});
  r["tasks"] = tasks;
  json skills = json::array();
  for (int i = 0; i < m.skill_count(); ++i) skills.push_back(m.skill(i).label);
  r["skills"] = skills;

  const fb::Model* fm = m.flatbuffer();
  if (const auto* p = fm->provenance())
    r["provenance"] = {{"source_sha256", str(p->source_sha256())},
                       {"source_name", str(p->source_name())},
                       {"tool", str(p->tool())},
                       {"tool_version", str(p->tool_version())},
                       {"created_utc", str(p->created_utc())},
                       {"quantize", str(p->quantize())}};
  else
    r["provenance"] = nullptr;
  if (const auto* q = fm->quant())
    r["quantization"] = {
        {"tensors_quantized", q->tensors_quantized()}, {"tensors_int4", q->tensors_int4()},
        {"max_abs_error", q->max_abs_error()},         {"max_rel_l2_error", q->max_rel_l2_error()},
        {"mean_rel_l2_error", q->mean_rel_l2_error()}, {"f32_bytes", q->f32_bytes()},
        {"file_weight_bytes", q->file_weight_bytes()}};
  else
    r["quantization"] = nullptr;
  char crc[16];
  std::snprintf(crc, sizeof(crc), "0x%08x", fm->file_crc());
  r["file_crc"] = crc;
  r["checksums"] = opts.checksums;
  if (opts.tensors) r["tensors"] = tensors;
  return r;
}

std::string describe_text(const json& r) {
  std::string o;
  char line[512];
  auto add = [&](const char* fmt, auto... args) {
    std::snprintf(line, sizeof(line), fmt, args...);
    o += line;
  };
  const json& c = r["config"];
  add("model        %s (format %d)\n", c["name"].get<std::string>().c_str(),
      r["format_version"].get<int>());
  add("config       D=%d L=%d heads=%d E=%d k=%d F=%d H=%d A=%d views=%d image=%d text_dim=%d "
      "routing=%s attention=%s\n",
      c["d_model"].get<int>(), c["n_layers"].get<int>(), c["n_heads"].get<int>(),
      c["n_experts"].get<int>(), c["top_k"].get<int>(), c["expert_hidden"].get<int>(),
      c["horizon"].get<int>(), c["action_dim"].get<int>(), c["n_views"].get<int>(),
      c["image_size"].get<int>(), c["text_dim"].get<int>(), c["routing"].get<std::string>().c_str(),
      c["attention"].get<std::string>().c_str());
  add("parameters   %lld in %d tensors\n", r["parameters"].get<long long>(),
      r["tensor_count"].get<int>());
  add("file         %s (%llu bytes), weights %s\n", human(r["file_bytes"].get<uint64_t>()).c_str(),
      r["file_bytes"].get<unsigned long long>(), human(r["weight_bytes"].get<uint64_t>()).c_str());
  add("checksums    %s (file CRC-32C %s)\n", r["checksums"].get<std::string>().c_str(),
      r["file_crc"].get<std::string>().c_str());
  // The int4 column only for files that have int4 tensors: int8 files print as they always did.
  const bool int4 = r["weights"]["int4_data_bytes"].get<uint64_t>() > 0;
  auto quant_columns = [&](const json& e) {
    std::string c = human(e["int8_data_bytes"].get<uint64_t>());
    c.insert(0, c.size() < 12 ? 12 - c.size() : 0, ' ');
    if (int4) {
      std::string c4 = human(e["int4_data_bytes"].get<uint64_t>());
      c += " " + std::string(c4.size() < 12 ? 12 - c4.size() : 0, ' ') + c4;
    }
    return c;
  };
  const std::string int4_head = int4 ? "    int4 data" : "";
  add("\n%-20s %8s %13s %12s%s %12s %12s\n", "module", "tensors", "parameters", "int8 data",
      int4_head.c_str(), "scales", "f32 data");
  for (const auto& m : r["modules"])
    add("%-20s %8d %13lld %s %12s %12s\n", m["module"].get<std::string>().c_str(),
        m["tensors"].get<int>(), m["parameters"].get<long long>(), quant_columns(m).c_str(),
        human(m["scale_bytes"].get<uint64_t>()).c_str(),
        human(m["f32_bytes"].get<uint64_t>()).c_str());
  if (!r["experts"].empty()) {
    add("\n%-14s %13s %12s%s %12s %12s\n", "layer/expert", "parameters", "int8 data",
        int4_head.c_str(), "scales", "f32 data");
    for (const auto& e : r["experts"]) {
      char key[32];
      std::snprintf(key, sizeof(key), "%d/%d", e["layer"].get<int>(), e["expert"].get<int>());
      add("%-14s %13lld %s %12s %12s\n", key, e["parameters"].get<long long>(),
          quant_columns(e).c_str(), human(e["scale_bytes"].get<uint64_t>()).c_str(),
          human(e["f32_bytes"].get<uint64_t>()).c_str());
    }
  }
  add("\narena        %s (%llu bytes), planner v%u, %zu buffers\n",
      human(r["arena_bytes"].get<uint64_t>()).c_str(), r["arena_bytes"].get<unsigned long long>(),
      r["plan"]["planner_version"].get<unsigned>(), r["plan"]["buffers"].size());
  for (const auto& b : r["plan"]["buffers"])
    add("  %-18s @%12llu  %s\n", b["name"].get<std::string>().c_str(),
        b["offset"].get<unsigned long long>(), human(b["size"].get<uint64_t>()).c_str());
  add("\ntasks        %zu\n", r["tasks"].size());
  for (const auto& t : r["tasks"])
    add("  %-20s %s\n", t["name"].get<std::string>().c_str(),
        t["instruction"].get<std::string>().c_str());
  add("skills       %zu\n", r["skills"].size());
  for (const auto& s : r["skills"]) add("  %s\n", s.get<std::string>().c_str());
  if (!r["provenance"].is_null()) {
    const json& p = r["provenance"];
    add("\nprovenance   %s %s, %s, quantize=%s\n", p["tool"].get<std::string>().c_str(),
        p["tool_version"].get<std::string>().c_str(), p["created_utc"].get<std::string>().c_str(),
        p["quantize"].get<std::string>().c_str());
    add("source       %s sha256:%s\n", p["source_name"].get<std::string>().c_str(),
        p["source_sha256"].get<std::string>().c_str());
  }
  if (!r["quantization"].is_null()) {
    const json& q = r["quantization"];
    const int n4 = q["tensors_int4"].get<int>(), n8 = q["tensors_quantized"].get<int>() - n4;
    std::string counts = n8 > 0 || n4 == 0 ? std::to_string(n8) + " int8" : "";
    if (n4 > 0) counts += (counts.empty() ? "" : " and ") + std::to_string(n4) + " int4";
    counts += " tensors";
    if (n4 > 0) counts += " (int4: a scale per 32 inputs)";
    add("quantization %s, max abs error %.3g, rel L2 error max %.3g mean %.3g, "
        "weights %s as f32 -> %s in the file\n",
        counts.c_str(), q["max_abs_error"].get<double>(), q["max_rel_l2_error"].get<double>(),
        q["mean_rel_l2_error"].get<double>(), human(q["f32_bytes"].get<uint64_t>()).c_str(),
        human(q["file_weight_bytes"].get<uint64_t>()).c_str());
  }
  if (r.contains("tensors")) {
    add("\n%-40s %-5s %-18s %12s\n", "tensor", "dtype", "shape", "bytes");
    for (const auto& t : r["tensors"]) {
      std::string shape = "[";
      for (size_t i = 0; i < t["shape"].size(); ++i)
        shape += (i ? ", " : "") + std::to_string(t["shape"][i].get<long long>());
      shape += "]";
      add("%-40s %-5s %-18s %12llu\n", t["name"].get<std::string>().c_str(),
          t["dtype"].get<std::string>().c_str(), shape.c_str(),
          t["bytes"].get<unsigned long long>());
    }
  }
  return o;
}

}  // namespace smodp::converter
