"""The ``babylon`` engine: a shadecheck export rendered by Babylon.js's StandardMaterial in headless Chromium.

``mapping`` (the scene's values as Babylon parameters, the export's ``pipelines.babylon``), ``browser``
(its page in the shared Chromium of :mod:`shadecheck.validation.interop.chromium`) and ``engine`` (the
registry's function).
"""
