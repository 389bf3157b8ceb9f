// Checkpoints (issue 6): a Simulation saved and loaded steps on bit for bit; a job checkpointed in any
// stage and resumed (on another thread count, once or twice) emits exactly the remaining samples and
// the same outcome as the uninterrupted run; checkpoints taken without stopping change nothing; bad
// blobs are refused with a reason.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "dem/checkpoint.hpp"
#include "dem/job.hpp"
#include "test_support.hpp"

namespace {

using dem::CheckpointError;
using dem::CheckpointInfo;
using dem::JobEvents;
using dem::JobOutcome;
using dem::JobSpec;
using dem::TriaxialSample;
using dem::test::seconds_since;

template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), sizeof(T) * a.size()) == 0);
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

std::string save(const dem::Simulation& sim) {
  dem::BinaryWriter w;
  sim.save_state(w);
  return w.take();
}

void expect_same_state(const dem::Simulation& a, const dem::Simulation& b) {
  EXPECT_TRUE(same_bytes(a.positions(), b.positions()));
  EXPECT_TRUE(same_bytes(a.velocities(), b.velocities()));
  EXPECT_TRUE(same_bytes(a.angular_velocities(), b.angular_velocities()));
  EXPECT_TRUE(same_bytes(a.orientations(), b.orientations()));
  EXPECT_TRUE(same_bytes(a.forces(), b.forces()));
  EXPECT_TRUE(same_bytes(a.sphere_positions(), b.sphere_positions()));
  EXPECT_TRUE(same_bytes(a.pair_forces(), b.pair_forces()));
  EXPECT_TRUE(same_bytes(a.neighbor_list().history(), b.neighbor_list().history()));
  EXPECT_EQ(a.neighbor_list().build_count(), b.neighbor_list().build_count());
  EXPECT_EQ(a.step_count(), b.step_count());
  EXPECT_TRUE(same_bits(a.time(), b.time()));
  for (int w = 0; w < 6; ++w) {
    const dem::Wall& x = a.walls().walls()[w];
    const dem::Wall& y = b.walls().walls()[w];
    EXPECT_TRUE(same_bits(x.position, y.position) && same_bits(x.velocity, y.velocity) &&
                same_bits(x.stress, y.stress) && same_bits(x.integral_speed, y.integral_speed))
        << "wall " << w;
  }
}

// 1. A packing in the middle of a servo compression (contacts, history, moving walls, integral servo
// state, a friction changed on the way), saved and loaded into a fresh Simulation: 200 more steps on
// both, bit-identical, on different thread counts.
TEST(Checkpoint, SimulationRoundTripStepsOnBitIdentical) {
  dem::test::PackingOptions o;
  o.count = 300;
  o.max_steps = 2500;
  o.initial_solid_fraction = 0.35;
  o.threads = 1;
  dem::Simulation a = dem::test::make_packing(o);
  a.set_threads(2);
  for (int axis = 0; axis < 3; ++axis) a.walls().set_stress(axis, 120e3, a.walls().wall(axis, 0).max_speed, 0.3, 0.01);
  a.set_friction_deg(12.0);
  a.step(50);
  ASSERT_GT(a.sphere_contact_count(), 150);

  const auto t0 = std::chrono::steady_clock::now();
  const std::string blob = save(a);
  const double t_save = seconds_since(t0);
  dem::Simulation b(dem::Material{});
  b.set_threads(1);
  const auto t1 = std::chrono::steady_clock::now();
  dem::BinaryReader r(blob);
  b.load_state(r);
  const double t_load = seconds_since(t1);
  EXPECT_EQ(r.remaining(), 0u);
  std::printf("%d elements, %d spheres, %d pairs: state %zu bytes, save %.2f ms, load %.2f ms\n", a.element_count(),
              a.sphere_count(), a.neighbor_list().pair_count(), blob.size(), 1e3 * t_save, 1e3 * t_load);
  EXPECT_EQ(b.threads(), 1);
  EXPECT_EQ(b.material().friction_deg, 12.0);
  EXPECT_EQ(save(b), blob) << "save(load(x)) == x";
  expect_same_state(a, b);
  EXPECT_TRUE(same_bits(a.unbalanced_force_ratio(), b.unbalanced_force_ratio()));

  const long builds = a.neighbor_list().build_count();
  a.step(200);
  b.step(200);
  expect_same_state(a, b);
  EXPECT_GT(a.neighbor_list().build_count(), builds) << "the 200 steps should include a list rebuild";
  EXPECT_EQ(save(a), save(b));

  // A simulation holding other templates refuses the state.
  dem::Simulation c(dem::Material{});
  c.add_template(dem::ElementTemplate::standard(4, 0.5));
  dem::BinaryReader r2(blob);
  EXPECT_THROW(c.load_state(r2), CheckpointError);
  // Truncated state: an error, never a crash.
  for (std::size_t cut : {std::size_t{0}, std::size_t{3}, blob.size() / 3, blob.size() - 1}) {
    dem::Simulation d(dem::Material{});
    dem::BinaryReader r3(std::string_view(blob).substr(0, cut));
    EXPECT_THROW(d.load_state(r3), CheckpointError) << "cut at " << cut;
  }
}

