# rehab::sqlite: the SQLite stores' shared helpers (statement wrapper, row
# loops, transactions, header check; header only). What rehab::pgsql's
# pg.hpp is to the PostgreSQL stores.
rehab_library(sqlite PUBLIC rehab::core SQLite::SQLite3)
