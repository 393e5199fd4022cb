"""Observation encoders: PointNet++ (scene), language, optional DINOv2 point features."""
