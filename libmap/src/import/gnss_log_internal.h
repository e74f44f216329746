// Private helpers shared by the GNSS log readers (gnss_log.cc, gpx_log.cc).
#pragma once

#include <cstdint>

#include "mpr/map/core/status.h"
#include "mpr/map/import/gnss_log.h"

namespace mpr::map::internal {

/// Days in month `m` (1..12) of year `y` (proleptic Gregorian).
int DaysInMonth(int y, int m);
/// Days since 1970-01-01 of a civil date (H. Hinnant's algorithm), any year.
int64_t DaysFromCivil(int64_t y, int m, int d);
/// Inverse of DaysFromCivil.
void CivilFromDays(int64_t days, int* y, int* m, int* d);

/// Drops points not later than their predecessor, then glitches (options.max_speed_mps), each
/// counted in skipped and details, the first few in warnings; errors: more than half the points
/// not later than their predecessor (not in time order), and "<source>: no usable fix
/// (<details>)" when nothing is left.
Status FinishLog(GnssLog* log, const GnssLogOptions& options);

}  // namespace mpr::map::internal
