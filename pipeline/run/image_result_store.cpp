#include "pipeline/run/image_result_store.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <utility>

#include "core/error.h"

namespace r3 {
namespace {

constexpr char kMagic[8] = {'R', '3', 'R', 'E', 'S', 'U', 'L', 'T'};
constexpr uint32_t kVersion = 2;
constexpr size_t kNameBytes = 48;

struct FileHeader {
  char magic[8];
  uint32_t version;
  uint32_t field_count;
  uint64_t images;
  uint64_t states_offset;
  uint64_t alignment;  // of every record (the creating machine's page size)
  uint64_t total_bytes;
};
struct FieldHeader {
  char name[kNameBytes];
  uint64_t values_per_image;
  uint64_t value_bytes;
  uint64_t record_bytes;
  uint64_t offset;
};
static_assert(sizeof(FileHeader) == 48 && sizeof(FieldHeader) == 80, "the file layout is fixed");

uint64_t round_up(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

std::string os_error(int code) { return std::strerror(code); }

struct Layout {
  uint64_t states_offset = 0, total = 0;
  std::vector<uint64_t> record_bytes, offsets;
};

Layout layout_for(int64_t images, const std::vector<StoreField>& fields, uint64_t alignment) {
  Layout l;
  l.states_offset = sizeof(FileHeader) + fields.size() * sizeof(FieldHeader);
  uint64_t at = round_up(l.states_offset + uint64_t(images) * fields.size(), alignment);
  for (const auto& f : fields) {
    l.record_bytes.push_back(round_up(uint64_t(f.values_per_image) * uint64_t(f.value_bytes), alignment));
    l.offsets.push_back(at);
    at += l.record_bytes.back() * uint64_t(images);
  }
  l.total = at;
  return l;
}

void check_fields(const std::string& path, int64_t images, const std::vector<StoreField>& fields) {
  if (images < 1) throw Error(path + ": a result store needs at least one image, got " + std::to_string(images));
  if (fields.empty()) throw Error(path + ": a result store needs at least one field");
  for (const auto& f : fields) {
    if (f.name.empty() || f.name.size() >= kNameBytes)
      throw Error(path + ": store field name '" + f.name + "' must have 1 to " + std::to_string(kNameBytes - 1) + " bytes");
    if (f.values_per_image < 1)
      throw Error(path + ": store field " + f.name + " needs at least one value per image");
    if (f.value_bytes != 1 && f.value_bytes != 4)
      throw Error(path + ": store field " + f.name + " has values of " + std::to_string(f.value_bytes) +
                  " bytes; the store holds float32 (4) or byte (1) values");
  }
}

std::string fields_text(const std::vector<StoreField>& fields) {
  std::string s;
  for (const auto& f : fields)
    s += (s.empty() ? "" : ", ") + f.name + " [" + std::to_string(f.values_per_image) + (f.value_bytes == 1 ? " bytes]" : "]");
  return s;
}

}  // namespace

ImageResultStore::ImageResultStore(ImageResultStore&& o) noexcept { *this = std::move(o); }

ImageResultStore& ImageResultStore::operator=(ImageResultStore&& o) noexcept {
  if (this != &o) {
    this->~ImageResultStore();
    path_ = std::move(o.path_);
    fd_ = std::exchange(o.fd_, -1);
    base_ = std::exchange(o.base_, nullptr);
    bytes_ = std::exchange(o.bytes_, 0);
    images_ = o.images_;
    fields_ = std::move(o.fields_);
    record_bytes_ = std::move(o.record_bytes_);
    offsets_ = std::move(o.offsets_);
    states_offset_ = o.states_offset_;
    durable_ = o.durable_;
  }
  return *this;
}

ImageResultStore::~ImageResultStore() {
  if (base_) ::munmap(base_, bytes_);
  if (fd_ >= 0) ::close(fd_);
  base_ = nullptr;
  fd_ = -1;
}

void ImageResultStore::map(int fd, int64_t images, const std::vector<StoreField>& fields,
                           const std::vector<uint64_t>& record_bytes, const std::vector<uint64_t>& offsets,
                           uint64_t states_offset, uint64_t bytes) {
  fd_ = fd;
  bytes_ = bytes;
  images_ = images;
  fields_ = fields;
  record_bytes_ = record_bytes;
  offsets_ = offsets;
  states_offset_ = states_offset;
  void* p = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (p == MAP_FAILED) throw Error(path_ + ": cannot be mapped into memory (" + os_error(errno) + ")");
  base_ = static_cast<uint8_t*>(p);
}

ImageResultStore ImageResultStore::create(const std::string& path, int64_t images,
                                          const std::vector<StoreField>& fields) {
  check_fields(path, images, fields);
  const uint64_t alignment = std::max<uint64_t>(4096, uint64_t(::sysconf(_SC_PAGESIZE)));
  const Layout l = layout_for(images, fields, alignment);
  ImageResultStore s;
  s.path_ = path;
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error(path + ": cannot be created (" + os_error(errno) + ")");
  // Reserve every block now: writing through a mapping into a block the disk
  // cannot provide would kill the process with SIGBUS.
  if (const int rc = ::posix_fallocate(fd, 0, off_t(l.total)); rc != 0) {
    ::close(fd);
    ::unlink(path.c_str());
    throw Error(path + ": cannot reserve " + std::to_string(l.total) + " bytes for the per-image results (" +
                os_error(rc) + ")");
  }
  s.map(fd, images, fields, l.record_bytes, l.offsets, l.states_offset, l.total);
  FileHeader h{};
  std::memcpy(h.magic, kMagic, sizeof kMagic);
  h.version = kVersion;
  h.field_count = uint32_t(fields.size());
  h.images = uint64_t(images);
  h.states_offset = l.states_offset;
  h.alignment = alignment;
  h.total_bytes = l.total;
  std::memcpy(s.base_, &h, sizeof h);
  for (size_t f = 0; f < fields.size(); ++f) {
    FieldHeader fh{};
    std::memcpy(fh.name, fields[f].name.data(), fields[f].name.size());
    fh.values_per_image = uint64_t(fields[f].values_per_image);
    fh.value_bytes = uint64_t(fields[f].value_bytes);
    fh.record_bytes = l.record_bytes[f];
    fh.offset = l.offsets[f];
    std::memcpy(s.base_ + sizeof h + f * sizeof fh, &fh, sizeof fh);
  }
  // States start Empty (the reserved blocks read as zeros).
  if (::msync(s.base_, size_t(round_up(l.states_offset + uint64_t(images) * fields.size(), alignment)), MS_SYNC) != 0)
    throw Error(path + ": cannot be written (" + os_error(errno) + ")");
  return s;
}

ImageResultStore ImageResultStore::open(const std::string& path, int64_t images,
                                        const std::vector<StoreField>& fields) {
  check_fields(path, images, fields);
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) throw Error(path + ": cannot be opened (" + os_error(errno) + ")");
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    throw Error(path + ": cannot be read (" + os_error(errno) + ")");
  }
  FileHeader h{};
  if (uint64_t(st.st_size) < sizeof h || ::pread(fd, &h, sizeof h, 0) != ssize_t(sizeof h) ||
      std::memcmp(h.magic, kMagic, sizeof kMagic) != 0) {
    ::close(fd);
    throw Error(path + ": not a regist3r-vk result store");
  }
  auto fail = [&](const std::string& why) {
    ::close(fd);
    throw Error(path + ": " + why);
  };
  if (h.version != kVersion)
    fail("result store version " + std::to_string(h.version) + ", this build reads version " + std::to_string(kVersion));
  if (h.alignment < 512 || (h.alignment & (h.alignment - 1)) != 0) fail("corrupt result store header (alignment)");
  std::vector<StoreField> stored;
  std::vector<FieldHeader> fh(h.field_count);
  if (h.field_count > 64 ||
      ::pread(fd, fh.data(), fh.size() * sizeof(FieldHeader), sizeof h) != ssize_t(fh.size() * sizeof(FieldHeader)))
    fail("corrupt result store header (fields)");
  for (const auto& f : fh) {
    if (std::memchr(f.name, 0, kNameBytes) == nullptr) fail("corrupt result store header (field name)");
    stored.push_back({std::string(f.name), int64_t(f.values_per_image), int64_t(f.value_bytes)});
  }
  if (h.images != uint64_t(images) || stored != fields)
    fail("the result store was made for " + std::to_string(h.images) + " images with fields " + fields_text(stored) +
         "; this run has " + std::to_string(images) + " images with fields " + fields_text(fields));
  const Layout l = layout_for(images, fields, h.alignment);
  for (size_t f = 0; f < fh.size(); ++f)
    if (fh[f].record_bytes != l.record_bytes[f] || fh[f].offset != l.offsets[f])
      fail("corrupt result store header (layout of field " + stored[f].name + ")");
  if (h.total_bytes != l.total || h.states_offset != l.states_offset) fail("corrupt result store header (size)");
  if (uint64_t(st.st_size) < l.total)
    fail("truncated: " + std::to_string(st.st_size) + " bytes, the layout needs " + std::to_string(l.total));
  ImageResultStore s;
  s.path_ = path;
  s.map(fd, images, fields, l.record_bytes, l.offsets, l.states_offset, l.total);
  for (size_t f = 0; f < fields.size(); ++f)
    for (int64_t i = 0; i < images; ++i)
      if (*s.state_byte(int(f), i) > uint8_t(RecordState::Released))
        throw Error(path + ": corrupt state of field " + fields[f].name + ", image " + std::to_string(i));
  return s;
}

