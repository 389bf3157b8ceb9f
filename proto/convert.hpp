#pragma once
// Conversions between the wire contract (dem.v1, SI) and core/'s structs: the one place where a
// field crosses the wire, used by demctl, the server and the worker. Lossless both ways (doubles are
// carried as doubles), so a job run from the wire computes what the same job runs in-process.
#include <cstdint>

#include "dem/calibration.hpp"
#include "dem/job.hpp"
#include "dem/v1/dem.pb.h"

namespace dem::wire {

v1::JobSpec to_proto(const JobSpec& spec);
/// Threads are not part of the wire spec (a worker's own setting): `threads` fills sample.threads.
JobSpec from_proto(const v1::JobSpec& spec, int threads = 1);

v1::PorosityBounds to_proto(const PorosityBounds& b);
PorosityBounds from_proto(const v1::PorosityBounds& b);

/// A triaxial job's snapshot (the two .vtp texts as bytes).
v1::Snapshot to_proto(const TriaxialSnapshot& s, std::int64_t job_id);

/// seq: the sample's per-job sequence number (from 1).
v1::Sample to_proto(const TriaxialSample& s, long seq);
TriaxialSample from_proto(const v1::Sample& s);

/// mean_rotation, mean_rotation_path: the last sample's rotation and rotation_path [rad].
v1::MacroParameters to_proto(const MacroParameters& m, double mean_rotation, double mean_rotation_path);
MacroParameters from_proto(const v1::MacroParameters& m);

// Calibration campaigns (dem/calibration.hpp).
v1::ModelParameters to_proto(const calibration::Parameters& p);
/// A calibration step's interval (its half-width is not on the wire: low and high are).
v1::ParameterInterval to_proto(const calibration::StepInterval& i);
calibration::Parameters from_proto(const v1::ModelParameters& p);
v1::CalibrationStep to_proto(calibration::Step step);
/// Throws std::invalid_argument for UNSPECIFIED or an unknown value.
calibration::Step from_proto(v1::CalibrationStep step);
/// Zero fields take the planner's defaults (calibration::Settings{}), but for planner_revision: 0
/// stays 0 (a campaign stored before the closing check); the server stamps a new campaign's.
/// rmax_over_rmin is not on it: the campaign's base sample has it (server/campaign.cpp).
calibration::Settings from_proto(const v1::CalibrationSettings& s);
/// Every field filled (the defaults made explicit), for the record.
v1::CalibrationSettings to_proto(const calibration::Settings& s);

v1::Progress to_proto(const Progress& p, const std::string& stage);
/// The protocol part of a Progress (stage and shear fields are the caller's).
Progress from_proto(const v1::Progress& p);
/// The shear's progress (phase "shear"): the current state `now` and the fraction of the final strain.
v1::Progress shear_progress(const TriaxialSample& now, double fraction, const std::string& stage);
/// The state carried by a shear progress: eps1, q, eps_v, porosity, step (the rest zero).
TriaxialSample shear_state(const v1::Progress& p);

v1::RdAt to_proto(RdAt at);
/// Throws InputError (field rd_at) for a value this side does not know.
RdAt from_proto(v1::RdAt at);
/// An attempt of a job with rd_at Sigma3 (JobOutcome::rd_attempts).
v1::RdAttempt to_proto(const RdAttempt& a);

v1::JobKind to_proto(JobKind kind);
/// Throws std::invalid_argument for JOB_KIND_UNSPECIFIED or an unknown value.
JobKind from_proto(v1::JobKind kind);

/// "queued", "running", ... for listings (and /metrics labels).
const char* state_name(v1::JobState state);
/// "running", "succeeded", "failed", "cancelled" for listings (and /metrics labels).
const char* state_name(v1::CampaignState state);

}  // namespace dem::wire
