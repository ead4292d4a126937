#pragma once
// Invariant checks of the fuzz entry points: a violated one prints what and
// aborts, which libFuzzer reports as a crash (and saves the input) and which
// fails the corpus replay test in a normal build.
#include <cstdio>
#include <cstdlib>

#define REHAB_FUZZ_CHECK(cond, what)                                                            \
  do {                                                                                          \
    if (!(cond)) {                                                                              \
      std::fprintf(stderr, "fuzz invariant violated at %s:%d: %s\n", __FILE__, __LINE__, what); \
      std::abort();                                                                             \
    }                                                                                           \
  } while (0)
