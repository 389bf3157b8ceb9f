#pragma once
// The snapshot folder of a triaxial job for ParaView: particles_NNNN.vtp and walls_NNNN.vtp per
// snapshot (dem/vtk_snapshot.hpp) and snapshots.pvd listing them with the requested axial strain [%]
// as time. `demctl run --out DIR` writes DIR/snapshots as the job goes; `demctl results ID
// --snapshots DIR` writes the same bytes from the service's copies. Every file is written atomically.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace demctl {

/// One snapshot as written.
struct SnapshotFile {
  int index = 0;             ///< into the job's snapshot strains
  double eps1_target = 0.0;  ///< requested axial strain [-]
  double eps1 = 0.0;         ///< reached [-]
  long step = 0;             ///< steps since the start of the shear
  double time_s = 0.0;       ///< [s] since the start of the shear
  std::string particles_file, walls_file;  ///< names in the folder
};

class SnapshotFolder {
 public:
  /// Creates `dir` (and its parents) if missing. Throws std::runtime_error.
  explicit SnapshotFolder(std::filesystem::path dir);
  /// Writes both files of one snapshot; call in index order.
  void add(SnapshotFile meta, const std::string& particles_vtp, const std::string& walls_vtp);
  /// Writes snapshots.pvd listing every snapshot added (also when none was).
  void write_pvd() const;
  const std::filesystem::path& dir() const { return dir_; }
  const std::vector<SnapshotFile>& files() const { return files_; }
  /// For result.json: [{index, eps1_target_percent, eps1_percent, step, time_s, particles, walls}],
  /// file names relative to `base` (the --out folder).
  nlohmann::json json(const std::filesystem::path& base) const;

 private:
  std::filesystem::path dir_;
  std::vector<SnapshotFile> files_;
};

}  // namespace demctl
