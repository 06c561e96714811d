"""Perception: objects, depth camera, features, VP-Tree, occlusion, observation model, segmentation
+ data association, ICP refinement. Imports only ``nvp`` (never ``robot`` or ``planning``)."""
