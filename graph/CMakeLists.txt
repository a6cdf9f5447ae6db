# graph/: graphs, batches, radius graphs and message-passing primitives. Builds on core/.
target_sources(cvgnn PRIVATE radius_graph.cpp spatial_order.cpp)
# Graph, batches, message passing and frames. Their headers go into the local list first, so the
# one PARENT_SCOPE line below exports them together with radius_graph.h.
target_sources(cvgnn PRIVATE graph.cpp graph_batch.cpp message_passing.cpp aggregations.cpp frames.cpp
  rotation_orders.cpp graph_transforms.cpp)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  graph/graph.h graph/graph_batch.h graph/message_passing.h graph/aggregations.h graph/frames.h
  graph/rotation_orders.h graph/graph_transforms.h)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  graph/radius_graph.h graph/spatial_order.h
  PARENT_SCOPE)
