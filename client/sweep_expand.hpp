#pragma once
// `demctl sweep JOB`: every job flag may be a comma list ("--rd 47,73 --sigma3 100,200,300"); the
// sweep is the product of the lists, in the order of the flags' names, the last flag varying fastest.
//
// Rule for lists: values are separated by ','. Two flags are not lists: --cycles (its commas
// already separate the cycles of ONE job, as in `run`; it is used as it is by every job of the
// sweep, so cycles cannot be swept: a text with ';' or given for several sweeps is refused) and
// --packing (a file path).
#include <cstddef>
#include <string>
#include <vector>

#include "job_flags.hpp"

namespace demctl {

inline constexpr std::size_t kMaxSweepJobs = 10000;

/// The flag texts of every job of the sweep, each with one value per flag. Throws UsageError for an
/// empty list item, a --cycles with ';', or more than kMaxSweepJobs combinations. Values are not
/// validated here (validate_job_flags does that, combination by combination).
std::vector<FlagTexts> expand_sweep(const FlagTexts& flags);

/// Names of the flags given with more than one value.
std::vector<std::string> swept_flags(const FlagTexts& flags);

}  // namespace demctl
