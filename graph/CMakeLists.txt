# graph/: graphs, batches, radius graphs and message-passing primitives. Builds on core/.
target_sources(cvgnn PRIVATE radius_graph.cpp spatial_order.cpp)
# Graph, batches, frames and the differentiable graph ops, one family per file: scatters and edge
# sums, rotated aggregations, extremes, attention. Their headers go into the local list first, so
# the one PARENT_SCOPE line below exports them together with radius_graph.h. (graph/detail/
# holds the ops' internal kernel headers, which are not installed.)
target_sources(cvgnn PRIVATE graph.cpp graph_batch.cpp scatter.cpp rotated_aggregation.cpp
  extremes.cpp attention.cpp attention_aggregate.cpp frames.cpp rotation_orders.cpp
  graph_transforms.cpp)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  graph/graph.h graph/graph_batch.h graph/scatter.h graph/rotated_aggregation.h graph/extremes.h
  graph/attention.h graph/frames.h graph/rotation_orders.h graph/graph_transforms.h)
set(CVGNN_PUBLIC_HEADERS ${CVGNN_PUBLIC_HEADERS}
  graph/radius_graph.h graph/spatial_order.h
  PARENT_SCOPE)
