#pragma once
// The near list: the pairs of the Verlet list (NeighborList) that touch or are within a margin of
// touching, in the Verlet list's order, with its transpose. A dense packing's Verlet list is about
// 40 % apart pairs, most of them far from touching: a listed pair whose gap (centre distance minus
// radius sum) exceeds the margin cannot touch before some sphere has moved margin / 2, so until then
// the step need not visit it at all (neither the contact law nor the element pass's column sums).
// Radius changes are not covered: the caller builds the near list of every listed pair
// (build_all) while radii change.
//
// The pairs skipped are exactly those the law would give zero force, torque and history, and a
// zero adds nothing to a sum, so the step's results are the same bits with or without it.
#include <vector>

#include "dem/contact_law.hpp"
#include "dem/neighbor_list.hpp"
#include "dem/vec.hpp"

namespace dem {

class NearList {
 public:
  NearList() = default;
  // It refers to the Verlet list it was built from: a copy (a copied or moved Simulation) starts
  // unbuilt, and the owner's next step builds it again from its own list.
  NearList(const NearList&) {}
  NearList& operator=(const NearList&) {
    invalidate();
    return *this;
  }

  /// Every listed pair of `list` (the margin is infinite), with the list's own reference positions.
  void build_all(const NeighborList& list);
  /// The listed pairs of `list` whose gap at the sphere centres `pos` [m] and radii `radius` [m] is
  /// below margin [m] (> 0). The others are apart: their entries of pair_force and history (slots
  /// of `list`) are set to zero, as the law would set them at the next step.
  void build(const NeighborList& list, const std::vector<Vec3>& pos, const std::vector<double>& radius,
             double margin, std::vector<PairReaction>& pair_force, std::vector<ContactHistory>& history);
  void invalidate() {
    valid_ = false;
    all_ = false;
    list_ = nullptr;
  }
  bool valid() const { return valid_; }
  /// Built by build_all: every listed pair.
  bool all() const { return all_; }
  /// True if never built (or invalidated), or if some sphere has moved max_displacement [m] since
  /// the build, which may have brought a skipped pair into contact.
  bool needs_rebuild(double max_displacement) const {
    return !valid_ || (!all_ && 2.0 * max_displacement >= margin_);
  }
  /// Sphere centres at the build [m] (after build_all, at the Verlet build), for the displacement
  /// check.
  const std::vector<Vec3>& reference_positions() const { return all_ ? list_->reference_positions() : ref_pos_; }

  /// CSR: the near pairs of sphere i are pair()[q] (slots of the Verlet list) for q in
  /// [row_start()[i], row_start()[i+1]), in the Verlet list's order; col_start / col_pair likewise
  /// for the pairs in which a sphere is the partner j.
  /// (After build_all these are the Verlet list's own arrays and an identity map: nothing is copied.)
  const std::vector<int>& row_start() const { return all_ ? list_->row_start() : row_start_; }
  const std::vector<int>& pair() const { return all_ ? identity_ : pair_; }
  const std::vector<int>& col_start() const { return all_ ? list_->col_start() : col_start_; }
  const std::vector<int>& col_pair() const { return all_ ? list_->col_pair() : col_pair_; }
  int pair_count() const { return all_ ? list_->pair_count() : static_cast<int>(pair_.size()); }
  /// Builds with a margin (not build_all) so far.
  long margin_build_count() const { return margin_builds_; }

 private:
  // The transpose of `list` restricted to the pairs with keep_[p] set.
  void build_columns(const NeighborList& list);

  const NeighborList* list_ = nullptr;  // the list of the last build
  bool valid_ = false;
  bool all_ = false;
  double margin_ = 0.0;
  long margin_builds_ = 0;
  std::vector<Vec3> ref_pos_;
  std::vector<int> row_start_, pair_, col_start_, col_pair_;
  std::vector<unsigned char> keep_;  // per Verlet pair: in the near list
  std::vector<int> identity_;        // 0, 1, 2, ...: pair() after build_all
};

}  // namespace dem
