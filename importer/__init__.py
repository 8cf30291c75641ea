"""Importers (optional `import` extra): covering shape fits of meshes, robot and fixture files.

Not imported by the core (`beatguard`) or the service: mesh and URDF libraries stay optional.
"""
