"""Textureless scenes built with trimesh: built-in scenes and a YAML scene-file format.

World frame = the left camera's OpenCV frame (x right, y down, z forward), metres.
"""
