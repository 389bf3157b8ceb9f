// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see pair_kernel.hpp.
#include "pair_kernel.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// Pairs per tile, a multiple of 4 (the transposes' width). The tile's inputs and outputs live in
// column arrays on the stack (20 + 10 columns of kTile doubles: 15 kB, in L1), so that the law runs
// over contiguous lanes.
constexpr int kTile = 64;

struct Tile {
  // The centre-to-centre vector x_j - x_i, not the two centres: the law uses the positions only
  // through that difference.
  alignas(64) double dx[kTile], dy[kTile], dz[kTile], ri[kTile], rj[kTile];
  alignas(64) double vxi[kTile], vyi[kTile], vzi[kTile], wxi[kTile], wyi[kTile], wzi[kTile];
  alignas(64) double vxj[kTile], vyj[kTile], vzj[kTile], wxj[kTile], wyj[kTile], wzj[kTile];
  alignas(64) double hx[kTile], hy[kTile], hz[kTile];
  alignas(64) double fx[kTile], fy[kTile], fz[kTile], tix[kTile], tiy[kTile], tiz[kTile], tjx[kTile], tjy[kTile],
      tjz[kTile], fn[kTile];
};

#if defined(__AVX2__)
// The moves between records and columns, in GCC's (and Clang's) vector types: the same source
// gives 256-bit shuffles on the AVX2 and AVX-512 targets. The older targets move one double at a
// time.
//
// Four 3-vector records in, three columns out, with whole-register loads and shuffles: each record
// is read as 4 doubles (the 4th, the next record's first, is dropped), so its index must not be the
// array's last.
using V4 = double __attribute__((vector_size(32)));
inline V4 load4(const double* p) {
  V4 v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
inline void store4(double* p, V4 v) { __builtin_memcpy(p, &v, sizeof v); }
using V2 = double __attribute__((vector_size(16)));
inline V2 low2(V4 v) { return V2{v[0], v[1]}; }
inline void store2(double* p, V2 v) { __builtin_memcpy(p, &v, sizeof v); }
inline V2 load2(const double* p) {
  V2 v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
static_assert(sizeof(PairReaction) == 7 * sizeof(double), "PairReaction: force, torque_j, F_n, contiguous");

// The 4 x 4 transpose: rows to columns, or columns to rows.
struct Four {
  V4 v[4];
};
inline Four transpose(V4 a, V4 b, V4 c, V4 d) {
  const V4 lo_ab = __builtin_shufflevector(a, b, 0, 4, 2, 6), hi_ab = __builtin_shufflevector(a, b, 1, 5, 3, 7);
  const V4 lo_cd = __builtin_shufflevector(c, d, 0, 4, 2, 6), hi_cd = __builtin_shufflevector(c, d, 1, 5, 3, 7);
  return Four{{__builtin_shufflevector(lo_ab, lo_cd, 0, 1, 4, 5), __builtin_shufflevector(hi_ab, hi_cd, 0, 1, 4, 5),
               __builtin_shufflevector(lo_ab, lo_cd, 2, 3, 6, 7), __builtin_shufflevector(hi_ab, hi_cd, 2, 3, 6, 7)}};
}
// Records a + 3 idx[l] (l < 4) to columns x, y, z (the 4th column, from the next record, dropped).
inline Four columns3(const double* a, const int* idx) {
  return transpose(load4(a + 3 * idx[0]), load4(a + 3 * idx[1]), load4(a + 3 * idx[2]), load4(a + 3 * idx[3]));
}
inline void store_columns3(const Four& c, double* x, double* y, double* z) {
  store4(x, c.v[0]), store4(y, c.v[1]), store4(z, c.v[2]);
}
// The 3 doubles at each of the 4 lanes' records a + 3 idx[l], from the 4-lane columns x, y, z:
// 2 + 1 stores, so that no store reaches past the record (the next may be another task's).
inline void store_records3(double* a, const int* idx, const double* x, const double* y, const double* z) {
  const V4 zero{};
  const Four r = transpose(load4(x), load4(y), load4(z), zero);
  for (int l = 0; l < 4; ++l) store2(a + 3 * idx[l], low2(r.v[l])), a[3 * idx[l] + 2] = r.v[l][2];
}
// The same with += in lane order (row sums: lanes of one row add in list order).
inline void add_records3(double* a, const int* idx, const double* x, const double* y, const double* z) {
  const V4 zero{};
  const Four r = transpose(load4(x), load4(y), load4(z), zero);
  for (int l = 0; l < 4; ++l) {
    double* q = a + 3 * idx[l];
    store2(q, load2(q) + low2(r.v[l]));
    q[2] += r.v[l][2];
  }
}
#endif

}  // namespace

// The pairs slot_of(0 .. count - 1) (Verlet slots). kRowSums: sphere i's share summed into its row of
// row_force / row_torque, which the caller has zeroed; otherwise its torque stored per slot in
// torque_i[3 p ..] (its force is out[p].force), for a row summed by another task (see pair_shares).
template <bool kRowSums, class SlotOf>
[[gnu::always_inline]] inline void pair_loop(const PairArgs& a, int count, SlotOf slot_of, double* row_force,
                                             double* row_torque, double* torque_i) {
  // Why these stages: with the spheres' state in 3-vectors and the pairs' outputs in records, a
  // vectorised loop that reads and writes them directly spends most of its instructions moving
  // single lanes in and out of registers. Here the tile's inputs are moved into columns four pairs at
  // a time, each record read with one 4-double load and the four turned into columns by a transpose
  // (the partners of one row are near each other, so this stays in cache); the law runs over the
  // columns with whole-register loads and stores; and transposes turn the columns back into records
  // for the stores. Moves change no value, and each lane computes exactly what the law computes for
  // one pair, so the results are the same bits on every target.
  //
  // Every near pair gets a lane, touching or not (a dense packing's near list is about 85 %
  // touching, so sorting them out cost more than the law on the rest). The law gives apart pairs
  // exact zeros (force, torques, F_n and history), as the near list's build gives the pairs it
  // leaves out, and a zero adds nothing to the row sums, which are never -0 (they start at +0, and
  // in round-to-nearest x + (-x) = +0): the same bits as a loop over the touching pairs only.
  const int* pi = a.pair_i;
  const int* pj = a.partner;
  double* hist = a.history;
  PairReaction* out = a.out;
  const double* X = a.X;
  const double* V = a.V;
  const double* W = a.W;
  const double* R = a.R;
  const double ec = a.contact_modulus, alpha = a.stiffness_ratio, mu = a.friction, dt = a.dt;
  Tile t;
  int lane_pair[kTile], lane_row[kTile];  // the tile's lanes -> Verlet slots, and their rows (sphere i)
  for (int q0 = 0; q0 < count; q0 += kTile) {
    const int n = count - q0 < kTile ? count - q0 : kTile;
    // 1. The pairs' inputs into columns, one lane per pair in list order.
    int k = 0;
#if defined(__AVX2__)
    for (; k + 4 <= n; k += 4) {
      int p[4], i[4], j[4];
      bool inner = true;  // no record is its array's last (see columns3)
      for (int l = 0; l < 4; ++l) {
        p[l] = slot_of(q0 + k + l), i[l] = pi[p[l]], j[l] = pj[p[l]];
        lane_pair[k + l] = p[l], lane_row[k + l] = i[l];
        inner &= (i[l] < a.sphere_count - 1) & (j[l] < a.sphere_count - 1) & (p[l] < a.slot_count - 1);
      }
      if (!inner) break;
      const Four xi = columns3(X, i), xj = columns3(X, j);
      store4(t.dx + k, xj.v[0] - xi.v[0]), store4(t.dy + k, xj.v[1] - xi.v[1]), store4(t.dz + k, xj.v[2] - xi.v[2]);
      for (int l = 0; l < 4; ++l) t.ri[k + l] = R[i[l]], t.rj[k + l] = R[j[l]];
      store_columns3(columns3(V, i), t.vxi + k, t.vyi + k, t.vzi + k);
      store_columns3(columns3(W, i), t.wxi + k, t.wyi + k, t.wzi + k);
      store_columns3(columns3(V, j), t.vxj + k, t.vyj + k, t.vzj + k);
      store_columns3(columns3(W, j), t.wxj + k, t.wyj + k, t.wzj + k);
      store_columns3(columns3(hist, p), t.hx + k, t.hy + k, t.hz + k);
    }
#endif
    for (; k < n; ++k) {
      const int p = slot_of(q0 + k), i = pi[p], j = pj[p];
      lane_pair[k] = p, lane_row[k] = i;
      t.dx[k] = X[3 * j] - X[3 * i], t.dy[k] = X[3 * j + 1] - X[3 * i + 1], t.dz[k] = X[3 * j + 2] - X[3 * i + 2];
      t.ri[k] = R[i], t.rj[k] = R[j];
      t.vxi[k] = V[3 * i], t.vyi[k] = V[3 * i + 1], t.vzi[k] = V[3 * i + 2];
      t.wxi[k] = W[3 * i], t.wyi[k] = W[3 * i + 1], t.wzi[k] = W[3 * i + 2];
      t.vxj[k] = V[3 * j], t.vyj[k] = V[3 * j + 1], t.vzj[k] = V[3 * j + 2];
      t.wxj[k] = W[3 * j], t.wyj[k] = W[3 * j + 1], t.wzj[k] = W[3 * j + 2];
      t.hx[k] = hist[3 * p], t.hy[k] = hist[3 * p + 1], t.hz[k] = hist[3 * p + 2];
    }
    // 2. The law, several pairs per instruction where the target allows (the scalar target is built
    //    without -fopenmp-simd, so this is then a plain loop). Apart lanes get exact zeros (the law's).
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      // i at the origin: the law's x_j - x_i is then dx - 0, the same bits as dx.
      const KernelSphere s{0.0, 0.0, 0.0, t.ri[k], t.vxi[k], t.vyi[k], t.vzi[k], t.wxi[k], t.wyi[k], t.wzi[k]};
      const KernelSphere c{t.dx[k], t.dy[k], t.dz[k], t.rj[k], t.vxj[k], t.vyj[k], t.vzj[k], t.wxj[k], t.wyj[k], t.wzj[k]};
      KernelOut o;
      contact_kernel(ec, alpha, mu, dt, s, c, t.hx[k], t.hy[k], t.hz[k], o);
      t.fx[k] = o.fx, t.fy[k] = o.fy, t.fz[k] = o.fz;
      t.tix[k] = o.tix, t.tiy[k] = o.tiy, t.tiz[k] = o.tiz;
      t.tjx[k] = o.tjx, t.tjy[k] = o.tjy, t.tjz[k] = o.tjz;
      t.fn[k] = o.fn;
    }
    // 3. Results back: sphere j's reaction to the pair's slot, sphere i's share summed into its row
    //    in list order (the lanes are in pair order).
    k = 0;
#if defined(__AVX2__)
    for (; k + 4 <= n; k += 4) {
      const int* p = lane_pair + k;
      store_records3(hist, p, t.hx + k, t.hy + k, t.hz + k);
      // PairReaction: force (3), torque_j (3), F_n: the first 4 in one store (inside the record).
      const Four r0 = transpose(load4(t.fx + k), load4(t.fy + k), load4(t.fz + k), load4(t.tjx + k));
      const Four r1 = transpose(load4(t.tjy + k), load4(t.tjz + k), load4(t.fn + k), V4{});
      for (int l = 0; l < 4; ++l) {
        double* q = out[p[l]].force.data();
        store4(q, r0.v[l]);
        store2(q + 4, low2(r1.v[l]));
        q[6] = r1.v[l][2];
      }
      if constexpr (kRowSums) {
        add_records3(row_force, lane_row + k, t.fx + k, t.fy + k, t.fz + k);
        add_records3(row_torque, lane_row + k, t.tix + k, t.tiy + k, t.tiz + k);
      } else {
        store_records3(torque_i, p, t.tix + k, t.tiy + k, t.tiz + k);
      }
    }
#endif
    for (; k < n; ++k) {
      const int p = lane_pair[k], i = lane_row[k];
      hist[3 * p] = t.hx[k], hist[3 * p + 1] = t.hy[k], hist[3 * p + 2] = t.hz[k];
      PairReaction& r = out[p];
      r.force[0] = t.fx[k], r.force[1] = t.fy[k], r.force[2] = t.fz[k];
      r.torque_j[0] = t.tjx[k], r.torque_j[1] = t.tjy[k], r.torque_j[2] = t.tjz[k];
      r.normal_force = t.fn[k];
      if constexpr (kRowSums) {
        row_force[3 * i] += t.fx[k], row_force[3 * i + 1] += t.fy[k], row_force[3 * i + 2] += t.fz[k];
        row_torque[3 * i] += t.tix[k], row_torque[3 * i + 1] += t.tiy[k], row_torque[3 * i + 2] += t.tiz[k];
      } else {
        torque_i[3 * p] = t.tix[k], torque_i[3 * p + 1] = t.tiy[k], torque_i[3 * p + 2] = t.tiz[k];
      }
    }
  }
}

void pair_rows_listed(const PairArgs& a, int i0, int i1, const int* slots, int count, double* row_force,
                      double* row_torque) {
  for (int i = i0; i < i1; ++i)
    for (int d = 0; d < 3; ++d) row_force[3 * i + d] = 0.0, row_torque[3 * i + d] = 0.0;
  pair_loop<true>(a, count, [slots](int k) { return slots[k]; }, row_force, row_torque, nullptr);
}

// All of the rows' pairs: their contiguous run of the near list.
void pair_rows(const PairArgs& a, int i0, int i1, double* row_force, double* row_torque) {
  pair_rows_listed(a, i0, i1, a.pair + a.row_start[i0], a.row_start[i1] - a.row_start[i0], row_force, row_torque);
}

void pair_shares(const PairArgs& a, const int* slots, int count, double* torque_i) {
  pair_loop<false>(a, count, [slots](int k) { return slots[k]; }, nullptr, nullptr, torque_i);
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
