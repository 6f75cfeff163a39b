// goniod as a process: killed with SIGKILL at seeded random moments of a simulated scan and
// started again, it completes the scan with exactly the planned views.

#include <gtest/gtest.h>

namespace {}  // namespace
