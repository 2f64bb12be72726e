// `smodp annotate`: the two-stage VLM annotation loop with retries, resume and a worker pool.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "internal.h"
#include "prompts.h"
#include "smodp/annotate/annotate.h"
#include "smodp/models/atomic_file.h"

namespace smodp::annotate {
namespace {

using nlohmann::json;

// Object lists from --objects: a list for every task, or an object keyed by task instruction
// or file stem (and "*" for the rest), each value a list of names or one comma-separated string.
class ObjectLists {
 public:
  explicit ObjectLists(const std::string& path) {
    if (path.empty()) return;
    std::ifstream in(path);
    if (!in) throw AnnotateError(path + ": cannot open the objects file");
    std::stringstream ss;
    ss << in.rdbuf();
    const json j = json::parse(ss.str(), nullptr, false);
    if (j.is_discarded()) throw AnnotateError(path + ": not valid JSON");
    if (j.is_array() || j.is_string()) {
      by_key_["*"] = names(j, path);
    } else if (j.is_object()) {
      for (auto it = j.begin(); it != j.end(); ++it) by_key_[it.key()] = names(it.value(), path);
    } else {
      throw AnnotateError(path + ": expected a list of object names or an object of lists");
    }
  }

  std::vector<std::string> lookup(const DemoInfo& d) const {
    const std::string stem = std::filesystem::path(d.file).stem().string();
    for (const std::string& k : {d.task, stem, std::string("*")}) {
      auto it = by_key_.find(k);
      if (it != by_key_.end()) return it->second;
    }
    return d.objects;
  }

 private:
  static std::vector<std::string> names(const json& v, const std::string& path) {
    std::vector<std::string> out;
    if (v.is_string()) {
      std::stringstream ss(v.get<std::string>());
      std::string item;
      while (std::getline(ss, item, ',')) {
        const size_t b = item.find_first_not_of(' '), e = item.find_last_not_of(' ');
        if (b != std::string::npos) out.push_back(item.substr(b, e - b + 1));
      }
      return out;
    }
    if (!v.is_array()) throw AnnotateError(path + ": object lists must be lists of strings");
    for (const json& s : v) {
      if (!s.is_string()) throw AnnotateError(path + ": object names must be strings");
      out.push_back(s.get<std::string>());
    }
    return out;
  }
  std::map<std::string, std::vector<std::string>> by_key_;
};

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) out += (i ? sep : "") + v[i];
  return out;
}

std::string skill_list(const SkillAnnotation& t) {
  std::vector<std::string> parts;
  for (const SkillSegment& s : t.skills)
    parts.push_back(std::to_string(s.number) + ". \"" + s.description + "\"");
  return join(parts, ", ");
}

bool retryable_status(long status) {
  return status == 0 || status == 408 || status == 409 || status == 429 || status >= 500;
}

struct Job {
  int demo = 0;  // index into the demo list
  int stage = 1;
};

class Annotator {
 public:
  Annotator(const AnnotateOptions& opts, std::vector<DemoInfo> demos)
      : opts_(opts),
        demos_(std::move(demos)),
        objects_(opts.objects_path),
        url_(detail::chat_completions_url(opts.endpoint)) {}

