#include "sweep_expand.hpp"

#include <sstream>

namespace demctl {

namespace {

/// For a flag whose commas separate the items of one job's list (used by every job of the sweep):
/// what a sweep allows for it; nullptr for any other flag.
const char* one_list_for_every_job(const std::string& name) {
  if (name == "--cycles")
    return "one cycle list AT[:FRACTION],... used by every job of the sweep (cycles cannot be swept; commas separate "
           "the cycles of one job)";
  if (name == "--snapshots") return "one strain list used by every job of the sweep (snapshots cannot be swept)";
  return nullptr;
}

bool is_list_flag(const std::string& name) { return name != "--packing" && !one_list_for_every_job(name); }

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> items;
  std::string item;
  std::stringstream in(text);
  while (std::getline(in, item, ',')) items.push_back(item);
  if (text.empty() || text.back() == ',') items.push_back("");  // "40," has an empty last item
  return items;
}

/// The values of each given list flag.
std::vector<std::pair<std::string, std::vector<std::string>>> lists(const FlagTexts& flags) {
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  for (const std::string& name : flags.given) {
    const std::string& text = flags.text.at(name);
    if (!is_list_flag(name)) {
      if (const char* allowed = one_list_for_every_job(name); allowed && text.find(';') != std::string::npos)
        throw UsageError(name + " = " + text + ": allowed " + allowed);
      continue;
    }
    out.emplace_back(name, split(text));
  }
  return out;
}

}  // namespace

std::vector<std::string> swept_flags(const FlagTexts& flags) {
  std::vector<std::string> names;
  for (const auto& [name, values] : lists(flags))
    if (values.size() > 1) names.push_back(name);
  return names;
}

std::vector<FlagTexts> expand_sweep(const FlagTexts& flags) {
  const auto values = lists(flags);
  std::size_t total = 1;
  for (const auto& [name, items] : values) {
    total *= items.size();
    if (total > kMaxSweepJobs) {
      throw UsageError(name + " = " + flags.text.at(name) + ": allowed a sweep of at most " +
                       std::to_string(kMaxSweepJobs) + " jobs (the lists multiply to more)");
    }
  }
  std::vector<FlagTexts> jobs(total, flags);
  // Mixed radix: the last flag varies fastest.
  std::size_t stride = total;
  for (const auto& [name, items] : values) {
    stride /= items.size();
    for (std::size_t j = 0; j < total; ++j) jobs[j].text[name] = items[(j / stride) % items.size()];
  }
  return jobs;
}

}  // namespace demctl