bool ImageResultStore::holds_complete_records(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  FileHeader h{};
  bool any = false;
  if (::pread(fd, &h, sizeof h, 0) == ssize_t(sizeof h) && std::memcmp(h.magic, kMagic, sizeof kMagic) == 0 &&
      h.version == kVersion && h.field_count <= 64 && h.images < (uint64_t(1) << 32)) {
    std::vector<uint8_t> states(size_t(h.images * h.field_count));
    if (!states.empty() && ::pread(fd, states.data(), states.size(), off_t(h.states_offset)) == ssize_t(states.size()))
      for (uint8_t b : states) any = any || b == uint8_t(RecordState::Complete);
  }
  ::close(fd);
  return any;
}

int ImageResultStore::field(const std::string& name) const {
  for (size_t f = 0; f < fields_.size(); ++f)
    if (fields_[f].name == name) return int(f);
  throw Error(path_ + ": the result store has no field " + name);
}

void ImageResultStore::check(int field, int64_t image) const {
  if (field < 0 || size_t(field) >= fields_.size() || image < 0 || image >= images_)
    throw Error(path_ + ": no record for field " + std::to_string(field) + ", image " + std::to_string(image));
}

uint8_t* ImageResultStore::state_byte(int field, int64_t image) const {
  return base_ + states_offset_ + uint64_t(image) * fields_.size() + uint64_t(field);
}