  AnnotateResult run() {
    std::error_code ec;
    if (std::filesystem::exists(opts_.out_path, ec)) done_ = read_annotation_file(opts_.out_path);
    result_.demos.resize(demos_.size());
    std::map<std::string, std::vector<int>> by_task;
    std::vector<std::string> task_order;
    for (size_t i = 0; i < demos_.size(); ++i) {
      const DemoInfo& d = demos_[i];
      DemoOutcome& o = result_.demos[i];
      o.key = d.key;
      o.task = d.task;
      if (!by_task.count(d.task)) task_order.push_back(d.task);
      by_task[d.task].push_back(static_cast<int>(i));
    }
    // Resume: a task whose demos are already in the file has its template there (the first
    // such demo in data order; stage 2 made them all carry the same descriptions).
    for (const std::string& task : task_order) {
      for (int i : by_task[task]) {
        auto it = done_.find(demos_[i].key);
        if (it == done_.end()) continue;
        if (!result_.templates.count(task)) {
          result_.templates[task] = it->second;
          result_.template_demo[task] = demos_[i].key;
        }
        DemoOutcome& o = result_.demos[i];
        o.status = "resumed";
        o.stage = result_.template_demo[task] == demos_[i].key ? 1 : 2;
        ++result_.resumed;
      }
      std::vector<int>& waiting = waiting_[task];
      for (int i : by_task[task])
        if (result_.demos[i].status.empty()) waiting.push_back(i);
      if (waiting.empty()) continue;
      if (result_.templates.count(task)) {
        for (int i : waiting) queue_.push_back({i, 2});
        waiting.clear();
      } else {
        queue_.push_back({waiting.front(), 1});
        waiting.erase(waiting.begin());
      }
    }
    todo_ = static_cast<int>(queue_.size());
    for (auto& [t, w] : waiting_) todo_ += static_cast<int>(w.size());
    if (opts_.verbose)
      std::fprintf(stderr, "annotate: %zu demos in %zu tasks, %d already annotated, %d to do\n",
                   demos_.size(), task_order.size(), result_.resumed, todo_);

    std::vector<std::thread> workers;
    const int n = std::max(1, std::min(opts_.concurrency, std::max(1, todo_)));
    for (int i = 0; i < n; ++i) workers.emplace_back([this] { work(); });
    for (auto& w : workers) w.join();
    if (write_error_) std::rethrow_exception(write_error_);
    if (!opts_.report_path.empty()) {
      try {
        models::write_file_atomic(opts_.report_path, report_to_json(result_, opts_) + "\n");
      } catch (const models::FileWriteError& e) {
        throw AnnotateError(std::string("cannot write the report: ") + e.what());
      }
    }
    return result_;
  }

