#pragma once
// Verlet half list of sphere-sphere pairs built from a cell grid (O(N)), with a skin so that it is
// rebuilt only when some sphere has moved (or grown) by more than skin/2 since the last build. Pairs of spheres of
// the same element are never listed. The tangential history of each contact is carried over when the
// list is rebuilt.
//
// Layout (CSR): the pairs of sphere i are p in [row_start[i], row_start[i+1]), with partner j > i in
// ascending order; pair_i[p] = i. The transpose (pairs in which a sphere is j) is col_start/col_pair.
// The build is deterministic: the same positions give the same list whatever the thread count.
#include <cstdint>
#include <vector>

#include "dem/contact_law.hpp"
#include "dem/vec.hpp"

namespace dem {

class BinaryWriter;
class BinaryReader;
class ThreadTeam;

class NeighborList {
 public:
  /// skin [m]: extra distance beyond contact for listing a pair.
  void set_skin(double skin) { skin_ = skin; }
  double skin() const { return skin_; }

  /// True if the largest reach change since the last build (displacement plus radius growth, [m])
  /// exceeds skin/2, or the list was never built.
  bool needs_rebuild(double max_displacement) const { return !built_ || 2.0 * max_displacement > skin_; }

  /// Rebuild from sphere centres [m], radii [m] and owning element ids, on `team`'s threads.
  void build(const std::vector<Vec3>& pos, const std::vector<double>& radius, const std::vector<int>& element,
             ThreadTeam& team);
  /// The same on a team of `threads` threads made for this build.
  void build(const std::vector<Vec3>& pos, const std::vector<double>& radius, const std::vector<int>& element,
             int threads);
  /// Forget everything (history included), e.g. after spheres were added.
  void clear();

  /// True once built (or loaded from a checkpoint of a built list): the CSR arrays are then consistent.
  bool built() const { return built_; }
  int pair_count() const { return static_cast<int>(partner_.size()); }
  long build_count() const { return builds_; }
  const std::vector<int>& row_start() const { return row_start_; }
  const std::vector<int>& partner() const { return partner_; }
  const std::vector<int>& pair_i() const { return pair_i_; }
  const std::vector<int>& col_start() const { return col_start_; }
  const std::vector<int>& col_pair() const { return col_pair_; }
  std::vector<ContactHistory>& history() { return history_; }
  const std::vector<ContactHistory>& history() const { return history_; }
  /// Sphere centres at the last build, for the displacement check.
  const std::vector<Vec3>& reference_positions() const { return ref_pos_; }

  /// Checkpoints: the skin, the build state and count, the CSR arrays, the contact history and the
  /// reference positions. The previous list (kept during a build only for the carry-over) and the
  /// cell scratch are rebuilt at every build, so they are not part of the state.
  void save_state(BinaryWriter& w) const;
  /// Reads what save_state wrote for a system of n_spheres spheres; throws CheckpointError if the
  /// arrays are inconsistent (sizes, indices out of range).
  void load_state(BinaryReader& r, int n_spheres);

 private:
  void bin_spheres(const std::vector<Vec3>& pos, double cell);
  void carry_over_history(int n_spheres, ThreadTeam& team);
  void build_transpose(int n_spheres);

  double skin_ = 0.0;
  bool built_ = false;
  long builds_ = 0;

  std::vector<int> row_start_, partner_, pair_i_, col_start_, col_pair_;
  std::vector<ContactHistory> history_;
  std::vector<Vec3> ref_pos_;

  // Previous list, kept for the history carry-over.
  std::vector<int> old_row_start_, old_partner_;
  std::vector<ContactHistory> old_history_;

  // Cell grid scratch, reused between builds.
  Vec3 origin_ = Vec3::Zero();
  double inv_cell_ = 1.0;
  int dims_[3] = {1, 1, 1};
  std::vector<int> cell_of_, cell_start_, cell_items_;
  std::vector<std::vector<int>> block_partner_;  // per block of spheres, reused between builds
  std::vector<int> cursor_;  // fill positions for the counting sorts
};

}  // namespace dem
