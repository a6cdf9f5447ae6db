# nn/: modules, losses, optimizers and model files. Knows graphs, not swarms.
find_package(nlohmann_json 3 REQUIRED)
find_package(NLopt REQUIRED)
target_sources(cvgnn PRIVATE
  module.cpp init.cpp phase_amplitude_tanh.cpp complex_sage_conv.cpp sage_conv.cpp models.cpp
  loss.cpp optimizer.cpp full_batch_optimizer.cpp model_file.cpp agent_runtime.cpp
  file_io.cpp graph_model.cpp model_registry.cpp activations.cpp message_passing.cpp
  equivariant_linear.cpp complex_gcn_conv.cpp complex_gat_conv.cpp norm_gate.cpp
  order_product.cpp equivariance.cpp parameter_gradcheck.cpp)
# Both are used only inside nn/*.cpp; the static library's users still link NLopt
# (cvgnnConfig.cmake finds it for them).
target_link_libraries(cvgnn PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> NLopt::nlopt
                            $<BUILD_INTERFACE:Eigen3::Eigen>)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  nn/module.h nn/init.h nn/phase_amplitude_tanh.h nn/complex_sage_conv.h nn/sage_conv.h
  nn/models.h nn/loss.h nn/optimizer.h nn/full_batch_optimizer.h nn/model_file.h
  nn/agent_runtime.h nn/aggregation_order.h nn/nn.h
  nn/file_io.h nn/graph_model.h nn/model_registry.h nn/activations.h nn/message_passing.h
  nn/equivariant_linear.h nn/complex_gcn_conv.h nn/complex_gat_conv.h nn/norm_gate.h
  nn/order_product.h nn/sequential.h nn/equivariance.h nn/parameter_gradcheck.h
  PARENT_SCOPE)
# zlib's crc32 for file checksums (file_io.cpp).
find_package(ZLIB REQUIRED)
target_link_libraries(cvgnn PRIVATE ZLIB::ZLIB)
