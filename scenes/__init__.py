"""The bin world: object catalog, scene generation, camera, ground truth, datasets.

Modules, one concept each:

- ``catalog`` / ``objects``: object classes with procedural meshes and colours
- ``workcell``: table, red source bin, blue destination bin (world frame, robot at origin)
- ``physics``: the PyBullet world that settles objects into the bin
- ``generate``: seeded scene generation (``generate_scene``)
- ``camera`` / ``render``: pinhole RGB-D camera and ray-cast rendering
- ``ground_truth`` / ``views``: masks, occlusion fractions and graph, difficulty
- ``metagraspnet`` / ``freegraspdata`` / ``scene_store``: dataset formats, read and write
- ``instructions``: free-form instruction generator
- ``dataset_build``: ``freegrasp scenes build``
"""
