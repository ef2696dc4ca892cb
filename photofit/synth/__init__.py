"""Synthetic captures. For now: pyrender scenes of photofit's meshes and cameras."""
