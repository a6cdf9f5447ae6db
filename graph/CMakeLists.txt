# graph/: graphs, batches, radius graphs, frames and the differentiable graph ops, one family per
# file: scatters and edge sums, rotated aggregations, extremes, attention. Builds on core/.
# graph/detail/ holds the ops' internal kernel headers, which are not installed.
target_sources(cvgnn_graph PRIVATE
  angle.cpp graph.cpp graph_batch.cpp radius_graph.cpp spatial_order.cpp frames.cpp
  rotation_orders.cpp graph_transforms.cpp
  scatter.cpp rotated_aggregation.cpp conditioned_aggregation.cpp extremes.cpp attention.cpp attention_aggregate.cpp)
cvgnn_public_headers(graph
  angle.h graph.h graph_batch.h radius_graph.h spatial_order.h frames.h rotation_orders.h
  graph_transforms.h scatter.h rotated_aggregation.h conditioned_aggregation.h extremes.h attention.h)
