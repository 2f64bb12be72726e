#include "smodp/sdk/policy_runner.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace smodp::sdk {

std::unique_ptr<MappedFile> MappedFile::open(const std::string& path, std::string* error) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) {
    *error = path + ": " + std::strerror(errno);
    return nullptr;
  }
  struct stat st;
  if (::fstat(fd, &st) != 0 || st.st_size <= 0) {
    *error = path + ": empty or unreadable file";
    ::close(fd);
    return nullptr;
  }
  void* p = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (p == MAP_FAILED) {
    *error = path + ": cannot map: " + std::strerror(errno);
    return nullptr;
  }
  std::unique_ptr<MappedFile> f(new MappedFile);
  f->data_ = static_cast<const uint8_t*>(p);
  f->size_ = static_cast<size_t>(st.st_size);
  return f;
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(const_cast<uint8_t*>(data_), size_);
}

std::unique_ptr<PolicyRunner> PolicyRunner::load(const std::string& model_path,
                                                 const RunnerOptions& opts, std::string* error) {
  std::unique_ptr<PolicyRunner> r(new PolicyRunner);
  r->file_ = MappedFile::open(model_path, error);
  if (!r->file_) return nullptr;
  runtime::LoadOptions lo;
  lo.verify_checksums = opts.verify_checksums;
  runtime::Status s = runtime::load_model(r->file_->data(), r->file_->size(), &r->view_, lo);
  if (!s.ok()) {
    *error = model_path + ": " + runtime::to_string(s.code) + ": " + s.message;
    return nullptr;
  }
  r->arena_bytes_ = r->view_.arena_bytes();
  r->arena_ = std::aligned_alloc(runtime::kArenaAlignment,
                                 (r->arena_bytes_ + runtime::kArenaAlignment - 1) /
                                     runtime::kArenaAlignment * runtime::kArenaAlignment);
  if (!r->arena_) {
    *error = "cannot allocate the arena (" + std::to_string(r->arena_bytes_) + " bytes)";
    return nullptr;
  }
  s = runtime::Policy::create(r->view_, r->arena_, r->arena_bytes_, opts.policy, &r->policy_);
  if (!s.ok()) {
    *error = model_path + ": " + runtime::to_string(s.code) + ": " + s.message;
    return nullptr;
  }
  return r;
}

PolicyRunner::~PolicyRunner() {
  std::free(arena_);
}

int PolicyRunner::find_task(const std::string& name) const {
  return view_.find_task(name.c_str());
}

}  // namespace smodp::sdk
