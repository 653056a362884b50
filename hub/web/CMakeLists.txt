# The map page: our sources plus Leaflet, three.js and Delatin from the npm registry (package-lock.json pins it),
# assembled into ${CMAKE_BINARY_DIR}/web, which the hub serves (no CDN; works offline).
find_program(NPM_EXECUTABLE npm)
set(web_out ${CMAKE_BINARY_DIR}/web)
set(web_sources ${CMAKE_CURRENT_SOURCE_DIR}/src/index.html ${CMAKE_CURRENT_SOURCE_DIR}/src/app.js ${CMAKE_CURRENT_SOURCE_DIR}/src/synth.js ${CMAKE_CURRENT_SOURCE_DIR}/src/view3d.js ${CMAKE_CURRENT_SOURCE_DIR}/src/style.css)
if(NPM_EXECUTABLE)
  set(leaflet_stamp ${CMAKE_CURRENT_BINARY_DIR}/npm-ci.stamp)
  add_custom_command(OUTPUT ${leaflet_stamp}
    COMMAND ${NPM_EXECUTABLE} ci --no-audit --no-fund --prefix ${CMAKE_CURRENT_BINARY_DIR}/npm
            --cache ${CMAKE_CURRENT_BINARY_DIR}/npm-cache
    COMMAND ${CMAKE_COMMAND} -E touch ${leaflet_stamp}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package.json ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    COMMENT "npm ci (Leaflet, three.js and Delatin for the map page)")
  # npm ci --prefix reads the manifests from the prefix directory.
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/npm)
  configure_file(package.json ${CMAKE_CURRENT_BINARY_DIR}/npm/package.json COPYONLY)
  configure_file(package-lock.json ${CMAKE_CURRENT_BINARY_DIR}/npm/package-lock.json COPYONLY)
  add_custom_command(OUTPUT ${web_out}/index.html
    COMMAND ${CMAKE_COMMAND} -E make_directory ${web_out}/leaflet
    COMMAND ${CMAKE_COMMAND} -E copy_directory ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/leaflet/dist ${web_out}/leaflet
    COMMAND ${CMAKE_COMMAND} -E make_directory ${web_out}/three
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/three/build/three.module.min.js
            ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/three/examples/jsm/controls/OrbitControls.js
            ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/three/examples/jsm/controls/MapControls.js
            ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/three/LICENSE ${web_out}/three/
    COMMAND ${CMAKE_COMMAND} -E make_directory ${web_out}/delatin
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/delatin/index.js
            ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules/delatin/LICENSE ${web_out}/delatin/
    COMMAND ${CMAKE_COMMAND} -E copy ${web_sources} ${web_out}/
    DEPENDS ${leaflet_stamp} ${web_sources}
    COMMENT "Assembling the map page into ${web_out}")
  add_custom_target(livemap_web ALL DEPENDS ${web_out}/index.html)
  install(DIRECTORY ${web_out}/ DESTINATION share/livemap/web COMPONENT hub)
else()
  message(WARNING "livemap: npm not found; the hub is built without its map page")
endif()
