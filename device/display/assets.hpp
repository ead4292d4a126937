#pragma once
// The page's files (index.html, the esbuild bundle app.js with three.js,
// app.css), embedded into rehab-display at build time: no file paths and no
// network at run time.
#include <string_view>
#include <vector>

namespace rehab::display {

struct Asset {
  std::string_view path;          // URL path, e.g. "/app.js"
  std::string_view content_type;
  std::string_view data;
};

// The embedded page; empty when the build had no node/npm (then the server
// answers every page request with an explanation).
const std::vector<Asset>& embedded_assets();

}  // namespace rehab::display
