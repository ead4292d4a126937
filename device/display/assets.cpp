// The page files, pulled into the binary by the assembler (.incbin): fast
// to build, no generated C++ source. Paths come from CMake (REHAB_DISPLAY_*).
#include "device/display/assets.hpp"

#include <cstddef>

#if defined(REHAB_DISPLAY_INDEX_HTML) && defined(REHAB_DISPLAY_APP_JS) && defined(REHAB_DISPLAY_APP_CSS)

#define REHAB_INCBIN(sym, file)                                  \
  __asm__(".section .rodata\n"                                   \
          ".balign 16\n"                                         \
          ".global " #sym "_begin\n" #sym "_begin:\n"            \
          ".incbin \"" file "\"\n"                               \
          ".global " #sym "_end\n" #sym "_end:\n"                \
          ".byte 0\n"                                            \
          ".previous\n")

REHAB_INCBIN(rehab_display_index_html, REHAB_DISPLAY_INDEX_HTML);
REHAB_INCBIN(rehab_display_app_js, REHAB_DISPLAY_APP_JS);
REHAB_INCBIN(rehab_display_app_css, REHAB_DISPLAY_APP_CSS);

extern "C" {
extern const char rehab_display_index_html_begin[];
extern const char rehab_display_index_html_end[];
extern const char rehab_display_app_js_begin[];
extern const char rehab_display_app_js_end[];
extern const char rehab_display_app_css_begin[];
extern const char rehab_display_app_css_end[];
}

namespace rehab::display {
namespace {
std::string_view view(const char* b, const char* e) { return {b, static_cast<std::size_t>(e - b)}; }
}  // namespace

const std::vector<Asset>& embedded_assets() {
  static const std::vector<Asset> assets{
      {"/", "text/html; charset=utf-8", view(rehab_display_index_html_begin, rehab_display_index_html_end)},
      {"/index.html", "text/html; charset=utf-8", view(rehab_display_index_html_begin, rehab_display_index_html_end)},
      {"/app.js", "text/javascript; charset=utf-8", view(rehab_display_app_js_begin, rehab_display_app_js_end)},
      {"/app.css", "text/css; charset=utf-8", view(rehab_display_app_css_begin, rehab_display_app_css_end)},
  };
  return assets;
}

}  // namespace rehab::display

#else

namespace rehab::display {
const std::vector<Asset>& embedded_assets() {
  static const std::vector<Asset> none;
  return none;
}
}  // namespace rehab::display

#endif