TEST(Checkpoint, ReaderRefusesAbsurdLengths) {
  dem::BinaryWriter w;
  w.u64(1ull << 60);  // a vector "of 2^60 doubles"
  w.f64(1.0);
  dem::BinaryReader r(w.bytes());
  EXPECT_THROW(r.f64_vector("v"), CheckpointError);
  dem::BinaryReader r2(w.bytes());
  EXPECT_THROW(r2.str("s"), CheckpointError);
  dem::BinaryWriter x;
  x.i32(-5);
  x.f64(-0.0);
  x.str("abc");
  dem::BinaryReader r3(x.bytes());
  EXPECT_EQ(r3.i32(), -5);
  EXPECT_TRUE(same_bits(r3.f64(), -0.0));
  EXPECT_EQ(r3.str(), "abc");
  EXPECT_THROW(r3.u8(), CheckpointError);
}

// ---------------------------------------------------------------- jobs

// A small triaxial job with every stage (bounds, sample, isotropic, shear with one unload-reload
// cycle): 60 1R elements, a soft contact and a fast REFD.
JobSpec small_job(int threads) {
  JobSpec s;
  s.kind = dem::JobKind::Triaxial;
  s.material.contact_modulus = 100e6;
  s.material.friction_deg = 30.0;
  s.sample.spheres_per_element = 1;
  s.sample.angularity = 0.0;
  s.sample.elements = 60;
  s.sample.seed = 3;
  s.sample.threads = threads;
  s.refd.growth_rate = 3e-3;
  s.refd.friction_steps = 3;
  s.refd.unbalanced_max = 0.03;
  s.rd = 0.5;
  s.sigma3 = 20e3;
  s.triaxial.inertial_number = 2e-3;
  s.triaxial.final_strain = 0.01;
  s.triaxial.sample_interval = 2e-3;
  s.triaxial.initial_sample_interval = 5e-4;
  s.triaxial.cycles = {{0.004, 0.5}};
  return s;
}

bool same_sample(const TriaxialSample& a, const TriaxialSample& b) {
  return a.step == b.step && std::memcmp(&a, &b, sizeof a) == 0;
}

void expect_same_samples(const std::vector<TriaxialSample>& a, const std::vector<TriaxialSample>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(same_sample(a[k], b[k])) << "sample " << k;
}