 private:
  void work() {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      cv_.wait(lock, [this] { return !queue_.empty() || in_flight_ == 0; });
      if (queue_.empty()) return;  // nothing queued and nobody can queue more
      const Job job = queue_.front();
      queue_.pop_front();
      ++in_flight_;
      const DemoInfo& d = demos_[job.demo];
      SkillAnnotation templ;
      if (job.stage == 2) templ = result_.templates.at(d.task);
      lock.unlock();
      DemoOutcome o = result_.demos[job.demo];
      o.stage = job.stage;
      SkillAnnotation a;
      try {
        a = annotate_one(d, job.stage == 2 ? &templ : nullptr, &o);
        o.status = "ok";
      } catch (const std::exception& e) {
        o.status = "failed";
        o.error = e.what();
      }
      lock.lock();
      finish(job, o, a);
      --in_flight_;
      cv_.notify_all();
    }
  }

  // Called with the lock held.
  void finish(const Job& job, const DemoOutcome& o, const SkillAnnotation& a) {
    const DemoInfo& d = demos_[job.demo];
    result_.demos[job.demo] = o;
    ++finished_;
    if (o.status == "ok") {
      ++result_.ok;
      done_[d.key] = a;
      try {
        write_annotation_file(done_, opts_.out_path);
      } catch (...) {
        if (!write_error_) write_error_ = std::current_exception();
      }
      if (job.stage == 1) {
        result_.templates[d.task] = a;
        result_.template_demo[d.task] = d.key;
        for (int i : waiting_[d.task]) queue_.push_back({i, 2});
        waiting_[d.task].clear();
      }
    } else {
      ++result_.failed;
      if (job.stage == 1) {
        // Without the skills of the first demo the others cannot be segmented consistently;
        // a later run (resume) tries the discovery again.
        for (int i : waiting_[d.task]) {
          DemoOutcome& s = result_.demos[i];
          s.status = "skipped";
          s.stage = 2;
          s.error = "no skill template for this task: discovery on " + d.key + " failed";
          ++result_.skipped;
          ++finished_;
        }
        waiting_[d.task].clear();
      }
    }
    if (opts_.verbose) {
      std::fprintf(stderr, "annotate: [%d/%d] %s stage %d: %s", finished_, todo_, d.key.c_str(),
                   job.stage, o.status.c_str());
      if (o.status == "ok")
        std::fprintf(stderr, " (%d skills, %d answer%s)\n", a.task_skill_count, o.answers,
                     o.answers == 1 ? "" : "s");
      else
        std::fprintf(stderr, ": %s\n", o.error.c_str());
    }
  }

  json user_content(const DemoInfo& d, const SkillAnnotation* templ, double duration) const {
    const auto objects = objects_.lookup(d);
    const std::string object_str = objects.empty() ? "not listed" : join(objects, ", ");
    std::map<std::string, std::string> vals = {{"task_name", d.task},
                                               {"object_list_str", object_str},
                                               {"time_length", detail::format_seconds(duration)}};
    if (templ) {
      vals["skill_count"] = std::to_string(templ->skills.size());
      vals["skill_description"] = skill_list(*templ);
    }
    const std::string prompt =
        detail::fill_prompt(templ ? prompts::kSegmentation : prompts::kDiscovery, vals);
    const auto frames = read_frames(d, opts_.read, opts_.downsample);
    const double interval = opts_.downsample / d.control_freq;
    const std::string note = detail::fill_prompt(
        prompts::kFrameNote,
        {{"frame_count", std::to_string(frames.size())},
         {"frame_interval", detail::format_seconds(interval)},
         {"last_frame_time", detail::format_seconds(interval * (frames.size() - 1))}});
    json content = json::array();
    content.push_back({{"type", "text"}, {"text", prompt}});
    content.push_back({{"type", "text"}, {"text", note}});
    const std::string mime = opts_.image_format == "png" ? "image/png" : "image/jpeg";
    for (const auto& f : frames) {
      const auto bytes = detail::encode_frame(f.data(), d.image_size, opts_.image_format,
                                              opts_.jpeg_quality, opts_.rotate180);
      content.push_back({{"type", "image_url"},
                         {"image_url",
                          {{"url", "data:" + mime + ";base64," +
                                       detail::base64_encode(bytes.data(), bytes.size())}}}});
    }
    return content;
  }

  // One request, with retries of failed HTTP calls; returns the answer text.
  std::string ask(const json& body, DemoOutcome* o) const {
    const std::string text = body.dump();
    double delay = opts_.backoff_s;
    for (int attempt = 0;; ++attempt) {
      ++o->requests;
      const detail::HttpResponse r =
          detail::http_post_json(url_, text, opts_.api_key, opts_.timeout_s);
      std::string problem;
      bool retry = true;
      if (r.status == 200) {
        try {
          return detail::completion_text(r.body);
        } catch (const AnnotateError& e) {
          problem = e.what();
        }
      } else if (r.status == 0) {
        problem = r.timed_out ? "no answer within " + detail::format_seconds(opts_.timeout_s) +
                                    " s (timeout)"
                              : "request failed: " + r.error;
      } else {
        problem = "HTTP " + std::to_string(r.status) + ": " + r.body.substr(0, 300);
        retry = retryable_status(r.status);
      }
      o->problems.push_back("request " + std::to_string(o->requests) + ": " + problem);
      if (!retry || attempt >= opts_.retries)
        throw AnnotateError(problem +
                            (retry ? " (after " + std::to_string(attempt + 1) + " requests)" : ""));
      std::this_thread::sleep_for(std::chrono::duration<double>(delay));
      delay = std::min(delay * 2, 60.0);
    }
  }

  SkillAnnotation annotate_one(const DemoInfo& d, const SkillAnnotation* templ,
                               DemoOutcome* o) const {
    const double duration = rounded_duration(d.length, d.control_freq);
    json messages = json::array();
    messages.push_back({{"role", "system"}, {"content", prompts::kSystem}});
    messages.push_back({{"role", "user"}, {"content", user_content(d, templ, duration)}});
    std::string last;
    for (int answer = 0; answer <= opts_.retries; ++answer) {
      json body = {{"model", opts_.model}, {"messages", messages}, {"temperature", 0}};
      if (opts_.max_tokens > 0) body["max_tokens"] = opts_.max_tokens;
      const std::string text = ask(body, o);
      ++o->answers;
      std::vector<std::string> problems;
      try {
        SkillAnnotation a = parse_answer(text);
        if (accept_annotation(&a, duration, templ, &problems)) return a;
      } catch (const AnnotateError& e) {
        problems = {e.what()};
      }
      last = join(problems, "; ");
      o->problems.push_back("answer " + std::to_string(o->answers) + ": " + last);
      // The conversation goes on: the model sees its answer and what was wrong with it.
      messages.push_back({{"role", "assistant"}, {"content", text}});
      messages.push_back({{"role", "user"},
                          {"content", detail::fill_prompt(prompts::kRetry, {{"problems", last}})}});
    }
    throw AnnotateError("no valid answer in " + std::to_string(o->answers) +
                        " answers; last problem: " + last);
  }

  const AnnotateOptions& opts_;
  const std::vector<DemoInfo> demos_;
  const ObjectLists objects_;
  const std::string url_;

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> queue_;
  std::map<std::string, std::vector<int>> waiting_;  // task -> demos waiting for its template
  int in_flight_ = 0, todo_ = 0, finished_ = 0;
  AnnotationFile done_;
  AnnotateResult result_;
  std::exception_ptr write_error_;
};

}  // namespace