uint64_t ImageResultStore::record_offset(int field, int64_t image) const {
  return offsets_[size_t(field)] + uint64_t(image) * record_bytes_[size_t(field)];
}

uint8_t* ImageResultStore::record(int field, int64_t image) const { return base_ + record_offset(field, image); }

RecordState ImageResultStore::state(int field, int64_t image) const {
  check(field, image);
  return RecordState(*state_byte(field, image));
}

void ImageResultStore::check_value_bytes(int field, int64_t bytes) const {
  if (fields_[size_t(field)].value_bytes != bytes)
    throw Error(path_ + ": field " + fields_[size_t(field)].name + " holds values of " +
                std::to_string(fields_[size_t(field)].value_bytes) + " bytes, read as " + std::to_string(bytes));
}

uint8_t* ImageResultStore::prepare_write(int field, int64_t image) {
  check(field, image);
  const uint64_t off = record_offset(field, image);
  // Cheap where the blocks exist; a released record gets them back here, with
  // a clear error rather than a SIGBUS when the disk is full.
  if (const int rc = ::posix_fallocate(fd_, off_t(off), off_t(record_bytes_[size_t(field)])); rc != 0)
    throw Error(path_ + ": no room for the " + fields_[size_t(field)].name + " of image " + std::to_string(image) +
                " (" + os_error(rc) + ")");
  *state_byte(field, image) = uint8_t(RecordState::Empty);
  return record(field, image);
}

