#pragma once
// The DEM system: rigid elements made of clumped spheres, the linear contact law, an optional box of
// servo-controlled walls, and a leapfrog integrator. SI units throughout.
//
// State is kept as structure of arrays: one vector per element quantity (position, velocity,
// orientation, angular momentum, ...) and one per sphere quantity (centre, velocity, radius, ...).
// A step is: pair forces (each pair writes only its own slot), and for each element, once every pair
// that touches its spheres is done, a pass that sums those forces in a fixed order, integrates, and
// updates its spheres. The two are interleaved chunk by chunk so that an element reads its pairs'
// reactions while they are still in cache (see step_segment). No atomics and no thread-local partial
// sums, so results are bit-identical for any number of threads (dem/thread_team.hpp; DESIGN.md 6).
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/material.hpp"
#include "dem/near_list.hpp"
#include "dem/neighbor_list.hpp"
#include "dem/thread_team_slot.hpp"
#include "dem/vec.hpp"
#include "dem/walls.hpp"

namespace dem {

namespace kernel {
struct PairArgs;
}
class BinaryWriter;
class BinaryReader;
class ThreadTeam;

/// Wall-clock seconds spent in each phase of step(), accumulated since construction.
/// The contact law and the element pass run interleaved, so their wall time is split between them in
/// proportion to the time the threads spent in each.
struct PhaseTimes {
  double neighbor_build = 0.0;  ///< cell binning, Verlet list, history carry-over
  double pair_forces = 0.0;     ///< contact law over listed pairs
  double elements = 0.0;        ///< force sums, walls, integration, sphere update
  double walls = 0.0;           ///< servo and wall motion
};

class Simulation {
 public:
  /// Throws std::invalid_argument if the material is invalid.
  explicit Simulation(const Material& material);

  // ---- building the system ----
  /// Register a template; returns its id. The crossing check is the caller's (check_not_crossable),
  /// since it depends on the sample's radius range.
  int add_template(const ElementTemplate& tmpl);
  const ElementTemplate& element_template(int id) const { return templates_[id]; }
  int template_count() const { return static_cast<int>(templates_.size()); }

  /// Add an element of template `tmpl`, radius R [m], centre of mass at `position` [m], orientation
  /// body->world, velocity [m/s] and angular velocity [rad/s, world frame]. Returns its index.
  int add_element(int tmpl, double radius, const Vec3& position, const Quat& orientation = Quat::Identity(),
                  const Vec3& velocity = Vec3::Zero(), const Vec3& angular_velocity = Vec3::Zero());

  /// Reorder elements (and their spheres) along a cell grid so that neighbours are close in memory:
  /// the pair and element loops then stay in cache. Returns order[new index] = old index. Contact
  /// history is dropped, so call it before contacts form (after generating or loading a packing).
  /// element_id(e) keeps the index an element had when it was added.
  std::vector<int> sort_elements_spatially();

  /// Use a box of walls (none by default: an open space).
  void set_walls(const WallBox& box);
  bool has_walls() const { return walls_.has_value(); }
  WallBox& walls() { return *walls_; }
  const WallBox& walls() const { return *walls_; }

  // ---- parameters ----
  const Material& material() const { return material_; }
  /// Change the friction angle [deg] (REFD lowers it step by step). Keeps contact history.
  void set_friction_deg(double phi_mu_deg);
  void set_local_damping(double lambda);
  /// Change the contact modulus E_c [Pa] (sample preparation works with a softer one). Normal forces
  /// follow at the next step (they are linear in the overlap) and the tangential ones are scaled by
  /// the same ratio now (the same elastic displacements on stiffer springs), so a static packing
  /// stays static with every contact force multiplied by it. The stable time step changes with it:
  /// call set_time_step(stable_time_step()) after.
  void set_contact_modulus(double contact_modulus);
  void set_gravity(const Vec3& g) { gravity_ = g; }
  /// Time step [s]; set_time_step(stable_time_step()) is the usual choice.
  void set_time_step(double dt);
  double time_step() const { return dt_; }
  /// Stiffness criterion: safety * min over elements of min(sqrt(m / k_t), sqrt(I_min / k_r)), with
  /// k_t = N_s E_c R (every sphere of the element loaded by a contact of its own stiffness) and
  /// k_r = E_c R (rho^2 + alpha l^2): normal forces act at most at the lever rho = max |offset| of a
  /// sphere centre, tangential ones at l = max(|offset| + r) on the surface. R is the element radius.
  /// The default safety leaves margin for ~6 contacts per sphere.
  double stable_time_step(double safety = 0.3) const;
  /// Verlet skin [m]; default 0.3 * smallest sphere radius at the first step.
  void set_skin(double skin);
  /// Threads used by this simulation (results do not depend on it); see dem/thread_team.hpp.
  void set_threads(int threads);
  int threads() const { return threads_; }
  /// Whether chunks of free spheres and free clumps go through the lane kernels (sphere_kernel.hpp,
  /// clump_kernel.hpp; the default) or, like every other chunk, through the per-element code. Both
  /// give the same bits: off, a test checks the kernels against that code.
  void set_element_kernels(bool on) { element_kernels_ = on; }

