// Where the tags sit on the testbed (body frame B). Fixed capacity, no heap.
#pragma once

#include <array>
#include <cstddef>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

inline constexpr std::size_t kMaxTags = 32;

// One tag fixed to the body: frame T (centre origin, x right, y up as printed, z out of
// the printed face), edge of the black square size_m.
struct TagPlacement {
  int id = -1;
  double size_m = 0.0;
  Mat3 R_BT = Mat3::Identity();  // maps tag coordinates into body coordinates
  Vec3 p_B = Vec3::Zero();       // tag centre in the body frame, metres
};

class TagLayout {
 public:
  // Returns false when the layout is full or the id is already present.
  [[nodiscard]] bool add(const TagPlacement& tag) {
    if (count_ >= kMaxTags || find(tag.id) != nullptr) return false;
    tags_[count_++] = tag;
    return true;
  }
  [[nodiscard]] const TagPlacement* find(int id) const {
    for (std::size_t i = 0; i < count_; ++i)
      if (tags_[i].id == id) return &tags_[i];
    return nullptr;
  }
  [[nodiscard]] std::size_t size() const { return count_; }
  [[nodiscard]] bool empty() const { return count_ == 0; }
  [[nodiscard]] const TagPlacement& operator[](std::size_t i) const { return tags_[i]; }
  [[nodiscard]] const TagPlacement* begin() const { return tags_.data(); }
  [[nodiscard]] const TagPlacement* end() const { return tags_.data() + count_; }
  void clear() { count_ = 0; }

 private:
  std::array<TagPlacement, kMaxTags> tags_{};
  std::size_t count_ = 0;
};

}  // namespace tagtruth::core
