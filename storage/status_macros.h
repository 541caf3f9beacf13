// Small macros for the storage internals: this abseil release has neither
// absl/log nor public status macros.
#ifndef CALIB_STORAGE_STATUS_MACROS_H_
#define CALIB_STORAGE_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/check.h"

// Broken storage invariants use CALIB_CHECK (calib/check.h), the project's
// one check macro.

// Returns the status of `expr` (an absl::Status) from the caller if not OK.
#define CALIB_STORAGE_RETURN_IF_ERROR(expr)                         \
  do {                                                              \
    if (absl::Status _calib_status = (expr); !_calib_status.ok()) { \
      return _calib_status;                                         \
    }                                                               \
  } while (0)

// `lhs = *expr` for an absl::StatusOr `expr`, or returns its error. `lhs` may
// declare a variable: CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, ...).
#define CALIB_STORAGE_ASSIGN_OR_RETURN(lhs, expr) \
  CALIB_STORAGE_ASSIGN_OR_RETURN_IMPL(CALIB_STORAGE_CONCAT(_calib_statusor_, __LINE__), lhs, expr)

#define CALIB_STORAGE_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                        \
  if (!tmp.ok()) return tmp.status();                       \
  lhs = std::move(*tmp)

#define CALIB_STORAGE_CONCAT(a, b) CALIB_STORAGE_CONCAT_INNER(a, b)
#define CALIB_STORAGE_CONCAT_INNER(a, b) a##b

#endif  // CALIB_STORAGE_STATUS_MACROS_H_
