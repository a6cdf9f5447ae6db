# nn/: modules, layers, models, model files, optimizers and the per-agent runtime. Knows graphs,
# not swarms.
#   framework/  Module, GraphModel, Sequential, the message-passing base, equivariance checks
#   layers/     the shipped layers (the paper's and the SO(2) toolkit's)
#   models/     the paper's two models
#   io/         model files and the architecture registry
#   optim/      losses and optimizers
#   agents/     one model per agent, exchanging messages (the per-agent runtime)
target_sources(cvgnn_nn PRIVATE
  framework/module.cpp framework/init.cpp framework/graph_model.cpp framework/message.cpp
  framework/aggregator.cpp framework/message_passing.cpp
  framework/equivariance.cpp framework/parameter_gradcheck.cpp
  layers/activations.cpp layers/phase_amplitude_tanh.cpp layers/norm_gate.cpp
  layers/equivariant_linear.cpp layers/order_product.cpp layers/complex_sage_conv.cpp
  layers/sage_conv.cpp layers/complex_gcn_conv.cpp layers/complex_gat_conv.cpp
  layers/invariant_mlp.cpp layers/radial_basis.cpp layers/so2_tensor_product_conv.cpp
  layers/so2_conv.cpp layers/invariant_gated_conv.cpp layers/pair_attention_conv.cpp
  models/paper_models.cpp models/tensor_product_gnn.cpp
  io/model_file.cpp io/model_registry.cpp io/plugin.cpp
  optim/loss.cpp optim/optimizer.cpp optim/full_batch_optimizer.cpp
  agents/agent_runtime.cpp)
cvgnn_public_headers(nn
  nn.h
  framework/module.h framework/init.h framework/graph_model.h framework/sequential.h
  framework/message.h framework/aggregator.h framework/message_passing.h
  framework/aggregation_order.h framework/equivariance.h
  framework/parameter_gradcheck.h
  layers/activations.h layers/phase_amplitude_tanh.h layers/norm_gate.h
  layers/equivariant_linear.h layers/order_product.h layers/complex_sage_conv.h
  layers/sage_conv.h layers/complex_gcn_conv.h layers/complex_gat_conv.h
  layers/invariant_mlp.h layers/radial_basis.h layers/so2_tensor_product_conv.h
  layers/so2_conv.h layers/invariant_gated_conv.h layers/pair_attention_conv.h
  models/paper_models.h models/tensor_product_gnn.h
  io/model_file.h io/model_registry.h io/plugin.h
  optim/loss.h optim/optimizer.h optim/full_batch_optimizer.h
  agents/agent_runtime.h)
find_package(nlohmann_json 3 REQUIRED)
find_package(NLopt REQUIRED)
# nlohmann_json is header-only and used only inside nn/*.cpp; the static library's users still
# link NLopt (cvgnnConfig.cmake finds it for them).
target_link_libraries(cvgnn_nn PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json> NLopt::nlopt ${CMAKE_DL_LIBS})