void expect_same_outcome(const JobOutcome& a, const JobOutcome& b) {
  EXPECT_TRUE(same_bits(a.bounds.n_max, b.bounds.n_max));
  EXPECT_TRUE(same_bits(a.bounds.n_min, b.bounds.n_min));
  EXPECT_EQ(a.bounds.steps, b.bounds.steps);
  ASSERT_EQ(a.bounds.path.size(), b.bounds.path.size());
  for (std::size_t k = 0; k < a.bounds.path.size(); ++k) {
    EXPECT_TRUE(same_bits(a.bounds.path[k].porosity, b.bounds.path[k].porosity));
    EXPECT_TRUE(same_bits(a.bounds.path[k].mean_stress, b.bounds.path[k].mean_stress));
    EXPECT_EQ(a.bounds.path[k].step, b.bounds.path[k].step);
  }
  EXPECT_EQ(a.bounds_found, b.bounds_found);
  ASSERT_EQ(a.prepared.has_value(), b.prepared.has_value());
  if (a.prepared) {
    EXPECT_TRUE(same_bits(a.prepared->porosity, b.prepared->porosity));
    EXPECT_TRUE(same_bits(a.prepared->rd, b.prepared->rd));
    EXPECT_TRUE(same_bits(a.prepared->coordination, b.prepared->coordination));
    EXPECT_TRUE(same_bits(a.prepared->friction_at_stop_deg, b.prepared->friction_at_stop_deg));
    EXPECT_EQ(a.prepared->steps, b.prepared->steps);
  }
  ASSERT_EQ(a.isotropic.has_value(), b.isotropic.has_value());
  if (a.isotropic) {
    EXPECT_TRUE(same_bits(a.isotropic->porosity, b.isotropic->porosity));
    EXPECT_TRUE(same_bits(a.isotropic->max_stress_error, b.isotropic->max_stress_error));
    EXPECT_EQ(a.isotropic->steps, b.isotropic->steps);
  }
  ASSERT_EQ(a.triaxial.has_value(), b.triaxial.has_value());
  if (a.triaxial) {
    expect_same_samples(a.triaxial->samples, b.triaxial->samples);
    EXPECT_TRUE(same_bits(a.triaxial->strain_rate, b.triaxial->strain_rate));
    EXPECT_TRUE(same_bits(a.triaxial->sigma3_max_deviation, b.triaxial->sigma3_max_deviation));
    EXPECT_EQ(a.triaxial->steps, b.triaxial->steps);
    EXPECT_TRUE(same_bits(a.triaxial->macro.phi_peak_deg, b.triaxial->macro.phi_peak_deg));
    EXPECT_TRUE(same_bits(a.triaxial->macro.psi_deg, b.triaxial->macro.psi_deg));
    EXPECT_TRUE(same_bits(a.triaxial->macro.E0, b.triaxial->macro.E0));
    EXPECT_TRUE(same_bits(a.triaxial->macro.phi_c_deg, b.triaxial->macro.phi_c_deg));
  }
}

/// One run of a job: everything it emitted.
struct JobRun {
  JobOutcome outcome;
  bool cancelled = false;
  std::vector<TriaxialSample> samples;
  std::vector<std::string> stages;
  std::map<std::string, int> polls;  // per stage label
  std::vector<CheckpointInfo> infos;
  std::string blob;  // the last checkpoint
};

/// Runs `spec` (resumed from `resume` if not empty). With stop_stage >= 0: a checkpoint at poll
/// `stop_poll` (1-based) of the stage with that index in the plan, then JobCancelled. With every:
/// a checkpoint at every poll, without stopping.
JobRun run(const JobSpec& spec, const std::string& resume = {}, int stop_stage = -1, int stop_poll = 0,
        bool every = false) {
  JobRun out;
  JobEvents ev;
  ev.on_stage = [&](const std::string& s) { out.stages.push_back(s); };
  ev.on_sample = [&](const TriaxialSample& s) { out.samples.push_back(s); };
  ev.checkpoint_due = [&] {
    const std::string& stage = out.stages.back();
    const int n = ++out.polls[stage];
    if (every) return true;
    return stop_stage >= 0 && stage.rfind(std::to_string(stop_stage + 1) + "/", 0) == 0 && n == stop_poll;
  };
  ev.on_checkpoint = [&](const CheckpointInfo& info, std::string blob) {
    out.infos.push_back(info);
    out.blob = std::move(blob);
    if (!every) throw dem::JobCancelled("checkpoint taken");
  };
  try {
    out.outcome = dem::run_job(spec, ev, resume);
  } catch (const dem::JobCancelled&) {
    out.cancelled = true;
  }
  return out;
}

const JobRun& reference() {
  static const JobRun r = [] {
    const auto t0 = std::chrono::steady_clock::now();
    JobRun x = run(small_job(1));
    std::printf("reference: %zu samples, %.1f s; polls:", x.samples.size(), seconds_since(t0));
    for (const auto& [stage, n] : x.polls) std::printf(" [%s] %d", stage.c_str(), n);
    std::printf("\n");
    return x;
  }();
  return r;
}