  // ---- running ----
  void step(int n = 1);
  double time() const { return time_; }
  long step_count() const { return steps_; }

  // ---- element state (index e) ----
  int element_count() const { return static_cast<int>(position_.size()); }
  int sphere_count() const { return static_cast<int>(sph_pos_.size()); }
  const std::vector<Vec3>& positions() const { return position_; }
  const std::vector<Vec3>& velocities() const { return velocity_; }
  const std::vector<Vec3>& angular_velocities() const { return omega_; }
  const std::vector<Quat>& orientations() const { return orientation_; }
  const std::vector<Vec3>& forces() const { return force_; }    ///< undamped resultant at the last step [N]
  const std::vector<Vec3>& torques() const { return torque_; }  ///< about the centre of mass [N m]
  int element_id(int e) const { return element_id_[e]; }  ///< index at add_element time
  double element_radius(int e) const { return radius_[e]; }
  double element_mass(int e) const { return mass_[e]; }
  double element_volume(int e) const { return volume_[e]; }
  int element_template_id(int e) const { return template_id_[e]; }
  const Vec3& element_principal_inertia(int e) const { return inertia_[e]; }
  /// Sphere range of element e: [sphere_begin(e), sphere_begin(e + 1)).
  int sphere_begin(int e) const { return sph_begin_[e]; }

  void set_velocity(int e, const Vec3& v);
  void set_angular_velocity(int e, const Vec3& w);
  /// Both at once [m/s, rad/s world frame]: the same as set_velocity then set_angular_velocity, with
  /// one rotation matrix and one pass over the spheres instead of two (FIRE sets every element's).
  void set_motion(int e, const Vec3& v, const Vec3& w);
  /// A prescribed element keeps its velocity and angular velocity (forces do not change them).
  void set_prescribed(int e, bool prescribed);
  /// Change the radius R [m] of element e: sphere offsets, radii, mass and inertia scale with it.
  void set_element_radius(int e, double radius);
  /// Every element's radius to base[e] * scale [m] (base: one radius per element, scale > 0): the
  /// same as set_element_radius(e, base[e] * scale) for each e, on the simulation's threads. The
  /// REFD radius control sets them all every step.
  void scale_element_radii(const std::vector<double>& base, double scale);
  /// A new velocity v [m/s] and angular velocity w [rad/s] of element e, written in place.
  using MotionUpdate = std::function<void(int e, Vec3& v, Vec3& w)>;
  /// The same, each element's motion first set by `motion` (as set_motion would): one pass over the
  /// elements where the two calls made two (REFD's FIRE stages change both every step).
  void scale_element_radii(const std::vector<double>& base, double scale, const MotionUpdate& motion);
  /// Runs body(begin, end) over element ranges that together cover [0, element_count()) once each,
  /// on the simulation's threads. The body must write only the state of the elements in its range
  /// (set_motion(e, ...) for e in it), so that nothing depends on the thread count.
  void for_element_ranges(const std::function<void(int begin, int end)>& body);

  // ---- sphere state (index s) ----
  const std::vector<Vec3>& sphere_positions() const { return sph_pos_; }
  const std::vector<double>& sphere_radii() const { return sph_radius_; }
  const std::vector<int>& sphere_elements() const { return sph_elem_; }

