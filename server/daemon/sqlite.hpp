// A thin RAII layer over SQLite's C API (the shape of SQLiteCpp): one owner per handle,
// move-only statements, a transaction that rolls back in its destructor unless committed, an
// exception that carries SQLite's extended result code, destructors that never throw.
// A Database is used from one thread (or strand) at a time.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace dem::server::daemon {

class SqliteError : public std::runtime_error {
public:
    SqliteError(const std::string& what, int extended_code)
        : std::runtime_error(what), code_(extended_code) {}
    int code() const noexcept { return code_; }           // extended result code
    int primary() const noexcept { return code_ & 0xff; } // SQLITE_CONSTRAINT, ...

private:
    int code_;
};

class Database {
public:
    explicit Database(const std::string& path); // ":memory:" for tests
    ~Database();
    Database(Database&& other) noexcept;
    Database& operator=(Database&& other) noexcept;
    Database(const Database&) = delete;
    Database& operator=(const Database&) = delete;

    void exec(const std::string& sql); // one or more statements without results
    sqlite3* handle() const noexcept { return db_; }
    std::int64_t changes() const noexcept;
    [[noreturn]] void fail(const std::string& what) const;

private:
    sqlite3* db_ = nullptr;
};

class Statement {
public:
    Statement(const Database& db, std::string_view sql);
    ~Statement();
    Statement(Statement&& other) noexcept;
    Statement& operator=(Statement&& other) noexcept;
    Statement(const Statement&) = delete;
    Statement& operator=(const Statement&) = delete;

    // 1-based parameter index.
    Statement& bind(int i, std::int64_t v);
    Statement& bind(int i, int v) { return bind(i, static_cast<std::int64_t>(v)); }
    Statement& bind(int i, double v);
    Statement& bind(int i, std::string_view v);
    Statement& bind(int i, const char* v) { return bind(i, std::string_view(v)); }
    Statement& bind(int i, const std::string& v) { return bind(i, std::string_view(v)); }
    Statement& bind(int i, std::nullptr_t);
    template <class T>
    Statement& bind(int i, const std::optional<T>& v) {
        return v ? bind(i, *v) : bind(i, nullptr);
    }

    bool step(); // true: a row is available; false: done
    void run();  // step() that must not return a row
    void reset();

    // 0-based column index.
    bool is_null(int c) const;
    std::int64_t int64(int c) const;
    double real(int c) const;
    std::string text(int c) const;
    std::optional<std::string> opt_text(int c) const;
    std::optional<std::int64_t> opt_int64(int c) const;

private:
    const Database* db_ = nullptr;
    sqlite3_stmt* stmt_ = nullptr;
};

// BEGIN IMMEDIATE ... COMMIT; rolls back when destroyed uncommitted.
class Transaction {
public:
    explicit Transaction(Database& db);
    ~Transaction();
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void commit();

private:
    Database& db_;
    bool done_ = false;
};

} // namespace dem::server::daemon