/// The samples of a run that stopped at a checkpoint, then of its resumption, are the reference's.
void expect_resumed_equal(const JobRun& first, const JobRun& resumed) {
  const JobRun& ref = reference();
  ASSERT_TRUE(first.cancelled);
  ASSERT_FALSE(resumed.cancelled);
  ASSERT_EQ(first.infos.size(), 1u);
  EXPECT_EQ(first.infos[0].samples_emitted, static_cast<long>(first.samples.size()));
  EXPECT_EQ(first.infos[0].stage, first.stages.back());
  EXPECT_EQ(resumed.stages.front(), first.stages.back()) << "resumed in the stage of the checkpoint";
  std::vector<TriaxialSample> all = first.samples;
  all.insert(all.end(), resumed.samples.begin(), resumed.samples.end());
  expect_same_samples(all, ref.samples);
  expect_same_outcome(resumed.outcome, ref.outcome);
  // Stage times: the reference ran all four stages itself; the resumed run times the stage it
  // resumed in from the checkpoint's step, and each later one whole, with the reference's steps.
  const auto& rt = ref.outcome.stage_times;
  ASSERT_EQ(rt.size(), 4u);
  long total = 0;
  for (const dem::StageTime& t : rt) {
    EXPECT_FALSE(t.resumed);
    EXPECT_EQ(t.steps_this_run, t.steps);
    EXPECT_GE(t.seconds, 0.0);
    total += t.steps;
  }
  EXPECT_EQ(total, ref.outcome.bounds.steps + ref.outcome.prepared->steps + ref.outcome.isotropic->steps +
                       ref.outcome.triaxial->steps);
  const auto& st = resumed.outcome.stage_times;
  ASSERT_FALSE(st.empty());
  ASSERT_LE(st.size(), rt.size());
  const std::size_t k0 = rt.size() - st.size();
  EXPECT_TRUE(st.front().resumed);
  EXPECT_EQ(st.front().steps, rt[k0].steps);
  EXPECT_GT(st.front().steps_this_run, 0);
  EXPECT_LE(st.front().steps_this_run, st.front().steps);
  EXPECT_EQ(st.front().steps_this_run, rt[k0].steps - (first.infos[0].step - [&] {
              long before = 0;
              for (std::size_t k = 0; k < k0; ++k) before += rt[k].steps;
              return before;
            }()));
  for (std::size_t k = 1; k < st.size(); ++k) {
    EXPECT_FALSE(st[k].resumed);
    EXPECT_EQ(st[k].steps, rt[k0 + k].steps);
    EXPECT_EQ(st[k].stage, rt[k0 + k].stage);
  }
}

// 2. A checkpoint in each stage, resumed on another thread count. Two threads only where the run
// is short: on two busy cores a 60-element system is several times slower on two threads than on one.
TEST(Checkpoint, JobResumedInEveryStageIsBitIdentical) {
  const JobRun& ref = reference();
  ASSERT_EQ(ref.stages.size(), 4u);
  ASSERT_TRUE(ref.outcome.triaxial);
  ASSERT_GE(ref.samples.size(), 10u);
  struct Case {
    int stage;
    int poll;  // > 0: that poll; 0: the middle poll of the stage; < 0: that many before its last poll
    int threads_first, threads_resumed;
  };
  // Porosity bounds: in the growth phase (2 -> 1 threads) and in the last friction decrement;
  // sample: mid-way and in its final stabilisation; isotropic: mid-stage; triaxial: mid-stage and
  // near the end (1 -> 2 threads).
  const Case cases[] = {{0, 3, 2, 1}, {0, -1, 1, 1}, {1, 0, 1, 1}, {1, -1, 1, 1},
                        {2, 0, 1, 1}, {3, 0, 1, 1},  {3, -3, 1, 2}};
  for (const Case& c : cases) {
    SCOPED_TRACE("stage " + ref.stages[c.stage] + ", poll " + std::to_string(c.poll));
    const int polls = ref.polls.at(ref.stages[c.stage]);
    ASSERT_GE(polls, 3);
    const int k = c.poll > 0 ? c.poll : (c.poll == 0 ? polls / 2 + 1 : polls + c.poll);
    const auto t0 = std::chrono::steady_clock::now();
    const JobRun first = run(small_job(c.threads_first), {}, c.stage, k);
    ASSERT_TRUE(first.cancelled);
    const dem::CheckpointInfo info = dem::read_checkpoint_info(first.blob);
    EXPECT_EQ(info.stage, ref.stages[c.stage]);
    EXPECT_EQ(info.step, first.infos[0].step);
    EXPECT_GT(info.step, 0);
    EXPECT_EQ(info.samples_emitted, static_cast<long>(first.samples.size()));
    if (c.stage < 3) {
      EXPECT_EQ(info.samples_emitted, 0);
    } else {
      EXPECT_GT(info.samples_emitted, 0);
    }
    const JobRun resumed = run(small_job(c.threads_resumed), first.blob);
    std::printf("stage %s: checkpoint at poll %d/%d, step %ld, %ld samples before, %zu bytes (%.1f s)\n",
                info.stage.c_str(), k, polls, info.step, info.samples_emitted, first.blob.size(), seconds_since(t0));
    expect_resumed_equal(first, resumed);
  }
}