const uint8_t* ImageResultStore::complete_record(int field, int64_t image) const {
  check(field, image);
  if (RecordState(*state_byte(field, image)) != RecordState::Complete)
    throw Error(path_ + ": the " + fields_[size_t(field)].name + " of image " + std::to_string(image) +
                " is not complete");
  return record(field, image);
}

std::span<float> ImageResultStore::writable(int field, int64_t image) {
  check(field, image);
  check_value_bytes(field, 4);
  return {reinterpret_cast<float*>(prepare_write(field, image)), size_t(fields_[size_t(field)].values_per_image)};
}

std::span<const float> ImageResultStore::complete(int field, int64_t image) const {
  check(field, image);
  check_value_bytes(field, 4);
  return {reinterpret_cast<const float*>(complete_record(field, image)),
          size_t(fields_[size_t(field)].values_per_image)};
}

std::span<uint8_t> ImageResultStore::writable_bytes(int field, int64_t image) {
  check(field, image);
  check_value_bytes(field, 1);
  return {prepare_write(field, image), size_t(fields_[size_t(field)].values_per_image)};
}

std::span<const uint8_t> ImageResultStore::complete_bytes(int field, int64_t image) const {
  check(field, image);
  check_value_bytes(field, 1);
  return {complete_record(field, image), size_t(fields_[size_t(field)].values_per_image)};
}

void ImageResultStore::mark_complete(int field, int64_t image) {
  check(field, image);
  // The values first, then the flag: a flag is never on disk before its values.
  if (durable_ && ::msync(record(field, image), record_bytes_[size_t(field)], MS_SYNC) != 0)
    throw Error(path_ + ": cannot be written (" + os_error(errno) + ")");
  uint8_t* s = state_byte(field, image);
  __atomic_store_n(s, uint8_t(RecordState::Complete), __ATOMIC_RELEASE);
  if (durable_) {
    const uint64_t page = uint64_t(::sysconf(_SC_PAGESIZE));
    uint8_t* start = base_ + (uint64_t(s - base_) / page) * page;
    if (::msync(start, size_t(s - start) + 1, MS_SYNC) != 0)
      throw Error(path_ + ": cannot be written (" + os_error(errno) + ")");
  }
}

void ImageResultStore::release(int field, int64_t image) {
  check(field, image);
  *state_byte(field, image) = uint8_t(RecordState::Released);
  const uint64_t off = record_offset(field, image);
  const uint64_t len = record_bytes_[size_t(field)];
  // Frees the blocks where the file system can punch holes; the pages leave
  // this process's memory either way.
  if (::fallocate(fd_, FALLOC_FL_PUNCH_HOLE | FALLOC_FL_KEEP_SIZE, off_t(off), off_t(len)) != 0)
    ::madvise(record(field, image), len, MADV_DONTNEED);
}

void ImageResultStore::drop_resident(int field, int64_t image) {
  check(field, image);
  // MAP_SHARED: the dirty pages stay in the page cache and reach the file; only
  // this process's mapping of them goes. A hint: a failure changes nothing.
  ::madvise(record(field, image), record_bytes_[size_t(field)], MADV_DONTNEED);
}

void ImageResultStore::drop_all_resident() {
  if (base_) ::madvise(base_, bytes_, MADV_DONTNEED);
}

}  // namespace r3
