// livemap-hub backup: a consistent copy of a hub's database, taken while the hub runs.
//
// A running hub keeps most of its data in the write-ahead log until a checkpoint, so copying
// hub.sqlite3 with cp gives a file without them (or a torn one). This uses SQLite's online
// backup API through a read connection of its own: the copy is one consistent snapshot of
// the database and its WAL, the hub keeps writing meanwhile (the copy restarts its pass only
// if the hub writes mid-step), and the result is written beside --to and renamed into place
// once PRAGMA integrity_check passes on it.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

namespace livemap::hub {

struct BackupCliOptions {
  std::string config;    // the hub's config: its database.path
  std::string database;  // or the database file itself
  std::string to;
  bool json = false;
};

CLI::App* add_backup_command(CLI::App& app, BackupCliOptions& o);
// Exit code: 0 the copy is in place and checks out; 1 it could not be made; 2 bad arguments.
int run_backup_command(const BackupCliOptions& o);

}  // namespace livemap::hub