// 3. Checkpointed again during the resumed run, resumed again.
TEST(Checkpoint, JobResumedTwiceIsBitIdentical) {
  const JobRun& ref = reference();
  const int prep = ref.polls.at(ref.stages[1]), shear = ref.polls.at(ref.stages[3]);
  ASSERT_GE(shear, 8);
  const JobRun first = run(small_job(1), {}, 1, prep / 2);  // in the sample preparation
  ASSERT_TRUE(first.cancelled);
  const JobRun second = run(small_job(1), first.blob, 3, shear - 4);  // late in the shear
  ASSERT_TRUE(second.cancelled);
  const CheckpointInfo info = dem::read_checkpoint_info(second.blob);
  EXPECT_EQ(info.stage, ref.stages[3]);
  EXPECT_EQ(info.samples_emitted, static_cast<long>(second.samples.size()));
  const JobRun third = run(small_job(2), second.blob);
  ASSERT_FALSE(third.cancelled);
  std::vector<TriaxialSample> all = first.samples;
  all.insert(all.end(), second.samples.begin(), second.samples.end());
  all.insert(all.end(), third.samples.begin(), third.samples.end());
  expect_same_samples(all, ref.samples);
  expect_same_outcome(third.outcome, ref.outcome);
  // A checkpoint's step counts the whole job: more than the steps of the stages before the shear.
  EXPECT_GT(info.step, ref.outcome.bounds.steps + ref.outcome.prepared->steps + ref.outcome.isotropic->steps);
}

// 4. Checkpoints at every poll, without stopping, change nothing; their steps increase.
TEST(Checkpoint, CheckpointsAtEveryPollChangeNothing) {
  const JobRun& ref = reference();
  const JobRun all = run(small_job(1), {}, -1, 0, true);
  ASSERT_FALSE(all.cancelled);
  expect_same_samples(all.samples, ref.samples);
  expect_same_outcome(all.outcome, ref.outcome);
  int polls = 0;
  for (const auto& [stage, n] : ref.polls) polls += n;
  EXPECT_EQ(static_cast<int>(all.infos.size()), polls);
  for (std::size_t k = 1; k < all.infos.size(); ++k) EXPECT_GT(all.infos[k].step, all.infos[k - 1].step);
  EXPECT_EQ(all.stages, ref.stages);
}

// A triaxial job on a packing of two-sphere clumps (a custom template, rebuilt from the packing when
// resuming): checkpoints in the isotropic compression and in the shear resume bit-identically.
TEST(Checkpoint, PackingJobResumesBitIdentical) {
  std::string text = "# box 0 0 0 0.4 0.4 0.4\n";
  char line[160];
  int id = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k, ++id) {
        const double x = 0.05 + 0.1 * i + 1e-3 * ((i * 7 + j * 3 + k) % 5), y = 0.05 + 0.1 * j, z = 0.05 + 0.1 * k;
        const double r = 0.03 + 0.001 * ((i + j + k) % 3);
        for (int side = -1; side <= 1; side += 2) {
          std::snprintf(line, sizeof line, "%.6f %.6f %.6f %.6f %d\n", x + side * 0.015, y, z, r, id);
          text += line;
        }
      }
  JobSpec spec = small_job(1);
  spec.packing = text;
  spec.packing_name = "clumps";
  spec.triaxial.final_strain = 0.006;
  spec.triaxial.cycles.clear();
  const JobRun ref = run(spec);
  ASSERT_FALSE(ref.cancelled);
  ASSERT_EQ(ref.stages.size(), 2u);
  EXPECT_EQ(ref.outcome.packing_elements, 64);
  for (int stage = 0; stage < 2; ++stage) {
    SCOPED_TRACE(ref.stages[stage]);
    const int polls = ref.polls.at(ref.stages[stage]);
    ASSERT_GE(polls, 2);
    const JobRun first = run(spec, {}, stage, polls / 2);
    ASSERT_TRUE(first.cancelled);
    JobSpec other_threads = spec;
    other_threads.sample.threads = 2;
    const JobRun resumed = run(other_threads, first.blob);
    ASSERT_FALSE(resumed.cancelled);
    std::vector<TriaxialSample> all = first.samples;
    all.insert(all.end(), resumed.samples.begin(), resumed.samples.end());
    expect_same_samples(all, ref.samples);
    expect_same_outcome(resumed.outcome, ref.outcome);
    EXPECT_EQ(resumed.outcome.packing_elements, 64);
  }
}

