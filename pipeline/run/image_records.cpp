#include "pipeline/run/image_records.h"

#include <algorithm>
#include <cstring>

#include "core/error.h"

namespace r3 {

ImageRecords::ImageRecords(size_t images) : heap_(images) {}

ImageRecords::ImageRecords(std::shared_ptr<ImageResultStore> store, const std::string& field)
    : store_(std::move(store)), field_(store_->field(field)) {}

bool ImageRecords::has(size_t i) const {
  if (in_store()) return store_->state(field_, int64_t(i)) == RecordState::Complete;
  return i < heap_.size() && !heap_[i].empty();
}

bool ImageRecords::was_released(size_t i) const {
  return in_store() && store_->state(field_, int64_t(i)) == RecordState::Released;
}

std::span<const float> ImageRecords::operator[](size_t i) const {
  if (in_store()) return has(i) ? store_->complete(field_, int64_t(i)) : std::span<const float>();
  return heap_.at(i);
}

void ImageRecords::set(size_t i, std::vector<float> values) {
  if (!in_store()) {
    heap_.at(i) = std::move(values);
    return;
  }
  set(i, std::span<const float>(values));
}

void ImageRecords::set(size_t i, std::span<const float> values) {
  if (!in_store()) {
    heap_.at(i).assign(values.begin(), values.end());
    return;
  }
  std::span<float> out = store_->writable(field_, int64_t(i));
  if (values.size() != out.size())
    throw Error(store_->path() + ": the " + store_->fields()[size_t(field_)].name + " of image " + std::to_string(i) +
                " has " + std::to_string(values.size()) + " values, the store holds " + std::to_string(out.size()));
  std::copy(values.begin(), values.end(), out.begin());
  store_->mark_complete(field_, int64_t(i));
  store_->drop_resident(field_, int64_t(i));
}

void ImageRecords::push_back(std::vector<float> values) {
  if (in_store()) throw Error(store_->path() + ": a result store has a fixed number of images");
  heap_.push_back(std::move(values));
}

void ImageRecords::release(size_t i) {
  if (!in_store()) {
    std::vector<float>().swap(heap_.at(i));
    return;
  }
  if (store_->state(field_, int64_t(i)) != RecordState::Released) store_->release(field_, int64_t(i));
}

void ImageRecords::drop_resident(size_t i) const {
  if (in_store()) store_->drop_resident(field_, int64_t(i));
}

bool same_values(std::span<const float> a, std::span<const float> b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size_bytes()) == 0);
}

}  // namespace r3
