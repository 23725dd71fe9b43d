#pragma once
// One record of float32 values per image (a pointmap, a confidence map, encoder
// features), held either on the heap (library callers, tests) or as one field
// of an ImageResultStore: then the values live in the memory-mapped file, are
// persisted as each record is set (what --resume continues from), and their
// pages can be handed back so host memory does not grow with the image count.
// Copies share the same store.
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "pipeline/run/image_result_store.h"

namespace r3 {

class ImageRecords {
 public:
  ImageRecords() = default;
  // `images` records on the heap, all unset.
  explicit ImageRecords(size_t images);
  // The field `field` of `store` (float32 values); records already Complete
  // in it (an interrupted run's) are set.
  ImageRecords(std::shared_ptr<ImageResultStore> store, const std::string& field);

  size_t size() const { return in_store() ? size_t(store_->images()) : heap_.size(); }
  bool in_store() const { return store_ != nullptr; }
  // Whether image i's record is set (and not released).
  bool has(size_t i) const;
  // Whether image i's record was released (a store's; on the heap: never).
  bool was_released(size_t i) const;
  // Image i's values; empty when unset or released.
  std::span<const float> operator[](size_t i) const;

  // Sets image i's values. In a store they are copied into the file and marked
  // Complete (persisted), then their pages are handed back; on the heap the
  // vector is moved in.
  void set(size_t i, std::vector<float> values);
  void set(size_t i, std::span<const float> values);
  // Appends a record (heap records only: a store's image count is fixed).
  void push_back(std::vector<float> values);
  // The values will not be read again: freed (in a store, their disk blocks too).
  void release(size_t i);
  // Hands image i's pages back to the kernel (a store; nothing on the heap);
  // the next read maps them in again from the file.
  void drop_resident(size_t i) const;

 private:
  std::vector<std::vector<float>> heap_;
  std::shared_ptr<ImageResultStore> store_;
  int field_ = -1;
};

// Bit-identical records: the same size and the same bytes.
bool same_values(std::span<const float> a, std::span<const float> b);

}  // namespace r3
