#pragma once
// Per-image results of a run (pointmaps, confidences, encoder features) in one
// memory-mapped file inside DIR.partial instead of the heap: host memory does
// not grow with the number of images, and what an interrupted run finished is
// still there for --resume.
//
// The file holds, for every image, one fixed-size float32 record per field,
// each record page-aligned so it can be dropped from memory or freed on disk
// on its own, and one state byte per (field, image): a record is Complete only
// after its values were written and flushed, so a run killed at any point
// leaves either a complete record or one marked Empty, never a torn one marked
// Complete. The whole file is reserved on disk when it is created: a full disk
// is an error then, not a SIGBUS in the middle of the run.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace r3 {

struct StoreField {
  std::string name;             // at most 47 bytes
  int64_t values_per_image = 0; // values of one image's record
  int64_t value_bytes = 4;      // 4: float32 (writable/complete), 1: bytes (writable_bytes/complete_bytes)
  bool operator==(const StoreField&) const = default;
};

enum class RecordState : uint8_t { Empty = 0, Complete = 1, Released = 2 };

class ImageResultStore {
 public:
  // Creates (or replaces) `path` for `images` images with `fields`. Throws
  // r3::Error naming the file when it cannot be created or its size reserved.
  static ImageResultStore create(const std::string& path, int64_t images, const std::vector<StoreField>& fields);
  // Opens a store written earlier (by an interrupted run). Throws r3::Error
  // naming the file when it is not a store, is truncated, or was made for
  // another number of images or other fields.
  static ImageResultStore open(const std::string& path, int64_t images, const std::vector<StoreField>& fields);

  // Whether the file at `path` is a store holding at least one Complete
  // record (false for anything else: missing, not a store, truncated).
  static bool holds_complete_records(const std::string& path);

  ImageResultStore(ImageResultStore&&) noexcept;
  ImageResultStore& operator=(ImageResultStore&&) noexcept;
  ImageResultStore(const ImageResultStore&) = delete;
  ImageResultStore& operator=(const ImageResultStore&) = delete;
  ~ImageResultStore();

  int64_t images() const { return images_; }
  const std::vector<StoreField>& fields() const { return fields_; }
  const std::string& path() const { return path_; }
  // The index of the field called `name`; throws r3::Error when there is none.
  int field(const std::string& name) const;

  RecordState state(int field, int64_t image) const;
  // A record to fill: its blocks are made sure to exist on disk first (a
  // released record is reallocated); throws r3::Error on a full disk.
  std::span<float> writable(int field, int64_t image);
  // A Complete record; throws r3::Error naming the field and image otherwise.
  std::span<const float> complete(int field, int64_t image) const;
  // The same for a field of bytes (value_bytes 1; the float ones need value_bytes 4).
  std::span<uint8_t> writable_bytes(int field, int64_t image);
  std::span<const uint8_t> complete_bytes(int field, int64_t image) const;
  // After the values are written: flushes them to the file, then marks the
  // record Complete (with `durable`, also waits until both are on disk).
  void mark_complete(int field, int64_t image);
  // The record is no longer needed: its disk blocks and memory are freed, and
  // it is marked Released (features nobody will read again).
  void release(int field, int64_t image);
  // Hands the record's pages back to the kernel (host memory), keeping the
  // values in the file; the next read maps them in again.
  void drop_resident(int field, int64_t image);
  // The same for every record of the file at once.
  void drop_all_resident();

  // Whether mark_complete waits for the disk (msync MS_SYNC) or only orders
  // the writes for a killed process (the page cache outlives it). Default: true.
  void set_durable(bool durable) { durable_ = durable; }

 private:
  ImageResultStore() = default;
  // Takes the open file and its layout, and maps it whole.
  void map(int fd, int64_t images, const std::vector<StoreField>& fields, const std::vector<uint64_t>& record_bytes,
           const std::vector<uint64_t>& offsets, uint64_t states_offset, uint64_t bytes);
  uint8_t* state_byte(int field, int64_t image) const;
  uint64_t record_offset(int field, int64_t image) const;  // in the file
  uint8_t* record(int field, int64_t image) const;
  void check(int field, int64_t image) const;
  void check_value_bytes(int field, int64_t bytes) const;
  uint8_t* prepare_write(int field, int64_t image);
  const uint8_t* complete_record(int field, int64_t image) const;

  std::string path_;
  int fd_ = -1;
  uint8_t* base_ = nullptr;
  uint64_t bytes_ = 0;
  int64_t images_ = 0;
  std::vector<StoreField> fields_;
  std::vector<uint64_t> record_bytes_, offsets_;
  uint64_t states_offset_ = 0;
  bool durable_ = true;
};

}  // namespace r3
