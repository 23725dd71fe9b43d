#include "model/checkpoint/file_map.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"

namespace r3 {

FileMap::~FileMap() {
  if (data) munmap(const_cast<std::byte*>(data), size);
}

std::shared_ptr<const FileMap> map_file(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(path + ": cannot open: " + std::strerror(errno));
  struct stat st{};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(path + ": not a regular file");
  }
  auto m = std::make_shared<FileMap>();
  if (st.st_size > 0) {
    void* addr = mmap(nullptr, size_t(st.st_size), PROT_READ, MAP_PRIVATE, fd, 0);
    if (addr == MAP_FAILED) {
      int err = errno;
      ::close(fd);
      throw Error(path + ": mmap failed: " + std::strerror(err));
    }
    m->data = static_cast<const std::byte*>(addr);
    m->size = size_t(st.st_size);
  }
  ::close(fd);
  return m;
}

}  // namespace r3
