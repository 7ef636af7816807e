"""Range sensing and the online map (docs/unknown.md): the lidar and depth camera
(``range_sensors``), the voxel map and its boxes (``occupancy``), and the mapper that flies
them with the controller (``online``)."""
