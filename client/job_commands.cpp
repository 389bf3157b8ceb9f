#include "job_commands.hpp"

namespace demctl {

std::string submitted_job_help(dem::JobKind kind) {
  switch (kind) {
    case dem::JobKind::PorosityBounds: return "find n_min, n_max (REFD, paper 2.3)";
    case dem::JobKind::Sample: return "a sample at --rd compressed to --sigma3";
    default: return "a drained triaxial test (paper 3)";
  }
}

JobLeaf::JobLeaf(CLI::App& parent, dem::JobKind k, const std::string& help)
    : kind(k), leaf(parent, dem::job_kind_name(k), help), flags(leaf.app(), k, false) {}

std::string no_job_message(const CLI::App* parent, const std::string& also) {
  const std::string name = command_path(parent);
  const auto word = extra_word(parent);
  const std::string what = word ? "unknown job '" + *word + "'" : name + " needs a job";
  return what + ": allowed porosity-bounds, sample, triaxial" + also + " (see demctl " + name + " --help)";
}

}  // namespace demctl
