// Online backups (dem-server --backup): SQLite's backup API copies a database a server may be
// writing to, as of one commit, into a verified file that appears only once complete.
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "sqlite_db.hpp"

namespace dem::server {

namespace {

std::int64_t count_rows(Db& db, const char* sql) {
  Query q(db, sql);
  return q.step() ? q.col_i64(0) : 0;
}

/// fsync of a file or directory; StoreError naming it when it fails.
void sync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) throw StoreError("backup: cannot open " + path + " to sync it: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  if (rc != 0) throw StoreError("backup: fsync of " + path + " failed: " + std::strerror(saved));
}

}  // namespace

BackupSummary backup_database(const std::string& from, const std::string& to) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(to, ec)) throw BackupError("--to " + to + ": exists already (a backup never overwrites a file)");
  if (!fs::is_regular_file(from, ec)) throw BackupError("--db " + from + ": no such database file");
  const fs::path target(to);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) throw BackupError("--to " + to + ": no directory " + dir.string());
  // Written under another name and renamed when complete, verified and synced: a crash or a failure
  // leaves no file at `to` that looks like a backup.
  const std::string partial = to + ".partial";
  fs::remove(partial, ec);
  BackupSummary out;
  try {
    Db source(from, /*create=*/false);
    Db copy(partial);
    sqlite3_backup* b = sqlite3_backup_init(copy.get(), "main", source.get(), "main");
    if (b == nullptr) copy.raise(sqlite3_errcode(copy.get()), "backup_init", nullptr);
    // All pages in one step: one read transaction, so the copy is the database as of one commit. A
    // WAL reader does not block the server's writers; the busy timeout covers a checkpoint or recovery.
    int rc = SQLITE_OK;
    for (int attempt = 0; attempt < 10; ++attempt) {
      rc = sqlite3_backup_step(b, -1);
      if (rc != SQLITE_BUSY && rc != SQLITE_LOCKED) break;
      sqlite3_sleep(100);
    }
    const int finish = sqlite3_backup_finish(b);
    if (rc != SQLITE_DONE) copy.raise(rc, "backup_step", nullptr);
    copy.check(finish, "backup_finish", nullptr);
    // One self-contained file (the copy's WAL folded in); dem-server switches it back to WAL on open.
    {
      Query q(copy, "PRAGMA journal_mode=DELETE");
      const std::string mode = q.step() ? q.col_text(0) : std::string();
      if (mode != "delete") throw StoreError("backup: cannot leave WAL mode on the copy (\"" + mode + "\")");
    }
    {
      Query q(copy, "PRAGMA integrity_check");
      const std::string verdict = q.step() ? q.col_text(0) : std::string("no answer");
      if (verdict != "ok") throw StoreError("backup: the copy fails PRAGMA integrity_check: " + verdict);
    }
    out.schema_version = static_cast<int>(count_rows(copy, "PRAGMA user_version"));
    if (out.schema_version >= 1) {
      out.jobs = count_rows(copy, "SELECT count(*) FROM jobs");
      out.samples = count_rows(copy, "SELECT count(*) FROM samples");
    }
    if (out.schema_version >= 2) out.checkpoints = count_rows(copy, "SELECT count(*) FROM checkpoints");
  } catch (...) {
    fs::remove(partial, ec);
    throw;
  }
  sync_path(partial, false);
  fs::rename(partial, to, ec);
  if (ec) {
    fs::remove(partial, ec);
    throw StoreError("backup: cannot rename " + partial + " to " + to + ": " + ec.message());
  }
  sync_path(dir.string(), true);
  out.bytes = static_cast<std::int64_t>(fs::file_size(to, ec));
  return out;
}

}  // namespace dem::server
