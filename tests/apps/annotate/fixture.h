// Small LIBERO-layout HDF5 files written with the HDF5 C API, and a fake VLM server process.
#pragma once

#include <string>
#include <vector>

namespace smodp::annotate_test {

struct FixtureFile {
  std::string path;
  std::string instruction;   // stored in data.attrs["problem_info"]
  std::vector<int> lengths;  // one demo per entry
  int image_size = 16;
  double control_freq = 20;  // written as env_args JSON (LIBERO) unless 0
  std::string bddl;          // data.attrs["bddl_file_content"] if not empty
};

void write_fixture(const FixtureFile& f);
// One episode in ALOHA's layout (/observations/images/cam_high and cam_low, /observations/qpos,
// /action, a language_instruction attribute on the root): f.lengths[0] steps, pixel (t, i) of
// cam_high t*7 + i, of cam_low t*7 + i + 100 (mod 256); no control frequency.
void write_aloha_fixture(const FixtureFile& f);

// Runs tests/apps/annotate/<script> (fake_vlm.py, fake_embedder.py) on a free port of
// 127.0.0.1 until destroyed.
class FakeVlm {
 public:
  FakeVlm(const std::string& scenario_json, const std::string& dir,
          const std::string& script = "fake_vlm.py");
  ~FakeVlm();
  std::string endpoint() const { return "http://127.0.0.1:" + std::to_string(port_); }
  // Every request the server saw, one JSON object per line.
  std::vector<std::string> log_lines() const;

 private:
  int pid_ = -1;
  int port_ = 0;
  std::string log_;
};

}  // namespace smodp::annotate_test
