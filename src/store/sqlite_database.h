#pragma once
// A thin RAII layer over SQLite's C API: a connection and prepared statements with typed binds. Written
// here rather than taken from a wrapper library because Debian 12 packages none that is maintained
// (sqlite_modern_cpp and SQLiteCpp are not packaged), and the store needs only these few calls.

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>

struct sqlite3;
struct sqlite3_stmt;

namespace scancell::store {

class DatabaseError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class Statement {
 public:
  Statement(sqlite3* database, const std::string& sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Binds by 1-based position; returns *this to chain.
  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, const std::string& value);
  Statement& bind_null(int index);
  Statement& bind(int index, const std::optional<std::string>& value);
  Statement& bind(int index, const std::optional<double>& value);
  Statement& bind(int index, const std::optional<std::int64_t>& value);

  // Steps once: true while a row is available.
  bool step();
  // Runs to completion (for statements without results).
  void run();

  std::int64_t column_int(int index) const;
  double column_double(int index) const;
  std::string column_text(int index) const;
  bool column_is_null(int index) const;
  std::optional<double> column_optional_double(int index) const;
  std::optional<std::int64_t> column_optional_int(int index) const;

 private:
  sqlite3* database_;
  sqlite3_stmt* statement_ = nullptr;
  std::string sql_;
};

class Database {
 public:
  // Opens (creating) the file, in WAL mode with foreign keys on and a busy timeout.
  explicit Database(const std::string& path);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  void execute(const std::string& sql);  // one or more statements without results
  Statement prepare(const std::string& sql) { return Statement(handle_, sql); }
  std::int64_t last_insert_id() const;
  int changes() const;
  sqlite3* handle() const { return handle_; }

 private:
  sqlite3* handle_ = nullptr;
  std::string path_;
};

// Commits when destroyed normally after commit(); rolls back otherwise (an exception unwinding).
class Transaction {
 public:
  explicit Transaction(Database& database);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit();

 private:
  Database& database_;
  bool done_ = false;
};

}  // namespace scancell::store
