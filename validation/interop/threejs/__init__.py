"""The ``threejs`` engine: a shadecheck export rendered by three.js's own materials in headless Chromium.

``mapping`` (the scene's values as three.js parameters, the export's ``pipelines.threejs``),
``browser`` (one Chromium per process, driven by Playwright) and ``engine`` (the registry's function).
"""
