#pragma once
// The store's schema: the migrations that bring a database file to Store::kSchemaVersion, and the
// connection settings the store relies on (WAL, synchronous=FULL, foreign keys).
#include <string>

#include "sqlite_db.hpp"

namespace dem::server {

/// WAL, synchronous=FULL, foreign keys on; StoreError when SQLite refuses one.
void configure(Db& db);
/// Applies the missing migrations, each in one transaction with its user_version. Throws StoreError
/// for a file (named `path`) from a newer dem-server.
void migrate(Db& db, const std::string& path);
/// PRAGMA user_version: the schema version of the file.
int user_version(Db& db);

}  // namespace dem::server