  // ---- observables ----
  double kinetic_energy() const;              ///< translational + rotational [J]
  Vec3 linear_momentum() const;               ///< [kg m/s]
  Vec3 angular_momentum() const;              ///< about the origin [kg m^2/s]
  int sphere_contact_count() const;           ///< overlapping sphere pairs of different elements
  int wall_contact_count() const;             ///< sphere-wall contacts
  /// Mean number of inter-element sphere contacts per element: 2 * contacts / elements.
  double coordination_number() const;
  double solid_volume() const;                ///< sum of the elements' union volumes [m^3]
  /// 1 - solid volume / box volume; needs walls.
  double porosity() const;
  /// Roux's grain diameter a [m] (the a of his reduced strain rate and of the growth's inertial
  /// number): the diameter of the sphere whose mass is the mean element mass, m = rho pi a^3 / 6.
  double grain_diameter() const;
  /// Mean |resultant force| over elements divided by the mean contact force magnitude over
  /// sphere-sphere and sphere-wall contacts (0 when there are no contacts): near 0 means static.
  double unbalanced_force_ratio() const;
  /// Store the current orientations as the reference for rotation measurements, and restart the
  /// rotation path from zero.
  void set_rotation_reference();
  /// Angle [rad] of the net rotation of element e since the reference orientation.
  double element_rotation(int e) const;
  double mean_rotation() const;  ///< mean of element_rotation over elements [rad]
  /// Adds each element's net rotation since the previous call (or the reference) to the rotation
  /// path. The net angle cancels rotation back and forth and is bounded by pi; the path does not.
  /// It resolves the path at the interval it is called at (the triaxial shear: every 1e-4 of axial
  /// strain), so that the contacts' vibration over a few steps is not counted.
  void accumulate_rotation_path();
  /// Mean over elements of the rotation path since the reference [rad]: the accumulated part plus
  /// each element's net rotation since the last accumulate_rotation_path().
  double mean_rotation_path() const;

  const NeighborList& neighbor_list() const { return nlist_; }
  /// The listed pairs the steps visit (dem/near_list.hpp).
  const NearList& near_list() const { return near_; }
  /// Off, every step visits every listed pair, as while radii change. The results are the same bits
  /// either way (on, the default, skips pairs that cannot touch); the switch is for checks and
  /// benchmarks.
  void set_near_list(bool enabled) { near_enabled_ = enabled; }
  const PhaseTimes& phase_times() const { return phase_times_; }
  /// Force of each listed pair at the last step (slot p of the neighbor list; zero when apart).
  const std::vector<PairReaction>& pair_forces() const { return pair_force_; }

  // ---- checkpoints (dem/checkpoint.hpp) ----
  /// Writes everything that influences future steps: material and contact parameters, templates,
  /// walls (servo state included), gravity, dt, skin, time, steps, element and sphere arrays, the
  /// neighbor list with its contact history, the last pair forces. Not the thread count (results do
  /// not depend on it) nor the phase times.
  void save_state(BinaryWriter& w) const;
  /// Replaces the whole state by one written by save_state; the next steps are then bit-identical to
  /// those of the saved simulation. Templates: a Simulation without any rebuilds them from their
  /// definition (standard nR, or custom from their spheres); one that has templates keeps them; both
  /// ways they must equal the stored ones bit for bit. Keeps this simulation's thread count. Throws
  /// CheckpointError for truncated or inconsistent data (and then leaves this simulation unchanged).
  void load_state(BinaryReader& r);

