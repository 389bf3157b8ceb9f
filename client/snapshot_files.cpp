#include "snapshot_files.hpp"

#include <stdexcept>
#include <system_error>

#include "dem/vtk_snapshot.hpp"
#include "file_write.hpp"

namespace demctl {

SnapshotFolder::SnapshotFolder(std::filesystem::path dir) : dir_(std::move(dir)) {
  std::error_code ec;
  std::filesystem::create_directories(dir_, ec);
  if (ec) throw std::runtime_error("cannot create the snapshot folder " + dir_.string() + ": " + ec.message());
}

void SnapshotFolder::add(SnapshotFile meta, const std::string& particles_vtp, const std::string& walls_vtp) {
  meta.particles_file = dem::particles_file_name(meta.index);
  meta.walls_file = dem::walls_file_name(meta.index);
  write_file_atomically(dir_, meta.particles_file, particles_vtp);
  write_file_atomically(dir_, meta.walls_file, walls_vtp);
  files_.push_back(std::move(meta));
}

void SnapshotFolder::write_pvd() const {
  std::vector<dem::PvdEntry> entries;
  for (const SnapshotFile& f : files_) entries.push_back({100.0 * f.eps1_target, f.particles_file, f.walls_file});
  write_file_atomically(dir_, dem::kSnapshotsPvdName, dem::snapshots_pvd(entries));
}

nlohmann::json SnapshotFolder::json(const std::filesystem::path& base) const {
  const std::filesystem::path rel = dir_.lexically_relative(base);
  nlohmann::json list = nlohmann::json::array();
  for (const SnapshotFile& f : files_)
    list.push_back({{"index", f.index},
                    {"eps1_target_percent", 100.0 * f.eps1_target},
                    {"eps1_percent", 100.0 * f.eps1},
                    {"step", f.step},
                    {"time_s", f.time_s},
                    {"particles", (rel / f.particles_file).string()},
                    {"walls", (rel / f.walls_file).string()}});
  return list;
}

}  // namespace demctl
