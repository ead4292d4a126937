#pragma once
// The outermost frame of a command-line program. An exception that escapes
// main's body (a bug, a library that throws where it should not, no memory)
// would otherwise reach std::terminate: an abort (exit 134, a core dump) and
// a message that depends on the C++ runtime. Here it is one line on stderr,
//   <program>: internal error: <what>
// and a documented exit code. The body's locals are destroyed first (the
// stack unwinds to this catch), so servers and DDS participants stop as on
// any other return.
//
//   int main(int argc, char** argv) {
//     return rehab::guarded_main("rehab-x", [&] { return run(argc, argv); });
//   }
//
// Thread safety: for main only. Exceptions of other threads are theirs to catch.
#include <cstdio>
#include <exception>
#include <new>
#include <string>

namespace rehab {

// EX_SOFTWARE of sysexits.h: "an internal software error has been detected".
inline constexpr int kInternalErrorExit = 70;

namespace detail {
// One line: control characters of `what` (a newline, an escape) become spaces.
inline void print_internal_error(const char* program, const char* what) noexcept {
  std::string line;
  try {
    line = what;
    for (auto& c : line)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = ' ';
    what = line.c_str();
  } catch (...) {
  }
  std::fprintf(stderr, "%s: internal error: %s\n", program, what);
}
}  // namespace detail

template <class Body>
int guarded_main(const char* program, Body&& body, int exit_code = kInternalErrorExit) noexcept {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    detail::print_internal_error(program, "out of memory");
  } catch (const std::exception& e) {
    detail::print_internal_error(program, e.what());
  } catch (...) {
    detail::print_internal_error(program, "unknown exception");
  }
  return exit_code;
}

}  // namespace rehab
