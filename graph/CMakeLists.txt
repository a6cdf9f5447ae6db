# graph/: graphs, batches, radius graphs, frames and message-passing primitives. Builds on core/.
target_sources(cvgnn_graph PRIVATE
  angle.cpp graph.cpp graph_batch.cpp radius_graph.cpp spatial_order.cpp frames.cpp rotation_orders.cpp
  graph_transforms.cpp message_passing.cpp aggregations.cpp)
cvgnn_public_headers(graph
  angle.h graph.h graph_batch.h radius_graph.h spatial_order.h frames.h rotation_orders.h
  graph_transforms.h message_passing.h aggregations.h)
