#include "dem/near_list.hpp"

#include "validate.hpp"

namespace dem {

void NearList::build_all(const NeighborList& list) {
  // The REFD growth rebuilds the Verlet list every few tens of steps: no copy of its arrays.
  const int np = list.pair_count();
  for (int p = static_cast<int>(identity_.size()); p < np; ++p) identity_.push_back(p);
  list_ = &list;
  margin_ = 0.0;
  all_ = true;
  valid_ = true;
}

void NearList::build(const NeighborList& list, const std::vector<Vec3>& pos, const std::vector<double>& radius,
                     double margin, std::vector<PairReaction>& pair_force, std::vector<ContactHistory>& history) {
  detail::require_positive("near-list margin [m]", margin);
  const std::vector<int>& rows = list.row_start();
  const std::vector<int>& partner = list.partner();
  const int ns = static_cast<int>(rows.size()) - 1;
  const int np = list.pair_count();
  keep_.assign(np, 0);
  row_start_.assign(ns + 1, 0);
  pair_.clear();
  for (int i = 0; i < ns; ++i) {
    for (int p = rows[i]; p < rows[i + 1]; ++p) {
      const int j = partner[p];
      const double reach = radius[i] + radius[j] + margin;
      if ((pos[j] - pos[i]).squaredNorm() < reach * reach) {
        keep_[p] = 1;
        pair_.push_back(p);
      } else {
        pair_force[p] = PairReaction{};
        history[p] = ContactHistory{};
      }
    }
    row_start_[i + 1] = static_cast<int>(pair_.size());
  }
  build_columns(list);
  list_ = &list;
  ref_pos_ = pos;
  margin_ = margin;
  ++margin_builds_;
  all_ = false;
  valid_ = true;
}

void NearList::build_columns(const NeighborList& list) {
  const std::vector<int>& cols = list.col_start();
  const std::vector<int>& col_pair = list.col_pair();
  const int ns = static_cast<int>(cols.size()) - 1;
  col_start_.assign(ns + 1, 0);
  col_pair_.clear();
  for (int s = 0; s < ns; ++s) {
    for (int k = cols[s]; k < cols[s + 1]; ++k)
      if (keep_[col_pair[k]]) col_pair_.push_back(col_pair[k]);
    col_start_[s + 1] = static_cast<int>(col_pair_.size());
  }
}

}  // namespace dem
