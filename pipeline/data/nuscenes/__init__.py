"""nuScenes (md4all protocol) extraction: raw devkit tree -> frames.parquet, 576x320 images, sparse LiDAR GT."""