// 5, 6. Bad blobs are refused with a reason; the header reads back.
std::string message_of(const JobSpec& spec, const std::string& blob) {
  try {
    dem::run_job(spec, {}, blob);
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "(no CheckpointError)";
}

TEST(Checkpoint, BadBlobsAreRefused) {
  JobSpec spec = small_job(1);
  spec.kind = dem::JobKind::PorosityBounds;
  const JobRun first = run(spec, {}, 0, 3);
  ASSERT_TRUE(first.cancelled);
  const std::string& blob = first.blob;
  ASSERT_GT(blob.size(), dem::kCheckpointHeaderBytes);
  const CheckpointInfo info = dem::read_checkpoint_info(blob);
  EXPECT_EQ(info.stage, "1/1 porosity bounds");
  EXPECT_EQ(info.step, first.infos[0].step);
  EXPECT_EQ(info.step, 150);  // polls every 50 steps
  EXPECT_EQ(info.samples_emitted, 0);

  const auto contains = [](const std::string& s, const char* what) { return s.find(what) != std::string::npos; };
  std::string bad = blob;
  bad[0] = 'X';
  EXPECT_TRUE(contains(message_of(spec, bad), "magic")) << message_of(spec, bad);
  EXPECT_THROW(dem::read_checkpoint_info(bad), CheckpointError);
  EXPECT_TRUE(contains(message_of(spec, "hello"), "magic"));

  bad = blob;
  bad[8] = 1;  // format version 1: an older worker's (its walls kept the servo's integral as summed errors;
               // version 2 had no rotation path)
  const std::string version = message_of(spec, bad);
  EXPECT_TRUE(contains(version, "version 1") && contains(version, "reads version 3")) << version;

  for (std::size_t cut : {std::size_t{7}, std::size_t{12}, std::size_t{27}, std::size_t{28}, std::size_t{100},
                          blob.size() / 2, blob.size() - 1}) {
    const std::string m = message_of(spec, blob.substr(0, cut));
    EXPECT_TRUE(contains(m, "truncated") || contains(m, "magic")) << "cut " << cut << ": " << m;
    EXPECT_THROW(dem::read_checkpoint_info(blob.substr(0, cut)), CheckpointError);
  }
  EXPECT_TRUE(contains(message_of(spec, blob + "x"), "padded"));

  for (std::size_t at : {dem::kCheckpointHeaderBytes + 3, blob.size() / 2, blob.size() - 5}) {
    bad = blob;
    bad[at] ^= 0x10;
    const std::string m = message_of(spec, bad);
    EXPECT_TRUE(contains(m, "checksum")) << "byte " << at << ": " << m;
  }
  bad = blob;
  bad[20] ^= 1;  // the checksum itself
  EXPECT_TRUE(contains(message_of(spec, bad), "checksum"));

  JobSpec other = spec;
  other.sample.seed = 4;
  EXPECT_TRUE(contains(message_of(other, blob), "another job spec")) << message_of(other, blob);
  JobSpec more_threads = spec;  // the thread count is not part of the spec's identity
  more_threads.sample.threads = 2;
  EXPECT_EQ(dem::job_spec_fingerprint(more_threads), dem::job_spec_fingerprint(spec));
  EXPECT_NE(dem::job_spec_fingerprint(other), dem::job_spec_fingerprint(spec));
  // The preparation's own material is part of it: a damping of its own, another stiffness cap, and
  // the one value of each is not taken for the other.
  JobSpec damped = spec, capped = spec, same_value = spec, frictionless = spec;
  damped.refd.damping = 0.07;
  capped.refd.max_stiffness_ratio = 2e4;
  same_value.refd.growth_inertial_number = 0.07;
  frictionless.refd.frictionless_damping = 0.07;
  JobSpec fire_off = spec;
  fire_off.refd.fire_time_step_factor = 0.0;
  for (const JobSpec* s : {&damped, &capped, &same_value, &frictionless, &fire_off})
    EXPECT_NE(dem::job_spec_fingerprint(*s), dem::job_spec_fingerprint(spec));
  EXPECT_NE(dem::job_spec_fingerprint(damped), dem::job_spec_fingerprint(same_value));
  EXPECT_NE(dem::job_spec_fingerprint(damped), dem::job_spec_fingerprint(frictionless));
  EXPECT_NE(dem::prepared_sample_fingerprint(damped), dem::prepared_sample_fingerprint(spec));

  // A blob of this spec resumes (porosity bounds: the same as the uninterrupted run).
  const JobRun resumed = run(spec, blob);
  const JobOutcome alone = dem::run_job(spec);
  expect_same_outcome(resumed.outcome, alone);
}

// Issue 20: a sample job with rd_at Sigma3 prepares its sample again until the RD at sigma3 is
// reached; a checkpoint taken during attempt 2 (its preparation, its compression) resumes the same
// iteration: the same attempts, the same outcome, bit for bit, on another thread count.
JobSpec rd_at_sigma3_job(int threads) {
  // small_job's material, with the 300 elements and REFD of test_triaxial_job's small_triaxial: RD 50 %
  // prepared is 54 % at 20 kPa.
  JobSpec s = small_job(threads);
  s.kind = dem::JobKind::Sample;
  s.sample.elements = 300;
  s.refd.growth_rate = 2e-4;
  s.refd.friction_steps = 5;
  s.refd.unbalanced_max = dem::RefdParams{}.unbalanced_max;
  s.rd_at = dem::RdAt::Sigma3;
  return s;
}

/// Runs spec, taking a checkpoint (then stopping) at poll `poll` of the stage labelled `label`.
JobRun run_to_label(const JobSpec& spec, const std::string& resume, const std::string& label, int poll) {
  JobRun out;
  JobEvents ev;
  ev.on_stage = [&](const std::string& s) { out.stages.push_back(s); };
  ev.checkpoint_due = [&] { return ++out.polls[out.stages.back()] == poll && out.stages.back() == label; };
  ev.on_checkpoint = [&](const CheckpointInfo& info, std::string blob) {
    out.infos.push_back(info);
    out.blob = std::move(blob);
    throw dem::JobCancelled("checkpoint taken");
  };
  try {
    out.outcome = dem::run_job(spec, ev, resume);
  } catch (const dem::JobCancelled&) {
    out.cancelled = true;
  }
  return out;
}

TEST(Checkpoint, RdAtSigma3ResumedDuringAttempt2IsBitIdentical) {
  const auto t0 = std::chrono::steady_clock::now();
  const JobRun ref = run(rd_at_sigma3_job(1), {}, -1, 0, false);
  ASSERT_FALSE(ref.cancelled);
  const auto& attempts = ref.outcome.rd_attempts;
  ASSERT_GE(attempts.size(), 2u) << "no case for the test: the first attempt was close enough";
  const std::string sample2 = "2/3 sample at RD (attempt 2)", iso2 = "3/3 isotropic compression (attempt 2)";
  ASSERT_GT(ref.polls.count(sample2), 0u);
  for (const std::string& label : {sample2, iso2}) {
    SCOPED_TRACE(label);
    const int polls = ref.polls.count(label) ? ref.polls.at(label) : 0;
    ASSERT_GE(polls, 2);
    const JobRun first = run_to_label(rd_at_sigma3_job(1), {}, label, polls / 2 + 1);
    ASSERT_TRUE(first.cancelled);
    EXPECT_EQ(dem::read_checkpoint_info(first.blob).stage, label);
    const JobRun resumed = run(rd_at_sigma3_job(2), first.blob);
    ASSERT_FALSE(resumed.cancelled);
    EXPECT_EQ(resumed.stages.front(), label) << "resumed in the stage and attempt of the checkpoint";
    expect_same_outcome(resumed.outcome, ref.outcome);
    const auto& got = resumed.outcome.rd_attempts;
    ASSERT_EQ(got.size(), attempts.size());
    for (std::size_t k = 0; k < got.size(); ++k) {
      EXPECT_TRUE(same_bits(got[k].target_rd, attempts[k].target_rd)) << k;
      EXPECT_TRUE(same_bits(got[k].rd_prepared, attempts[k].rd_prepared)) << k;
      EXPECT_TRUE(same_bits(got[k].rd_at_sigma3, attempts[k].rd_at_sigma3)) << k;
      EXPECT_EQ(got[k].steps, attempts[k].steps) << k;
    }
  }
  // The fingerprint tells the modes apart: a checkpoint of one does not resume the other.
  JobSpec prepared_mode = rd_at_sigma3_job(1);
  prepared_mode.rd_at = dem::RdAt::Preparation;
  EXPECT_NE(dem::job_spec_fingerprint(prepared_mode), dem::job_spec_fingerprint(rd_at_sigma3_job(1)));
  EXPECT_NE(dem::prepared_sample_fingerprint(prepared_mode), dem::prepared_sample_fingerprint(rd_at_sigma3_job(1)));
  const JobRun other = run_to_label(prepared_mode, {}, "2/3 sample at RD", 2);
  ASSERT_TRUE(other.cancelled);
  EXPECT_NE(message_of(rd_at_sigma3_job(1), other.blob).find("checkpoint of another job spec"), std::string::npos);
  std::printf("rd_at sigma3: %zu attempts, reference and 2 resumptions (%.1f s)\n", attempts.size(), seconds_since(t0));
}

}  // namespace