 private:
  void sync_spheres(int e);
  void sync_spheres(int e, const Mat3& rot);  // rot: orientation of e as a matrix
  bool is_centred_sphere(int e) const;       // one sphere at the centre of mass
  struct ElementPass;  // the step's constants for integrate_chunk (simulation.cpp)
  void forces_and_motion(PhaseTimes& times);
  void plan_segments(int segments);
  void balance_segments();  // moves the cuts toward equal busy times (after each step)
  struct SegmentWalk;  // one segment's position in its rows and chunks during a step (simulation.cpp)
  void step_segment(int g, const ElementPass& pass, ThreadTeam& team, double& pair_s, double& element_s);
  void list_segment_rows(int g, int top, int last_row);  // segment_rows_[g], when stale
  void pair_block(int i0, int i1);  // the contact law over rows [i0, i1)
  // The contact law over rows [i0, i1) of segment walk.g's top rows: their pairs but the cross ones,
  // then the cross pairs' shares (computed at the segment's start) added in list order.
  void listed_pair_block(const SegmentWalk& walk, int i0, int i1);
  // The rows [i0, i1) in blocks (listed_pair_block from walk.top on), integrating after each block
  // the chunks it completes; adds the seconds spent in each to walk.
  void rows_and_chunks(SegmentWalk& walk, int i0, int i1, const ElementPass& pass);
  // Integrates walk's chunks whose rows end by row b1, in order, up to the first that still needs an
  // earlier segment's cross pairs.
  void integrate_completed(SegmentWalk& walk, int b1, const ElementPass& pass);
  kernel::PairArgs pair_args();  // the pair loops' inputs for this step
  void integrate_chunk(int c, const ElementPass& pass);
  void reduce_chunk_partials();
  void update_near_list();  // rebuilds near_ when needed (at the start of each step)
  void index_chunk_rows();  // chunk_first_row_ and the column rounds, after each near-list build
  void prepare_first_step();
  void rotate_free(int c);  // the free rotations of chunk c's elements
  void update_rigid_body_derived(int e);
  void update_rigid_body_derived(int e, const Mat3& rot);  // rot: orientation of e as a matrix
  // set_element_radius without the check, returning e's growth since the list build [m]; the
  // caller folds it into max_growth_.
  double resize_element(int e, double radius);
  // body(c_begin, c_end) over chunk ranges covering every chunk once: on the team from
  // kParallelLoopElements elements, in one call below (simulation.cpp).
  void for_chunk_ranges(const std::function<void(int c_begin, int c_end)>& body);
  void size_scratch_buffers();  // the step's per-sphere, per-thread and per-chunk buffers

  Material material_;
  ContactParams params_;
  std::vector<ElementTemplate> templates_;
  std::optional<WallBox> walls_;
  Vec3 gravity_ = Vec3::Zero();
  double dt_ = 0.0;
  double skin_ = -1.0;
  int threads_ = 1;
  ThreadTeamSlot team_;  // threads_ threads, made at the first loop that needs them
  double time_ = 0.0;
  long steps_ = 0;
  bool ready_ = false;
  double max_disp_ = 0.0;    // largest sphere move since the near list's build [m]
  double disp_offset_ = 0.0;  // largest sphere move from the Verlet build to the near build [m]
  double max_growth_ = 0.0;  // largest sphere-surface growth since the last list build [m]

  // Elements (structure of arrays).
  std::vector<int> template_id_, element_id_;
  std::vector<double> radius_, mass_, inv_mass_, volume_;
  std::vector<double> growth_since_build_;  // reach added by radius changes since the list build [m]
  std::vector<Vec3> inertia_, inv_inertia_;  // principal, body frame
  std::vector<Vec3> position_, velocity_, omega_, ang_mom_, force_, torque_;
  std::vector<Quat> orientation_, reference_orientation_;
  std::vector<Quat> path_orientation_;  // at the last accumulate_rotation_path()
  double rotation_path_sum_ = 0.0;      // sum over elements of the accumulated path [rad]
  std::vector<unsigned char> prescribed_;
  std::vector<unsigned char> isotropic_;  // equal principal moments: free rotation is exact
  // One sphere at the centre of mass (is_centred_sphere, read twice per element and step): derived
  // from the spheres' offsets, set by add_element and load_state, not in checkpoints.
  std::vector<unsigned char> centred_;
  void set_centred(int e);  // centred_[e] from e's spheres
  std::vector<int> sph_begin_{0};

  // Spheres (structure of arrays).
  std::vector<int> sph_elem_;
  std::vector<Vec3> sph_body_;  // offset from the element centre in the body frame [m]
  std::vector<double> sph_radius_;
  std::vector<Vec3> sph_pos_, sph_vel_, sph_omega_;

