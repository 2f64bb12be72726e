#include "smodp/runtime/model_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace smodp::runtime {

MappedFile::~MappedFile() {
  release();
}

MappedFile::MappedFile(MappedFile&& other) noexcept {
  *this = static_cast<MappedFile&&>(other);
}

MappedFile& MappedFile::operator=(MappedFile&& other) noexcept {
  if (this != &other) {
    release();
    data_ = other.data_;
    size_ = other.size_;
    map_ = other.map_;
    other.data_ = nullptr;
    other.size_ = 0;
    other.map_ = nullptr;
  }
  return *this;
}

void MappedFile::release() {
  if (map_) ::munmap(map_, size_);
  data_ = nullptr;
  size_ = 0;
  map_ = nullptr;
}

Status MappedFile::open(const char* path, MappedFile* out) {
  if (!path || !out) return Status::Error(ErrorCode::kInvalidArgument, "null path or output");
  out->release();
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0)
    return Status::Error(ErrorCode::kIo, "%s: cannot open: %s", path, std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return Status::Error(ErrorCode::kIo, "%s: cannot stat: %s", path, std::strerror(e));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return Status::Error(ErrorCode::kIo, "%s: not a regular file", path);
  }
  const size_t size = static_cast<size_t>(st.st_size);
  if (size == 0) {
    ::close(fd);
    // An empty file still needs a valid, aligned pointer for the loader to reject.
    alignas(64) static const uint8_t kEmpty[64] = {};
    out->data_ = kEmpty;
    return Status::Ok();
  }
  void* p = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int e = errno;
  ::close(fd);
  if (p == MAP_FAILED)
    return Status::Error(ErrorCode::kIo, "%s: cannot map: %s", path, std::strerror(e));
  out->map_ = p;
  out->data_ = static_cast<const uint8_t*>(p);
  out->size_ = size;
  return Status::Ok();
}

Status ModelFile::open(const char* path, ModelFile* out, const LoadOptions& opts) {
  if (!path || !out) return Status::Error(ErrorCode::kInvalidArgument, "null path or output");
  ModelFile f;
  Status s = MappedFile::open(path, &f.file_);
  if (!s.ok()) return s;
  s = load_model(f.file_.data(), f.file_.size(), &f.view_, opts);
  if (!s.ok()) return Status::Error(s.code, "%s: %s: %s", path, to_string(s.code), s.message);
  *out = static_cast<ModelFile&&>(f);
  return Status::Ok();
}

}  // namespace smodp::runtime