AnnotateResult annotate(const AnnotateOptions& opts) {
  if (opts.endpoint.empty()) throw AnnotateError("--endpoint is required");
  if (opts.model.empty()) throw AnnotateError("--model is required");
  if (opts.downsample < 1) throw AnnotateError("--downsample must be at least 1");
  if (opts.retries < 0) throw AnnotateError("--retries must not be negative");
  if (opts.concurrency < 1) throw AnnotateError("--concurrency must be at least 1");
  if (!(opts.timeout_s > 0)) throw AnnotateError("--timeout must be positive");
  if (opts.image_format != "jpeg" && opts.image_format != "png")
    throw AnnotateError("--image-format must be jpeg or png");
  if (opts.out_path.empty()) throw AnnotateError("--out is required");
  auto demos = list_demos(expand_demo_paths(opts.data), opts.read);
  return Annotator(opts, std::move(demos)).run();
}

std::string report_to_json(const AnnotateResult& r, const AnnotateOptions& opts) {
  json tasks = json::array();
  for (const auto& [task, t] : r.templates) {
    json skills = json::array();
    for (const SkillSegment& s : t.skills) skills.push_back(s.description);
    tasks.push_back({{"task", task},
                     {"template_demo", r.template_demo.at(task)},
                     {"skill_count", t.task_skill_count},
                     {"skills", skills}});
  }
  json demos = json::array();
  for (const DemoOutcome& o : r.demos)
    demos.push_back({{"key", o.key},
                     {"task", o.task},
                     {"stage", o.stage},
                     {"status", o.status},
                     {"requests", o.requests},
                     {"answers", o.answers},
                     {"problems", o.problems},
                     {"error", o.error}});
  json j = {{"endpoint", opts.endpoint},
            {"model", opts.model},
            {"annotations", opts.out_path},
            {"downsample", opts.downsample},
            {"summary",
             {{"demos", r.demos.size()},
              {"ok", r.ok},
              {"resumed", r.resumed},
              {"failed", r.failed},
              {"skipped", r.skipped}}},
            {"tasks", tasks},
            {"demos", demos}};
  return j.dump(2);
}

}  // namespace smodp::annotate