  PhaseTimes phase_times_;
  NeighborList nlist_;
  NearList near_;          // the listed pairs the step visits (all of them while radii change)
  bool resized_ = false;   // a radius changed since the last step
  int quiet_steps_ = 0;    // steps since the last radius change
  bool near_enabled_ = true;
  bool element_kernels_ = true;  // set_element_kernels
  std::vector<PairReaction> pair_force_;
  std::vector<Vec3> row_force_, row_torque_;  // per sphere: its share of its own list row

  // Deterministic reductions: fixed-size chunks of elements, summed in chunk order.
  struct WallPartial {
    double force[6], stiffness[6];
    int contacts[6];
    double max_disp2;
  };
  std::vector<WallPartial> partial_;
  // The walls' force on a sphere at x [m] of radius r [m] into fw [N] (frictionless: no moment about
  // its centre), each touching wall's share added to wp; false, with fw untouched, if the sphere is
  // at least r from every wall.
  static bool wall_force(const ElementPass& pass, const Vec3& x, double r, Vec3& fw, WallPartial& wp);
  // The wall forces of spheres s0 .. s0 + count - 1, for the lane kernels: of the ones that touch a
  // wall (wall_force), in order, the offset k (from s0) into which[] and the force into
  // force[3 w ..]; returns how many.
  int sparse_wall_forces(const ElementPass& pass, int s0, int count, int* which, double* force, WallPartial& wp);
  // Chunk c's elements are all free spheres (sphere_kernel.hpp): one sphere at the centre of mass,
  // equal principal moments, not prescribed.
  bool free_sphere_chunk(int c) const;
  // integrate_chunk's forces, leapfrog, rotations and sphere copies for such a chunk, in lanes.
  void advance_sphere_chunk(int c, const ElementPass& pass, WallPartial& wp);
  // The spheres per element if chunk c's elements are all free clumps (clump_kernel.hpp): the same
  // number of spheres, 2 to kClumpMaxSpheres, unequal principal moments, not prescribed; else 0.
  int free_clump_chunk(int c) const;
  // integrate_chunk for such a chunk, one element per lane.
  void advance_clump_chunk(int c, int spheres, const ElementPass& pass, WallPartial& wp);
  std::vector<double> chunk_growth_;  // scale_element_radii: per chunk, the largest growth [m]

  // Interleaving (step_segment): segments of whole chunks, each a task. A segment first computes its
  // cross pairs (rows here, partners in a later segment), then signals, then walks its rows and
  // chunks in order. Its top rows (from the first with a cross pair) go without their cross pairs,
  // whose shares on sphere i it adds from pair_force_ and cross_torque_. A chunk that is a partner
  // of an earlier segment's rows (an incoming chunk) is integrated once every earlier segment has
  // signalled, which they do at their start.
  struct SegmentRows {
    std::vector<int> cross;         // Verlet slots of the cross pairs, in list order
    std::vector<int> listed;        // Verlet slots of the top rows' other pairs, in list order
    std::vector<int> cross_start;   // per row of [top, last]: its first entry of cross
    std::vector<int> listed_start;  // per row of [top, last]: its first entry of listed
  };
  std::vector<int> chunk_first_row_;  // per chunk: the first list row with a pair on its spheres
  // The near list's column entries of each chunk's spheres in rounds: every sphere's first entry,
  // then every second entry, and so on (each sphere's in column order). Consecutive entries then add
  // to different spheres, so the sums do not wait on each other; per sphere, the order is the
  // column's. Per entry, its pair slot and its sphere (the pair's partner, stored: looking it up
  // through the pair cost 2-3 % of the step).
  std::vector<int> col_round_pair_, col_round_sphere_;
  std::vector<int> segment_start_;    // chunk ranges of the segments, segments + 1 entries
  std::vector<double> segment_cut_;   // the same, unrounded: where balance_segments puts them
  std::vector<double> segment_busy_s_;  // per segment, this step's seconds of work (not waiting)
  std::vector<int> segment_top_row_;  // per segment: its first row with a partner in a later segment
  std::vector<SegmentRows> segment_rows_;
  bool segment_rows_stale_ = true;   // the near list or the cuts changed: list_segment_rows again
  std::vector<Vec3> cross_torque_;   // per Verlet slot, of the cross pairs: sphere i's torque [N m]
  std::vector<double> thread_pair_s_, thread_element_s_;  // per thread, this step's busy time
};

}  // namespace dem
