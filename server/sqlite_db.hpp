#pragma once
// A thin, checked SQLite layer for the store: every SQLite call's result code is checked, and a
// failure is a StoreError naming the call, SQLite's message and the SQL. Not thread-safe: the store's
// lock guards the one connection.
#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <unordered_map>

#include "store.hpp"  // StoreError

namespace dem::server {

/// One connection, with its cache of prepared statements.
class Db {
 public:
  /// `create`: make the file when it is missing (a backup's source must exist).
  explicit Db(const std::string& path, bool create = true);
  ~Db();
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;

  sqlite3* get() const { return db_; }

  [[noreturn]] void raise(int rc, const char* what, const char* sql) const;
  void check(int rc, const char* what, const char* sql) const {
    if (rc != SQLITE_OK) raise(rc, what, sql);
  }

  /// Runs one or more statements without results.
  void exec(const char* sql);

  /// The statement of `sql`, prepared once (SQLITE_PREPARE_PERSISTENT) and kept until the connection closes.
  sqlite3_stmt* prepared(const char* sql);

  /// The rowid of the last INSERT on this connection.
  std::int64_t last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }

 private:
  sqlite3* db_ = nullptr;
  std::unordered_map<std::string, sqlite3_stmt*> stmts_;
};

/// One use of a cached prepared statement; reset on destruction.
class Query {
 public:
  Query(Db& db, const char* sql) : db_(db), sql_(sql), stmt_(db.prepared(sql)) {}
  ~Query() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  Query(const Query&) = delete;
  Query& operator=(const Query&) = delete;

  Query& i64(int i, std::int64_t v) {
    db_.check(sqlite3_bind_int64(stmt_, i, v), "bind", sql_);
    return *this;
  }
  Query& text(int i, const std::string& v) {
    db_.check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT), "bind", sql_);
    return *this;
  }
  Query& text_or_null(int i, const std::string& v) { return v.empty() ? null(i) : text(i, v); }
  Query& blob(int i, const std::string& v) {
    db_.check(sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT), "bind", sql_);
    return *this;
  }
  Query& null(int i) {
    db_.check(sqlite3_bind_null(stmt_, i), "bind", sql_);
    return *this;
  }
  Query& f64(int i, double v) {
    db_.check(sqlite3_bind_double(stmt_, i, v), "bind", sql_);
    return *this;
  }

  /// True when a row is ready, false when done.
  bool step();
  /// A statement without a result row.
  void run();
  int changes() const { return sqlite3_changes(db_.get()); }

  std::int64_t col_i64(int c) const { return sqlite3_column_int64(stmt_, c); }
  double col_f64(int c) const { return sqlite3_column_double(stmt_, c); }
  bool col_null(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::string col_text(int c) const;
  std::string col_blob(int c) const;

 private:
  Db& db_;
  const char* sql_;
  sqlite3_stmt* stmt_;
};

/// BEGIN IMMEDIATE ... COMMIT; rolled back unless committed.
class Transaction {
 public:
  explicit Transaction(Db& db) : db_(db) { db_.exec("BEGIN IMMEDIATE"); }
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    db_.exec("COMMIT");
    done_ = true;
  }

 private:
  Db& db_;
  bool done_ = false;
};

}  // namespace dem::server