// The fingerprints are written from the one list of result inputs (dem/result_inputs.hpp). The
// fingerprints of prepared samples and checkpoints made before it must hold: this is the encoding
// they were made with (written out here on purpose, not shared), for a spec with none and with
// every optional input.
std::uint64_t prepared_fingerprint_as_made_before_the_list(const JobSpec& spec) {
  dem::BinaryWriter w;
  w.str("dem::PreparedSample/1");
  const dem::Material& m = spec.material;
  for (double v : {m.contact_modulus, m.stiffness_ratio, m.friction_deg, m.density, m.local_damping}) w.f64(v);
  const dem::SampleSpec& s = spec.sample;
  w.i32(s.spheres_per_element);
  w.f64(s.angularity);
  w.i32(s.elements);
  w.f64(s.rmax_over_rmin);
  w.f64(s.box_volume);
  w.u64(s.seed);
  const dem::RefdParams& f = spec.refd;
  for (double v : {f.sigma0, f.growth_rate, f.unbalanced_max, f.stress_tolerance}) w.f64(v);
  if (f.growth_inertial_number > 0.0) w.f64(f.growth_inertial_number);
  const auto named = [&w](const char* name, double v) {
    w.str(name);
    w.f64(v);
  };
  if (f.damping != -1.0) named("refd.damping", f.damping);
  if (f.frictionless_damping != -1.0) named("refd.frictionless_damping", f.frictionless_damping);
  if (f.max_stiffness_ratio > 0.0) named("refd.max_stiffness_ratio", f.max_stiffness_ratio);
  if (f.fire_time_step_factor > 0.0) named("refd.fire_time_step_factor", f.fire_time_step_factor);
  w.i32(f.friction_steps);
  w.i64(f.max_steps);
  w.f64(spec.rd);
  w.boolean(false);  // no bounds
  return dem::fnv1a64(w.bytes().data(), w.size());
}

TEST(Checkpoint, FingerprintsMadeBeforeTheOneListOfInputsHold) {
  JobSpec none;
  none.kind = dem::JobKind::Preparation;
  none.rd = 0.73;
  none.refd.damping = -1.0;
  none.refd.frictionless_damping = -1.0;
  none.refd.max_stiffness_ratio = 0.0;
  none.refd.fire_time_step_factor = 0.0;
  JobSpec every = none;
  every.refd.growth_inertial_number = 0.01;
  every.refd.damping = 0.05;
  every.refd.frictionless_damping = 0.2;
  every.refd.max_stiffness_ratio = 1e4;
  every.refd.fire_time_step_factor = 2.0;
  for (const JobSpec& spec : {none, every, JobSpec{}}) {  // and the defaults
    EXPECT_EQ(dem::prepared_sample_fingerprint(spec), prepared_fingerprint_as_made_before_the_list(spec));
  }
  EXPECT_NE(dem::prepared_sample_fingerprint(none), dem::prepared_sample_fingerprint(every));
}
