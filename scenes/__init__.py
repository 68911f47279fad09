"""Scenes: the scene model, the TOML loader, triangle geometry and the built-in library."""

from shadecheck.scenes.errors import SceneError
from shadecheck.scenes.loader import builtin_names, load_scene
from shadecheck.scenes.model import AreaLight, Camera, DirectionalLight, Material, PointLight, Scene, SceneObject

__all__ = ["SceneError", "load_scene", "builtin_names", "Scene", "Camera", "Material",
           "SceneObject", "PointLight", "DirectionalLight", "AreaLight"]
