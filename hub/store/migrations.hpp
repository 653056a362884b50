// Numbered schema migrations. Each runs once, in order, inside a transaction, and is
// recorded in schema_migrations. The schema is documented in the README (Database).
#pragma once

#include <string>
#include <vector>

#include "common/sqlite/sqlite.hpp"

namespace livemap::hub {

struct Migration {
  int version;
  std::string name;
  std::string sql;
};

const std::vector<Migration>& migrations();

// Brings the database to the newest version. A database newer than this binary is refused.
Status migrate(sql::Database& db, int64_t now_ms);

}  // namespace livemap::hub
