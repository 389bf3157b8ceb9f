#pragma once
// What `demctl run`, `submit` and `sweep` share: one subcommand per job kind, each with the job flags
// (job_flags.hpp).
#include <CLI/CLI.hpp>
#include <string>

#include "dem/job.hpp"
#include "job_flags.hpp"
#include "service_command.hpp"

namespace demctl {

/// The kinds a job command takes, in --help order.
inline constexpr dem::JobKind kJobKinds[] = {dem::JobKind::PorosityBounds, dem::JobKind::Sample,
                                             dem::JobKind::Triaxial};

/// What a job of `kind` is, for `submit --help` and `sweep --help`.
std::string submitted_job_help(dem::JobKind kind);

/// `submit KIND` or `sweep KIND` on `parent`: the connection flags, then the job flags of `kind`
/// without --threads (the worker's setting).
struct JobLeaf {
  JobLeaf(CLI::App& parent, dem::JobKind kind, const std::string& help);

  dem::JobKind kind;
  ServiceLeaf leaf;
  JobFlagSet flags;
};

/// `parent` (run, submit, sweep) given without a job: "unknown job 'X': allowed porosity-bounds, sample,
/// triaxial ALSO (see demctl PARENT --help)" for a word X, else "PARENT needs a job: ...".
std::string no_job_message(const CLI::App* parent, const std::string& also = "");

}  // namespace demctl
