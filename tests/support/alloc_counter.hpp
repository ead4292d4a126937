#pragma once
// Allocation counting for the "no allocation in the real-time path" tests.
// Linking rehab::test_alloc_counter into a test binary replaces the global
// operator new/delete (every form, aligned included) with ones that count
// each allocation; allocations() reads the count. Thread-safe (relaxed
// atomic), so a test may read it while the real-time thread runs.
#include <cstdint>

namespace rehab::testing {

// Allocations made through operator new in this process so far.
std::uint64_t allocations() noexcept;

}  // namespace rehab::testing
