// PostgreSQL ClinicStore (in progress).
#include "clinic/pgsql/uri.hpp"
