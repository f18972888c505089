# The Python client (tells_client) and its gRPC stubs, generated from proto/ by protoc
# and Debian's grpc_python_plugin into build/python/site, beside a copy of the package:
# PYTHONPATH=build/python/site is all a notebook needs (with python3-grpcio, python3-protobuf).
find_program(TELLS_GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(NOT TELLS_GRPC_PYTHON_PLUGIN)
  message(STATUS "grpc_python_plugin not found: the Python client is not built")
  return()
endif()
set(out ${CMAKE_CURRENT_BINARY_DIR}/site)
set(protos ${PROJECT_SOURCE_DIR}/proto/tells/v1/result.proto ${PROJECT_SOURCE_DIR}/proto/tells/v1/tells.proto)
set(stubs ${out}/tells/v1/result_pb2.py ${out}/tells/v1/tells_pb2.py ${out}/tells/v1/tells_pb2_grpc.py)
add_custom_command(
  OUTPUT ${stubs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${out}
  COMMAND protobuf::protoc -I ${PROJECT_SOURCE_DIR}/proto --python_out=${out} --grpc_python_out=${out}
          --plugin=protoc-gen-grpc_python=${TELLS_GRPC_PYTHON_PLUGIN} tells/v1/result.proto tells/v1/tells.proto
  DEPENDS ${protos}
  COMMENT "Generating the Python client's gRPC stubs"
  VERBATIM)
file(GLOB package CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tells_client/*.py)
set(copies "")
foreach(f IN LISTS package)
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${out}/tells_client/${name} COMMAND ${CMAKE_COMMAND} -E copy ${f} ${out}/tells_client/${name}
                     DEPENDS ${f} VERBATIM)
  list(APPEND copies ${out}/tells_client/${name})
endforeach()
add_custom_target(tells_python ALL DEPENDS ${stubs} ${copies})
