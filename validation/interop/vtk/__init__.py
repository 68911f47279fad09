"""The ``vtk`` engine: a shadecheck export rendered by VTK's own vtkProperty Phong (OpenGL2, Mesa EGL).

``mapping`` (the scene's values as VTK parameters, the export's ``pipelines.vtk``), ``host`` (one worker
process per process), ``worker`` (the process that imports VTK and renders) and ``engine`` (the
registry's function).
"""
