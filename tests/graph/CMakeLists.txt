cvgnn_add_test(test_radius_graph test_radius_graph.cpp test_spatial_order.cpp)
cvgnn_add_test(test_graph test_graph.cpp test_message_passing.cpp test_graph_batch.cpp test_frames.cpp
  test_rotation_orders.cpp test_aggregations.cpp test_conditioned_aggregation.cpp test_edge_attributes.cpp
  test_graph_transforms.cpp
  test_thread_determinism.cpp)
