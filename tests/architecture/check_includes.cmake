# Fails when a part includes a header it must not (docs/architecture.md, "Parts and their
# rules"). Run by ctest as architecture_includes: cmake -DROOT=<source dir> -P this file.
#
# Each rule: a folder, the project header folders (smodp/<name>) it may include, and the
# third-party headers it must not include. A quoted include that climbs out of its folder
# ("../") is always an error: it reaches another part's internals.
cmake_minimum_required(VERSION 3.22)
set(rules
  "models|models|Eigen,opencv2,dds/,mujoco,hdf5,CLI/"
  "runtime|models,runtime,fb|Eigen,opencv2,dds/,mujoco,hdf5,CLI/,nlohmann/"
  "converter|models,runtime,fb,converter|Eigen,opencv2,dds/,mujoco,hdf5,CLI/"
  "trainer/src|models,trainer|dds/,mujoco,CLI/"
  "trainer/include|models,trainer|dds/,mujoco,CLI/"
  "sdk|models,runtime,sdk,dds,smodp.h,version.h|Eigen,mujoco,hdf5,CLI/,curl/"
  "targets/sim|models,runtime,sdk,dds,sim|CLI/,curl/")
set(errors "")
foreach(rule ${rules})
  string(REPLACE "|" ";" parts "${rule}")
  list(GET parts 0 dir)
  list(GET parts 1 allowed)
  list(GET parts 2 banned)
  string(REPLACE "," ";" allowed "${allowed}")
  string(REPLACE "," ";" banned "${banned}")
  file(GLOB_RECURSE files "${ROOT}/${dir}/*.h" "${ROOT}/${dir}/*.cc" "${ROOT}/${dir}/*.c"
       "${ROOT}/${dir}/*.inc")
  foreach(f ${files})
    file(STRINGS "${f}" lines REGEX "^[ \t]*#[ \t]*include")
    file(RELATIVE_PATH rel "${ROOT}" "${f}")
    foreach(line ${lines})
      if(line MATCHES "#[ \t]*include[ \t]*\"smodp/([a-z_.]+)")
        set(part "${CMAKE_MATCH_1}")
        if(NOT part IN_LIST allowed)
          string(APPEND errors "${rel}: includes smodp/${part} (${dir} may use: ${allowed})\n")
        endif()
      elseif(line MATCHES "#[ \t]*include[ \t]*\"[^\"]*\\.\\./")
        string(APPEND errors "${rel}: reaches outside its folder: ${line}\n")
      endif()
      foreach(b ${banned})
        if(line MATCHES "#[ \t]*include[ \t]*<${b}")
          string(APPEND errors "${rel}: includes <${b}...>, which ${dir} must not use\n")
        endif()
      endforeach()
    endforeach()
  endforeach()
endforeach()
if(errors)
  message(FATAL_ERROR "Layering violations:\n${errors}")
endif()
message(STATUS "layering: every part includes only what docs/architecture.md allows")
