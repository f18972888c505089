# `tells dashboard`: the web application over a coordinator (server.h), served by
# Debian's cpp-httplib; its front end (web/) and the npm packages it bundles are compiled
# into the program, so that it serves every asset itself.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)  # the tests' HTTP client too

set(web ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(assets
    /index.html=${web}/index.html
    /assets/style.css=${web}/style.css
    /assets/app.js=${web}/app.js
    /assets/charts.js=${web}/charts.js
    /assets/pages.js=${web}/pages.js
    /assets/policy.js=${web}/policy.js
    /assets/uPlot.iife.min.js=${web}/node_modules/uplot/dist/uPlot.iife.min.js
    /assets/uPlot.min.css=${web}/node_modules/uplot/dist/uPlot.min.css)
set(asset_files "")
foreach(pair IN LISTS assets)
  string(REGEX REPLACE "^[^=]*=" "" file "${pair}")
  list(APPEND asset_files ${file})
endforeach()
set(generated ${CMAKE_CURRENT_BINARY_DIR}/assets.cc)
add_custom_command(
  OUTPUT ${generated}
  COMMAND ${CMAKE_COMMAND} "-DFILES=${assets}" -DOUT=${generated} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${asset_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  COMMENT "Embedding the dashboard's web files"
  VERBATIM)

add_library(tells_dashboard api.cc report_api.cc events.cc executor.cc server.cc ${generated})
target_include_directories(tells_dashboard PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tells_dashboard PUBLIC tells_client PRIVATE PkgConfig::HTTPLIB tells_options)
