#include "sqlite_db.hpp"

#include <iostream>

namespace dem::server {

Db::Db(const std::string& path, bool create) {
  const int rc = sqlite3_open_v2(
      path.c_str(), &db_, SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0) | SQLITE_OPEN_FULLMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close(db_);
    db_ = nullptr;
    throw StoreError("cannot open database " + path + ": " + msg);
  }
  check(sqlite3_extended_result_codes(db_, 1), "sqlite3_extended_result_codes", nullptr);
  check(sqlite3_busy_timeout(db_, 10000), "sqlite3_busy_timeout", nullptr);
}

Db::~Db() {
  for (auto& [sql, stmt] : stmts_) sqlite3_finalize(stmt);  // returns the last step's error: already reported
  const int rc = sqlite3_close(db_);
  if (rc != SQLITE_OK) std::cerr << "dem-server: closing the database failed: " << sqlite3_errstr(rc) << std::endl;
}

void Db::raise(int rc, const char* what, const char* sql) const {
  std::string msg = std::string("SQLite ") + what + " failed (" + sqlite3_errstr(rc) + "): " + sqlite3_errmsg(db_);
  if (sql) msg += " [SQL: " + std::string(sql) + "]";
  throw StoreError(msg);
}

void Db::exec(const char* sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = std::string("SQLite exec failed (") + sqlite3_errstr(rc) + "): " + (err ? err : sqlite3_errmsg(db_)) +
                      " [SQL: " + sql + "]";
    sqlite3_free(err);
    throw StoreError(msg);
  }
}

sqlite3_stmt* Db::prepared(const char* sql) {
  auto it = stmts_.find(sql);
  if (it != stmts_.end()) return it->second;
  sqlite3_stmt* stmt = nullptr;
  check(sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr), "prepare", sql);
  stmts_.emplace(sql, stmt);
  return stmt;
}

bool Query::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  db_.raise(rc, "step", sql_);
}

void Query::run() {
  if (step()) throw StoreError(std::string("unexpected result row [SQL: ") + sql_ + "]");
}

std::string Query::col_text(int c) const {
  const unsigned char* p = sqlite3_column_text(stmt_, c);
  const int n = sqlite3_column_bytes(stmt_, c);
  return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
}

std::string Query::col_blob(int c) const {
  const void* p = sqlite3_column_blob(stmt_, c);
  const int n = sqlite3_column_bytes(stmt_, c);
  return p ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
}

Transaction::~Transaction() {
  if (!done_) sqlite3_exec(db_.get(), "ROLLBACK", nullptr, nullptr, nullptr);  // nothing to do on failure
}

}  // namespace dem::server
