#include "dem/neighbor_list.hpp"

#include "dem/checkpoint.hpp"
#include "dem/thread_team.hpp"

#include <algorithm>
#include <cmath>

namespace dem {

void NeighborList::clear() {
  built_ = false;
  row_start_.clear();
  partner_.clear();
  pair_i_.clear();
  col_start_.clear();
  col_pair_.clear();
  history_.clear();
  old_row_start_.clear();
  old_partner_.clear();
  old_history_.clear();
}

void NeighborList::bin_spheres(const std::vector<Vec3>& pos, double cell) {
  const int n = static_cast<int>(pos.size());
  Vec3 lo = pos[0], hi = pos[0];
  for (const Vec3& p : pos) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  // Bound the grid to O(N) cells even when spheres are spread far apart (a dilute gas).
  const double max_cells = 8.0 * n + 27.0;
  for (;;) {
    double total = 1.0;
    for (int a = 0; a < 3; ++a) total *= std::floor((hi[a] - lo[a]) / cell) + 1.0;
    if (total <= max_cells) break;
    cell *= 1.25;
  }
  origin_ = lo;
  inv_cell_ = 1.0 / cell;
  for (int a = 0; a < 3; ++a) dims_[a] = static_cast<int>(std::floor((hi[a] - lo[a]) * inv_cell_)) + 1;
  const int ncell = dims_[0] * dims_[1] * dims_[2];

  cell_of_.resize(n);
  cell_start_.assign(ncell + 1, 0);
  for (int i = 0; i < n; ++i) {
    int c[3];
    for (int a = 0; a < 3; ++a)
      c[a] = std::min(dims_[a] - 1, static_cast<int>((pos[i][a] - origin_[a]) * inv_cell_));
    cell_of_[i] = (c[2] * dims_[1] + c[1]) * dims_[0] + c[0];
    ++cell_start_[cell_of_[i] + 1];
  }
  for (int c = 0; c < ncell; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_items_.resize(n);
  cursor_.assign(cell_start_.begin(), cell_start_.end() - 1);
  for (int i = 0; i < n; ++i) cell_items_[cursor_[cell_of_[i]]++] = i;  // ascending i within each cell
}

void NeighborList::build(const std::vector<Vec3>& pos, const std::vector<double>& radius,
                         const std::vector<int>& element, int threads) {
  ThreadTeam team(threads);
  build(pos, radius, element, team);
}

void NeighborList::build(const std::vector<Vec3>& pos, const std::vector<double>& radius,
                         const std::vector<int>& element, ThreadTeam& team) {
  const int n = static_cast<int>(pos.size());
  // Keep the previous list for the history carry-over.
  std::swap(old_row_start_, row_start_);
  std::swap(old_partner_, partner_);
  std::swap(old_history_, history_);
  if (static_cast<int>(old_row_start_.size()) != n + 1) {
    old_row_start_.clear();
    old_partner_.clear();
    old_history_.clear();
  }

  row_start_.assign(n + 1, 0);
  if (n == 0) {
    partner_.clear();
    pair_i_.clear();
    history_.clear();
    col_start_.assign(1, 0);
    col_pair_.clear();
    ref_pos_.clear();
    built_ = true;
    ++builds_;
    return;
  }
  const double rmax = *std::max_element(radius.begin(), radius.end());
  bin_spheres(pos, 2.0 * rmax + skin_);

  // Fixed blocks of consecutive spheres, each with its own buffer, concatenated in block order: the
  // list depends neither on the number of threads nor on how the runtime hands out blocks.
  const int nblocks = std::clamp(n / 512, 1, 256);
  if (static_cast<int>(block_partner_.size()) < nblocks) block_partner_.resize(nblocks);
  const auto block_begin = [n, nblocks](int b) { return static_cast<int>(static_cast<long>(n) * b / nblocks); };
  team.run(nblocks, [&](int b_begin, int b_end, int) {
  for (int b = b_begin; b < b_end; ++b) {
    std::vector<int>& out = block_partner_[b];
    out.clear();
    for (int i = block_begin(b); i < block_begin(b + 1); ++i) {
      const std::size_t row_begin = out.size();
      int c[3];
      for (int a = 0; a < 3; ++a)
        c[a] = std::min(dims_[a] - 1, static_cast<int>((pos[i][a] - origin_[a]) * inv_cell_));
      for (int dz = -1; dz <= 1; ++dz) {
        const int z = c[2] + dz;
        if (z < 0 || z >= dims_[2]) continue;
        for (int dy = -1; dy <= 1; ++dy) {
          const int y = c[1] + dy;
          if (y < 0 || y >= dims_[1]) continue;
          for (int dx = -1; dx <= 1; ++dx) {
            const int x = c[0] + dx;
            if (x < 0 || x >= dims_[0]) continue;
            const int cell = (z * dims_[1] + y) * dims_[0] + x;
            for (int k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) {
              const int j = cell_items_[k];
              if (j <= i || element[j] == element[i]) continue;
              const double reach = radius[i] + radius[j] + skin_;
              if ((pos[j] - pos[i]).squaredNorm() < reach * reach) out.push_back(j);
            }
          }
        }
      }
      std::sort(out.begin() + static_cast<long>(row_begin), out.end());
      row_start_[i + 1] = static_cast<int>(out.size() - row_begin);
    }
  }
  });
  for (int i = 0; i < n; ++i) row_start_[i + 1] += row_start_[i];
  const int npairs = row_start_[n];
  partner_.resize(npairs);
  pair_i_.resize(npairs);
  history_.resize(npairs);
  team.run(nblocks, [&](int b_begin, int b_end, int) {
    for (int b = b_begin; b < b_end; ++b) {
      std::copy(block_partner_[b].begin(), block_partner_[b].end(), partner_.begin() + row_start_[block_begin(b)]);
      for (int i = block_begin(b); i < block_begin(b + 1); ++i)
        for (int p = row_start_[i]; p < row_start_[i + 1]; ++p) pair_i_[p] = i;
    }
  });
  carry_over_history(n, team);
  build_transpose(n);
  ref_pos_ = pos;
  built_ = true;
  ++builds_;
}

void NeighborList::carry_over_history(int n, ThreadTeam& team) {
  const bool have_old = !old_row_start_.empty();
  team.run(n, [&](int i_begin, int i_end, int) {
  for (int i = i_begin; i < i_end; ++i) {
    int q = have_old ? old_row_start_[i] : 0;
    const int q_end = have_old ? old_row_start_[i + 1] : 0;
    for (int p = row_start_[i]; p < row_start_[i + 1]; ++p) {
      // Both rows are sorted by partner: one merge pass finds the surviving contacts.
      while (q < q_end && old_partner_[q] < partner_[p]) ++q;
      if (q < q_end && old_partner_[q] == partner_[p]) {
        history_[p] = old_history_[q];
      } else {
        history_[p] = ContactHistory{};
      }
    }
  }
  });
}

void NeighborList::build_transpose(int n) {
  col_start_.assign(n + 1, 0);
  for (int j : partner_) ++col_start_[j + 1];
  for (int s = 0; s < n; ++s) col_start_[s + 1] += col_start_[s];
  col_pair_.resize(partner_.size());
  cursor_.assign(col_start_.begin(), col_start_.end() - 1);
  for (int p = 0; p < static_cast<int>(partner_.size()); ++p) col_pair_[cursor_[partner_[p]]++] = p;
}

}  // namespace dem

// ---------------------------------------------------------------- checkpoints

namespace dem {

namespace {
constexpr std::uint32_t kListTag = 0x4c495354;  // "LIST"
}

void NeighborList::save_state(BinaryWriter& w) const {
  static_assert(sizeof(ContactHistory) == 3 * sizeof(double) && sizeof(Vec3) == 3 * sizeof(double));
  w.u32(kListTag);
  w.f64(skin_);
  w.boolean(built_);
  w.i64(builds_);
  w.i32_vector(row_start_);
  w.i32_vector(partner_);
  w.i32_vector(pair_i_);
  w.i32_vector(col_start_);
  w.i32_vector(col_pair_);
  w.f64_records(history_);
  w.f64_records(ref_pos_);
}

void NeighborList::load_state(BinaryReader& r, int n) {
  BinaryReader::check(r.u32("neighbor list tag") == kListTag, "neighbor list section missing");
  const double skin = r.f64("list skin");
  const bool built = r.boolean("list built");
  const long builds = r.i64("list builds");
  std::vector<int> row = r.i32_vector("list row_start"), partner = r.i32_vector("list partner"),
                   pair_i = r.i32_vector("list pair_i"), col = r.i32_vector("list col_start"),
                   col_pair = r.i32_vector("list col_pair");
  std::vector<ContactHistory> history;
  std::vector<Vec3> ref;
  r.f64_records(history, "list history");
  r.f64_records(ref, "list reference positions");
  BinaryReader::check(std::isfinite(skin) && skin >= 0.0 && builds >= 0, "neighbor list skin or build count");
  if (built) {
    const std::size_t np = partner.size();
    bool ok = static_cast<int>(row.size()) == n + 1 && static_cast<int>(col.size()) == n + 1 && pair_i.size() == np &&
              col_pair.size() == np && history.size() == np && static_cast<int>(ref.size()) == n && row[0] == 0 &&
              col[0] == 0 && static_cast<std::size_t>(row[n]) == np && static_cast<std::size_t>(col[n]) == np;
    for (int i = 0; ok && i < n; ++i) {
      ok = row[i] <= row[i + 1] && col[i] <= col[i + 1];
      for (int p = row[i]; ok && p < row[i + 1]; ++p) ok = pair_i[p] == i && partner[p] > i && partner[p] < n;
    }
    for (std::size_t p = 0; ok && p < np; ++p) ok = col_pair[p] >= 0 && static_cast<std::size_t>(col_pair[p]) < np;
    BinaryReader::check(ok, "neighbor list arrays inconsistent with " + std::to_string(n) + " spheres");
  }
  skin_ = skin;
  built_ = built;
  builds_ = builds;
  row_start_.swap(row);
  partner_.swap(partner);
  pair_i_.swap(pair_i);
  col_start_.swap(col);
  col_pair_.swap(col_pair);
  history_.swap(history);
  ref_pos_.swap(ref);
  old_row_start_.clear();
  old_partner_.clear();
  old_history_.clear();
}

}  // namespace dem
