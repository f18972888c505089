// The dashboard's web application: its files, compiled into `tells` by the build
// (embed_assets.cmake) from web/ and the npm packages it bundles, so that the dashboard
// serves every asset itself and works with no internet.
#pragma once

#include <string_view>

namespace tells::dashboard {

struct Asset {
  std::string_view content_type;
  std::string_view body;
};

// The file served at `path` ("/assets/app.js"), or nullptr.
const Asset* FindAsset(std::string_view path);

}  // namespace tells::dashboard
