// Faults that lose nothing (docs/reliability.md): the real `smodp convert`, `smodp sim collect`
// and `smodp train` processes killed with SIGKILL at seeded random moments, or run out of disk
// space, leave either the previous output or the complete new one, never a truncated file that
// a later command would load.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "smodp/trainer/data.h"

namespace smodp::faults {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::string fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("smodp_faults_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

struct Child {
  pid_t pid = -1;
  std::string log;  // stdout and stderr
};

// Starts the tool in its own process group, so a kill reaches the workers `sim collect` forks
// as well, the way a terminal's kill of a job does. file_limit > 0: RLIMIT_FSIZE in bytes, with
// SIGXFSZ ignored so a write beyond it fails with EFBIG, as on a full disk.
Child spawn(const std::vector<std::string>& args, const std::string& log, long file_limit = 0) {
  Child c;
  c.log = log;
  c.pid = fork();
  if (c.pid == 0) {
    setpgid(0, 0);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    if (file_limit > 0) {
      signal(SIGXFSZ, SIG_IGN);
      const rlimit r{static_cast<rlim_t>(file_limit), static_cast<rlim_t>(file_limit)};
      setrlimit(RLIMIT_FSIZE, &r);
    }
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  setpgid(c.pid, c.pid);  // also from here: the kill below may come before the child runs
  return c;
}

int wait_exit(const Child& c) {
  int status = 0;
  waitpid(c.pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Kills the process group after `delay`; true if the tool was still running then.
bool kill_after(const Child& c, std::chrono::microseconds delay) {
  std::this_thread::sleep_for(delay);
  int status = 0;
  const bool running = waitpid(c.pid, &status, WNOHANG) == 0;
  kill(-c.pid, SIGKILL);
  if (running) waitpid(c.pid, &status, 0);
  // The group's other members (collect's workers) are reaped by init once they die; wait until
  // none is left, so the next round does not race them for the same files.
  for (int i = 0; i < 2000 && kill(-c.pid, 0) == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return running;
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::vector<std::string> temp_files(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().string().find(".tmp") != std::string::npos) out.push_back(e.path().string());
  return out;
}

// A small tmpfs, so "the disk is full" is the real ENOSPC; where this process may not mount
// (not root, a container without the capability) the tests use RLIMIT_FSIZE instead.
class SmallDisk {
 public:
  SmallDisk(const std::string& dir, size_t bytes) : dir_(dir) {
    fs::create_directories(dir);
    mounted_ =
        ::mount("tmpfs", dir.c_str(), "tmpfs", 0, ("size=" + std::to_string(bytes)).c_str()) == 0;
  }
  ~SmallDisk() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }

 private:
  std::string dir_;
  bool mounted_ = false;
};

class Faults : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fresh_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  std::string dir_;
};

// Converts the same checkpoint again and again over a previous model, killed at seeded random
// moments across the whole run: the output is always byte for byte the old model or the new.
TEST_F(Faults, ConvertKilledAtRandomMomentsLeavesTheOldOrTheNewModel) {
  const std::string ckpt = dir_ + "/tiny.safetensors", out = dir_ + "/policy.smodp";
  ASSERT_EQ(wait_exit(spawn({SMODP_CLI, "init", "--config", "tiny", "--seed", "4", "-o", ckpt},
                            dir_ + "/init.log")),
            0);
  auto convert = [&](const std::string& to, const std::string& stamp) {
    return std::vector<std::string>{SMODP_CLI, "convert", ckpt, "-o", to, "--created-utc", stamp};
  };
  ASSERT_EQ(wait_exit(spawn(convert(dir_ + "/old.smodp", "2026-01-01T00:00:00Z"), dir_ + "/o.log")),
            0);
  const auto t0 = Clock::now();
  ASSERT_EQ(wait_exit(spawn(convert(dir_ + "/new.smodp", "2026-02-02T00:00:00Z"), dir_ + "/n.log")),
            0);
  const double run_s = seconds_since(t0);
  const std::string old_bytes = slurp(dir_ + "/old.smodp"), new_bytes = slurp(dir_ + "/new.smodp");
  ASSERT_NE(old_bytes, new_bytes);

  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> when(0.0, 1.1 * run_s);
  int killed = 0, old_seen = 0, new_seen = 0;
  for (int round = 0; round < 12; ++round) {
    fs::copy_file(dir_ + "/old.smodp", out, fs::copy_options::overwrite_existing);
    const Child c = spawn(convert(out, "2026-02-02T00:00:00Z"), dir_ + "/kill.log");
    const auto delay = std::chrono::microseconds(static_cast<int64_t>(when(rng) * 1e6));
    killed += kill_after(c, delay);
    const std::string now = slurp(out);
    ASSERT_TRUE(now == old_bytes || now == new_bytes)
        << "round " << round << ": " << now.size() << " bytes, neither model";
    old_seen += now == old_bytes;
    new_seen += now == new_bytes;
  }
  std::printf("convert: %d of 12 runs killed; old model left %d times, new %d times\n", killed,
              old_seen, new_seen);
  EXPECT_GT(killed, 0) << "every run finished before its kill: the test did not test anything";
}

// The demos of every HDF5 file the collection left, compared with the uninterrupted run's.
void expect_complete_or_absent(const std::string& dir, const std::string& ref, int round) {
  for (const auto& e : fs::directory_iterator(ref)) {
    const std::string name = e.path().filename().string();
    const std::string got = dir + "/" + name;
    if (!fs::exists(got)) continue;
    if (e.path().extension() == ".hdf5") {
      trainer::DataOptions o;
      std::vector<trainer::Demo> a, b;
      ASSERT_NO_THROW(a = trainer::read_demo_file(got, o, nullptr))
          << "round " << round << ": " << name << " exists but does not load";
      b = trainer::read_demo_file(e.path().string(), o, nullptr);
      ASSERT_EQ(a.size(), b.size()) << "round " << round << ": " << name;
      for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(a[i].actions, b[i].actions) << name << " demo " << i;
        EXPECT_EQ(a[i].views, b[i].views) << name << " demo " << i;
      }
    } else if (e.path().extension() == ".json") {
      EXPECT_EQ(nlohmann::json::parse(slurp(got), nullptr, false),
                nlohmann::json::parse(slurp(e.path().string())))
          << "round " << round << ": " << name;
    }
  }
}

// Two tasks, two demos each, in two worker processes; 16 px images unless the trainer reads
// them (its tiny config has 64 px cameras).
std::vector<std::string> collect_args(const std::string& out, const std::string& px = "16") {
  return {SMODP_CLI, "sim",   "collect", "--suite",   "multi", "--demos",      "2",
          "--tasks", "0",     "1",       "--workers", "2",     "--image-size", px,
          "--quiet", "--out", out};
}

TEST_F(Faults, SimCollectKilledAtRandomMomentsLeavesOnlyCompleteFiles) {
  const std::string ref = dir_ + "/ref";
  const auto t0 = Clock::now();
  ASSERT_EQ(wait_exit(spawn(collect_args(ref), dir_ + "/ref.log")), 0) << slurp(dir_ + "/ref.log");
  const double run_s = seconds_since(t0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> when(0.0, run_s);
  int killed = 0;
  for (int round = 0; round < 5; ++round) {
    // Into the same directory each time: a later round's kill must not spoil what an earlier
    // round completed.
    const std::string out = dir_ + "/killed";
    const Child c = spawn(collect_args(out), dir_ + "/kill.log");
    killed += kill_after(c, std::chrono::microseconds(static_cast<int64_t>(when(rng) * 1e6)));
    expect_complete_or_absent(out, ref, round);
  }
  std::printf("sim collect: %d of 5 runs killed\n", killed);
  EXPECT_GT(killed, 0);
  // The collection run to completion over the debris of the killed ones is the reference.
  ASSERT_EQ(wait_exit(spawn(collect_args(dir_ + "/killed"), dir_ + "/last.log")), 0);
  expect_complete_or_absent(dir_ + "/killed", ref, 5);
  for (const auto& e : fs::directory_iterator(ref))
    EXPECT_TRUE(fs::exists(dir_ + "/killed/" + e.path().filename().string()));
}

// Out of disk space: the command fails naming the file and the reason, the previous output is
// untouched and no partial or temporary file is left.
struct FullDisk {
  std::string dir;  // where the command writes
  long limit = 0;   // RLIMIT_FSIZE for the command, 0 with the tmpfs
  std::string why;  // the message the OS gives
};

// disk_bytes: the tmpfs's size; file_bytes: the largest file without it.
FullDisk full_disk(const std::string& base, size_t disk_bytes, size_t file_bytes,
                   std::unique_ptr<SmallDisk>* disk) {
  FullDisk f;
  f.dir = base + "/disk";
  *disk = std::make_unique<SmallDisk>(f.dir, disk_bytes);
  if ((*disk)->mounted()) {
    f.why = "No space left on device";
  } else {
    f.limit = static_cast<long>(file_bytes);
    f.why = "File too large";
  }
  std::printf("full disk: %s\n", (*disk)->mounted() ? "tmpfs" : "RLIMIT_FSIZE");
  return f;
}

TEST_F(Faults, ConvertOnAFullDiskFailsClearlyAndKeepsTheOldModel) {
  const std::string ckpt = dir_ + "/tiny.safetensors";
  ASSERT_EQ(wait_exit(spawn({SMODP_CLI, "init", "--config", "tiny", "-o", ckpt}, dir_ + "/i.log")),
            0);
  ASSERT_EQ(
      wait_exit(spawn({SMODP_CLI, "convert", ckpt, "-o", dir_ + "/old.smodp"}, dir_ + "/c.log")),
      0);
  const std::string old_bytes = slurp(dir_ + "/old.smodp");
  // Room for the old model and half the new one.
  std::unique_ptr<SmallDisk> disk;
  const FullDisk f =
      full_disk(dir_, old_bytes.size() + old_bytes.size() / 2, old_bytes.size() / 2, &disk);
  const std::string out = f.dir + "/policy.smodp";
  fs::copy_file(dir_ + "/old.smodp", out);
  const Child c = spawn({SMODP_CLI, "convert", ckpt, "-o", out}, dir_ + "/full.log", f.limit);
  EXPECT_NE(wait_exit(c), 0);
  const std::string log = slurp(c.log);
  EXPECT_NE(log.find(out + ": write failed: " + f.why), std::string::npos) << log;
  EXPECT_EQ(slurp(out), old_bytes);
  EXPECT_TRUE(temp_files(f.dir).empty());
}

TEST_F(Faults, SimCollectOnAFullDiskFailsClearlyAndLeavesNoPartialFile) {
  std::unique_ptr<SmallDisk> disk;
  const FullDisk f = full_disk(dir_, 96 * 1024, 96 * 1024, &disk);  // each task's file is ~150 KiB
  const Child c = spawn(collect_args(f.dir + "/data"), dir_ + "/full.log", f.limit);
  EXPECT_NE(wait_exit(c), 0);
  const std::string log = slurp(c.log);
  EXPECT_NE(log.find("sim collect: "), std::string::npos) << log;
  EXPECT_NE(log.find("a worker failed"), std::string::npos) << log;
  // The disk holds less than one task's file, so nothing may be committed.
  for (const auto& e : fs::directory_iterator(f.dir + "/data")) {
    std::string loads = "loads";
    try {
      trainer::read_demo_file(e.path().string(), trainer::DataOptions{}, nullptr);
    } catch (const std::exception& x) {
      loads = x.what();
    }
    ADD_FAILURE() << "left behind: " << e.path() << " (" << fs::file_size(e.path()) << " bytes; "
                  << loads << ")\n"
                  << log;
  }
}

// The disk fills after one task's file: that file is complete (HDF5 flushes a compressed
// dataset only when it is closed, so an unchecked close once committed a file with holes), and
// no worker report is left behind.
TEST_F(Faults, SimCollectOnADiskThatFillsMidwayKeepsOnlyCompleteTaskFiles) {
  const std::string ref = dir_ + "/ref";
  ASSERT_EQ(wait_exit(spawn(collect_args(ref), dir_ + "/ref.log")), 0) << slurp(dir_ + "/ref.log");
  SmallDisk disk(dir_ + "/disk", 240 * 1024);  // room for one ~155 KiB task file, not two
  if (!disk.mounted()) GTEST_SKIP() << "needs a tmpfs: a per-file size limit never fills midway";
  const Child c = spawn(collect_args(dir_ + "/disk/data"), dir_ + "/full.log");
  EXPECT_NE(wait_exit(c), 0);
  EXPECT_NE(slurp(c.log).find("a worker failed"), std::string::npos) << slurp(c.log);
  for (const auto& e : fs::directory_iterator(dir_ + "/disk/data")) {
    EXPECT_EQ(e.path().extension(), ".hdf5") << "left behind: " << e.path();
    EXPECT_TRUE(fs::exists(ref + "/" + e.path().filename().string())) << e.path();
  }
  expect_complete_or_absent(dir_ + "/disk/data", ref, 0);
}

TEST_F(Faults, TrainOnAFullDiskFailsClearlyAndLeavesNoPartialCheckpoint) {
  ASSERT_EQ(wait_exit(spawn(collect_args(dir_ + "/data", "64"), dir_ + "/c.log")), 0);
  std::unique_ptr<SmallDisk> disk;
  const FullDisk f =
      full_disk(dir_, 256 * 1024, 256 * 1024, &disk);  // a tiny checkpoint is ~900 KiB
  const std::string run = f.dir + "/run";
  const Child c =
      spawn({SMODP_CLI, "train", "--config", "tiny", "--data", dir_ + "/data", "--annotations",
             dir_ + "/data/annotations.json", "--steps", "2", "--batch", "2", "--out", run, "-q"},
            dir_ + "/full.log", f.limit);
  EXPECT_NE(wait_exit(c), 0);
  const std::string log = slurp(c.log);
  EXPECT_NE(log.find(f.why), std::string::npos) << log;
  ASSERT_TRUE(fs::is_directory(run)) << log;
  for (const auto& e : fs::directory_iterator(run)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".safetensors"), std::string::npos) << "left behind: " << name;
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << "left behind: " << name;
  }
}

}  // namespace
}  // namespace smodp::faults
