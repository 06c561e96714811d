"""Perception layer: objects, depth camera, features, VP-Tree, occlusion, observation model, segmentation, ICP."""
